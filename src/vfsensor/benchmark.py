"""Speed of the perception step on simulated 640x480 Kinect frames (and, when present, of
the force estimation), each measured in the same run as a baseline so the ratios hold on
any machine.

Figures (milliseconds per frame, medians over the frames): ``self_filter_ms``,
``human_extraction_ms``, ``localization_ms`` (exact primitives, tracker hands),
``perception_frame_ms`` (the whole step of ``DepthPerception.process`` without tracker),
``algorithm1_ms`` (the paper's nearest-vertex Algorithm 1, 5 mm mesh) and
``localization_speedup_vs_algorithm1``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from vfsensor.errors import InputError
from vfsensor.estimation import ContactPoint, estimate_forces
from vfsensor.model import RobotModel


def _median_ms(fn: Callable[[], Any], repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(times))


def run_benchmark(frames: int = 30, seed: int = 0, progress: bool = False) -> dict[str, Any]:
    """Measure the perception step on ``frames`` simulated frames (two hands touching)."""
    if isinstance(frames, bool) or not isinstance(frames, (int, np.integer)) or frames < 1:
        raise InputError(f"frames must be a positive integer, got {frames!r}")
    from vfsensor.perception.localization import Algorithm1Localizer, ContactLocalizer
    from vfsensor.perception.pipeline import DepthPerception
    from vfsensor.sim.hands import simulate_touches

    robot = RobotModel("lwr4")
    scenes = simulate_touches(seed=seed, duration=max(1.5, frames / 30.0), hands=2, progress=progress)
    scenes = ([f for f in scenes if (f.truth_link > 0).any()] or scenes)[:frames]
    perception = DepthPerception(robot, scenes[0].camera)
    parts: dict[str, list[float]] = {"self_filter": [], "human_extraction": [], "localization": []}
    whole = []
    for f in scenes:
        perception.process(f.q, f.depth)  # warm
        t0 = time.perf_counter()
        perception.process(f.q, f.depth)
        whole.append(time.perf_counter() - t0)
        for k in parts:
            parts[k].append(perception.last.timings[k])
    perception.close()
    fast, alg1 = ContactLocalizer(robot), Algorithm1Localizer(robot, spacing=0.005)
    f = scenes[len(scenes) // 2]
    loc_ms = min(_median_ms(lambda: fast.locate(f.q, f.hands), 200) for _ in range(3))
    alg_ms = min(_median_ms(lambda: alg1.locate(f.q, f.hands), 30) for _ in range(3))
    out: dict[str, Any] = {
        "frames": len(scenes), "image": "640x480",
        "perception_frame_ms": 1e3 * float(np.median(whole)),
        "self_filter_ms": float(np.median(parts["self_filter"])),
        "human_extraction_ms": float(np.median(parts["human_extraction"])),
        "localization_ms": loc_ms, "algorithm1_ms": alg_ms,
        "algorithm1_vertices": len(alg1.vertices),
        "localization_speedup_vs_algorithm1": alg_ms / loc_ms,
    }
    out |= _estimation_figures(robot)
    return out


def _estimation_figures(robot: RobotModel) -> dict[str, Any]:
    """Observer / estimation tick times as ratios to a bare Pinocchio crba, if available."""
    import pinocchio as pin

    from vfsensor.observer import MomentumObserver

    q = np.full(robot.n, 0.3)
    data = robot.pin.createData()
    base_us = 1e3 * _median_ms(lambda: pin.crba(robot.pin, data, q), 2000)
    out: dict[str, Any] = {"crba_baseline_us": base_us}
    obs = MomentumObserver(robot)
    tau = robot.gravity(q)
    ticks = iter(range(10**9))
    out["observer_tick_us"] = 1e3 * _median_ms(lambda: obs.update(next(ticks) * 1e-3, q, tau, np.zeros(robot.n)),
                                               500)
    out["observer_tick_vs_crba"] = out["observer_tick_us"] / base_us
    r = obs.update(1e6, q, tau, np.zeros(robot.n))
    state = obs.state
    assert state is not None
    contact = ContactPoint(4, state.positions[4] + np.array([0.0, 0.0, 0.02]))
    out["estimation_tick_us"] = 1e3 * _median_ms(lambda: estimate_forces(state, r, [contact]), 500)
    out["estimation_tick_vs_crba"] = out["estimation_tick_us"] / base_us
    return out


def format_figures(fig: dict[str, Any]) -> str:
    """The figures as aligned text lines."""
    return "\n".join(f"{k:38s} {v:10.3f}" if isinstance(v, float) else f"{k:38s} {v}" for k, v in fig.items())
