"""The momentum observer against MuJoCo's true external torque."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from vfsensor.errors import InputError
from vfsensor.model import RobotModel
from vfsensor.observer import JointFriction, MomentumObserver
from vfsensor.sim.agents import HangingMass
from vfsensor.sim.controllers import JointTracker, hold, sinusoids
from vfsensor.sim.scenarios import (
    MOTION_AMPLITUDE,
    MOTION_FREQUENCY,
    MOTION_PHASE,
    MOTION_Q0,
    PUSH_START,
    free_motion,
    push_link4,
)
from vfsensor.sim.world import World


@pytest.fixture(scope="module")
def push():
    return push_link4(3.0)


def first_order(t: np.ndarray, u: np.ndarray, gain: float) -> np.ndarray:
    """dr/dt = K (u - r) for u held over each sample: the ideal residual."""
    out = np.zeros_like(u)
    for k in range(1, len(t)):
        a = np.exp(-gain * (t[k] - t[k - 1]))
        out[k] = a * out[k - 1] + (1 - a) * u[k]
    return out


def residual(rec, gain: float, **kw) -> np.ndarray:
    return MomentumObserver("lwr4", gain, **kw).run(rec.array("t"), rec.array("q"), rec.array("tau"),
                                                  rec.array("dq"))


@pytest.mark.parametrize(("gain", "rms_bound"), [(50, 0.05), (200, 0.02), (1000, 0.02)])
def test_residual_follows_the_true_external_torque(push, gain: float, rms_bound: float) -> None:
    t, tau_ext = push.array("t"), push.array("tau_ext")
    assert np.abs(push.array("dq")).max() > 0.9  # the robot really moves at about 1 rad/s
    r = residual(push, gain)
    scale = np.linalg.norm(tau_ext[t > PUSH_START], axis=1).mean()
    ideal = first_order(t, tau_ext, gain)
    assert np.abs(r - ideal).max() < 0.02 * scale
    settled = t >= PUSH_START + 0.3
    rms = np.sqrt(np.mean(np.sum((r[settled] - tau_ext[settled]) ** 2, axis=1)))
    assert rms < rms_bound * np.sqrt(np.mean(np.sum(tau_ext[settled] ** 2, axis=1)))


def test_no_contact_no_residual() -> None:
    rec = free_motion(3.0)
    assert np.abs(residual(rec, 50)).max() < 0.1
    derived = MomentumObserver("lwr4", 50).run(rec.array("t"), rec.array("q"), rec.array("tau"))
    assert np.abs(derived).max() < 0.1  # encoder positions only


def test_stable_for_any_gain(push) -> None:
    dt = 1e-3
    for gain in (2.5 / dt, 50 / dt):  # naive Euler diverges for K dt > 2
        r = residual(push, gain)
        assert np.all(np.isfinite(r))
        np.testing.assert_allclose(r[-1], push.array("tau_ext")[-1], atol=0.05)


def test_per_joint_gains_and_reset(push) -> None:
    gains = np.array([20, 40, 60, 80, 100, 120, 140.0])
    observer = MomentumObserver("lwr4", gains)
    t, q, tau, dq = (push.array(k) for k in ("t", "q", "tau", "dq"))
    for k in range(1500):
        observer.update(t[k], q[k], tau[k], dq[k])
    onset = int(np.searchsorted(t, PUSH_START))
    # after 0.5 s of contact, the slow joints lag more: per-joint exponential response
    lag = np.abs(observer.residual - push.array("tau_ext")[1499]) / np.abs(push.array("tau_ext")[1499]).clip(1e-3)
    assert lag[0] >= lag[-1] or np.abs(push.array("tau_ext")[1499][0]) < 1e-3
    observer.reset()
    np.testing.assert_array_equal(observer.residual, 0.0)
    observer.update(t[onset + 100], q[onset + 100], tau[onset + 100], dq[onset + 100])
    np.testing.assert_array_equal(observer.residual, 0.0)  # starts again from the current momentum


def test_a_gain_changed_while_running_sets_the_response(push) -> None:
    """K_I raised from 50 to 1000 /s at the push's onset: r then follows the ideal first-order
    response of the new gain (the filter's pole is not kept from the old one)."""
    t, q, tau, dq, tau_ext = (push.array(k) for k in ("t", "q", "tau", "dq", "tau_ext"))
    onset = int(np.searchsorted(t, PUSH_START))
    observer = MomentumObserver("lwr4", 50.0)
    for k in range(onset):
        observer.update(t[k], q[k], tau[k], dq[k])
    observer.gain = 1000.0
    r = np.array([observer.update(t[k], q[k], tau[k], dq[k]) for k in range(onset, onset + 200)])
    ideal = first_order(t[onset - 1: onset + 200], tau_ext[onset - 1: onset + 200], 1000.0)[1:]
    scale = np.abs(tau_ext[onset + 199]).max()
    assert np.abs(r[20:] - ideal[20:]).max() < 0.05 * scale  # the old gain's pole: a third of the torque off
    with pytest.raises(InputError, match="gain"):
        observer.gain = 0.0


def test_friction_model_removes_joint_friction() -> None:
    viscous = np.array([0.8, 0.8, 0.5, 0.5, 0.3, 0.2, 0.2])
    world = World("lwr4")
    world.model.dof_damping[:7] = viscous  # the real arm has viscous joint friction
    trajectory = sinusoids(MOTION_Q0, MOTION_AMPLITUDE, MOTION_FREQUENCY, MOTION_PHASE)
    world.reset(*trajectory(0.0)[:2])
    rec = world.run(2.0, JointTracker(trajectory))
    plain = residual(rec, 100)
    modelled = residual(rec, 100, friction=JointFriction(viscous=viscous))
    assert np.abs(plain).max() > 0.2  # friction looks like an external torque
    assert np.abs(modelled).max() < 0.02


def test_payload_model_removes_a_known_load() -> None:
    q = np.array([0, np.pi / 2, -np.pi / 2, -np.pi / 4, np.pi / 2, 0, np.pi / 4])
    robot = RobotModel("lwr4")
    point = robot.update(q, np.zeros(7)).to_world(7, [0, 0, 0.078])
    world = World("lwr4", agents=[HangingMass(7, point, 1.5, start=0.0)])
    world.reset(q)
    rec = world.run(3.0, JointTracker(hold(q)))
    plain = residual(rec, 50)
    loaded = MomentumObserver(RobotModel("lwr4", payload=(1.5, [0, 0, 0.078])), 50).run(
        rec.array("t"), rec.array("q"), rec.array("tau"), rec.array("dq"))
    assert np.abs(plain[-1]).max() > 5.0
    assert np.abs(loaded[-1]).max() < 0.05 * np.abs(plain[-1]).max()
    assert world.data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number == 0


def test_bad_samples_are_refused() -> None:
    observer = MomentumObserver("lwr4", 50)
    observer.update(0.0, np.zeros(7), np.zeros(7), np.zeros(7))
    with pytest.raises(InputError, match="increase strictly"):
        observer.update(0.0, np.zeros(7), np.zeros(7), np.zeros(7))
    with pytest.raises(InputError, match="NaN"):
        observer.update(0.001, np.zeros(7), np.full(7, np.nan), np.zeros(7))
    with pytest.raises(InputError, match=r"shape \(7,\)"):
        observer.update(0.001, np.zeros(6), np.zeros(7))
    with pytest.raises(InputError, match="> 0"):
        MomentumObserver("lwr4", -1.0)
    with pytest.raises(InputError, match="must be real numbers, got booleans"):
        observer.update(0.002, np.zeros(7, dtype=bool), np.zeros(7))
    with pytest.raises(InputError, match="one row per sample, got 3, 2, 3"):
        observer.run(np.arange(3) * 1e-3, np.zeros((2, 7)), np.zeros((3, 7)))
    assert observer.run([], np.zeros((0, 7)), np.zeros((0, 7))).shape == (0, 7)


@pytest.mark.parametrize("friction", [None, JointFriction(viscous=0.4, coulomb=0.2)])
def test_a_block_step_gives_what_the_steps_give(push, friction) -> None:
    """step_many over blocks (from a fresh observer, then continuing; stamps with jitter,
    per-joint gains) leaves the same residuals and state as step one sample at a time."""
    gains = np.array([20, 40, 60, 80, 100, 120, 140.0])
    onset = int(np.searchsorted(push.array("t"), PUSH_START))
    t, q, tau, dq = (push.array(k)[onset - 300: onset + 650] for k in ("t", "q", "tau", "dq"))
    t = t + np.random.default_rng(3).uniform(0, 2e-4, len(t))  # jittered sample period
    one, many = MomentumObserver("lwr4", gains, friction), MomentumObserver("lwr4", gains, friction)
    singles = np.array([one.step(t[k], q[k], tau[k], dq[k]) for k in range(900)])
    blocks = []
    for start, end in ((0, 1), (1, 400), (400, 900)):
        r, states = many.step_many(t[start:end], q[start:end], tau[start:end], dq[start:end])
        assert len(states) == end - start and states[-1] is many.state
        np.testing.assert_array_equal(states[-1].q, q[end - 1])
        blocks.append(r)
    np.testing.assert_allclose(np.vstack(blocks), singles, rtol=0, atol=1e-12)
    assert np.abs(singles).max() > 1.0  # the push is in the block
    for k in range(900, 950):  # and the two go on alike
        np.testing.assert_allclose(many.step(t[k], q[k], tau[k], dq[k]), one.step(t[k], q[k], tau[k], dq[k]),
                                   rtol=0, atol=1e-12)
