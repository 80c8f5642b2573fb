"""The model update against finite differences and the LWR facts of lwr4.md."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from vfsensor.errors import InputError, ModelError, UnknownLinkError
from vfsensor.model import RobotModel


def random_states(robot: RobotModel, count: int = 20, seed: int = 0):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        q = rng.uniform(0.8 * robot.lower, 0.8 * robot.upper)
        yield q, rng.uniform(-1.5, 1.5, robot.n)


def test_coriolis_transpose_matches_dM_dt_identity(robot: RobotModel) -> None:
    # dM/dt = C + C^T, so C^T dq = (dM/dt) dq - C dq; dM/dt by central differences along dq,
    # C dq from Pinocchio's recursive Newton-Euler (an independent algorithm).
    h = 1e-6
    for q, dq in random_states(robot):
        state = robot.update(q, dq)
        dM = (robot.mass_matrix(q + h * dq) - robot.mass_matrix(q - h * dq)) / (2 * h)
        c_dq = pin.rnea(robot.pin, robot.pin.createData(), q, dq, np.zeros(robot.n)) - robot.gravity(q)
        np.testing.assert_allclose(state.coriolis_t_dq, dM @ dq - c_dq, atol=1e-6)


def test_point_jacobians_match_finite_differences(robot: RobotModel) -> None:
    rng = np.random.default_rng(1)
    h = 1e-7
    for q, _ in random_states(robot, seed=2):
        link = int(rng.integers(1, robot.n + 1))
        local = rng.uniform(-0.1, 0.1, 3)
        state = robot.update(q, np.zeros(robot.n))
        point = state.to_world(link, local)
        J = state.contact_jacobian(link, point, part="full")
        R0, _ = robot.link_placements(q)
        for j in range(robot.n):
            step = np.zeros(robot.n)
            step[j] = h
            plus = robot.update(q + step, np.zeros(robot.n))
            minus = robot.update(q - step, np.zeros(robot.n))
            velocity = (plus.to_world(link, local) - minus.to_world(link, local)) / (2 * h)
            dR = (plus.rotations[link] - minus.rotations[link]) / (2 * h) @ R0[link].T
            omega = np.array([dR[2, 1], dR[0, 2], dR[1, 0]])
            np.testing.assert_allclose(J[:3, j], velocity, atol=1e-6)
            np.testing.assert_allclose(J[3:, j], omega, atol=1e-6)
        np.testing.assert_array_equal(J[:, link:], 0.0)  # distal joints do not move the point
        np.testing.assert_allclose(state.contact_jacobian(link, point), J[:3])


def test_lwr4_kinematics_match_the_published_figures(lwr4: RobotModel) -> None:
    flange = lwr4.pin.getFrameId("lwr_flange")
    data = lwr4.pin.createData()
    pin.framesForwardKinematics(lwr4.pin, data, np.zeros(7))
    np.testing.assert_allclose(data.oMf[flange].translation, [0, 0, 1.178], atol=1e-12)
    pin.framesForwardKinematics(lwr4.pin, data, np.array([0, 0.3, 0, 0, 0, 0, 0]))
    np.testing.assert_allclose(data.oMf[flange].translation, [-0.2565, 0, 1.1392], atol=1e-4)
    q = np.array([0, np.pi / 2, -np.pi / 2, -np.pi / 4, np.pi / 2, 0, np.pi / 4])
    pin.framesForwardKinematics(lwr4.pin, data, q)
    _, p = lwr4.link_placements(q)
    np.testing.assert_allclose(p[4], [-0.4, 0, 0.31], atol=1e-9)  # elbow axis
    np.testing.assert_allclose(p[6], [-0.6758, -0.2758, 0.31], atol=1e-4)  # wrist
    np.testing.assert_allclose(data.oMf[flange].translation, [-0.7309, -0.3309, 0.31], atol=1e-4)
    assert 14 <= sum(lwr4.pin.inertias[j].mass for j in range(8)) + 2 <= 18
    np.testing.assert_allclose(np.rad2deg(lwr4.upper), [170, 120, 170, 120, 170, 120, 170])
    np.testing.assert_allclose(lwr4.effort_limit, [176, 176, 100, 100, 100, 38, 38])


def test_inertias_are_physical(robot: RobotModel) -> None:
    for j in range(1, robot.n + 1):
        inertia = robot.pin.inertias[j]
        eig = np.linalg.eigvalsh(inertia.inertia)
        assert inertia.mass > 0 and np.all(eig > 0)
        assert eig[0] + eig[1] >= eig[2] - 1e-12  # triangle inequality


def test_links_by_index_or_name(lwr4: RobotModel) -> None:
    assert lwr4.link_index(4) == 4
    assert lwr4.link_index("lwr_link_7") == 7
    assert lwr4.link_index("3") == 3
    for bad in (0, 8, "hand", 2.5, True):
        with pytest.raises(UnknownLinkError, match=r"valid links are 1\.\.7"):
            lwr4.link_index(bad)  # type: ignore[arg-type]


def test_bad_models_and_states(tmp_path, lwr4: RobotModel) -> None:
    with pytest.raises(ModelError, match="named robots are lwr4, planar3r, panda"):
        RobotModel("abb_irb")  # ur5 is a named robot now (example-robot-data)
    with pytest.raises(ModelError, match="not found"):
        RobotModel(tmp_path / "none.urdf")
    broken = tmp_path / "broken.urdf"
    broken.write_text("<robot name='x'><link name='a'></robot>")
    with pytest.raises(ModelError, match="cannot load URDF"):
        RobotModel(broken)
    class Described:  # any os.PathLike names a file
        def __fspath__(self) -> str:
            return str(lwr4.urdf_path)

    assert RobotModel(Described()).n == 7  # type: ignore[arg-type]
    binary = tmp_path / "binary.urdf"
    binary.write_bytes(bytes(np.random.default_rng(0).integers(128, 256, 300, dtype=np.uint8)))
    with pytest.raises(ModelError, match="not text"):
        RobotModel(binary)
    with pytest.raises(InputError, match=r"shape \(7,\)"):
        lwr4.update(np.zeros(6), np.zeros(7))
    with pytest.raises(InputError, match="NaN"):
        lwr4.update(np.full(7, np.nan), np.zeros(7))


def test_payload_and_perturbation_change_the_dynamics(lwr4: RobotModel) -> None:
    q = np.array([0, 1.0, 0, -1.0, 0, 0.5, 0])
    loaded = RobotModel("lwr4", payload=(2.0, [0, 0, 0.1]))
    extra = loaded.gravity(q) - lwr4.gravity(q)
    state = lwr4.update(q, np.zeros(7))
    point = state.to_world(7, [0, 0, 0.1])
    np.testing.assert_allclose(extra, -state.contact_jacobian(7, point).T @ [0, 0, -2.0 * 9.81], atol=1e-9)
    other = lwr4.perturbed(seed=3)
    assert not np.allclose(other.gravity(q), lwr4.gravity(q))
    np.testing.assert_allclose(RobotModel("lwr4").gravity(q), lwr4.gravity(q))  # original untouched


def test_every_non_finite_entry_is_caught_and_no_large_value_is_mistaken_for_one(lwr4: RobotModel) -> None:
    # NaN and +-inf anywhere are caught, and the largest floats are not mistaken for them
    for bad in (np.nan, np.inf, -np.inf):
        for j in range(7):
            q = np.zeros(7)
            q[j] = bad
            with pytest.raises(InputError, match="NaN or infinite"):
                lwr4.check_q(q)
    huge = np.full(7, np.finfo(float).max)
    huge[::2] *= -1
    assert np.array_equal(lwr4.check_q(huge), huge)


def test_link_indices_out_of_range_are_errors_not_crashes(lwr4: RobotModel) -> None:
    """Pinocchio reads past its arrays for an index beyond the model (a segfault for a
    Jacobian, another link's frame for -1): every index is checked first."""
    state = lwr4.update(np.zeros(7), np.zeros(7))
    for call in (lambda: state.jacobian(8), lambda: state.jacobian(-1), lambda: state.frame(-1),
                 lambda: state.link_point(9, np.zeros(3)), lambda: state.link_point_jacobian(9, np.zeros(3)),
                 lambda: state.link_point_jacobian("lwr_link_4", np.zeros(3))):
        with pytest.raises(UnknownLinkError, match=r"index 0\.\.7"):
            call()
    with pytest.raises(InputError, match=r"shape \(3,\)"):
        state.link_point(4, np.zeros(2))
    np.testing.assert_array_equal(state.link_point_jacobian(4, [0.0, 0.0, 0.1]),
                                  state.link_point_jacobian(4, np.array([0.0, 0.0, 0.1])))


def test_the_models_own_calls_leave_live_states_right(lwr4: RobotModel) -> None:
    """RobotModel.link_placements, gravity and mass_matrix share Pinocchio's data with the
    states: a state's frames and Jacobians stay its own after them."""
    rng = np.random.default_rng(3)
    q = rng.uniform(-1, 1, 7)
    state = lwr4.update(q, np.zeros(7))
    local = np.array([0.01, 0.02, 0.03])
    J, p = state.link_point_jacobian(5, local), state.link_point(5, local)
    for other in (lwr4.link_placements, lwr4.gravity, lwr4.mass_matrix):
        other(rng.uniform(-1, 1, 7))
        np.testing.assert_allclose(state.link_point_jacobian(5, local), J, atol=1e-15)
        np.testing.assert_allclose(state.link_point(5, local), p, atol=1e-15)


class _Loud(np.ndarray):
    """An array that fails when formatted."""

    def __repr__(self) -> str:
        raise AssertionError("formatted")


def test_a_valid_vector_is_checked_without_formatting_it(robot: RobotModel) -> None:
    # an array's repr costs more than a whole tick: the checks format a value only to refuse it
    q = np.zeros(robot.n).view(_Loud)
    robot.update(q, q)
    bad = np.zeros(robot.n, dtype=complex).view(_Loud)
    with pytest.raises(AssertionError, match="formatted"):
        robot.check_q(bad)
