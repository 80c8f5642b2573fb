"""A VirtualForceSensor over a recorded log, and its results as table columns.

The offline commands, the validation and the tests all run a log through the same sensor
a live loop uses (``VirtualForceSensor.update``), sample by sample, chunk by chunk, so a
log of any length streams through in constant memory.
"""

from __future__ import annotations

import itertools
import warnings
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vfsensor.errors import InputError, VfsensorWarning
from vfsensor.io.log import Log, iter_log
from vfsensor.io.table import TableWriter, is_table, refuse_overwriting_inputs
from vfsensor.progress import bar
from vfsensor.sensor import Estimate, VirtualForceSensor

Array = NDArray[np.float64]
Sample = tuple[float, Array, Array, "Array | None", bool]
BLOCK = 2048  # samples run through the sensor at once
REST_MOTION = 0.01  # [rad] a joint moving more than this during a tare window: not at rest


def _samples(chunk: Log, use_dq: bool) -> Iterator[Sample]:
    """(t, q, tau, dq, bad) per sample; ``bad`` marks samples the reader flagged as faulty."""
    fault = chunk.fault
    dq = chunk.dq if use_dq else None
    for k in range(len(chunk.t)):
        yield (float(chunk.t[k]), chunk.q[k], chunk.tau[k], None if dq is None else dq[k],
               bool(fault is not None and fault[k]))


Frame = tuple[float, "Array | None", "Array | None"]  # (t [s], depth (H, W) [m] or None, hands (k, 3) [m] or None)


def run_log(sensor: VirtualForceSensor, log: Log | Iterable[Log], *, tare: tuple[float, float] | None = None,
            use_dq: bool = True, progress: bool = False, frames: Iterable[Frame] | None = None) -> Iterator[Estimate]:
    """The sensor's Estimate at every sample of a log.

    Args:
        sensor: the sensor (it is reset first; its tare bias and attached points are kept).
        log: a Log, or an iterable of Log chunks (a streamed file).
        tare: (start, end) [s] from the first sample: a window with the robot at rest and
            untouched; its residual bias is removed from the whole run (detection and forces).
            The window's samples are run once to measure the bias, then the log is run from
            its start.
        use_dq: use the logged velocities (False: derive them from q).
        progress: show a progress bar.
        frames: camera frames and tracker readings (t, depth, hands) in time order, each
            given to the first sample at or after its time stamp (the latest one when
            several fall before a sample).

    Yields:
        One Estimate per sample; samples the reader flagged as faulty yield
        ``valid=False`` estimates without reaching the sensor.
    """
    sensor.reset()
    chunks: Iterator[Log] = iter([log] if isinstance(log, Log) else log)
    if tare is not None:
        chunks = itertools.chain(_tare(sensor, chunks, tare, use_dq), chunks)
    yield from bar(_run(sensor, chunks, use_dq, frames), "samples", progress)


def _run(sensor: VirtualForceSensor, chunks: Iterator[Log], use_dq: bool,
         frames: Iterable[Frame] | None) -> Iterator[Estimate]:
    if frames is None:  # a chunk at a time, unless the reader flagged bad samples in it
        for chunk in chunks:
            if chunk.fault is not None and chunk.fault.any():
                yield from (_tick(sensor, sample) for sample in _samples(chunk, use_dq))
            else:  # in blocks, so that few estimates (each with its model state) are alive at once
                dq = chunk.dq if use_dq else None
                for i in range(0, len(chunk.t), BLOCK):
                    end = i + BLOCK
                    yield from sensor.update_many(chunk.t[i:end], chunk.q[i:end], chunk.tau[i:end],
                                                  None if dq is None else dq[i:end])
        return
    pending, frame = iter(frames), None
    upcoming = next(pending, None)
    for chunk in chunks:
        for sample in _samples(chunk, use_dq):
            while upcoming is not None and upcoming[0] <= sample[0]:
                frame, upcoming = upcoming, next(pending, None)
            yield _tick(sensor, sample, frame)
            if not sample[4]:  # a bad sample leaves the frame to the next good one
                frame = None


