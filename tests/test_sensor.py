"""The VirtualForceSensor facade on MuJoCo runs, scored against the simulator's truth."""

from __future__ import annotations

import gc

import numpy as np
import pytest

from vfsensor.errors import InputError
from vfsensor.model import RobotModel
from vfsensor.sensor import VirtualForceSensor, _below
from vfsensor.sim.agents import PointForce
from vfsensor.sim.controllers import JointTracker, hold
from vfsensor.sim.hands import Hand
from vfsensor.sim.sampling import surface_points
from vfsensor.sim.world import World

Q = np.array([0.3, 0.7, -0.2, -1.3, 0.4, 0.9, 0.2])


def run_sensor(world: World, sensor: VirtualForceSensor, duration: float, hands: list[Hand] | None = None):
    controller = JointTracker(hold(world.q))
    out = []
    for k in range(round(duration / world.dt)):
        tau = controller(world)
        world.tau = np.clip(tau, -world.robot.effort_limit, world.robot.effort_limit)
        q, dq, tau_m = world.measure()
        seen = None
        if hands and k % 33 == 0:
            seen = np.array([h.hand_position(world) for h in hands])
        out.append((world.t, sensor.update(world.t, q, tau_m, dq, hands=seen)))
        world.step(tau)
    return out


def test_tracked_hand_gives_the_contact_and_its_force() -> None:
    robot = RobotModel("lwr4")
    point = robot.update(Q, np.zeros(7)).to_world(5, [0.0, -0.08, 0.32])
    hand = Hand(5, point, force=15.0, start=0.3, end=5.0, label="h1")
    world = World(robot, agents=[hand])
    world.reset(Q)
    sensor = VirtualForceSensor(robot, gain=100.0, max_distance=0.08)
    out = run_sensor(world, sensor, 1.5, [hand])
    _, est = out[-1]
    f_true, p_true, link = hand.contact(world)
    assert est.contact and link == 5 and len(est.contacts) == 1
    c = est.contacts[0]
    assert c.link == 5 and c.source == "hands" and c.observed_dims == 3
    assert np.linalg.norm(c.point - p_true) < 0.005
    assert np.linalg.norm(c.force - f_true) < 0.05 * np.linalg.norm(f_true)
    assert np.all(c.force_std > 0) and np.all(c.force_std < 1.0)
    assert not any(e.contact for tt, e in out if tt < 0.2)  # nothing before the touch


@pytest.mark.parametrize(("link", "seed"), [(6, 0), (7, 1), (5, 2), (7, 3), (6, 5)])
def test_without_camera_the_residual_locates_the_contact(link: int, seed: int) -> None:
    """A push into the surface of a distal link: the residual alone gives a point whose
    force explains r, and the truth lies within the reported spread (the points that fit
    as well); where the spread is small the point is pinned."""
    robot = RobotModel("lwr4")
    points, normals = surface_points(robot, Q, link, 1, np.random.default_rng(seed))
    force = -15.0 * normals[0]  # into the surface
    world = World(robot, agents=[PointForce(link, points[0], force, start=0.2)])
    world.reset(Q)
    sensor = VirtualForceSensor(robot, gain=100.0)
    _, est = run_sensor(world, sensor, 1.0)[-1]
    assert est.contact and len(est.contacts) == 1 and sensor.explained
    c = est.contacts[0]
    assert c.source == "residual"
    error = np.linalg.norm(c.point - points[0])
    assert error <= max(0.01, c.spread)
    if c.spread < 0.02:
        assert error < 0.01 and c.link == link
    J = est.state.contact_jacobian(c.link, c.point)
    assert np.linalg.norm(J.T @ c.force - est.residual) < 0.05 * np.linalg.norm(est.residual)
    # the force's uncertainty includes the point's: the truth lies within it
    assert np.linalg.norm(c.force - force) <= 3 * np.linalg.norm(c.force_std) + 0.02 * np.linalg.norm(force)


