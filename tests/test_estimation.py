"""Contact force estimation, eqs. (9)-(11): recovery, observability, separation, uncertainty."""

from __future__ import annotations

import numpy as np
import pytest

from kinematics import fd_torque
from vfsensor.errors import InputError, UnknownLinkError
from vfsensor.estimation import (
    ContactPoint,
    DampingRule,
    estimate_forces,
    stacked_jacobian_t,
    unobserved_part,
)
from vfsensor.model import RobotModel


def random_contact(robot: RobotModel, rng: np.random.Generator, link: int | None = None) -> tuple:
    """A random configuration within the limits and a point near a link's frame."""
    lower, upper = np.maximum(robot.lower, -2.5), np.minimum(robot.upper, 2.5)
    q = rng.uniform(lower, upper)
    state = robot.update(q, np.zeros(robot.n))
    link = int(rng.integers(1, robot.n + 1)) if link is None else link
    point = state.positions[link] + rng.uniform(-0.12, 0.12, 3)
    return state, ContactPoint(link, point)


def test_planar_3r_example_of_fig_3() -> None:
    robot = RobotModel("planar3r")
    state = robot.update([0.0, 0.0, np.pi / 4], np.zeros(3))
    c1, F1 = ContactPoint(1, np.array([0.5, 0.0, 0.0])), np.array([-1.0, -1.0, 0.0])
    est = estimate_forces(state, fd_torque(robot, state.q, 1, c1.point, F1), [c1])
    np.testing.assert_allclose(est.forces[0], [0.0, -1.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(est.unobserved_part(F1)[0], [-1.0, 0.0, 0.0], atol=1e-12)
    assert est.rank == 1 and est.condition == np.inf and est.unobservable_basis.shape == (3, 2)
    c2, F2 = ContactPoint(2, np.array([1.5, 0.0, 0.0])), np.array([-1.0, 0.0, 0.0])
    r2 = fd_torque(robot, state.q, 2, c2.point, F2)
    np.testing.assert_allclose(r2, 0.0, atol=1e-9)  # absorbed by the structure
    est2 = estimate_forces(state, r2, [c2])
    np.testing.assert_allclose(est2.forces[0], 0.0, atol=1e-9)
    np.testing.assert_allclose(unobserved_part(est2, F2)[0], F2, atol=1e-12)  # reported, not invented
    assert est2.observable_fraction(F2) == pytest.approx(0.0, abs=1e-12)


def test_jacobian_transpose_matches_virtual_work(robot: RobotModel) -> None:
    rng = np.random.default_rng(11)
    for _ in range(5):
        state, contact = random_contact(robot, rng)
        force = rng.normal(0, 10, 3)
        A = stacked_jacobian_t(state, [contact])
        np.testing.assert_allclose(A @ force, fd_torque(robot, state.q, contact.link, contact.point, force),
                                   atol=1e-6)


@pytest.mark.parametrize("rule", [DampingRule.none(), None], ids=["undamped", "default-rule"])
def test_observable_force_recovered_and_unobservable_part_reported(robot: RobotModel, rule) -> None:
    rng = np.random.default_rng(7)
    undamped = 0
    for _ in range(60):
        state, contact = random_contact(robot, rng)
        force = rng.normal(0, 20, 3)
        r = stacked_jacobian_t(state, [contact]) @ force
        est = estimate_forces(state, r, [contact], damping=rule)
        if est.damping > 0:
            continue  # near-singular: the damped estimate is biased on purpose (tested below)
        undamped += 1
        P = est.observable
        np.testing.assert_allclose(P @ P, P, atol=1e-12)
        np.testing.assert_allclose(est.forces[0], P @ force, atol=1e-9 * max(1.0, np.linalg.norm(force)))
        lost = est.unobserved_part(force)[0]
        np.testing.assert_allclose(est.forces[0] + lost, force, atol=1e-9 * np.linalg.norm(force))
        # what is lost produces no residual: it is truly invisible, not mis-estimated
        np.testing.assert_allclose(stacked_jacobian_t(state, [contact]) @ lost, 0.0, atol=1e-9)
        assert est.rank + est.unobservable_basis.shape[1] == 3
        if est.rank == 3:
            assert np.linalg.norm(lost) < 1e-9 * np.linalg.norm(force)
    assert undamped >= 50


def test_paper_double_contact_is_separable(lwr4: RobotModel) -> None:
    q = [0.0, np.pi / 2, -np.pi / 2, -np.pi / 4, np.pi / 2, 0.0, np.pi / 4]
    state = lwr4.update(q, np.zeros(7))
    contacts = [ContactPoint(7, np.array([-0.7371, -0.3371, 0.326])),
                ContactPoint(4, np.array([-0.5414, -0.1414, 0.326]))]
    forces = np.array([[0.0, 0.0, -1.93 * 9.81], [0.0, 0.0, -2.03 * 9.81]])
    r = stacked_jacobian_t(state, contacts) @ forces.reshape(-1)
    est = estimate_forces(state, r, contacts)
    assert est.rank == 6 and est.damping == 0.0  # s_min = 6.7 mm > eps: no damping bias
    np.testing.assert_allclose(est.forces, forces, atol=1e-9)


def test_full_wrench_needs_six_informative_residuals(lwr4: RobotModel) -> None:
    state = lwr4.update([0.3, 0.7, -0.4, -1.1, 0.6, 0.9, 0.2], np.zeros(7))
    wrench = np.array([3.0, -5.0, 8.0, 0.4, -0.3, 0.2])
    for link, rank in ((7, 6), (6, 6), (4, 4), (3, 3)):
        contact = ContactPoint(link, state.positions[link] + np.array([0.05, -0.04, 0.03]))
        r = stacked_jacobian_t(state, [contact], full_wrench=True) @ wrench
        est = estimate_forces(state, r, [contact], full_wrench=True)
        assert est.rank == rank and est.moments is not None
        assert est.unobservable_basis.shape == (6, 6 - rank)
        stacked = np.concatenate([est.forces[0], est.moments[0]])
        np.testing.assert_allclose(stacked, est.observable @ wrench, atol=1e-9)  # minimum-norm solution
        if rank == 6:
            np.testing.assert_allclose(stacked, wrench, atol=1e-9)
        else:
            assert np.linalg.norm(est.unobserved_part(wrench)) > 0.1


def test_two_contacts_separated_when_stacked_jacobian_has_full_rank(robot: RobotModel) -> None:
    rng = np.random.default_rng(3)
    separated = 0
    for _ in range(40):
        links = np.sort(rng.choice(np.arange(1, robot.n + 1), 2, replace=False))
        state, c1 = random_contact(robot, rng, int(links[0]))
        c2 = ContactPoint(int(links[1]), state.positions[links[1]] + rng.uniform(-0.12, 0.12, 3))
        forces = rng.normal(0, 15, (2, 3))
        A = stacked_jacobian_t(state, [c1, c2])
        est = estimate_forces(state, A @ forces.reshape(-1), [c1, c2], damping=DampingRule.none())
        assert est.rank == np.linalg.matrix_rank(A, tol=1e-9 * np.linalg.norm(A, 2))
        if est.rank == 6:
            separated += 1
            np.testing.assert_allclose(est.forces, forces, atol=1e-9 * np.abs(forces).max())
            assert np.isfinite(est.condition)
        else:
            np.testing.assert_allclose(est.forces.reshape(-1), est.observable @ forces.reshape(-1), atol=1e-8)
    if robot.n >= 6:
        assert separated >= 5  # pairs with a proximal link (1, 2) have too few residuals
    else:  # a planar arm: 3 residuals can never separate 2 x 3 unknowns
        assert separated == 0


@pytest.mark.parametrize("rule", [DampingRule.none(), DampingRule(threshold=1.0, max_damping=0.2)],
                         ids=["undamped", "damped"])
def test_covariance_matches_monte_carlo(lwr4: RobotModel, rule: DampingRule) -> None:
    rng = np.random.default_rng(5)
    state = lwr4.update([0.1, 0.8, -0.2, -1.3, 0.5, 0.7, 0.0], np.zeros(7))
    contacts = [ContactPoint(5, state.positions[5] + [0.06, 0.0, 0.02]),
                ContactPoint(7, state.positions[7] + [0.0, 0.05, 0.04])]
    std = np.array([0.3, 0.3, 0.1, 0.1, 0.02, 0.02, 0.02])
    force = rng.normal(0, 10, 6)
    clean = stacked_jacobian_t(state, contacts) @ force
    est = estimate_forces(state, clean, contacts, residual_std=std, damping=rule)
    assert (est.damping > 0) == (rule.threshold > 0)
    samples = np.array([estimate_forces(state, clean + rng.normal(0, std), contacts, damping=rule).forces.reshape(-1)
                        for _ in range(4000)])
    empirical = np.cov(samples.T)
    assert np.linalg.norm(empirical - est.covariance) < 0.08 * np.linalg.norm(est.covariance)
    np.testing.assert_allclose(samples.mean(axis=0), est.forces.reshape(-1),
                               atol=4 * np.sqrt(np.diag(est.covariance)).max() / np.sqrt(len(samples)))
    np.testing.assert_allclose(est.force_std().reshape(-1), np.sqrt(np.diag(est.covariance)))


def test_damping_grows_only_below_the_threshold_and_is_continuous() -> None:
    rule = DampingRule(threshold=0.01, max_damping=0.02)
    assert rule.damping(0.02) == 0.0 and rule.damping(0.01) == 0.0
    assert rule.damping(0.0) == pytest.approx(0.02)
    values = [rule.damping(s) for s in np.linspace(0.0, 0.01, 11)]
    assert np.all(np.diff(values) <= 0)
    # planar 3R, contact on link 2 at (1 + a, b): s_min -> 0 as the point nears the link line
    robot = RobotModel("planar3r")
    state = robot.update([0.0, 0.0, 0.5], np.zeros(3))
    r = np.array([1.0, 0.4, 0.0])
    on_line = estimate_forces(state, r, [ContactPoint(2, np.array([1.3, 0.0, 0.0]))], damping=rule)
    assert on_line.rank == 1
    previous = None
    for b in (1e-3, 1e-5, 1e-8):
        est = estimate_forces(state, r, [ContactPoint(2, np.array([1.3, b, 0.0]))], damping=rule)
        assert est.rank == 2 and est.damping > 0
        assert np.linalg.norm(est.gain, 2) <= 1 / (2 * est.damping) + 1e-9  # noise gain capped
        previous = est
    assert previous is not None
    # uniform DLS also shrinks the well-conditioned direction by s^2 / (s^2 + lambda^2): the
    # near-singular estimate tends to the rank-deficient one up to (lambda / s_max)^2
    s_max = np.linalg.norm(stacked_jacobian_t(state, [ContactPoint(2, np.array([1.3, 0.0, 0.0]))]), 2)
    bound = (rule.max_damping / s_max) ** 2 * np.linalg.norm(on_line.forces) + 1e-6
    assert np.linalg.norm(previous.forces - on_line.forces) <= bound


def test_bad_input_raises_vfsensor_errors(lwr4: RobotModel) -> None:
    state = lwr4.update(np.zeros(7), np.zeros(7))
    ok = ContactPoint(4, np.array([0.0, 0.0, 0.7]))
    with pytest.raises(InputError, match="shape"):
        estimate_forces(state, np.zeros(6), [ok])
    with pytest.raises(InputError, match="NaN"):
        estimate_forces(state, np.full(7, np.nan), [ok])
    with pytest.raises(UnknownLinkError, match="valid links"):
        estimate_forces(state, np.zeros(7), [ContactPoint(8, np.zeros(3))])
    with pytest.raises(InputError, match="point"):
        estimate_forces(state, np.zeros(7), [ContactPoint(4, np.zeros(2))])
    with pytest.raises(InputError, match="at least one"):
        estimate_forces(state, np.zeros(7), [])
    with pytest.raises(InputError, match="ContactPoint"):
        estimate_forces(state, np.zeros(7), [(4, [0, 0, 0.7])])  # type: ignore[list-item]
    with pytest.raises(InputError, match="residual_std"):
        estimate_forces(state, np.zeros(7), [ok], residual_std=-1.0)
    with pytest.raises(InputError, match="residual_std"):
        estimate_forces(state, np.zeros(7), [ok], residual_std=np.ones(3))
    with pytest.raises(InputError, match="DampingRule"):
        DampingRule(threshold=float("nan"))
    est = estimate_forces(state, np.zeros(7), [ok])
    with pytest.raises(InputError, match="true stacked"):
        est.unobserved_part(np.zeros(4))


def _near_singular_lwr(lwr4: RobotModel) -> tuple:
    """The nearly stretched LWR (joints 2, 4, 6 near 0) pushed on link 5 where J^T's s_min is ~2 mm."""
    q = np.array([-1.09, -0.09, 0.08, 0.04, -0.04, -0.11, 1.3])
    state = lwr4.update(q, np.zeros(7))
    contact = ContactPoint(5, state.to_world(5, [0.0147, 0.0582, 0.32]))  # on link 5's surface
    s = np.linalg.svd(stacked_jacobian_t(state, [contact]), compute_uv=False)
    return state, contact, s


def test_noise_free_data_near_a_singularity_gives_the_exact_force(lwr4: RobotModel) -> None:
    state, contact, s = _near_singular_lwr(lwr4)
    assert 1e-4 < s[-1] < 5e-3  # near-singular, not rank-deficient
    force = np.array([12.0, -30.0, 8.0])
    r = fd_torque(lwr4, state.q, 5, contact.point, force)  # virtual work: independent of the Jacobian
    exact = estimate_forces(state, r, [contact], method="map")  # residual_std 0: no damping
    np.testing.assert_allclose(exact.forces[0], force, atol=1e-3)
    assert exact.damping == 0.0
    damped = estimate_forces(state, r, [contact], method="damped")  # the paper's rule loses some of it
    assert damped.damping > 0 and np.linalg.norm(damped.forces[0] - force) > 1.0


def test_map_estimate_is_the_posterior_mean(lwr4: RobotModel) -> None:
    state, contact, _ = _near_singular_lwr(lwr4)
    std = np.array([0.08, 0.08, 0.05, 0.05, 0.02, 0.02, 0.02])
    r = np.random.default_rng(1).normal(0, 1.0, 7)
    est = estimate_forces(state, r, [contact], residual_std=std, force_scale=40.0, method="map")
    A = stacked_jacobian_t(state, [contact])
    inv = np.diag(1 / std**2)
    posterior = np.linalg.solve(A.T @ inv @ A + np.eye(3) / 40.0**2, A.T @ inv @ r)  # Bayes, written out
    np.testing.assert_allclose(est.forces[0], posterior, rtol=1e-9, atol=1e-9)
    assert est.damping == pytest.approx(0.08 / 40.0)


def test_map_has_the_smallest_error_when_forces_and_noise_are_as_stated(lwr4: RobotModel) -> None:
    state, contact, _ = _near_singular_lwr(lwr4)
    rng = np.random.default_rng(9)
    A = stacked_jacobian_t(state, [contact])
    std, scale = 0.05, 30.0
    sq = {"map": 0.0, "damped": 0.0, "pinv": 0.0}
    for _ in range(400):
        force = rng.normal(0, scale, 3)
        r = A @ force + rng.normal(0, std, 7)
        for name, kwargs in (("map", {"method": "map"}), ("damped", {"method": "damped"}),
                             ("pinv", {"damping": DampingRule.none()})):  # (the plain pseudo-inverse)
            est = estimate_forces(state, r, [contact], residual_std=std, force_scale=scale, **kwargs)
            sq[name] += float(np.sum((est.forces[0] - force) ** 2))
    assert sq["map"] < 0.8 * min(sq["damped"], sq["pinv"])  # the Bayes estimate beats both


def test_map_covariance_matches_monte_carlo(lwr4: RobotModel) -> None:
    rng = np.random.default_rng(12)
    state, contact, _ = _near_singular_lwr(lwr4)
    std = np.array([0.3, 0.3, 0.1, 0.1, 0.02, 0.02, 0.02])
    clean = stacked_jacobian_t(state, [contact]) @ np.array([5.0, -10.0, 3.0])
    est = estimate_forces(state, clean, [contact], residual_std=std, method="map")
    samples = np.array([estimate_forces(state, clean + rng.normal(0, std), [contact], residual_std=std,
                                        method="map").forces[0] for _ in range(4000)])
    assert np.linalg.norm(np.cov(samples.T) - est.covariance) < 0.08 * np.linalg.norm(est.covariance)


def test_bad_method_and_force_scale_raise(lwr4: RobotModel) -> None:
    state = lwr4.update(np.zeros(7), np.zeros(7))
    ok = ContactPoint(4, np.array([0.0, 0.0, 0.7]))
    with pytest.raises(InputError, match="method"):
        estimate_forces(state, np.zeros(7), [ok], method="bayes")  # type: ignore[arg-type]
    with pytest.raises(InputError, match="force_scale"):
        estimate_forces(state, np.zeros(7), [ok], force_scale=0.0)


@pytest.mark.parametrize(("method", "std", "full", "two"), [
    ("map", 0.05, False, False), ("damped", 0.0, False, False),
    ("map", [0.2, 0.1, 0.1, 0.05, 0.02, 0.01, 0.01], False, True), ("damped", 0.05, True, False),
    ("map", 0.05, True, True)])
def test_a_batch_estimates_as_one_at_a_time(method: str, std, full: bool, two: bool) -> None:
    """Random configurations and points on every link (rank-deficient ones included):
    estimate_many gives what estimate gives for each."""
    from vfsensor.estimation import ForceEstimator

    robot, rng = RobotModel("lwr4"), np.random.default_rng(7)
    estimator = ForceEstimator(robot.n, std, method, full_wrench=full)  # type: ignore[arg-type]
    cases = []
    for k in range(40):
        state, c = random_contact(robot, rng, link=1 + k % robot.n)
        contacts = [c] + ([random_contact(robot, rng, link=robot.n)[1]] if two else [])
        cases.append((state, rng.normal(0, 3, robot.n), contacts))
    A = np.array([stacked_jacobian_t(s, cs, full) for s, _, cs in cases])
    batch = estimator.estimate_many(A, np.array([r for _, r, _ in cases]))
    for (state, r, contacts), b in zip(cases, batch):
        a = estimator.estimate(state, r, [c.link for c in contacts], [c.point for c in contacts])
        assert (a.rank, a.block) == (b.rank, b.block) and a.damping == pytest.approx(b.damping, abs=1e-12)
        assert a.condition == pytest.approx(b.condition, rel=1e-9)
        scale = 1 + np.abs(a.stacked).max()
        np.testing.assert_allclose(b.stacked, a.stacked, atol=1e-9 * scale)
        np.testing.assert_allclose(b.force_std(), a.force_std(), atol=1e-9)
        np.testing.assert_allclose(b.observable, a.observable, atol=1e-9)
        np.testing.assert_allclose(b.covariance, a.covariance, atol=1e-9)
