"""Camera-free localization: surface samples, one tick, the robot's motion, noise, two contacts.

Residuals are made by virtual work (finite differences of the forward kinematics, not the
library's Jacobians) at points drawn by ``validation.surface_points`` (its own sampler).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from kinematics import fd_torque
from vfsensor.errors import InputError, UnknownLinkError
from vfsensor.model import RobotModel
from vfsensor.perception.surface import RobotSurface, surface_samples
from vfsensor.proprioception import ResidualLocalizer
from vfsensor.robots import example_robot_data
from vfsensor.sim.sampling import surface_points

SPACING = 0.004  # the localizer's fine spacing


def push(normal: np.ndarray, rng: np.random.Generator, tangential: float = 0.3) -> np.ndarray:
    """A 10-50 N force into the surface, inside a friction cone of mu = ``tangential``."""
    t = rng.normal(size=3)
    t -= (t @ normal) * normal
    d = -normal + tangential * rng.uniform() * t / np.linalg.norm(t)
    return rng.uniform(10, 50) * d / np.linalg.norm(d)


def random_q(robot: RobotModel, rng: np.random.Generator) -> np.ndarray:
    return rng.uniform(np.maximum(robot.lower + 0.3, -2.0), np.minimum(robot.upper - 0.3, 2.0))


@pytest.fixture(scope="module")
def localizer(lwr4: RobotModel) -> ResidualLocalizer:
    return ResidualLocalizer(lwr4, residual_std=0.01, budget=None)


def test_surface_samples_lie_on_the_outer_surface_with_outward_normals(lwr4: RobotModel) -> None:
    eye = (np.tile(np.eye(3), (lwr4.n + 1, 1, 1)), np.zeros((lwr4.n + 1, 3)))
    for i, (points, normals) in enumerate(surface_samples(lwr4, 0.01)):
        assert len(points) > 50 and points.shape == normals.shape
        np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-12)
        own = RobotSurface(lwr4, links=[i])
        # on the union of the link's primitives: on one, inside none of the others (by more than
        # the 0.1 mm that surface_samples allows at seams)
        np.testing.assert_allclose(own.query(None, points, eye).distance, 0.0, atol=1e-4)
        outside = own.query(None, points + 1e-3 * normals, eye).distance > 0.9e-3 - 1e-6
        assert np.mean(outside) > 0.99  # (not quite all: normals on seams between primitives)


@pytest.mark.parametrize("link", [5, 6, 7])
def test_one_tick_pins_a_contact_with_five_or_more_informative_joints(
        lwr4: RobotModel, localizer: ResidualLocalizer, link: int) -> None:
    rng = np.random.default_rng(link)
    errors, force_errors, right = [], [], 0
    for _ in range(8):
        q = random_q(lwr4, rng)
        point, normal = surface_points(lwr4, q, link, 1, rng)
        force = push(normal[0], rng)
        localizer.reset()
        found = localizer.update(lwr4.update(q, np.zeros(7)), fd_torque(lwr4, q, link, point[0], force), link)
        assert len(found) == 1 and found[0].explained
        right += found[0].link == link  # (a force that hardly loads joint i fits link i - 1 too)
        errors.append(np.linalg.norm(found[0].point - point[0]))
        force_errors.append(np.linalg.norm(found[0].force - force) / np.linalg.norm(force))
        assert errors[-1] <= found[0].spread + SPACING  # the truth is within the spread
    # exact, every one: the search also starts where the tick's lines of action enter the link
    # (the basin is narrower than the fine spacing; without those starts 3 of these 24 pushes
    # were found 1.7-11 cm off)
    assert max(errors) < 1e-4 and right >= 7
    assert max(force_errors) < 0.01


def test_friction_cone_picks_the_entry_point_not_the_exit(lwr4: RobotModel, localizer: ResidualLocalizer) -> None:
    # a push straight through link 7's axis: the line of action meets the surface twice,
    # and both points explain r exactly without the cone
    q = np.array([0.3, 0.7, -0.4, -1.1, 0.6, 0.9, 0.2])
    state = lwr4.update(q, np.zeros(7))
    cyl = next(s for s in lwr4.shapes if s.link == 7)
    centre = state.to_world(7, cyl.placement[:3, 3])
    side = state.rotations[7] @ cyl.placement[:3, :3] @ np.array([1.0, 0.0, 0.0])
    entry, exit_ = centre + cyl.size[0] * side, centre - cyl.size[0] * side
    force = -30.0 * side  # pushes in at ``entry``, would pull at ``exit_``
    localizer.reset()
    found = localizer.update(state, fd_torque(lwr4, q, 7, entry, force), 7)
    assert np.linalg.norm(found[0].point - entry) < 3e-3
    assert np.linalg.norm(found[0].point - exit_) > 0.08
    np.testing.assert_allclose(found[0].force, force, atol=0.5)


def fixed_push(robot: RobotModel, rng: np.random.Generator, link: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A random configuration q0 and a push into the surface of ``link`` there, as a point and
    a force fixed in the link's frame (they move with it)."""
    q0 = random_q(robot, rng)
    point, normal = surface_points(robot, q0, link, 1, rng)
    R0, p0 = robot.link_placements(q0)
    return q0, R0[link].T @ (point[0] - p0[link]), R0[link].T @ push(normal[0], rng)