def test_the_search_starts_while_the_detector_confirms_a_contact() -> None:
    """The detector declares a contact min_duration after the residual first crosses the
    threshold; the camera-free search starts at the crossing, so the contact's first tick
    already reports a point and does no more work than any other call (its budget)."""
    robot = RobotModel("lwr4")
    points, normals = surface_points(robot, Q, 6, 1, np.random.default_rng(0))
    world = World(robot, agents=[PointForce(6, points[0], -15.0 * normals[0], start=0.2)])
    world.reset(Q)
    sensor = VirtualForceSensor(robot, gain=100.0)
    localizer = sensor.fallback
    assert localizer is not None and localizer.budget is not None
    controller = JointTracker(hold(world.q))
    units, estimates = [], []
    for _ in range(300):
        tau = controller(world)
        world.tau = tau
        q, dq, tau_m = world.measure()
        before = localizer._units
        estimates.append(sensor.update(world.t, q, tau_m, dq))
        units.append(localizer._units - before)
        world.step(tau)
    first = next(k for k, e in enumerate(estimates) if e.contact)
    assert sum(units[:first]) > 0  # the search ran before the contact was declared
    assert estimates[first].contacts and estimates[first].contacts[0].source == "residual"
    assert max(units[first:]) <= localizer.budget


def test_tare_removes_the_bias_of_a_wrong_model() -> None:
    truth = RobotModel("lwr4")
    world = World(truth)
    world.reset(Q)
    sensor = VirtualForceSensor(truth.perturbed(seed=5, mass_rel=0.05), gain=100.0)
    rest = run_sensor(world, sensor, 0.5)
    bias = np.array([e.residual for _, e in rest[-100:]])
    assert np.abs(bias.mean(axis=0)).max() > 0.3  # the model error looks like a touch
    sensor.tare(bias)
    _, est = run_sensor(world, sensor, 0.2)[-1]
    assert np.abs(est.residual).max() < 0.05 and not est.contact


def test_bad_samples() -> None:
    sensor = VirtualForceSensor("lwr4")
    sensor.update(0.0, Q, np.zeros(7), np.zeros(7))
    rejected = sensor.update(0.001, np.full(7, np.nan), np.zeros(7), np.zeros(7))
    assert not rejected.valid and "q has non-finite values" in (rejected.fault or "")
    with pytest.raises(InputError, match="shape"):
        sensor.update(0.002, np.zeros(6), np.zeros(7), np.zeros(7))
    with pytest.raises(InputError):
        sensor.update(0.002, Q, np.zeros(7), np.zeros(7), hands=np.zeros((2, 2)))


def test_bad_arguments_are_vfsensor_errors() -> None:
    from vfsensor.detection import ContactDetector
    from vfsensor.errors import VfsensorError
    from vfsensor.observer import JointFriction, MomentumObserver

    for make in (lambda: MomentumObserver("lwr4", gain="abc"), lambda: ContactDetector(7, threshold="x"),
                 lambda: JointFriction(viscous=np.nan), lambda: JointFriction(smoothing=0.0),
                 lambda: MomentumObserver("lwr4", friction=JointFriction(viscous=[1.0, 2.0])),
                 lambda: VirtualForceSensor(None), lambda: VirtualForceSensor(123),  # type: ignore[arg-type]
                 lambda: VirtualForceSensor("lwr4", detector="x"), lambda: VirtualForceSensor("lwr4", friction=0.1),
                 lambda: VirtualForceSensor("lwr4", residual_std="x"),
                 lambda: VirtualForceSensor("lwr4", max_distance="x"),
                 lambda: VirtualForceSensor("lwr4", full_wrench="no"), lambda: VirtualForceSensor("lwr4").tare("abc"),
                 lambda: ContactDetector(7).isolate(np.zeros(3)),
                 lambda: RobotModel("lwr4").update(Q, np.zeros(7)).contact_jacobian(4, [0, 0, 0.5], part="angular")):
        with pytest.raises(VfsensorError):
            make()
    sensor = VirtualForceSensor("lwr4")
    for q in (Q + 1e-3j, [0j] * 7):  # NumPy would drop the imaginary part
        with pytest.raises(InputError, match="must be real"):
            sensor.update(0.0, q, np.zeros(7), np.zeros(7))
    for block in (np.tile(Q + 1e-3j, (2, 1)), np.zeros((2, 7), dtype=bool)):  # as update refuses them
        with pytest.raises(InputError, match="must be real"):
            sensor.update_many([0.0, 0.001], block, np.zeros((2, 7)))
    with pytest.raises(InputError, match="must be numeric"):  # a ragged list, as before
        sensor.update(0.0, [0, 0, 0, 0, 0, 0, [0, 1]], np.zeros(7), np.zeros(7))
    with pytest.raises(InputError, match="time stamp"):
        sensor.update("later", Q, np.zeros(7), np.zeros(7))
    with pytest.raises(InputError, match="no camera"):
        sensor.update(0.0, Q, np.zeros(7), np.zeros(7), depth=np.zeros((480, 640), np.float32))


