"""vfsensor on each robot, loaded from its original description, against MuJoCo built from the same files.

``python bench/robots.py [EPISODES] [--robots lwr4,panda,...] [--out FILE]``: per robot

- residual: RMS of r - tau_ext [Nm] (all joints) over a 3 s moving run with a 20 N push on
  link 4 from t = 1 s (the 0.1 s after the push starts left out: the observer's lag);
- force: median relative error of the force estimated at the true push point, t >= 1.5 s;
- camera-free: median distance [mm] of the ResidualLocalizer's point (every tick of the push) to the truth
  point (the isolated link given), t >= 1.5 s every 50 ms;
- depth: EPISODES episodes (default 4) of 1.5 s of one hand touching random points of links
  3..n, seen by the simulated Kinect (noisy): contact point error median / p95 [mm] and link
  right, against MuJoCo's contact point; robot pixels the self-filter leaves [%];
- invented: contacts reported in 20 noisy frames of the robot at random configurations with
  nobody in view;
- time: median per-frame perception time [ms] (640x480, depth only).

The figures are printed as a table and JSON, and with ``--out`` written to FILE.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

from vfsensor.estimation import ContactPoint, estimate_forces
from vfsensor.model import RobotModel
from vfsensor.observer import MomentumObserver
from vfsensor.perception.pipeline import DepthPerception
from vfsensor.proprioception import ResidualLocalizer
from vfsensor.sim.camera import DepthNoise, SimDepthCamera
from vfsensor.sim.hands import random_configuration, simulate_touches
from vfsensor.sim.scenarios import push
from vfsensor.sim.world import World

LINK = 4


def proprioceptive(robot: RobotModel) -> dict[str, float]:
    """Residual, force at the known point and camera-free localization in a moving push run."""
    rec = push(3.0, robot=robot, link=LINK)
    t, q, dq, tau, tau_ext = (rec.array(k) for k in ("t", "q", "dq", "tau", "tau_ext"))
    observer = MomentumObserver(robot, 50.0)
    localizer = ResidualLocalizer(robot, residual_std=0.05, lag=1.0 / 50.0)
    r = np.zeros_like(q)
    force_err, loc_err = [], []
    for k in range(len(t)):
        r[k] = observer.update(t[k], q[k], tau[k], dq[k])
        state = observer.state
        assert state is not None
        if t[k] < 1.1:
            continue
        found = localizer.update(state, r[k], LINK, t[k])  # every tick of the contact: evidence over the motion
        if t[k] < 1.5 or k % 50:
            continue
        point = np.array([rec.array(f"f1_p{a}")[k] for a in "xyz"])
        force = np.array([rec.array(f"f1_{a}")[k] for a in "xyz"])
        est = estimate_forces(state, r[k], [ContactPoint(LINK, point)])
        force_err.append(float(np.linalg.norm(est.forces[0] - force) / np.linalg.norm(force)))
        loc_err.append(float(np.linalg.norm(found[0].point - point)) if found else np.inf)
    keep = (t >= 0.1) & ~((t >= 1.0) & (t < 1.1))
    return {"residual_rms_Nm": float(np.sqrt(np.mean(np.sum((r - tau_ext)[keep] ** 2, axis=1)))),
            "force_error_pct": 100 * float(np.median(force_err)),
            "camera_free_mm": 1e3 * float(np.median(loc_err))}


def depth(robot: RobotModel, episodes: int, seed: int) -> dict[str, float]:
    """Depth localization, self-filter and per-frame time on simulated touches."""
    frames = simulate_touches(seed=seed, duration=1.5 * episodes, hands=1, robot=robot)
    perception = DepthPerception(robot, frames[0].camera)
    err, link, times, pixels = [], [], [], np.zeros(2)
    for f in frames:
        found = perception.process(f.q, f.depth)
        times.append(sum(perception.last.timings.values()))
        assert perception.last.filter is not None
        robot_px = (f.link >= 0) & (f.depth > 0)
        pixels += [(robot_px & ~perception.last.filter.robot).sum(), robot_px.sum()]
        for k in np.flatnonzero(f.truth_link > 0):
            truth = f.truth_point[k]
            near = min(found, key=lambda c: np.linalg.norm(c.point - truth)) if found else None
            err.append(float(np.linalg.norm(near.point - truth)) if near else np.inf)
            link.append(near is not None and near.link == f.truth_link[k])
    perception.close()
    e = np.array(err)
    return {"frames": len(frames), "contacts": len(e), "depth_median_mm": 1e3 * float(np.median(e)),
            "depth_p95_mm": 1e3 * float(np.percentile(e, 95, method="nearest")),
            "depth_link_right_pct": 100 * float(np.mean(link)),
            "robot_pixels_left_pct": 100 * pixels[0] / max(pixels[1], 1),
            "frame_ms": float(np.median(times))}


def invented(robot: RobotModel, seed: int, count: int = 20) -> int:
    """Contacts reported with nobody in view, over ``count`` noisy frames."""
    world = World(robot)
    cam = SimDepthCamera(world, noise=DepthNoise(seed=seed))
    perception = DepthPerception(robot, cam.camera)
    rng = np.random.default_rng(seed)
    total = 0
    for _ in range(count):
        world.reset(random_configuration(robot, rng, cam.camera))
        total += len(perception.process(world.q, cam.render()))
    cam.close()
    perception.close()
    return total


def main(argv: list[str]) -> None:
    options: dict[str, str] = {}
    for name in ("--robots", "--out"):
        if name in argv:
            i = argv.index(name)
            options[name] = argv[i + 1]
            del argv[i: i + 2]
    episodes = int(argv[0]) if argv else 4
    names = options.get("--robots", "lwr4,panda,ur5,xarm7,kinova").split(",")
    results: dict[str, dict[str, float]] = {}
    for name in names:
        start = time.perf_counter()
        robot = RobotModel(name)
        row = proprioceptive(robot) | depth(robot, episodes, seed=11) | {"invented": float(invented(robot, 5))}
        results[name] = row | {"bench_s": time.perf_counter() - start}
        print(name, json.dumps(results[name]), flush=True)
    header = ("robot", "residual RMS [Nm]", "force err [%]", "camera-free [mm]", "depth median/p95 [mm]",
              "link right [%]", "robot px left [%]", "invented", "frame [ms]")
    print("| " + " | ".join(header) + " |\n|" + "---|" * len(header))
    for name, r in results.items():
        print(f"| {name} | {r['residual_rms_Nm']:.3f} | {r['force_error_pct']:.1f} | {r['camera_free_mm']:.0f} | "
              f"{r['depth_median_mm']:.1f} / {r['depth_p95_mm']:.1f} | {r['depth_link_right_pct']:.1f} | "
              f"{r['robot_pixels_left_pct']:.2f} | {r['invented']:.0f} | {r['frame_ms']:.1f} |")
    if "--out" in options:
        Path(options["--out"]).write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main(sys.argv[1:])