def test_motion_pins_a_contact_one_tick_cannot(lwr4: RobotModel) -> None:
    localizer = ResidualLocalizer(lwr4, residual_std=0.01, stride=1, budget=None)
    rng = np.random.default_rng(4)
    first_errors, first_spreads, last_errors, covered = [], [], [], []
    for _ in range(4):
        q0, local, local_force = fixed_push(lwr4, rng, 4)
        localizer.reset()
        for k in range(24):  # the arm moves, the point and force stay fixed on link 4
            q = q0 + 0.3 * np.sin(0.15 * k + np.arange(7))
            R, p = lwr4.link_placements(q)
            truth = R[4] @ local + p[4]
            found = localizer.update(lwr4.update(q, np.zeros(7)), fd_torque(lwr4, q, 4, truth, R[4] @ local_force), 4)
            error = np.linalg.norm(found[0].point - truth)
            covered.append(error <= found[0].spread + SPACING)
            if k == 0:
                first_errors.append(error)
                first_spreads.append(found[0].spread)
        last_errors.append(error)
    assert max(first_spreads) > 0.03  # one tick of a 4-joint contact cannot pin the point...
    assert np.median(last_errors) < 5e-3 and max(last_errors) < 0.02  # ...the motion does
    assert np.mean(covered) >= 0.9


def test_the_observers_lag_is_counted_as_noise_on_a_moving_arm(lwr4: RobotModel) -> None:
    # r is tau_ext through the observer's first-order filter (gain K): on a fast arm it trails
    # J^T F by about dtau/dt / K, far more than the stated noise; without the lag term the
    # points found on links 6-7 here are 4-22 mm off and a third of them outside the spread
    K, dt = 50.0, 1e-3
    localizer = ResidualLocalizer(lwr4, residual_std=0.005, lag=1.0 / K, budget=None)
    rng = np.random.default_rng(6)
    errors, covered = [], []
    for link in (6, 7, 6, 7):
        q0, local, local_force = fixed_push(lwr4, rng, link)
        phase = rng.uniform(0.0, 2 * np.pi, 7)
        localizer.reset()
        r = None
        for k in range(700):
            t = k * dt
            q, dq = q0 + 0.4 * np.sin(3.0 * t + phase), 1.2 * np.cos(3.0 * t + phase)
            R, p = lwr4.link_placements(q)
            truth = R[link] @ local + p[link]
            tau = fd_torque(lwr4, q, link, truth, R[link] @ local_force)
            r = tau if r is None else r + (1.0 - np.exp(-K * dt)) * (tau - r)  # the observer's filter
            if k >= 100:  # the contact's 0.6 s: 30 ticks of evidence
                found = localizer.update(lwr4.update(q, dq), r, link, t)
        error = np.linalg.norm(found[0].point - truth)
        errors.append(error)
        covered.append(error <= found[0].spread + SPACING)
    assert np.median(errors) < 3e-3
    assert all(covered)