def test_a_refused_frame_leaves_the_sensor_as_it_was() -> None:
    sensor = VirtualForceSensor("lwr4")
    sensor.update(0.0, Q, np.zeros(7), np.zeros(7))
    with pytest.raises(InputError):
        sensor.update(0.001, Q, np.zeros(7), np.zeros(7), hands=[[0.0, np.nan, 1.0]])
    sensor.update(0.001, Q, np.zeros(7), np.zeros(7))  # the same tick again is fine


def test_cross_check_flags_a_tracked_hand_that_is_not_the_one_pushing() -> None:
    """A push on link 7 (MuJoCo). A tracker that sees a hand at the pushed point agrees with
    the residual; one that sees a hand resting on link 4 (the wrong hand) is reported with
    the distance to where the residual puts the contact."""
    robot = RobotModel("lwr4")
    points, normals = surface_points(robot, Q, 7, 1, np.random.default_rng(1))
    wrong, wrong_normals = surface_points(robot, Q, 4, 1, np.random.default_rng(4))
    for hand_at, normal, near in ((points[0], normals[0], True), (wrong[0], wrong_normals[0], False)):
        world = World(robot, agents=[PointForce(7, points[0], -15.0 * normals[0], start=0.2)])
        world.reset(Q)
        sensor = VirtualForceSensor(robot, gain=100.0, max_distance=0.05, cross_check=True)
        palm = (hand_at + 0.01 * normal)[None]  # the arm holds still: the palm stays there
        controller, est = JointTracker(hold(world.q)), None
        for k in range(round(0.8 / world.dt)):
            tau = controller(world)
            world.tau = tau
            q, dq, tau_m = world.measure()
            est = sensor.update(world.t, q, tau_m, dq, hands=palm if k % 33 == 0 else None)
            world.step(tau)
        assert est is not None and est.contact and len(est.contacts) == 1
        c = est.contacts[0]
        assert c.source == "hands" and c.disagreement is not None
        if near:
            assert c.link == 7 and c.disagreement < 0.04  # the residual alone: a few cm on a still arm
        else:
            assert c.link == 4 and c.disagreement > 0.15
            assert np.linalg.norm(hand_at - points[0]) > 0.15  # the truth: the two are that far apart
    plain = VirtualForceSensor(robot)
    plain.attach(7, points[0])
    assert plain.update(0.0, Q, np.zeros(7), np.zeros(7)).contacts[0].disagreement is None


def _pushed_motion(robot: RobotModel, ticks: int, link: int, local: np.ndarray, force: float):
    """The benchmark's moving arm (inverse dynamics) with a force pushing on ``link`` at a
    point fixed to it from 0.1 s on: M ddq + ... = tau + J^T F, so tau = tau_free - J^T F."""
    from vfsensor.benchmark import motion

    t, q, dq, tau = motion(robot, ticks)
    tau = tau.copy()
    forces = np.zeros((ticks, 3))
    for k in np.flatnonzero(t >= 0.1):
        s = robot.update(q[k], dq[k])
        forces[k] = force * s.frame(link)[0] @ np.array([0.0, 0.0, -1.0])
        tau[k] -= s.contact_jacobian(link, s.to_world(link, local)).T @ forces[k]
    return t, q, dq, tau, forces


def _assert_same(one: list, many: list, atol: float) -> None:
    """The estimates of update_many as those of update: verdicts exactly, residuals to 1e-12
    Nm, contacts' points, forces, stds and projectors to ``atol``."""
    assert len(many) == len(one)
    for a, b in zip(one, many):
        assert (a.valid, a.fault, a.contact, a.detection) == (b.valid, b.fault, b.contact, b.detection)
        np.testing.assert_allclose(a.residual, b.residual, rtol=0, atol=1e-12)
        assert len(a.contacts) == len(b.contacts)
        for ca, cb in zip(a.contacts, b.contacts):
            assert (ca.link, ca.kind, ca.observed_dims, ca.source) == (cb.link, cb.kind, cb.observed_dims, cb.source)
            for name in ("point", "force", "force_std", "projector"):
                np.testing.assert_allclose(getattr(ca, name), getattr(cb, name), rtol=0, atol=atol)
            assert ca.spread == pytest.approx(cb.spread, abs=atol)


