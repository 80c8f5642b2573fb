"""The live API survives bad samples: rejected before they touch any state, flagged, and
the residual back on its fault-free course at the next good sample."""

from __future__ import annotations

import numpy as np
import pytest

from vfsensor import VirtualForceSensor
from vfsensor.errors import InputError
from vfsensor.experiments.runs import signals
from vfsensor.model import RobotModel
from vfsensor.sim.scenarios import free_motion
from vfsensor.sim.world import SensorNoise

FAULT_AT = 600  # sample index of the fault (t = 0.6 s)


@pytest.fixture(scope="module")
def signal() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """1.5 s of the LWR moving with realistic sensor noise, nothing touching it."""
    log = signals(free_motion(1.5, SensorNoise.realistic(seed=4)))  # moving, nothing touching it
    assert log.dq is not None
    return log.t, log.q, log.tau, log.dq


def run(signal, fault=None, skip=()) -> tuple[list, VirtualForceSensor]:
    t, q, tau, dq = signal
    sensor = VirtualForceSensor(RobotModel("lwr4"), gain=100.0)
    out = []
    for k in range(len(t)):
        if k in skip:
            out.append(None)
            continue
        sample = (t[k], q[k].copy(), tau[k].copy(), dq[k].copy())
        if fault is not None and k == FAULT_AT:
            sample = fault(*sample)
        out.append(sensor.update(*sample))
    return out, sensor


def _spike(t, q, tau, dq):
    tau[3] = 1e6
    return t, q, tau, dq


def _fast(t, q, tau, dq):
    dq[1] = 1e200
    return t, q, tau, dq


def _jump(t, q, tau, dq):
    q[2] += 0.5
    return t, q, tau, dq


def _nan(t, q, tau, dq):
    return t, np.full(7, np.nan), tau, dq


def _back_in_time(t, q, tau, dq):
    return t - 0.01, q, tau, dq


@pytest.mark.parametrize("fault", [_spike, _fast, _jump, _nan, _back_in_time])
def test_a_rejected_sample_changes_nothing(signal, fault) -> None:
    clean, _ = run(signal)
    faulty, _ = run(signal, fault)
    bad = faulty[FAULT_AT]
    assert not bad.valid and bad.fault and bad.state is None and not bad.contact
    # the next good sample is back on the fault-free residual (one sample held twice)
    after = np.array([e.residual for e in faulty[FAULT_AT + 1:]])
    ref = np.array([e.residual for e in clean[FAULT_AT + 1:]])
    assert np.abs(after - ref).max() < 0.05  # [Nm]
    assert np.abs(after[50:] - ref[50:]).max() < 1e-3
    assert not any(e.contact for e in faulty)
    assert all(e.valid for e in faulty[FAULT_AT + 1:])


def test_a_gap_restarts_the_observer_without_a_false_contact(signal) -> None:
    clean, _ = run(signal)
    gap = range(FAULT_AT, FAULT_AT + 500)  # 0.5 s without samples
    faulty, _ = run(signal, skip=gap)
    first = faulty[FAULT_AT + 500]
    assert not first.valid and "gap" in (first.fault or "")
    assert not any(e is not None and e.contact for e in faulty)
    settle = 3.0 / 100.0
    later = [k for k in range(FAULT_AT + 500, len(clean)) if clean[k].t > first.t + settle]
    assert all(faulty[k].valid for k in later)
    err = max(np.abs(faulty[k].residual - clean[k].residual).max() for k in later)
    assert err < 0.1  # [Nm], the restarted observer agrees with the one that never stopped


def test_a_jump_that_stays_restarts_the_observer_there(signal) -> None:
    """A log spliced at 0.6 s onto the same motion 0.4 s later (a jump no drive can make,
    and the signals then consistent from there): the samples of the jump are rejected, then
    the observer restarts where the joints went, with no false contact, and agrees with an
    observer that ran the later motion all along."""
    t, q, tau, dq = signal
    cut = 400  # the later part starts 400 samples further on
    spliced = tuple(np.concatenate([a[:FAULT_AT], a[FAULT_AT + cut:]]) for a in (q, tau, dq))
    n = len(spliced[0])
    out, _ = run((t[:n], *spliced))
    assert not out[FAULT_AT].valid and "jumped" in (out[FAULT_AT].fault or "")
    restarted = [k for k, e in enumerate(out) if e.fault and "restarted" in e.fault]
    assert len(restarted) == 1 and restarted[0] > FAULT_AT
    assert not any(e.contact for e in out)
    reference, _ = run((t[: len(t) - cut - FAULT_AT], q[FAULT_AT + cut:], tau[FAULT_AT + cut:], dq[FAULT_AT + cut:]))
    late = range(restarted[0] + 100, n)
    err = max(np.abs(out[k].residual - reference[k - FAULT_AT].residual).max() for k in late)
    assert err < 0.1  # [Nm]
    assert all(out[k].valid for k in late)


def test_wrong_shapes_are_errors_and_leave_no_trace(signal) -> None:
    t, q, tau, dq = signal
    sensor = VirtualForceSensor("lwr4")
    sensor.update(t[0], q[0], tau[0], dq[0])
    with pytest.raises(InputError, match=r"tau must have shape \(7,\)"):
        sensor.update(t[1], q[1], tau[1][:6], dq[1])
    with pytest.raises(InputError, match="must be a number"):
        sensor.update("soon", q[1], tau[1], dq[1])
    assert sensor.update(t[1], q[1], tau[1], dq[1]).valid


def test_arrays_refilled_in_place_between_ticks(signal) -> None:
    """A control loop that reuses its buffers: the sensor keeps its own copies."""
    t, q, tau, dq = signal
    reference = VirtualForceSensor("lwr4", gain=100.0)
    reused = VirtualForceSensor("lwr4", gain=100.0)
    qb, taub, dqb = np.empty(7), np.empty(7), np.empty(7)
    for k in range(300):
        expected = reference.update(t[k], q[k].copy(), tau[k].copy(), dq[k].copy())
        qb[:], taub[:], dqb[:] = q[k], tau[k], dq[k]
        got = reused.update(t[k], qb, taub, dqb)
        np.testing.assert_array_equal(got.residual, expected.residual)
    qb[2] += 0.5  # a jump is still seen against the previous sample, not the refilled buffer
    assert not reused.update(t[300], qb, taub, dqb).valid
