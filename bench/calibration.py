"""Calibration on simulated imperfect robots, scored against what the simulation knows.

``python bench/calibration.py [--robots lwr4,panda,ur5] [--seeds 3] [--minutes 10] [--json OUT.json]``

Per arm and seed, a robot that differs from its URDF (``Imperfections.draw``: friction, links
10-20 % off, a 0.2-1 kg tool, torque offsets; the UR5 as a motor-current robot with rotor
inertia and torque constants 5-10 % off) is calibrated on 1 minute of one excitation and
tested on other motion:

- the free-motion residual RMS per joint over ``--minutes`` of held-out motion: with the
  URDF model (before), calibrated (after), and with the observer that knows the imperfect
  robot exactly (the floor: the sensor noise as it shows in the residual);
- contacts declared in that held-out free motion, with the calibration and with the URDF
  model at its 1 Nm default threshold (time in contact);
- 10 N pushes on links 4..n (the surface point facing the push), on the arm holding still and
  on the arm moving: the detection delay, and the RMS error of the force at the known
  point over the push's last 0.7 s in % of |F|, beside the same push on the exact robot (the
  error the noise alone leaves);
- camera-free (the residual alone locates the push): the point's median error over the push
  with the calibration, beside the same pushes on the exact robot (no imperfection, URDF
  model: the localizer as before); and the contacts the localizer invents in free motion
  (none can be, with no contact declared).

Also the calibration's time per 1-minute recording.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vfsensor.calibration import Calibration, calibrate
from vfsensor.errors import VfsensorWarning
from vfsensor.model import RobotModel
from vfsensor.progress import bar
from vfsensor.sensor import VirtualForceSensor
from vfsensor.sim.agents import PointForce
from vfsensor.sim.controllers import JointTracker, hold
from vfsensor.sim.imperfect import Imperfections
from vfsensor.sim.scenarios import free_motion, motion, push_point
from vfsensor.sim.world import Recording, SensorNoise, World

Array = NDArray[np.float64]
GAIN = 50.0
PUSH = 10.0  # [N]
PUSH_START, PUSH_END = 1.0, 2.0  # [s]
SCORED = 1.3  # [s] forces scored from here to the push's end (the observer has settled)
DIRECTION = np.array([0.6, 0.0, -0.8])


def signals(rec: Recording) -> tuple[Array, Array, Array, Array]:
    """(t, q, tau, dq) in the sensor's order."""
    return rec.array("t"), rec.array("q"), rec.array("tau"), rec.array("dq")


def rms(r: Array, t: Array) -> Array:
    settled = t > t[0] + 5.0 / GAIN
    return np.sqrt((r[settled] ** 2).mean(axis=0))


def held_out(robot: RobotModel, imperfect: Imperfections, cal: Calibration, seed: int,
             minutes: float) -> dict[str, Any]:
    """Free-motion figures over ``minutes`` of held-out motion, in 1-minute pieces."""
    from vfsensor.calibration import residuals

    sums = {k: np.zeros(robot.n) for k in ("before", "after", "floor")}
    samples, events, plain_contact = 0, 0, 0
    for piece in range(max(1, round(minutes))):
        rec = free_motion(min(60.0, 60.0 * minutes), SensorNoise.realistic(1000 * seed + piece), robot=robot,
                          imperfect=imperfect, motion_seed=5000 + 100 * seed + piece)
        t, q, tau, dq = signals(rec)
        settled = t > t[0] + 5.0 / GAIN
        observer = imperfect.observer(World(robot, imperfect=imperfect), GAIN)
        for name, r in (("before", residuals(robot, t, q, dq, tau, GAIN)),
                        ("after", residuals(robot, t, q, dq, tau, GAIN, cal)),
                        ("floor", observer.run(t, q, tau, dq))):
            sums[name] += (r[settled] ** 2).sum(axis=0)
        samples += int(settled.sum())
        sensor = VirtualForceSensor(robot, gain=GAIN, calibration=cal)  # with its camera-free localizer
        estimates = sensor.update_many(t, q, tau, dq)
        contact = np.array([e.contact for e in estimates])
        events += int(np.count_nonzero(np.diff(contact.astype(int)) == 1) + contact[0])
        invented = sum(len(e.contacts) for e in estimates)
        assert invented == 0 or events > 0
        plain = VirtualForceSensor(robot, gain=GAIN, locate=False)
        plain_contact += sum(e.contact for e in plain.update_many(t, q, tau, dq))
    out = {k: np.sqrt(v / samples) for k, v in sums.items()}
    return {"rms_before": out["before"].tolist(), "rms_after": out["after"].tolist(),
            "rms_floor": out["floor"].tolist(), "after_over_floor": float(np.max(out["after"] / out["floor"])),
            "false_contacts": events, "minutes": samples / 1000.0 / 60.0,
            "urdf_in_contact": plain_contact / samples}


