"""Calibration from free motion, checked against simulated imperfect robots whose truth is
known: MuJoCo's compiled inertias, the drives' friction, offsets and scale."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

from vfsensor.calibration import Calibration, calibrate, consistent, filtered_acceleration, residuals
from vfsensor.cli import main
from vfsensor.errors import InputError, VfsensorWarning
from vfsensor.io.table import write_table
from vfsensor.model import RobotModel
from vfsensor.sensor import VirtualForceSensor
from vfsensor.sim.agents import PointForce
from vfsensor.sim.imperfect import Imperfections
from vfsensor.sim.scenarios import free_motion, moving_world, push_point
from vfsensor.sim.world import Recording, SensorNoise, World

GAIN = 50.0


def signals(rec: Recording) -> tuple[np.ndarray, ...]:
    return rec.array("t"), rec.array("q"), rec.array("dq"), rec.array("tau")


@pytest.fixture(scope="module")
def lwr_case(lwr4: RobotModel) -> tuple[Imperfections, Calibration]:
    """An imperfect LWR calibrated on a minute of one excitation."""
    imperfect = Imperfections.draw(lwr4, seed=11)
    rec = free_motion(60.0, SensorNoise.realistic(1), robot=lwr4, imperfect=imperfect, motion_seed=101)
    with warnings.catch_warnings():
        warnings.simplefilter("error", VfsensorWarning)
        cal = calibrate(lwr4, *signals(rec), gain=GAIN, recording="excitation")
    return imperfect, cal


def floor(imperfect: Imperfections, robot: RobotModel, rec: Recording) -> np.ndarray:
    """Per joint RMS residual of the observer that knows the imperfect robot exactly."""
    observer = imperfect.observer(World(robot, imperfect=imperfect), GAIN)
    t, q, dq, tau = signals(rec)
    r = observer.run(t, q, tau, dq)
    return np.sqrt((r[rec.array("t") > 0.1] ** 2).mean(axis=0))


def test_the_fit_finds_the_drives_and_reaches_the_noise_floor(lwr4: RobotModel, lwr_case) -> None:
    imperfect, cal = lwr_case
    np.testing.assert_allclose(cal.coulomb, imperfect.coulomb, atol=0.05 + 0.05 * imperfect.coulomb.max())
    np.testing.assert_allclose(cal.offset, imperfect.offset, atol=0.1)  # (up to 0.3 Nm; it trades with gravity)
    # gravity (links off by 10-20 %, the tool on the last): the calibrated model's against the
    # true one's (MuJoCo's compiled bodies), along other motion (masses alone are not
    # identifiable; what they do is)
    true = imperfect.observer(World(lwr4, imperfect=imperfect)).robot
    fitted = cal.model(lwr4)
    qs = free_motion(5.0, None, robot=lwr4, motion_seed=505).array("q")[::50]
    g_true = np.array([true.gravity(q) for q in qs])
    before = np.sqrt(((np.array([lwr4.gravity(q) for q in qs]) - g_true) ** 2).mean())
    after = np.sqrt(((np.array([fitted.gravity(q) for q in qs]) - g_true) ** 2).mean())
    assert after < 0.1 * before, (after, before)  # (what is left is under the noise)
    assert all(consistent(p) for p in cal.inertias)
    # other motion, held out entirely: before, the model error; after, the sensor noise alone
    test = free_motion(10.0, SensorNoise.realistic(2), robot=lwr4, imperfect=imperfect, motion_seed=202)
    settled = test.array("t") > 0.1
    before = np.sqrt((residuals(lwr4, *signals(test), GAIN)[settled] ** 2).mean(axis=0))
    after = np.sqrt((residuals(lwr4, *signals(test), GAIN, cal)[settled] ** 2).mean(axis=0))
    best = floor(imperfect, lwr4, test)
    assert (before > 5 * best).all()
    # within 1.5x of the floor, or 10 mNm of it (half the torque noise the simulation adds:
    # the distal joints' floor is a few mNm)
    assert (after < np.maximum(1.5 * best, best + 0.01)).all(), (after, best)
    assert (cal.rms_after < 0.2 * cal.rms_before).all()


def test_no_false_contact_in_free_motion_and_a_push_is_caught(lwr4: RobotModel, lwr_case) -> None:
    imperfect, cal = lwr_case
    test = free_motion(20.0, SensorNoise.realistic(3), robot=lwr4, imperfect=imperfect, motion_seed=303)
    sensor = VirtualForceSensor(lwr4, gain=GAIN, calibration=cal, locate=False)
    t, q, dq, tau = signals(test)
    assert not any(e.contact for e in sensor.update_many(t, q, tau, dq))
    plain = VirtualForceSensor(lwr4, gain=GAIN, locate=False)  # the URDF model: contact most of the time
    assert np.mean([e.contact for e in plain.update_many(t, q, tau, dq)]) > 0.5
    # a 10 N push on link 6 of the moving imperfect arm: declared within 20 ms
    force = PointForce(6, np.zeros(3), 10.0 * np.array([0.0, 0.6, -0.8]), start=1.0)
    world, tracker = moving_world([force], SensorNoise.realistic(4), lwr4, imperfect, motion_seed=404)
    force.point = push_point(world, 6)
    force.bind(world)
    rec = world.run(1.5, tracker)
    sensor = VirtualForceSensor(lwr4, gain=GAIN, calibration=cal, locate=False)
    estimates = sensor.update_many(*[signals(rec)[k] for k in (0, 1, 3, 2)])
    onset = next(e.t for e in estimates if e.contact)
    assert 1.0 <= onset <= 1.02


def test_a_calibration_file_round_trips_and_refuses_another_robot(lwr_case, tmp_path: Path) -> None:
    _, cal = lwr_case
    path = cal.save(tmp_path / "cal.toml")
    text = path.read_text()
    assert "excitation" in text and "Nm s/rad" in text
    back = Calibration.load(path)
    for name in ("inertias", "viscous", "coulomb", "offset", "envelope", "sigma", "rms_before", "rms_after"):
        np.testing.assert_array_equal(getattr(back, name), getattr(cal, name))
    with pytest.raises(InputError, match="another URDF"):
        back.check(RobotModel("lwr4", payload=(1.0, np.zeros(3))))
    with pytest.raises(InputError, match="7 joints"):
        VirtualForceSensor("planar3r", calibration=path)
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace("[drives]", "[drive]"))
    with pytest.raises(InputError, match="not a vfsensor calibration"):
        Calibration.load(bad)


@pytest.mark.filterwarnings("ignore:the recording lasts")
def test_a_recording_that_cannot_support_a_fit_is_refused(lwr4: RobotModel) -> None:
    rec = free_motion(3.0, None, robot=lwr4)
    with pytest.raises(InputError, match="5 s or more"):
        calibrate(lwr4, *signals(rec))
    t = np.arange(0.0, 8.0, 1e-3)
    q = np.tile(np.array([0.2, 0.6, -0.3, -1.2, 0.4, 0.8, 0.1]), (len(t), 1))
    q[:, :6] += 0.3 * np.sin(t)[:, None]  # joint 7 never moves
    with pytest.raises(InputError, match="lwr_joint_7 move less"):
        calibrate(lwr4, t, q, None, np.zeros_like(q))
    with pytest.raises(InputError, match="NaN"):
        calibrate(lwr4, t, np.where(t[:, None] > 4, np.nan, q), None, np.zeros_like(q))


def test_the_envelope_follows_the_filtered_acceleration_as_the_detector_does(lwr_case) -> None:
    _, cal = lwr_case
    rng = np.random.default_rng(5)
    t = np.cumsum(np.full(200, 1e-3))
    dq = np.cumsum(rng.normal(0.0, 0.01, (200, cal.n)), axis=0)
    detector = cal.detector()
    expected = cal.thresholds(dq, filtered_acceleration(t, dq, cal.gain))
    for k in range(len(t)):
        detector.step(float(t[k]), np.zeros(cal.n), dq=dq[k])
        np.testing.assert_allclose(detector.thresholds_now(), expected[k], rtol=1e-9)


def test_calibrate_command_writes_a_file_that_estimate_uses(lwr4: RobotModel, tmp_path: Path) -> None:
    imperfect = Imperfections.draw(lwr4, seed=12)
    log = tmp_path / "free.csv"
    write_table(log, free_motion(12.0, SensorNoise.realistic(6), robot=lwr4, imperfect=imperfect,
                                 motion_seed=7).columns())
    cal = tmp_path / "cal.toml"
    assert main(["calibrate", str(log), "--robot", "lwr4", "--out", str(cal)]) == 0
    out = tmp_path / "r.csv"
    assert main(["residual", str(log), "--robot", "lwr4", "--calibration", str(cal), "--out", str(out)]) == 0
    assert main(["estimate", str(log), "--robot", "lwr4", "--calibration", str(cal), "--threshold", "2",
                 "--out", str(out)]) == 1  # the calibration sets the thresholds
    assert main(["estimate", str(log), "--robot", "panda", "--calibration", str(cal), "--out", str(out)]) == 1


UR10 = Path(__file__).resolve().parents[2] / "shared" / "data" / "real" / "ur10"


@pytest.mark.skipif(not (UR10 / "ur-static.csv").is_file(), reason="needs shared/data/real/ur10")
def test_the_real_ur10_held_still_has_each_push_declared_and_released() -> None:
    """Calibrated on the real UR10's 5.7 s of free motion, the held posture's four pushes (as
    its motor currents show them, no model involved) are each declared and released; with the
    URDF model one contact runs from the first push to the end."""
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
    try:
        import ur10
    finally:
        sys.path.pop(0)
    out = ur10.run(UR10)
    pushes = [p for p in out["static_pushes_visible"] if p[1] - p[0] > 1.0]
    declared = out["static_contacts_calibrated"]
    assert len(pushes) == 4 and len(declared) == 4
    for (a, b), (on, off) in zip(pushes, declared):
        assert a - 0.2 < on < b and a < off < b + 0.3  # within the push, released by its end
    assert len(out["static_contacts_urdf"]) == 1 and out["static_in_contact_urdf"] > 0.9
    assert (np.array(out["free_heldout_rms_after"]) < 0.7 * np.array(out["free_heldout_rms_before"])).all()


def test_detection_is_held_while_the_observer_settles(lwr4: RobotModel) -> None:
    """A robot pushed from its first sample: no contact for the observer's settling time
    (3 / K_I) after start-up, nor inside a tare window; then the push is declared."""
    from vfsensor.io.log import Log
    from vfsensor.runner import run_log
    from vfsensor.sim.controllers import JointTracker, hold

    q0 = np.array([0.2, 0.6, -0.3, -1.2, 0.4, 0.8, 0.1])
    force = PointForce(4, np.zeros(3), np.array([12.0, 0.0, -16.0]), start=0.0)
    world = World(lwr4, agents=[force])
    world.reset(q0)
    force.point = push_point(world, 4)
    force.bind(world)
    rec = world.run(0.5, JointTracker(hold(q0)))
    t, q, dq, tau = signals(rec)
    sensor = VirtualForceSensor(lwr4, gain=GAIN, locate=False)
    first = next(e.t for e in sensor.update_many(t, q, tau, dq) if e.contact)
    assert 3.0 / GAIN <= first < 3.0 / GAIN + 0.01
    # at rest with a 3 Nm torque offset on joint 2: the observer's start-up transient rises
    # through the threshold inside a tare window, where nothing is declared (then tared away)
    hold_rec = World(lwr4)
    hold_rec.reset(q0)
    rest = hold_rec.run(0.6, JointTracker(hold(q0)))
    t, q, dq, tau = signals(rest)
    tau = tau + np.array([0.0, 3.0, 0, 0, 0, 0, 0])
    untared = VirtualForceSensor(lwr4, gain=GAIN, locate=False).update_many(t, q, tau, dq)
    assert any(e.contact for e in untared)  # (the premise: the offset is seen)
    tared = list(run_log(VirtualForceSensor(lwr4, gain=GAIN, locate=False), Log(t, q, tau, dq), tare=(0.0, 0.3)))
    assert not any(e.contact for e in tared)


@pytest.mark.filterwarnings("ignore:the recording lasts")
def test_a_push_inside_the_recording_is_named(lwr4: RobotModel) -> None:
    """A contact in the free motion meant for calibration: the held-out check says so."""
    force = PointForce(4, np.zeros(3), np.array([12.0, 0.0, -16.0]), start=10.0, end=10.5)
    world, tracker = moving_world([force], SensorNoise.realistic(8), lwr4, motion_seed=9)
    force.point = push_point(world, 4)
    force.bind(world)
    rec = world.run(12.0, tracker)
    with pytest.warns(VfsensorWarning, match="touching the robot"):
        calibrate(lwr4, *signals(rec))