def test_locate_gives_updates_points_without_the_forces(lwr4: RobotModel) -> None:
    """``locate`` (the sensor's call) runs the same search as ``update``: the same points, in
    link frames, the same spreads and verdict, call by call."""
    a, b = ResidualLocalizer(lwr4, residual_std=0.01), ResidualLocalizer(lwr4, residual_std=0.01)
    rng = np.random.default_rng(9)
    q0, local, local_force = fixed_push(lwr4, rng, 5)
    for k in range(60):
        q = q0 + 0.2 * np.sin(0.05 * k + np.arange(7))
        R, p = lwr4.link_placements(q)
        r = fd_torque(lwr4, q, 5, R[5] @ local + p[5], R[5] @ local_force)
        state = lwr4.update(q, np.zeros(7))
        full, points = a.update(state, r, 5, 1e-3 * k), b.locate(state, r, 5, 1e-3 * k)
        assert len(full) == len(points) and b.explained == all(c.explained for c in full)
        for c, (link, at, spread) in zip(full, points):
            assert c.link == link and c.spread == spread
            np.testing.assert_allclose(state.to_world(link, at), c.point, atol=1e-12)
    assert points


def test_no_call_does_more_than_its_budget_and_the_first_answers(lwr4: RobotModel) -> None:
    """Real time (1 kHz, a tick of evidence every 20 calls): the work of every call, counted
    in candidates scored at a tick, stays within the budget, the first call of a contact
    included (it answers at once, provisionally); the search spread over the calls still
    pins a link-4 contact over the motion."""
    localizer = ResidualLocalizer(lwr4, residual_std=0.01)
    assert localizer.budget is not None and localizer.stride == 20
    rng = np.random.default_rng(5)
    work, first_covered, last_errors, last_covered = [], [], [], []
    for _ in range(3):
        q0, local, local_force = fixed_push(lwr4, rng, 4)
        localizer.reset()
        for k in range(24 * 20):
            q = q0 + 0.3 * np.sin(0.15 * k / 20 + np.arange(7))
            R, p = lwr4.link_placements(q)
            truth = R[4] @ local + p[4]
            before = localizer.evaluations
            found = localizer.update(lwr4.update(q, np.zeros(7)), fd_torque(lwr4, q, 4, truth, R[4] @ local_force), 4)
            work.append(localizer.evaluations - before)
            if k == 0:
                assert len(found) == 1  # an answer at once...
                first_covered.append(np.linalg.norm(found[0].point - truth) <= found[0].spread + SPACING)
                assert not localizer._idle  # ...while the search goes on over the next calls
        last_errors.append(np.linalg.norm(found[0].point - truth))
        last_covered.append(last_errors[-1] <= found[0].spread + SPACING)
    assert max(work) <= localizer.budget and max(work) > localizer.budget / 4
    assert all(first_covered)  # the provisional spread is honest too
    assert np.median(last_errors) < 5e-3 and all(last_covered)


@pytest.mark.parametrize("name", ["xarm7", "panda"])
def test_mesh_arms_in_real_time(name: str) -> None:
    """Third-party arms with mesh geometry: the moving arm pushed on link 5 or 6, every call
    within the budget; the truth (virtual work of the force) within the reported spread."""
    if example_robot_data() is None:
        pytest.skip("example-robot-data is not installed")
    robot = RobotModel(name)
    localizer = ResidualLocalizer(robot, residual_std=0.01)
    rng = np.random.default_rng(3)
    work, errors, covered = [], [], []
    for link in (5, 6):
        q0 = random_q(robot, rng)
        point, normal = surface_points(robot, q0, link, 1, rng)
        R0, p0 = robot.link_placements(q0)
        local, local_force = R0[link].T @ (point[0] - p0[link]), R0[link].T @ push(normal[0], rng)
        localizer.reset()
        for k in range(12 * 20):
            q = q0 + 0.3 * np.sin(0.15 * k / 20 + np.arange(robot.n))
            R, p = robot.link_placements(q)
            truth = R[link] @ local + p[link]
            before = localizer.evaluations
            found = localizer.update(robot.update(q, np.zeros(robot.n)),
                                     fd_torque(robot, q, link, truth, R[link] @ local_force), link)
            work.append(localizer.evaluations - before)
        errors.append(np.linalg.norm(found[0].point - truth))
        covered.append(errors[-1] <= found[0].spread + SPACING)
    assert max(work) <= localizer.budget  # type: ignore[operator]
    assert all(covered) and np.median(errors) < 0.02