def _tare(sensor: VirtualForceSensor, chunks: Iterator[Log], tare: tuple[float, float], use_dq: bool) -> list[Log]:
    """Run the tare window, tare the sensor and reset it; the chunks read so far."""
    start, end = tare
    if not (np.isfinite(start) and np.isfinite(end) and 0.0 <= start < end):
        raise InputError(f"the tare window must be 0 <= start < end [s], got {tare}")
    buffered: list[Log] = []
    rest: list[Array] = []
    positions: list[Array] = []
    t0 = None
    for chunk in chunks:
        buffered.append(chunk)
        for sample in _samples(chunk, use_dq):
            t0 = sample[0] if t0 is None else t0
            if sample[0] >= t0 + end:
                break
            est = _tick(sensor, sample)
            # (the observer's start-up transient is no bias: the window's samples after it)
            if est.valid and sample[0] >= t0 + max(start, sensor.settle_time):
                rest.append(est.residual + sensor.detector.bias)
                positions.append(sample[1])
        else:
            continue
        break
    else:
        span = 0.0 if t0 is None else float(buffered[-1].t[-1]) - t0
        raise InputError(f"the tare window ends at {end} s but the log lasts {span:.3f} s")
    if len(rest) < 2:
        raise InputError(f"the tare window {start}..{end} s holds {len(rest)} valid sample(s); need 2 or more")
    rest_r = np.array(rest)
    _check_rest(rest_r, np.array(positions), sensor, (start, end))
    sensor.tare(rest_r)
    sensor.reset()
    assert t0 is not None
    sensor.hold_detection(t0 + end)  # untouched there by the tare's own premise
    return buffered


def _check_rest(residuals: Array, q: Array, sensor: VirtualForceSensor, window: tuple[float, float]) -> None:
    """Warn when the robot moved during the tare window (a joint by more than REST_MOTION),
    or when the residual's level changes there (the robot was not at rest or was touched):
    the halves' means differ by more than a third of the threshold. Noise alone averages
    out of the means."""
    travel = q.max(axis=0) - q.min(axis=0)
    j = int(np.argmax(travel))
    if travel[j] > REST_MOTION:
        warnings.warn(f"joint {j + 1} moved by {travel[j]:.3f} rad during the tare window {window[0]}..{window[1]} s: "
                      "the robot was not at rest there, so the tared bias and noise are those of the motion",
                      VfsensorWarning, stacklevel=3)
        return
    threshold = float(np.linalg.norm(sensor.detector.threshold)) if sensor.detector.mode == "norm" \
        else float(np.min(sensor.detector.threshold))
    half = len(residuals) // 2
    shift = float(np.linalg.norm(residuals[half:].mean(axis=0) - residuals[:half].mean(axis=0)))
    if shift > threshold / 3:
        warnings.warn(f"the residual's level changes by {shift:.2f} Nm during the tare window "
                      f"{window[0]}..{window[1]} s "
                      f"(detection threshold {threshold:.2f} Nm): the robot was not at rest and untouched there, "
                      "so the tared bias is off", VfsensorWarning, stacklevel=3)


def _tick(sensor: VirtualForceSensor, sample: Sample, frame: Frame | None = None) -> Estimate:
    t, q, tau, dq, bad = sample
    if bad:
        return Estimate(t, np.full(sensor.robot.n, np.nan), sensor.detector.detection, valid=False,
                        fault="bad sample in the log")  # (the verdict stands across it: a contact goes on)
    if frame is None:
        return sensor.update(t, q, tau, dq)
    return sensor.update(t, q, tau, dq, depth=frame[1], hands=frame[2])


def columns(estimates: list[Estimate], n: int, slots: int = 0, full_wrench: bool = False,
            with_std: bool = False, located: bool = False, cross_checked: bool = False) -> dict[str, Any]:
    """Result columns of a run (one row per estimate).

    Columns: ``t`` [s], ``r1..rn`` [Nm], ``valid`` (0/1), ``contact`` (0/1), ``link``,
    ``kind``; per contact slot k = 1..slots: ``f{k}_x..z`` [N] (``m{k}_x..z`` [Nm] with
    ``full_wrench``, ``f{k}_x_std..`` [N] with ``with_std``; ``c{k}_link``, ``c{k}_x..z``
    [m], ``c{k}_spread`` [m] and ``c{k}_source`` when the points are ``located`` rather than
    given; ``c{k}_disagreement`` [m] when ``cross_checked``, see ``EstimatedContact``), and
    ``rank`` of the stacked J^T. Empty cells (NaN / None) where a slot is unused, and in
    every slot while no contact is declared (a given point's force is then noise). A
    declared contact that no point explains within the noise has ``c1_source`` "not located".
    """
    N = len(estimates)
    cols: dict[str, Any] = {"t": np.array([e.t for e in estimates])}
    r = np.array([e.residual for e in estimates]).reshape(N, n)
    cols |= {f"r{j + 1}": r[:, j] for j in range(n)}
    cols |= {"valid": [int(e.valid) for e in estimates], "contact": [int(e.contact) for e in estimates],
             "link": _whole([e.detection.link for e in estimates]), "kind": [e.detection.kind for e in estimates]}
    for k in range(slots):
        here = [e.contacts[k] if k < len(e.contacts) and e.contact else None for e in estimates]

        def block(get: Any, here: list[Any] = here) -> Array:
            return np.array([get(c) if c is not None else np.full(3, np.nan) for c in here]).reshape(N, 3)

        name = f"{k + 1}"
        if located:
            cols[f"c{name}_link"] = _whole([c.link if c is not None else None for c in here])
            points = block(lambda c: c.point)
            cols |= {f"c{name}_{a}": points[:, j] for j, a in enumerate("xyz")}
            cols[f"c{name}_spread"] = np.array([c.spread if c is not None else np.nan for c in here])
            cols[f"c{name}_source"] = [c.source if c is not None else
                                       "not located" if k == 0 and e.contact and not e.contacts else None
                                       for c, e in zip(here, estimates)]
            if cross_checked:
                cols[f"c{name}_disagreement"] = np.array(
                    [np.nan if c is None or c.disagreement is None else c.disagreement for c in here])
        force = block(lambda c: c.force)
        cols |= {f"f{name}_{a}": force[:, j] for j, a in enumerate("xyz")}
        if full_wrench:
            moment = block(lambda c: c.moment)
            cols |= {f"m{name}_{a}": moment[:, j] for j, a in enumerate("xyz")}
        if with_std:
            std = block(lambda c: c.force_std)
            cols |= {f"f{name}_{a}_std": std[:, j] for j, a in enumerate("xyz")}
    if slots:
        cols["rank"] = _whole([e.forces.rank if e.forces is not None else None for e in estimates])
    return cols


