"""One bad sample breaks neither a contact nor the sensor."""

from __future__ import annotations

import numpy as np
import pytest

from vfsensor import VirtualForceSensor
from vfsensor.errors import InputError
from vfsensor.experiments.runs import signals
from vfsensor.model import RobotModel
from vfsensor.sim.scenarios import free_motion, push


@pytest.fixture(scope="module")
def pushed() -> tuple[np.ndarray, ...]:
    """The LWR moving, 20 N on link 4 from 1 s to the end (2 s)."""
    log = signals(push(2.0))
    assert log.dq is not None
    return log.t, log.q, log.tau, log.dq


def test_a_rejected_sample_in_a_contact_does_not_split_it(pushed) -> None:
    t, q, tau, dq = pushed
    sensor = VirtualForceSensor(RobotModel("lwr4"), gain=100.0, locate=False)
    flags = []
    for k in range(len(t)):
        bad = k == 1500  # mid-contact: a NaN torque
        e = sensor.update(t[k], q[k], np.full(7, np.nan) if bad else tau[k], dq[k])
        assert e.valid != bad
        flags.append(e.contact)
    onsets = np.count_nonzero(np.diff(np.array(flags, dtype=int)) == 1)
    assert onsets == 1 and flags[1500] and all(flags[1100:])


@pytest.mark.parametrize("ahead", [1.0, 1e9])
def test_a_stamp_from_the_future_leaves_the_sensor_alive(ahead: float) -> None:
    log = signals(free_motion(1.0))
    assert log.dq is not None
    sensor = VirtualForceSensor(RobotModel("lwr4"), gain=100.0, locate=False)
    out = []
    for k in range(len(log.t)):
        stamp = log.t[k] + ahead if k == 400 else log.t[k]
        out.append(sensor.update(stamp, log.q[k], log.tau[k], log.dq[k]))
    after = out[401:]
    assert after[0].fault is not None and "out of sequence" in after[0].fault  # restarted at the genuine one
    assert all(e.valid for e in after[int(3 / 100.0 / 1e-3) + 2:])  # valid again once settled (3 / K_I)
    assert not any(e.contact for e in out)
    assert after[-1].t == log.t[-1]


def test_a_tare_of_one_sample_is_refused() -> None:
    sensor = VirtualForceSensor("lwr4", locate=False)
    with pytest.raises(InputError, match="N >= 2"):
        sensor.tare(np.zeros((1, 7)))