def push(robot: RobotModel, imperfect: Imperfections | None, link: int, moving: bool, seed: int) -> Recording:
    """10 N on ``link`` from 1 s to 2 s at the surface point facing the push."""
    force = PointForce(link, np.zeros(3), PUSH * DIRECTION, start=PUSH_START, end=PUSH_END)
    world = World(robot, agents=[force], noise=SensorNoise.realistic(seed), imperfect=imperfect)
    trajectory = motion(robot, 700 + seed)
    q0, dq0, _ = trajectory(0.0)
    world.reset(q0, dq0 if moving else None)
    force.point = push_point(world, link)
    force.bind(world)
    return world.run(PUSH_END + 0.2, JointTracker(trajectory if moving else hold(q0)))


def push_figures(robot: RobotModel, imperfect: Imperfections, cal: Calibration, link: int, moving: bool,
                 seed: int) -> dict[str, Any]:
    rec = push(robot, imperfect, link, moving, seed)
    estimates = run(_known(robot, cal, link, rec), rec, moving)
    onset = next((e.t for e in estimates if e.contact and e.t >= PUSH_START - 0.05), np.nan)
    early = any(e.contact for e in estimates if e.t < PUSH_START)
    out = {"link": link, "moving": moving, "delay_ms": 1e3 * (onset - PUSH_START), "early": early,
           "force_rms_pct": force_error(robot, rec, cal, link, moving, estimates)}
    out["located_mm"], out["located_share"] = located(robot, rec, cal, moving)
    exact = push(robot, None, link, moving, seed)  # the same push on the robot its URDF describes
    out["force_exact_pct"] = force_error(robot, exact, None, link, moving)
    out["located_exact_mm"], out["located_exact_share"] = located(robot, exact, None, moving)
    return out


def _known(robot: RobotModel, cal: Calibration | None, link: int, rec: Recording) -> VirtualForceSensor:
    """A sensor that knows the push's point (the recording's truth at its start)."""
    sensor = VirtualForceSensor(robot, gain=GAIN, calibration=cal, locate=False)
    sensor.attach(link, np.array([rec.array(f"f1_p{a}")[0] for a in "xyz"]))
    return sensor


def force_error(robot: RobotModel, rec: Recording, cal: Calibration | None, link: int, moving: bool,
                estimates: list[Any] | None = None) -> float:
    """RMS error [% of |F|] of the force at the known point over the push's last 0.7 s (a
    tick with no contact declared counts as a zero force)."""
    if estimates is None:
        estimates = run(_known(robot, cal, link, rec), rec, moving)
    t = rec.array("t")
    truth = np.column_stack([rec.array(f"f1_{a}") for a in "xyz"])
    force = np.array([e.contacts[0].force if e.contacts and e.contact else np.zeros(3) for e in estimates])
    scored = (t >= SCORED) & (t < PUSH_END)
    error = np.linalg.norm(force[scored] - truth[scored], axis=1)
    return 100 * float(np.sqrt((error**2).mean())) / PUSH