def test_a_block_gives_what_the_ticks_give_one_by_one() -> None:
    robot = RobotModel("lwr4")
    local = np.array([0.0, 0.0, 0.05])
    t, q, dq, tau, forces = _pushed_motion(robot, 600, 6, local, 20.0)
    tau[400, 2] = np.nan  # a bad sample: its block goes tick by tick
    sensors = []
    for _ in range(2):
        s = VirtualForceSensor(robot, gain=100.0)
        s.attach(6, robot.update(q[0], dq[0]).to_world(6, local))
        sensors.append(s)
    one = [sensors[0].update(t[k], q[k], tau[k], dq[k]) for k in range(len(t))]
    many = sensors[1].update_many(t[:300], q[:300], tau[:300], dq[:300]) + \
        sensors[1].update_many(t[300:], q[300:], tau[300:], dq[300:])
    _assert_same(one, many, atol=1e-10)
    assert not many[400].valid and "tau has non-finite" in str(many[400].fault)
    late = [e for e in many[450:] if e.contact]
    assert late and all(np.linalg.norm(e.contacts[0].force - forces[450 + i]) < 1.0 for i, e in enumerate(many[450:]))


@pytest.mark.parametrize("case", ["located", "jump"])
def test_blocks_of_any_size_give_what_the_ticks_give(case: str) -> None:
    """Blocks of one sample, blocks that go on from ticks and from other blocks, contacts
    located from the residual, and a block that starts right where a rejected joint jump that
    stays is accepted (the observer restarts there, as it does tick by tick, instead of
    integrating the leap): update_many gives what update gives."""
    robot = RobotModel("lwr4")
    t, q, dq, tau, _ = _pushed_motion(robot, 500, 6, np.array([0.0, 0.0, 0.05]), 20.0)
    if case == "jump":
        q = q.copy()
        q[250:, 0] += 0.1  # a spliced log: the joint is elsewhere from sample 250 on
    one = VirtualForceSensor(robot, gain=100.0)
    ticks = [one.update(t[k], q[k], tau[k], dq[k]) for k in range(len(t))]
    if case == "jump":
        at = next(k for k in range(250, len(t)) if not str(ticks[k].fault).startswith("q["))
        assert ticks[at].fault == "restarted where the joints jumped to"
        cuts = [0, 100, 251, at, len(t)]  # the jump rejected in a block; the next block starts at its end
    else:
        assert any(c.source == "residual" for e in ticks for c in e.contacts)
        cuts = [0, 1, 2, 90, 91, 150, 300, len(t)]
    many = VirtualForceSensor(robot, gain=100.0)
    blocks = [many.update(t[0], q[0], tau[0], dq[0])]  # a tick first, then blocks
    for a, b in zip([1, *cuts[2:-1]], cuts[2:]):
        blocks += many.update_many(t[a:b], q[a:b], tau[a:b], dq[a:b])
    _assert_same(ticks, blocks, atol=1e-8)


def test_a_new_located_contact_does_not_inherit_the_last_ones_point_uncertainty() -> None:
    """The force std a residual-located point's spread adds is taken afresh for a new
    contact, even on the same link with the same number of points."""
    from vfsensor.detection import NO_CONTACT, Detection
    from vfsensor.sensor import _Point

    robot = RobotModel("lwr4")
    state = robot.update(Q, np.zeros(7))
    points, normals = surface_points(robot, Q, 6, 2, np.random.default_rng(1))
    touch = Detection(True, 6, "intentional", 0.0)
    local = [state.to_local(6, p) for p in points]
    r = [state.contact_jacobian(6, p).T @ (-30.0 * n) for p, n in zip(points, normals)]
    sensor = VirtualForceSensor(robot, residual_std=0.01)
    first = _Point(6, local[0], "residual", 0.02)
    sensor._estimate(state, r[0], touch, [first])
    sensor._seen = [first]
    sensor._points(0.1, state, r[0], NO_CONTACT)  # that contact ends
    second = [_Point(6, local[1], "residual", 0.2)]
    after = sensor._estimate(state, r[1], touch, second)[0][0]
    fresh = VirtualForceSensor(robot, residual_std=0.01)._estimate(state, r[1], touch, second)[0][0]
    np.testing.assert_allclose(after.force_std, fresh.force_std, rtol=1e-12)
    assert np.linalg.norm(fresh.force_std) > 0.1  # the spread does widen it