def test_noisy_residual_localized_within_the_spread(lwr4: RobotModel) -> None:
    std = 0.05
    localizer = ResidualLocalizer(lwr4, residual_std=std, stride=1, budget=None)
    rng = np.random.default_rng(8)
    errors, covered = [], []
    for link in (5, 6, 7):
        for _ in range(3):
            q = random_q(lwr4, rng)
            point, normal = surface_points(lwr4, q, link, 1, rng)
            clean = fd_torque(lwr4, q, link, point[0], push(normal[0], rng))
            state = lwr4.update(q, np.zeros(7))
            localizer.reset()
            for _ in range(10):  # the arm holding still: only the noise changes
                found = localizer.update(state, clean + rng.normal(0, std, 7), link)
            errors.append(np.linalg.norm(found[0].point - point[0]))
            covered.append(errors[-1] <= found[0].spread + SPACING)
            assert found[0].explained
    assert np.median(errors) < 0.01
    assert np.mean(covered) >= 0.85


def two_pushes(lwr4: RobotModel, localizer: ResidualLocalizer, seed: int,
               single: ResidualLocalizer | None = None) -> tuple[list, list, list, np.ndarray, np.ndarray]:
    """Pushes on links 4 and 7 of a moving arm (24 ticks), the detector's link 4: what the
    localizer (and ``single``) found at the end, the truths, the last q and r."""
    rng = np.random.default_rng(seed)
    q0 = np.array([0.2, 0.6, -0.3, -1.2, 0.4, 0.8, 0.1])
    p7, n7 = surface_points(lwr4, q0, 7, 1, rng)
    p4, n4 = surface_points(lwr4, q0, 4, 1, rng)
    R0, o0 = lwr4.link_placements(q0)
    fixed = [(7, R0[7].T @ (p7[0] - o0[7]), R0[7].T @ push(n7[0], rng)),
             (4, R0[4].T @ (p4[0] - o0[4]), R0[4].T @ push(n4[0], rng))]
    localizer.reset()
    if single is not None:
        single.reset()
    found, alone = [], []
    for k in range(24):
        q = q0 + 0.3 * np.sin(0.15 * k + np.arange(7))
        R, o = lwr4.link_placements(q)
        truths = [R[i] @ c + o[i] for i, c, _ in fixed]
        r = sum(fd_torque(lwr4, q, i, t, R[i] @ f) for (i, _, f), t in zip(fixed, truths))
        state = lwr4.update(q, np.zeros(7))
        found = localizer.update(state, r, 4)
        if single is not None:
            alone = single.update(state, r, 4)
    return found, alone, truths, q, r


@pytest.mark.slow
@pytest.mark.parametrize("seed", [5, 0])
def test_two_contacts_when_one_cannot_explain_the_residual(lwr4: RobotModel, seed: int) -> None:
    """Pushes on links 4 and 7 of a moving arm. Seed 5: the pair is found. Seed 0: it is not
    within the 24 ticks (links 7 and 4, but the points not pinned), and the localizer says the
    residual stays unexplained rather than reporting a pair that does not fit as certain."""
    localizer = ResidualLocalizer(lwr4, residual_std=0.01, stride=1, budget=None)
    single = ResidualLocalizer(lwr4, residual_std=0.01, stride=1, max_contacts=1, budget=None)
    found, alone, truths, q, r = two_pushes(lwr4, localizer, seed, single)
    assert not alone[0].explained  # one point is not enough, and says so
    if seed == 0:
        assert not all(c.explained for c in found)
        return
    assert len(found) == 2 and found[0].explained and found[1].explained
    assert {c.link for c in found} == {4, 7}
    # the two forces reproduce the residual (where exactly the points are stays loose:
    # 10 unknowns against 7 residuals per tick, pinned only as far as the motion goes)
    A = [fd_torque(lwr4, q, c.link, c.point, c.force) for c in found]
    assert np.linalg.norm(sum(A) - r) < 0.05 * np.linalg.norm(r)
    assert min(np.linalg.norm(c.point - truths[0]) for c in found if c.link == 7) < 0.04