def run(sensor: VirtualForceSensor, rec: Recording, moving: bool) -> list[Any]:
    """The sensor over a push; on the arm holding still, tared before the push (0.3-0.9 s), as
    one would."""
    from vfsensor.io.log import Log
    from vfsensor.runner import run_log

    t, q, tau, dq = signals(rec)
    return list(run_log(sensor, Log(t, q, tau, dq), tare=None if moving else (0.3, 0.9)))


def located(robot: RobotModel, rec: Recording, cal: Calibration | None, moving: bool) -> tuple[float, float]:
    """Median error [mm] of the camera-free point over the push's last 0.8 s where one is
    given, and the share of those ticks that have one (the rest: "contact, not located")."""
    truth = np.column_stack([rec.array(f"f1_p{a}") for a in "xyz"])
    sensor = VirtualForceSensor(robot, gain=GAIN, calibration=cal)
    errors = []
    for k, e in enumerate(run(sensor, rec, moving)):
        if PUSH_START + 0.2 <= e.t < PUSH_END:
            errors.append(np.linalg.norm(e.contacts[0].point - truth[k]) if e.contacts else np.nan)
    given = np.isfinite(errors)
    return (1e3 * float(np.nanmedian(errors)) if given.any() else float("nan")), float(given.mean())


def run_arm(name: str, seed: int, minutes: float) -> dict[str, Any]:
    robot = RobotModel.load(name)
    current = name.startswith("ur")
    imperfect = Imperfections.draw(robot, seed, current=current)
    rec = free_motion(60.0, SensorNoise.realistic(seed), robot=robot, imperfect=imperfect, motion_seed=100 + seed)
    t, q, tau, dq = signals(rec)
    start = time.perf_counter()
    cal = calibrate(robot, t, q, dq, tau, torque="current" if current else "sensor", gain=GAIN)
    seconds = time.perf_counter() - start
    out: dict[str, Any] = {"robot": name, "seed": seed, "torque": cal.torque, "calibrate_s": seconds}
    out |= held_out(robot, imperfect, cal, seed, minutes)
    out["pushes"] = [push_figures(robot, imperfect, cal, link, moving, 10 * seed + link)
                     for link in range(4, robot.n + 1) for moving in (False, True)]
    return out


def summary(runs: list[dict[str, Any]]) -> str:
    lines = ["arm    seed  after/floor  false  URDF in contact  delay max [ms]  force static / moving [% RMS]"
             " (exact robot)  located calibrated / exact [mm]  calibrate [s]"]
    for r in runs:
        p = r["pushes"]
        static = [x["force_rms_pct"] for x in p if not x["moving"]]
        moving = [x["force_rms_pct"] for x in p if x["moving"]]
        exact = [max(x["force_exact_pct"] for x in p if x["moving"] is m) for m in (False, True)]
        lines.append(f"{r['robot']:6s} {r['seed']:4d} {r['after_over_floor']:11.2f} {r['false_contacts']:6d} "
                     f"{100 * r['urdf_in_contact']:15.0f}% {max(x['delay_ms'] for x in p):14.0f} "
                     f"{max(static):9.1f} / {max(moving):5.1f} ({exact[0]:.1f} / {exact[1]:.1f}) "
                     f"{np.nanmedian([x['located_mm'] for x in p]):18.1f} / "
                     f"{np.nanmedian([x['located_exact_mm'] for x in p]):5.1f} {r['calibrate_s']:13.1f}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> list[dict[str, Any]]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--robots", default="lwr4,panda,ur5")
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--minutes", type=float, default=10.0, help="held-out free motion per case [min]")
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args(argv)
    warnings.simplefilter("ignore", VfsensorWarning)
    cases = [(name, seed) for name in args.robots.split(",") for seed in range(1, args.seeds + 1)]
    runs = [run_arm(name, seed, args.minutes) for name, seed in bar(cases, "arms", True)]
    print(summary(runs))
    if args.json is not None:
        args.json.write_text(json.dumps(runs, indent=1))
    return runs


if __name__ == "__main__":
    main(sys.argv[1:])