@dataclass(frozen=True)
class RunSummary:
    """What a run over a file did: ``samples`` processed, contact ``events`` detected,
    ``rejected`` samples (invalid ticks)."""

    samples: int
    events: int
    rejected: int


def _whole(values: list[int | None]) -> Array:
    """Whole numbers with gaps (None) as a float column, NaN for the gaps: numeric in every
    chunk of a Parquet result, even one with no value at all (CSV writes 4, not 4.0)."""
    return np.array([np.nan if v is None else v for v in values], dtype=float)


def run_file(sensor: VirtualForceSensor, log_path: str | Path, out: str | Path, *,
             tare: tuple[float, float] | None = None, use_dq: bool = True, residual_only: bool = False,
             progress: bool = True, tolerate_faults: bool = False, joint_states: str = "/joint_states",
             chunk_size: int = 8192, frames: Iterable[Frame] | None = None, **table: Any) -> RunSummary:
    """Run the sensor over a log file and write its results, streaming in chunks.

    Args:
        sensor: the configured sensor (attached points included).
        log_path: the joint-signal log: ``.csv``, ``.parquet`` or a ROS bag (``joint_states``
            is its JointState topic).
        out: the result: a ``.csv`` or ``.parquet`` table (``t, r1..rn, valid`` only with
            ``residual_only``, else the columns of ``columns(**table)``), or any other path
            for a ROS 2 bag folder (MCAP) of the standard messages.
        tare, use_dq, frames: as in ``run_log``; tolerate_faults: skip and flag bad samples of the file.
        chunk_size: estimates held in memory before they are written.
    """
    robot = sensor.robot
    chunks = iter_log(log_path, robot, use_dq=use_dq, tolerate_faults=tolerate_faults, joint_states=joint_states,
                      extra=False)
    estimates = run_log(sensor, chunks, tare=tare, use_dq=use_dq, progress=progress, frames=frames)
    samples = events = rejected = 0
    was_contact = False
    writer: Any
    if not is_table(out):
        from vfsensor.io.bag import BagWriter

        refuse_overwriting_inputs(out, [log_path])
        writer = BagWriter(out, robot)
    else:
        writer = TableWriter(out, inputs=[log_path])
    with writer:
        held: list[Estimate] = []
        for est in estimates:
            samples += 1
            events += est.contact and not was_contact
            was_contact = est.contact
            rejected += not est.valid
            if isinstance(writer, TableWriter):
                held.append(est)
                if len(held) == chunk_size:
                    writer.write(_table(held, robot.n, residual_only, table))
                    held = []
            else:
                writer.write(est)
        if isinstance(writer, TableWriter) and (held or samples == 0):
            writer.write(_table(held, robot.n, residual_only, table))
    return RunSummary(samples, events, rejected)


def _table(estimates: list[Estimate], n: int, residual_only: bool, table: dict[str, Any]) -> dict[str, Any]:
    if residual_only:
        cols = columns(estimates, n)
        return {k: v for k, v in cols.items() if k in ("t", "valid") or (k[0] == "r" and k[1:].isdigit())}
    return columns(estimates, n, **table)
