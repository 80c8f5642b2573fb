"""Calibration on a real robot: the UR10 recordings of ``shared/data/real/ur10``.

``python bench/ur10.py [--data ../shared/data/real/ur10] [--json OUT.json] [--figure OUT.png]``

The three recordings (100 Hz; torque = motor current x the authors' torque constants; see
their README) are converted to vfsensor logs, the robot is calibrated on the free motion
(``no_torque.csv``, ``--torque current``) and tested on the other two:

- the residual RMS per joint in free motion, URDF model (``--robot ur10``) and calibrated:
  on the free motion's own held-out quarter, and on ``link4.csv`` outside its pushes;
- on ``ur-static.csv`` (the arm held in one posture, pushed by hand), the contacts declared
  (tare: the first 3 s) beside the pushes visible in the signals: the intervals where the
  motor currents of joints 1-3 leave their level at rest, read off the raw currents alone
  (no model), and the time in contact with the URDF model at the default threshold.
"""

from __future__ import annotations

import argparse
import json
import sys
import warnings
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vfsensor.calibration import Calibration, calibrate, residuals
from vfsensor.errors import VfsensorWarning
from vfsensor.io.log import Log
from vfsensor.model import RobotModel
from vfsensor.runner import run_log
from vfsensor.sensor import VirtualForceSensor

Array = NDArray[np.float64]
DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "real" / "ur10"
TORQUE_CONSTANT = np.array([10.0, 10.6956, 8.4566, 9.0029, 9.48, 10.1232])  # [Nm/A], the recordings' README
GAIN = 50.0
TARE = 3.0  # [s] the held posture's first seconds, untouched
# link4.csv's pushes, read off its signals (the residual of every model jumps there; the
# arm also stops abruptly at 17 s): excluded from its free-motion figures
LINK4_PUSHES = ((3.0, 4.7), (8.9, 10.5), (16.7, 17.8))


def read(path: Path) -> Log:
    """A recording as a Log (t from 0 [s], q [rad], dq [rad/s], tau = current x K [Nm])."""
    a = np.loadtxt(path, delimiter=",")
    return Log(a[:, 0] - a[0, 0], a[:, 1:7], a[:, 13:19] * TORQUE_CONSTANT, a[:, 7:13])


def visible_pushes(log: Log, level: float = 10.0, gap: float = 0.3) -> list[tuple[float, float]]:
    """Where joints 1-3's torque leaves its value at rest (the median of the first TARE
    seconds) by more than ``level`` [Nm] (above the 7-8 Nm that stiction holds after a push),
    joined across gaps shorter than ``gap`` [s], kept when longer than 0.3 s: the pushes as
    the raw currents show them."""
    rest = np.median(log.tau[log.t < TARE, :3], axis=0)
    off = (np.abs(log.tau[:, :3] - rest) > level).any(axis=1)
    spans: list[tuple[float, float]] = []
    for k in np.flatnonzero(off):
        if spans and log.t[k] - spans[-1][1] <= gap:
            spans[-1] = (spans[-1][0], float(log.t[k]))
        else:
            spans.append((float(log.t[k]), float(log.t[k])))
    return [s for s in spans if s[1] - s[0] > 0.3]


def contacts(sensor: VirtualForceSensor, log: Log, tare: bool = True) -> tuple[list[tuple[float, float]], float]:
    """The contacts declared over a log (tared on its first TARE s, for an arm at rest there)
    as (onset, end) [s], and the share of the time in contact."""
    flags = np.array([e.contact for e in run_log(sensor, log, tare=(0.0, TARE) if tare else None)])
    spans, start = [], None
    for k, flag in enumerate(flags):
        if flag and start is None:
            start = float(log.t[k])
        elif not flag and start is not None:
            spans.append((start, float(log.t[k])))
            start = None
    if start is not None:
        spans.append((start, float(log.t[-1])))
    return spans, float(flags.mean())


def rms(robot: RobotModel, log: Log, cal: Calibration | None, keep: Array) -> list[float]:
    assert log.dq is not None
    r = residuals(robot, log.t, log.q, log.dq, log.tau, GAIN, cal)
    keep = keep & (log.t > 5.0 / GAIN)
    return np.sqrt((r[keep] ** 2).mean(axis=0)).tolist()