@pytest.mark.slow
def test_a_pair_reported_as_explained_is_the_true_one(lwr4: RobotModel) -> None:
    """Ten seeded pairs of pushes (links 4 and 7): a pair on other links can fit the window
    nearly as well (10 unknowns a tick against 7 residuals), so the search starts from the
    detector's link too; whatever it reports as explaining r is on the true links, and it
    finds several."""
    localizer = ResidualLocalizer(lwr4, residual_std=0.01, stride=1, budget=None)
    right = 0
    for seed in range(10):
        found = two_pushes(lwr4, localizer, seed)[0]
        if all(c.explained for c in found):
            assert sorted(c.link for c in found) == [4, 7], seed
            right += 1
    assert right >= 3


def test_bad_input_raises_vfsensor_errors(lwr4: RobotModel, localizer: ResidualLocalizer) -> None:
    with pytest.raises(InputError, match="residual_std"):
        ResidualLocalizer(lwr4, residual_std=0.0)
    with pytest.raises(InputError, match="max_contacts"):
        ResidualLocalizer(lwr4, max_contacts=3)
    with pytest.raises(InputError, match="window"):
        ResidualLocalizer(lwr4, window=0)
    with pytest.raises(InputError, match="budget"):
        ResidualLocalizer(lwr4, budget=10)
    state = lwr4.update(np.zeros(7), np.zeros(7))
    with pytest.raises(InputError, match="shape"):
        localizer.update(state, np.zeros(6), 4)
    with pytest.raises(UnknownLinkError, match="valid links"):
        localizer.update(state, np.zeros(7), 9)
    with pytest.raises(InputError, match="ModelState"):
        localizer.update(np.zeros(7), np.zeros(7), 4)  # type: ignore[arg-type]


@pytest.mark.slow
def test_benchmark_quick_mode_runs() -> None:
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
    import camera_free

    result = camera_free.main(["--quick"])
    static = result["table"]["static, noise-free"]["links"]
    assert all(row["error_mm"][0] < 5.0 for row in static.values())
    # the host's baseline: a fixed computation sized to the median call
    assert 0.5 < result["table"]["host_update_us"]["time"][0] / result["table"]["time_update_us"][0] < 2.0


@pytest.mark.slow
def test_an_unpinned_contact_is_reported_at_the_centre_of_what_fits() -> None:
    """The moving LWR pushed on link 4 in MuJoCo (8 seeded pushes of the camera-free bench),
    with realistic noise and a perturbed model: four informative joints leave a patch of the
    surface that fits within the noise, and the model's errors move the best fit about
    within it. The point reported is the patch's centre: median error under 2 cm (the best
    fit's is 22 mm), the truth within the spread every time."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
    import camera_free

    cache: dict = {}
    cases = [camera_free.run_case("lwr4", 4, 400 + j, True, True, cache, 1.2) for j in range(8)]
    assert all(c["detected"] and c["within_spread"] for c in cases)
    assert np.median([c["error"] for c in cases]) < 0.02


@pytest.mark.slow
def test_the_near_singular_force_cases_move_inside_the_joint_limits() -> None:
    """The Panda cannot straighten joints 4 and 6 (limits -0.07 and -0.0175 rad): the bench's
    near-singular pushes move within the limits, so MuJoCo's external torque is the push
    alone, and the force estimated from it at the known point is right to the sample
    period's averaging (a limit's constraint torque once made it 96 % off)."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
    import camera_free

    forces = camera_free.force_near_singular("panda", [1], False, 1.2)
    assert forces["left_at_a_limit"] == 0 and len(forces["rms_error_pct_map_exact_torque"]) >= 2
    assert max(forces["rms_error_pct_map_exact_torque"]) < 3.0
    # every one of the three links tried is a case or counted as left out
    left = forces["left_at_a_limit"] + forces["left_outside_the_range"] + forces["left_no_configuration"]
    assert len(forces["rms_error_pct_map"]) + left == 3