def test_a_bad_block_is_refused_whole() -> None:
    sensor = VirtualForceSensor("lwr4")
    with pytest.raises(InputError, match=r"q must have shape \(3, 7\)"):
        sensor.update_many([0.0, 0.001, 0.002], np.zeros((3, 6)), np.zeros((3, 7)))
    with pytest.raises(InputError, match="one-dimensional"):
        sensor.update_many([[0.0, 0.001]], np.zeros((2, 7)), np.zeros((2, 7)))
    with pytest.raises(InputError, match="must be numbers"):
        sensor.update_many(["a", "b"], np.zeros((2, 7)), np.zeros((2, 7)))
    assert sensor.update(0.0, Q, np.zeros(7), np.zeros(7)).valid  # nothing changed


def test_an_unpinned_point_widens_the_force_std_and_can_drop_observed_directions() -> None:
    """r = J^T F at a point of link 4 (closed form). Reported at that point with a growing
    spread, the force stays right in the directions still observed, but its std grows with the
    spread; a direction whose std passes half the force scale no longer counts as observed,
    and the reported force has no part along it (its projector is that of the rest)."""
    from vfsensor.detection import Detection
    from vfsensor.sensor import _Point

    robot = RobotModel("lwr4")
    state = robot.update(Q, np.zeros(7))
    points, normals = surface_points(robot, Q, 4, 1, np.random.default_rng(0))
    force = -30.0 * normals[0]
    r = state.contact_jacobian(4, points[0]).T @ force
    touch = Detection(True, 4, "intentional", 0.0)
    for scale, dims_far in ((50.0, 3), (10.0, 2)):
        sensor = VirtualForceSensor(robot, force_scale=scale, residual_std=0.01)
        stds, dims = [], []
        for spread in (0.0, 0.05, 0.2):
            sensor.reset()  # a new contact: its point's force change taken afresh
            c = sensor._estimate(state, r, touch, [_Point(4, state.to_local(4, points[0]), "residual", spread)])[0][0]
            stds.append(np.linalg.norm(c.force_std))
            dims.append(c.observed_dims)
            P = c.projector
            assert np.linalg.matrix_rank(P, tol=1e-9) == c.observed_dims
            np.testing.assert_allclose(P @ c.force, c.force, atol=1e-9)  # nothing outside the observed directions
            assert np.linalg.norm(P @ (c.force - force)) < 0.05 * np.linalg.norm(force)
        assert stds[0] < stds[1] < stds[2] and stds[2] > 10 * stds[0]
        assert dims[0] == 3 and dims[2] <= dims_far


def test_no_phantom_force_where_the_residual_cannot_place_the_push() -> None:
    """The moving LWR pushed with 20 N on link 4 (MuJoCo), located from the residual alone:
    the push's direction leaves the friction cone of its surface, so no point fits it well and
    the point found is uncertain by centimetres. At a wrong point near a singular Jacobian the
    least-squares force is kilonewtons (1.2 kN at t = 2.4 s, 61 times the push, when it was
    reported whole); the directions that the point's uncertainty leaves unknown are not
    reported, so no contact reports ten times the true force, and every force lies within its
    own projector's range (the directions counted as observed)."""
    from vfsensor.sim.scenarios import scenario

    rec = scenario("push-link4").run(3.0, None, False)
    t, q, dq, tau = rec.array("t"), rec.array("q"), rec.array("dq"), rec.array("tau")
    true = np.linalg.norm(np.column_stack([rec.array(f"f1_{a}") for a in "xyz"]), axis=1)
    sensor = VirtualForceSensor("lwr4", gain=50.0)
    largest, located = 0.0, 0
    for k in range(len(t)):
        estimate = sensor.update(t[k], q[k], tau[k], dq[k])
        for c in estimate.contacts:
            assert c.source == "residual"
            np.testing.assert_allclose(c.projector @ c.force, c.force, atol=1e-6)
            largest = max(largest, float(np.linalg.norm(c.force)))
            located += 1
    assert located > 1000 and np.max(true) == pytest.approx(20.0, rel=0.01)
    assert largest < 10 * np.max(true)


