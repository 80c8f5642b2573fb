"""Camera-free contact localization and force estimation, scored against MuJoCo.

``python bench/camera_free.py [--robot lwr4] [--cases 4] [--seed 0] [--quick] [--friction 0.5]
[--force-scale 50] [--json OUT.json]`` (``--json`` adds the run to the file under the arm's
name: bench/camera_free_results.json holds one run per arm.)

For every link from 3 to n, ``--cases`` pushes of 10-50 N at seeded random points of the
link's outer surface (``vfsensor.sim.sampling.surface_points``), the force fixed in the link's
frame and inside a friction cone of mu = 0.3 pushing into the surface, its line of action
out of the robot for 5 cm toward the pusher (redrawn otherwise: a mesh has surface in
crevices and at joints that only a push through the arm reaches); each on the arm
holding still and on the arm moving (sinusoids on every joint, up to ~0.6 rad/s), noise-free
and with realistic noise (``SensorNoise.realistic``, a perturbed model, tared before the
push). Everything goes through what a real robot gives: MuJoCo records t, q, dq, tau; the
``MomentumObserver`` gives r; the ``ContactDetector`` isolates the link; the
``ResidualLocalizer`` runs at every tick of the contact. Scored at the end of the push:
localization error, force error, whether the truth lies within the reported spread.

Force at a known point near singular configurations: the moving arm pushed on links 4-6,
F^ from ``estimate_forces`` with the true point at every tick, noise-aware (``"map"``) vs the
paper's damped least squares (``"damped"``); RMS error over the push in % of |F|, and the
smallest singular value of J^T seen.

Time per call of ``ResidualLocalizer.update`` (every call: median, p99, max; the calls that
add a tick of evidence; a contact's first call) and per ``estimate_forces``; the most work
units (candidates scored at a tick) of one call; the first call's answer (error, spread).
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vfsensor.benchmark import fixed_work
from vfsensor.detection import ContactDetector
from vfsensor.estimation import ContactPoint, estimate_forces, stacked_jacobian_t
from vfsensor.model import RobotModel
from vfsensor.observer import MomentumObserver
from vfsensor.perception.surface import RobotSurface
from vfsensor.proprioception import ResidualLocalizer
from vfsensor.sim.agents import PointForce
from vfsensor.sim.controllers import JointTracker, hold, sinusoids
from vfsensor.sim.sampling import surface_points
from vfsensor.sim.world import SensorNoise, World

Array = NDArray[np.float64]
PUSH_START, RAMP = 0.35, 0.1  # [s]
TARE = (0.05, 0.3)  # [s] residual samples before the push: bias and noise level
FRICTION = 0.3  # the pushes' tangential share; the localizer assumes mu = 0.5
REACH = 0.05  # [m] the length of a push's line of action (toward the pusher) kept out of the robot
GAIN = 50.0  # [1/s] the observer's
STD_FLOOR = 0.02  # [Nm] lowest residual std the localizer is told (observer lag, model)
MOTION_AMPLITUDE, MOTION_FREQUENCY = 0.3, 2.0  # [rad], [rad/s]
SINGULAR_S_MIN = 0.004  # [m] the singular cases keep J^T's s_min below this (median over the push)
SINGULAR_AMPLITUDE = 0.1  # [rad] their motion, small enough to stay near the singularity
# The lag of a gain-50 observer alone (|r - tau_ext| ~ 0.01-0.09 Nm on a moving arm) becomes
# 8-57 % of force error at these s_min whatever the estimator: the force test observes at 500.
SINGULAR_GAIN = 500.0  # [1/s]
SINGULAR_STD_FLOOR = 0.005  # [Nm] the residual std the estimator is told, at least
# [rad] the singular cases' motion stays this far inside the joint limits: at a limit MuJoCo's
# constraint torque (13-790 Nm on the Panda) enters tau and the residual, no push of the test
LIMIT_MARGIN = 0.05


class LinkForce(PointForce):
    """A push fixed in the link frame (it turns with the link, so it keeps pushing in),
    ramped in smoothly over RAMP."""

    def __init__(self, link: int, point: Array, force: Array, start: float) -> None:
        super().__init__(link, point, force, start=start)
        self.base_force = np.asarray(force, float)

    def bind(self, world: World) -> None:
        super().bind(world)
        R, _ = world.link_pose(self.link)
        self.local_force = R.T @ self.base_force

    def current(self, world: World) -> Array:
        s = np.clip((world.t - self.start) / RAMP, 0.0, 1.0)
        R, _ = world.link_pose(self.link)
        return (3 * s * s - 2 * s**3) * (R @ self.local_force)

    def apply(self, world: World) -> None:
        import mujoco

        f = self.current(world)
        if np.any(f):
            mujoco.mj_applyFT(world.model, world.data, f, np.zeros(3), self.world_point(world),
                              world.link_body[self.link], world.data.qfrc_applied)

    def truth(self, world: World) -> dict[str, float]:
        f, p = self.current(world), self.world_point(world)
        return {f"f1_{a}": float(v) for a, v in zip("xyz", f)} | {f"f1_p{a}": float(v) for a, v in zip("xyz", p)}


_MODELS: dict[str, RobotModel] = {}


def _model(name: str) -> RobotModel:
    """One true model per arm for the whole run (its surface samples are built once)."""
    if name not in _MODELS:
        _MODELS[name] = RobotModel(name)
    return _MODELS[name]


def _trajectory(robot: RobotModel, q0: Array, moving: bool, amplitude: float = MOTION_AMPLITUDE) -> Any:
    phase = np.arange(robot.n) * 0.7
    return (sinusoids(q0, amplitude, MOTION_FREQUENCY * (1 + 0.1 * np.arange(robot.n)), phase)
            if moving else hold(q0))


_SURFACES: dict[str, RobotSurface] = {}


def _reachable(robot: RobotModel, q: Array, point: Array, force: Array) -> bool:
    """Whether a pusher can stand on the push's line of action: the line from the point back
    against the force (where the pusher is) stays out of the robot for REACH."""
    if robot.name not in _SURFACES:
        _SURFACES[robot.name] = RobotSurface(robot)
    back = point - np.linspace(REACH / 10, REACH, 10)[:, None] * force / np.linalg.norm(force)
    return bool(np.all(_SURFACES[robot.name].query(q, back).distance > 0))


def _case(robot: RobotModel, link: int, rng: np.random.Generator, moving: bool,
          q0: Array | None = None, amplitude: float = MOTION_AMPLITUDE,
          reach: bool = True) -> tuple[Array, Array, Array, Array]:
    """A configuration (the motion's centre), a surface point at the motion's start, its
    normal and a push into it; with ``reach``, one that a pusher can reach (``_reachable``: a
    mesh's surface has points in crevices and joints that a push along the sampled direction
    cannot get to)."""
    if q0 is None:
        lower, upper = np.maximum(robot.lower + 0.3, -2.0), np.minimum(robot.upper - 0.3, 2.0)
        q0 = rng.uniform(lower, upper)
    start = _trajectory(robot, q0, moving, amplitude)(0.0)[0]
    for _ in range(100):
        point, normal = surface_points(robot, start, link, 1, rng)
        tangent = rng.normal(size=3)
        tangent -= (tangent @ normal[0]) * normal[0]
        tangent /= np.linalg.norm(tangent)
        direction = -normal[0] + FRICTION * rng.uniform() * tangent
        force = rng.uniform(10.0, 50.0) * direction / np.linalg.norm(direction)
        if not reach or _reachable(robot, start, point[0], force):
            break
    else:
        print(f"warning: no push a pusher can reach on link {link} in 100 draws: the last one is used",
              file=sys.stderr)
    return q0, point[0], normal[0], force


def _simulate(robot: RobotModel, q0: Array, link: int, point: Array, force: Array, moving: bool,
              noise: bool, duration: float, seed: int, amplitude: float = MOTION_AMPLITUDE) -> Any:
    push = LinkForce(link, point, force, PUSH_START)
    world = World(robot, [push], noise=SensorNoise.realistic(seed) if noise else None)
    trajectory = _trajectory(robot, q0, moving, amplitude)
    start, dq0, _ = trajectory(0.0)
    world.reset(start, dq0)
    return world.run(duration, JointTracker(trajectory))


def _observe(rec: Any, model: RobotModel, gain: float = GAIN) -> tuple[Array, Array, list, ContactDetector]:
    obs = MomentumObserver(model, gain=gain)
    t, q, dq, tau = rec.array("t"), rec.array("q"), rec.array("dq"), rec.array("tau")
    rows, states = [], []
    for k in range(len(t)):
        rows.append(obs.update(t[k], q[k], tau[k], dq[k]))
        states.append(obs.state if obs.state is not None else model.update(q[k], dq[k]))
    r = np.array(rows)
    detector = ContactDetector(model.n)
    detector.tare(r[(t >= TARE[0]) & (t < TARE[1])])
    return t, r, states, detector


def run_case(robot_name: str, link: int, seed: int, moving: bool, noise: bool, localizer: dict,
             duration: float, fixed: Callable[[], None] | None = None, friction: float = 0.5) -> dict[str, Any]:
    """One push: localization and force at the end of it, and the localizer's call times;
    with ``fixed``, the times of that computation too, run right after every call;
    ``friction``: the friction coefficient the localizer assumes."""
    true_model = _model(robot_name)
    model = true_model.perturbed(seed) if noise else true_model
    rng = np.random.default_rng(seed)
    q0, point, _, force = _case(true_model, link, rng, moving)
    rec = _simulate(true_model, q0, link, point, force, moving, noise, duration, seed)
    t, r, states, detector = _observe(rec, model)
    std = np.maximum(detector.noise_std, STD_FLOOR)
    if robot_name not in localizer:  # built once, as the sensor builds it (the model error is dynamics only)
        localizer.clear()
        localizer[robot_name] = ResidualLocalizer(true_model, residual_std=std, friction=friction, lag=1.0 / GAIN)
    loc: ResidualLocalizer = localizer[robot_name]
    loc.set_noise(std)  # the tare's noise level, as the sensor sets it
    loc.reset()
    out: dict[str, Any] = {"link": link, "seed": seed, "moving": moving, "noise": noise,
                           "force_true": float(np.linalg.norm(force))}
    times, cpu, tick_times, first_times, units, found = [], [], [], [], [], []
    host: dict[str, list[float]] = {"time": [], "cpu": []}
    answered = False
    gc.collect(1)  # this push's simulation and states old, as a live loop's set-up would be
    for k in range(len(t)):
        det = detector.update(t[k], r[k])
        residual = r[k] - detector.bias
        ahead = not det.contact and detector.pending  # as the sensor: the search starts at the crossing
        link = detector.isolate(residual) if ahead else det.link
        if link is None or not (det.contact or ahead):
            if loc._calls and not det.contact:  # a crossing that did not last: forget it
                loc.reset()
                answered = False
            continue
        first, adds, before = det.contact and not answered, loc._calls % loc.stride == 0, loc.evaluations
        answered |= det.contact
        t0, c0 = time.perf_counter(), time.thread_time()
        found = loc.update(states[k], residual, link, t[k], answer=det.contact)
        dt = time.perf_counter() - t0
        times.append(dt)
        cpu.append(time.thread_time() - c0)
        units.append(loc.evaluations - before)
        if fixed is not None:  # the host's share, in the same moments
            t0, c0 = time.perf_counter(), time.thread_time()
            fixed()
            host["time"].append(time.perf_counter() - t0)
            host["cpu"].append(time.thread_time() - c0)
        if adds:
            tick_times.append(dt)
        if first:  # the contact's first call: a provisional answer, the search goes on
            first_times.append(dt)
            out["first_cpu"] = cpu[-1]
            truth = np.array([rec.array(f"f1_p{a}")[k] for a in "xyz"])
            out["first_answer"] = bool(found)
            if found:
                err = float(np.linalg.norm(found[0].point - truth))
                out["first_error"], out["first_within_spread"] = err, bool(err <= found[0].spread + loc.fine_spacing)
        out["isolated"] = det.link if det.contact else out.get("isolated")
    if not found:
        return out | {"detected": False}
    truth_point = np.array([rec.array(f"f1_p{a}")[-1] for a in "xyz"])
    truth_force = np.array([rec.array(f"f1_{a}")[-1] for a in "xyz"])
    best = min(found, key=lambda c: float(np.linalg.norm(c.point - truth_point)))
    error = float(np.linalg.norm(best.point - truth_point))
    total = np.sum([c.force for c in found], axis=0) if len(found) > 1 else found[0].force
    return out | {"detected": True, "error": error, "spread": best.spread, "link_found": best.link,
                  "contacts": len(found), "explained": best.explained, "fit": best.fit,
                  "force_error": float(np.linalg.norm(best.force - truth_force) / np.linalg.norm(truth_force)),
                  "sum_force_error": float(np.linalg.norm(total - truth_force) / np.linalg.norm(truth_force)),
                  "within_spread": bool(error <= best.spread + loc.fine_spacing),
                  "times": times, "cpu": cpu, "tick_times": tick_times, "first_times": first_times, "units": max(units),
                  "host": host}


def _singular_case(robot: RobotModel, link: int, rng: np.random.Generator) -> tuple[Array, Array, Array]:
    """A motion centre with joints 2, 4, 6 nearly straight (within 0.3 rad, as far as their
    limits allow the motion) and a surface point of ``link`` whose J^T has a smallest singular
    value under SINGULAR_S_MIN at the motion's start."""
    trajectory = None
    reach = SINGULAR_AMPLITUDE + LIMIT_MARGIN
    low, high = np.maximum(robot.lower[1::2] + reach, -0.3), np.minimum(robot.upper[1::2] - reach, 0.3)
    if np.any(low > high):
        raise RuntimeError(f"joints 2, 4, 6 of {robot.name} cannot move about straight within their limits")
    for _ in range(5000):
        q0 = rng.uniform(np.maximum(robot.lower + 0.3, -2.0), np.minimum(robot.upper - 0.3, 2.0))
        q0[1::2] = rng.uniform(low, high)
        _, point, _, force = _case(robot, link, rng, True, q0, SINGULAR_AMPLITUDE, reach=False)
        trajectory = _trajectory(robot, q0, True, SINGULAR_AMPLITUDE)
        local = robot.update(trajectory(0.0)[0], np.zeros(robot.n)).to_local(link, point)
        s_min = []
        for t in np.linspace(PUSH_START + RAMP, 1.2, 5):
            state = robot.update(trajectory(t)[0], np.zeros(robot.n))
            contact = ContactPoint(link, state.to_world(link, local))
            s_min.append(np.linalg.svd(stacked_jacobian_t(state, [contact]), compute_uv=False)[-1])
        if np.median(s_min) < SINGULAR_S_MIN:
            return q0, point, force
    raise RuntimeError(f"no near-singular configuration found for link {link}")


def force_near_singular(robot_name: str, seeds: list[int], noise: bool, duration: float,
                        force_scale: float = 50.0) -> dict[str, Any]:
    """The moving arm pushed on links 4-6 at known points, near a singular configuration:
    noise-aware vs damped estimates, RMS error over the ticks with 0.9 mm <= s_min < 5 mm
    (the range of the issue) in % of |F|; also with MuJoCo's exact external torque in place
    of the residual, told the floor's noise (what the estimator alone does). A case whose arm
    came within LIMIT_MARGIN / 2 of a joint limit is left out and counted, and so are the
    cases with no tick in that range and the links with no such configuration. ``force_scale``:
    the noise-aware estimate's prior std of each force component [N] (the library's default;
    the pushes' components are about 19 N RMS)."""
    true_model = _model(robot_name)
    methods = ("map", "damped", "map_exact_torque")
    errors: dict[str, list[float]] = {m: [] for m in methods}
    s_min, est_times, at_limit, outside, impossible = [], [], 0, 0, 0
    for seed in seeds:
        for link in [i for i in (4, 5, 6) if i <= true_model.n]:
            model = true_model.perturbed(seed) if noise else true_model
            try:
                q0, point, force = _singular_case(true_model, link, np.random.default_rng(1000 + seed + 10 * link))
            except RuntimeError:
                impossible += 1  # this arm has no such configuration
                continue
            rec = _simulate(true_model, q0, link, point, force, True, noise, duration, seed, SINGULAR_AMPLITUDE)
            q = rec.array("q")
            if np.any(q < true_model.lower + LIMIT_MARGIN / 2) or np.any(q > true_model.upper - LIMIT_MARGIN / 2):
                at_limit += 1  # the tracking left the planned motion: a limit's torque would be in r
                continue
            t, r, states, detector = _observe(rec, model, SINGULAR_GAIN)
            std = max(float(np.sqrt(np.mean(detector.noise_std**2))), SINGULAR_STD_FLOOR)
            local = states[0].to_local(link, point)
            truth = np.column_stack([rec.array(f"f1_{a}") for a in "xyz"])
            exact = rec.array("tau_ext")
            idx = np.flatnonzero(t >= PUSH_START + RAMP + 0.1)
            contacts = [ContactPoint(link, states[k].to_world(link, local)) for k in idx]
            s = np.array([np.linalg.svd(stacked_jacobian_t(states[k], [c]), compute_uv=False)[-1]
                          for k, c in zip(idx, contacts)])
            s_min += s.tolist()
            near = (s >= 0.0009) & (s < 0.005)
            if not np.any(near):
                outside += 1
                continue
            for method in methods:
                sq = []
                for k, c in zip(idx[near], np.array(contacts, dtype=object)[near]):
                    exact_torque = method == "map_exact_torque"  # told the floor: it has no noise
                    residual = exact[k] if exact_torque else r[k] - detector.bias
                    t0 = time.perf_counter()
                    est = estimate_forces(states[k], residual, [c],
                                          residual_std=SINGULAR_STD_FLOOR if exact_torque else std,
                                          method="damped" if method == "damped" else "map",
                                          force_scale=force_scale)
                    if method == "map":
                        est_times.append(time.perf_counter() - t0)
                    sq.append(float(np.sum((est.forces[0] - truth[k]) ** 2)))
                errors[method].append(float(np.sqrt(np.mean(sq)) / np.linalg.norm(force) * 100))
    return {"rms_error_pct_" + k: v for k, v in errors.items()} | {
        "s_min_mm": [float(1e3 * np.min(s_min)), float(1e3 * np.median(s_min))] if s_min else [],
        "left_at_a_limit": at_limit, "left_outside_the_range": outside, "left_no_configuration": impossible,
        "force_scale": force_scale, "times": est_times}


def _host(cases: list[dict[str, Any]]) -> dict[str, list[float]]:
    """Wall and CPU time [us] (median, p99, max) of a computation that always does the same
    work, about the median call's length, run right after every call (all pushes but the
    first, on which it is sized): its maximum is what the host alone adds to a call of that
    length in the same moments."""
    return {k: _median_p99_max_us([x for c in cases for x in c.get("host", {}).get(k, [])]) for k in ("time", "cpu")}


def _median_p99_max_us(seconds: list[float]) -> list[float]:
    return [1e6 * float(np.median(seconds)), 1e6 * float(np.percentile(seconds, 99)), 1e6 * float(np.max(seconds))]


def _stats(values: list[float]) -> list[float]:
    return [float(np.median(values)), float(np.percentile(values, 90))] if values else [float("nan")] * 2


def summarize(cases: list[dict[str, Any]]) -> dict[str, Any]:
    """Per (motion, noise) and per link: median / p90 localization error [mm] and force error [%]."""
    table: dict[str, Any] = {}
    for moving in (False, True):
        for noise in (False, True):
            group = [c for c in cases if c["moving"] == moving and c["noise"] == noise and c.get("detected")]
            name = f"{'moving' if moving else 'static'}, {'realistic' if noise else 'noise-free'}"
            rows = {}
            for link in sorted({c["link"] for c in group}):
                mine = [c for c in group if c["link"] == link]
                rows[link] = {"cases": len(mine),
                              "error_mm": [1e3 * v for v in _stats([c["error"] for c in mine])],
                              "force_pct": [100 * v for v in _stats([c["force_error"] for c in mine])],
                              "spread_mm": 1e3 * float(np.median([c["spread"] for c in mine])),
                              "within_spread": float(np.mean([c["within_spread"] for c in mine])),
                              "link_right": float(np.mean([c["link_found"] == c["link"] for c in mine]))}
            unpinned = [c for c in group if c["spread"] > 0.02]
            table[name] = {"links": rows, "missed": sum(1 for c in cases if c["moving"] == moving
                                                        and c["noise"] == noise and not c.get("detected")),
                           "coverage_unpinned": float(np.mean([c["within_spread"] for c in unpinned]))
                           if unpinned else None, "unpinned": len(unpinned)}
    times = [t for c in cases for t in c.get("times", [])]
    ticks = [t for c in cases for t in c.get("tick_times", [])]
    firsts = [t for c in cases for t in c.get("first_times", [])]
    cpu = [t for c in cases for t in c.get("cpu", [])]
    table["time_update_us"] = _median_p99_max_us(times)
    # the thread's CPU time: without the waits for the machine's other threads (the
    # hypervisor's pauses of the virtual CPU still count: the guest does not see them)
    table["cpu_update_us"] = _median_p99_max_us(cpu)
    table["time_first_call_us"] = [1e6 * float(np.median(firsts)), 1e6 * float(np.max(firsts))]
    first_cpu = [c["first_cpu"] for c in cases if "first_cpu" in c]
    table["cpu_first_call_us"] = [1e6 * float(np.median(first_cpu)), 1e6 * float(np.max(first_cpu))]
    table["time_evidence_tick_us"] = [1e6 * float(np.median(ticks)), 1e6 * float(np.percentile(ticks, 99))]
    table["units_per_call_max"] = max(c.get("units", 0) for c in cases)
    answered = [c for c in cases if "first_error" in c]
    errors = [c["first_error"] for c in answered]
    table["first_call"] = {"answered": float(np.mean([c.get("first_answer", False) for c in cases if "isolated" in c])),
                           "error_mm": 1e3 * float(np.median(errors)) if answered else None,
                           "within_spread": float(np.mean([c["first_within_spread"] for c in answered]))
                           if answered else None}
    return table


def format_summary(table: dict[str, Any], forces: dict[str, Any]) -> str:
    lines = []
    for name, group in table.items():
        if not isinstance(group, dict) or "links" not in group:
            continue
        coverage = group["coverage_unpinned"]
        lines.append(f"{name}: (missed {group['missed']}; truth within spread where not pinned (> 2 cm): "
                     f"{'-' if coverage is None else round(coverage, 2)} of {group['unpinned']})")
        lines.append("  link  n  error median/p90 [mm]  force median/p90 [%]  spread [mm]  in spread  link right")
        for link, row in group["links"].items():
            lines.append(f"  {link:>4} {row['cases']:>2}  {row['error_mm'][0]:8.1f} {row['error_mm'][1]:8.1f}"
                         f"       {row['force_pct'][0]:7.1f} {row['force_pct'][1]:7.1f}      {row['spread_mm']:7.1f}"
                         f"     {row['within_spread']:.2f}       {row['link_right']:.2f}")
    t, f1 = table["time_update_us"], table["time_first_call_us"]
    lines.append(f"localizer update, every call: median {t[0]:.0f} us, p99 {t[1]:.0f} us, max {t[2]:.0f} us;"
                 f" calls adding a tick: median {table['time_evidence_tick_us'][0]:.0f} us, "
                 f"p99 {table['time_evidence_tick_us'][1]:.0f} us; a contact's first call: "
                 f"median {f1[0]:.0f} us, max {f1[1]:.0f} us; at most {table['units_per_call_max']} candidates"
                 " scored in a call")
    c = table["cpu_update_us"]
    lines.append(f"  CPU time per call (the thread's; a hypervisor's pauses still count): median {c[0]:.0f} us, "
                 f"p99 {c[1]:.0f} us, max {c[2]:.0f} us; a contact's first call: "
                 f"median {table['cpu_first_call_us'][0]:.0f} us, max {table['cpu_first_call_us'][1]:.0f} us")
    if "host_update_us" in table:
        h = table["host_update_us"]
        lines.append(f"  a fixed computation of the median call's length, run after every call: "
                     f"median {h['time'][0]:.0f} us, p99 {h['time'][1]:.0f} us, max {h['time'][2]:.0f} us "
                     f"(CPU max {h['cpu'][2]:.0f} us)")
    fc = table["first_call"]
    if fc["error_mm"] is not None:
        lines.append(f"first call: answered in {100 * fc['answered']:.0f} % of contacts, error median "
                     f"{fc['error_mm']:.1f} mm, truth within the spread in {100 * fc['within_spread']:.0f} %")
    for noise, f in forces.items():
        if not f["rms_error_pct_map"]:
            lines.append(f"force near singular configurations, {noise}: no case on this arm")
            continue
        m, d, x = (f[f"rms_error_pct_{k}"] for k in ("map", "damped", "map_exact_torque"))
        lines.append(f"force at a known point, moving arm near singular (0.9 <= s_min < 5 mm), links 4-6, {noise}: "
                     f"RMS error map (force scale {f['force_scale']:g} N) {np.mean(m):.2f} % (max {np.max(m):.2f})"
                     f" | damped {np.mean(d):.2f} % "
                     f"(max {np.max(d):.2f}) | map from the exact torque {np.mean(x):.2f} % (max {np.max(x):.2f});"
                     f" s_min min/median {f['s_min_mm'][0]:.2f}/{f['s_min_mm'][1]:.2f} mm;"
                     f" {len(m)} cases (left out: {f['left_at_a_limit']} at a joint limit,"
                     f" {f['left_outside_the_range']} with no tick in that s_min range,"
                     f" {f['left_no_configuration']} with no such configuration found);"
                     f" estimate {1e6 * np.median(f['times']):.0f} us median, "
                     f"{1e6 * np.percentile(f['times'], 99):.0f} us p99")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robot", default="lwr4")
    parser.add_argument("--cases", type=int, default=4, help="pushes per link and condition")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--quick", action="store_true", help="a smoke test: one case on two links")
    parser.add_argument("--json", type=Path)
    parser.add_argument("--friction", type=float, default=0.5,
                        help="the friction coefficient the localizer assumes (the sensor's contact_friction)")
    parser.add_argument("--force-scale", type=float, default=50.0,
                        help="prior std [N] of each force component of the near-singular force estimates")
    args = parser.parse_args(argv)
    load = os.getloadavg()[0]
    robot = RobotModel(args.robot)
    duration = 0.8 if args.quick else 1.2
    links = [robot.n - 1, robot.n] if args.quick else list(range(3, robot.n + 1))
    count = 1 if args.quick else args.cases
    cache: dict = {}
    cases = []
    fixed: Callable[[], None] | None = None
    for noise in (False, True):
        for moving in (False, True):
            for link in links:
                for j in range(count):
                    seed = args.seed + 100 * link + j
                    cases.append(run_case(args.robot, link, seed, moving, noise, cache, duration, fixed,
                                          args.friction))
                    if fixed is None and cases[-1].get("times"):
                        fixed = fixed_work(float(np.median(cases[-1]["times"])))
    table = summarize(cases)
    if any(c.get("host", {}).get("time") for c in cases):
        table["host_update_us"] = _host(cases)
    seeds = [args.seed] if args.quick else [args.seed + j for j in range(max(1, count // 2))]
    forces = {label: force_near_singular(args.robot, seeds, noise, duration, args.force_scale)
              for label, noise in (("noise-free", False), ("realistic", True))}
    print(format_summary(table, forces))
    result = {"command": "python bench/camera_free.py " + " ".join(sys.argv[1:] if argv is None else argv),
              "load_average_1min": [load, os.getloadavg()[0]],  # at the start and the end: timings move with it
              "friction": args.friction,
              "table": table,
              "forces": {k: {kk: vv for kk, vv in v.items() if kk != "times"} for k, v in forces.items()},
              "cases": [{k: v for k, v in c.items() if k not in ("times", "cpu", "tick_times", "first_times", "host")}
                        for c in cases]}
    if args.json is not None:  # one entry per arm: the file keeps the other arms' runs
        store = json.loads(args.json.read_text()) if args.json.exists() else {}
        store[args.robot] = result
        args.json.write_text(json.dumps(store, indent=1, default=float))
    return result


if __name__ == "__main__":
    main()