def run(data: Path) -> dict[str, Any]:
    robot = RobotModel.load("ur10")
    free, link4, static = (read(data / f"{name}.csv") for name in ("no_torque", "link4", "ur-static"))
    assert free.dq is not None
    with warnings.catch_warnings(record=True) as said:
        warnings.simplefilter("always", VfsensorWarning)
        cal = calibrate(robot, free.t, free.q, free.dq, free.tau, torque="current", gain=GAIN,
                        recording="no_torque.csv")
    out: dict[str, Any] = {"calibration_warnings": [str(w.message) for w in said]}
    out["free_heldout_rms_before"], out["free_heldout_rms_after"] = cal.rms_before.tolist(), cal.rms_after.tolist()
    outside = np.ones(len(link4.t), dtype=bool)
    for a, b in LINK4_PUSHES:
        outside &= ~((link4.t >= a) & (link4.t < b))
    out["link4_free_rms_before"] = rms(robot, link4, None, outside)
    out["link4_free_rms_after"] = rms(robot, link4, cal, outside)
    rest = static.t < TARE
    out["static_rest_rms_before"] = rms(robot, static, None, rest)
    out["static_rest_rms_after"] = rms(robot, static, cal, rest)
    out["static_pushes_visible"] = visible_pushes(static)
    out["static_contacts_calibrated"], out["static_in_contact_calibrated"] = contacts(
        VirtualForceSensor(robot, gain=GAIN, calibration=cal, locate=False), static)
    out["static_contacts_urdf"], out["static_in_contact_urdf"] = contacts(
        VirtualForceSensor(robot, gain=GAIN, locate=False), static)
    out["link4_contacts_calibrated"], _ = contacts(VirtualForceSensor(robot, gain=GAIN, calibration=cal,
                                                                      locate=False), link4, tare=False)
    out["calibration"] = {"torque_scale": cal.torque_scale.tolist(), "coulomb": cal.coulomb.tolist(),
                          "viscous": cal.viscous.tolist(), "rotor_inertia": cal.rotor_inertia.tolist(),
                          "notes": cal.notes}
    return out


def figure(data: Path, path: Path) -> None:
    """ur-static's residual of joints 1-3, URDF model and calibrated, with the pushes seen in
    the currents (shaded) and the calibrated contacts (bars)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    robot = RobotModel.load("ur10")
    free, static = read(data / "no_torque.csv"), read(data / "ur-static.csv")
    assert free.dq is not None and static.dq is not None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", VfsensorWarning)
        cal = calibrate(robot, free.t, free.q, free.dq, free.tau, torque="current", gain=GAIN)
    fig, axes = plt.subplots(2, 1, figsize=(10, 6), sharex=True, layout="constrained")
    spans, _ = contacts(VirtualForceSensor(robot, gain=GAIN, calibration=cal, locate=False), static)
    for ax, model, title in ((axes[0], None, "URDF model"), (axes[1], cal, "calibrated on no_torque.csv")):
        r = residuals(robot, static.t, static.q, static.dq, static.tau, GAIN, model)
        r = r - r[static.t < TARE].mean(axis=0)  # tared, as the sensor is
        for j in range(3):
            ax.plot(static.t, r[:, j], lw=1, label=f"$r_{j + 1}$")
        for k, (a, b) in enumerate(visible_pushes(static)):
            ax.axvspan(a, b, color="0.85", zorder=0, label="push (motor currents)" if k == 0 else None)
        ax.set_ylabel("residual [Nm]")
        ax.set_title(f"UR10 held still and pushed by hand: {title}", fontsize=10)
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    for k, (a, b) in enumerate(spans):
        axes[1].plot([a, b], [axes[1].get_ylim()[0] * 0.9] * 2, lw=5, color="C3",
                     label="contact declared" if k == 0 else None)
    axes[1].legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    axes[1].set_xlabel("time from the recording's start [s]")
    fig.savefig(path, dpi=90)


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", type=Path, default=DATA)
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument("--figure", type=Path, default=None)
    args = parser.parse_args(argv)
    out = run(args.data)
    print(json.dumps({k: v for k, v in out.items() if k != "calibration"}, indent=1))
    if args.json is not None:
        args.json.write_text(json.dumps(out, indent=1))
    if args.figure is not None:
        figure(args.data, args.figure)
    return out


if __name__ == "__main__":
    main(sys.argv[1:])