def test_a_spread_that_shrinks_step_by_step_does_not_shrink_the_force_uncertainty_with_it() -> None:
    """At a tick of ``push-link4`` (2.457 s) and a point of link 4 near a singular Jacobian (where
    the camera-free search once put the contact at that tick), the force's change over a point's
    spread is far from linear in the spread: a spread that shrinks from 15 cm to 12 mm by 0.6 a
    tick, its change scaled down each tick, ended a hundred times under the variance measured
    at 12 mm directly (how a 0.75 kN phantom hid behind a 12 N std). Kept, and measured anew
    whenever the spread halves, it stays within 4x."""
    from vfsensor.sensor import _Point
    from vfsensor.sim.scenarios import scenario

    rec = scenario("push-link4").run(3.0, None, False)
    t, q, dq, tau = rec.array("t"), rec.array("q"), rec.array("dq"), rec.array("tau")
    sensor = VirtualForceSensor("lwr4", gain=50.0)
    for k in range(len(t)):
        estimate = sensor.update(t[k], q[k], tau[k], dq[k])
        if t[k] >= 2.456 and estimate.contacts:
            break
    state, r = estimate.state, estimate.residual
    link, local = 4, np.array([0.0561, -0.0325, 0.0057])  # [m], link 4's frame
    point = state.to_world(link, local)

    def covariance(spreads: list[float]) -> np.ndarray:
        fresh = VirtualForceSensor("lwr4", gain=50.0)
        at = fresh._estimator.estimate(state, r, [link], [point]).forces
        for spread in spreads:
            var = fresh._point_covariance(state, r, [_Point(link, local, "residual", spread)], [point], at)
        return var[0]

    spreads = [0.15 * 0.6**j for j in range(6)]
    stepwise, direct = covariance(spreads), covariance(spreads[-1:])
    assert np.trace(direct) > 100.0**2  # a steep place: the force moves by hundreds of N within 12 mm
    assert 0.25 < np.trace(stepwise) / np.trace(direct) < 4.0


def test_the_force_scale_check_agrees_with_the_eigenvalues() -> None:
    """``_below`` (leading minors of limit I - S) says whether every eigenvalue of a symmetric
    3x3 S is under the limit as ``eigvalsh`` does, on seeded random covariances from rank 0
    to 3 and limits on both sides of their largest eigenvalue."""
    rng = np.random.default_rng(7)
    for _ in range(2000):
        A = rng.normal(size=(3, int(rng.integers(0, 4)))) * 10.0 ** rng.uniform(-3, 3)
        S = A @ A.T
        top = float(np.linalg.eigvalsh(S)[-1])
        for limit in (top * 0.9 + 1e-9, top * 1.1 + 1e-9, rng.uniform(0, 2 * top + 1.0)):
            assert _below(S, limit) == bool(top < limit), (S, limit)


def test_the_build_leaves_no_young_objects_for_a_tick_to_collect() -> None:
    """Objects left in the young generations are traversed by the first collection that
    comes during the ticks (measured: a gen-1 collection of a build's leftovers, 0.7 ms in
    a tick); the build moves them to the oldest."""
    VirtualForceSensor("lwr4", gain=100.0)  # (the first build in a process also imports)
    gc.collect()
    sensor = VirtualForceSensor("lwr4", gain=100.0)
    young = len(gc.get_objects(generation=0)) + len(gc.get_objects(generation=1))
    assert young < 20, f"{young} objects young after the build"
    assert sensor.fallback is not None


@pytest.mark.slow
def test_a_push_off_the_friction_cone_is_located_once_the_cone_is_wide_enough() -> None:
    """The moving Panda pushed on link 4 by a force fixed in the base frame: as the link turns
    the push leans up to 39 degrees off the surface's normal, outside the default cone (27
    degrees), where no point near the truth fits and the residual is explained elsewhere.
    With ``contact_friction=1`` (45 degrees) the point is found and its spread covers it."""
    from vfsensor.experiments.runs import signals
    from vfsensor.runner import run_log
    from vfsensor.sim.scenarios import push

    rec = push(3.0, robot="panda")
    truth = np.column_stack([rec.array(f"f1_p{a}") for a in "xyz"])
    errors = {}
    for mu in (0.5, 1.0):
        sensor = VirtualForceSensor("panda", gain=50.0, contact_friction=mu)
        late = [(k, e) for k, e in enumerate(run_log(sensor, signals(rec))) if e.contacts and e.t > 1.8]
        error = np.array([np.linalg.norm(e.contacts[0].point - truth[k]) for k, e in late])
        covered = np.mean([err <= e.contacts[0].spread + 0.004 for err, (_, e) in zip(error, late)])
        errors[mu] = (float(np.median(error)), float(covered))
    assert errors[1.0][0] < 0.01 and errors[1.0][1] > 0.9
    assert errors[0.5][0] > 0.03  # the default cone's answer: elsewhere
    with pytest.raises(InputError, match="contact_friction"):
        VirtualForceSensor("panda", contact_friction=-1.0)
