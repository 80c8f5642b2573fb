"""Speed of every tick and of the perception step, each against a floor measured in the
same run, so the ratios hold on any machine.

The floor of a tick is the cheapest Pinocchio calls that give what one observer tick needs:
``crba`` + ``computeCoriolisMatrix`` + ``computeGeneralizedGravity`` and one joint Jacobian,
called from a Python loop on the same moving configurations, in blocks alternating with
the ticks' (the host's speed drifts within a run: each ratio is to the floor timed in the
same moments as its own ticks; ``floor_us`` is the median over all). The ticks are
``VirtualForceSensor.update`` on the LWR moving on sinusoids (drive torques from inverse
dynamics, a force of 20 N applied where there is a contact):

    tick_no_contact    nothing touches the robot
    tick_contact       a known point carried on its link (``attach``), its force every tick
    tick_hands         a tracked hand given every tick (closest surface point every tick)
    tick_residual      the contact located from the residual alone (no camera); also the
                       first contact tick and the relocation ticks
    tick_two_contacts  two known points
    tick_calibrated    as tick_no_contact, with a calibration (friction, offsets, thresholds
                       that follow the motion); tick_calibrated_contact: as tick_contact

each with its median and 99th percentile [us] and its ratio to the floor; the residual tick's
maximum beside that of a fixed computation of the same median length (sized on the ticks
just before the end of the first tenth), timed as often in the same moments, after each block of ticks
(``host_max_us``: what the host's interruptions alone add to a call); ``calibrated_cost``
and ``calibrated_contact_cost``: each calibrated tick's floor ratio over its uncalibrated
twin's. Calibration: seconds to fit a minute of 1 kHz free motion. Offline: samples
per second and peak memory of ``vfsensor residual`` and ``vfsensor estimate`` (one known
contact) over a simulated-signal log of ``offline_minutes``. Perception: milliseconds per
640x480 frame of the self-filter and human extraction on the LWR and the Panda (meshes),
the localization against the paper's Algorithm 1, and microseconds per tracked hand of
its closest surface point against one primitive's (LWR) or one mesh's (Panda) distance.
"""

from __future__ import annotations

import gc
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vfsensor.errors import InputError
from vfsensor.model import RobotModel

Array = NDArray[np.float64]
BLOCK = 50  # ticks timed between two runs of the floor
Q0 = np.array([0.2, 0.6, -0.3, -1.2, 0.4, 0.8, 0.1])


def _median_ms(fn: Callable[[], Any], repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(times))


def _seconds(fn: Callable[[], Any]) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def fixed_work(seconds: float) -> Callable[[], None]:
    """A computation that always does the same work, about ``seconds`` [s] long here (NumPy
    on small arrays, as a tick does): timed many times, its maximum over its median is what
    the host's interruptions, not the work, add to a call of that length."""
    A = np.random.default_rng(0).normal(size=(2, 7, 3))

    def unit() -> None:
        np.linalg.svd(A)
        (A @ A.transpose(0, 2, 1)).sum()

    reps = 1

    def work() -> None:
        for _ in range(reps):
            unit()

    for _ in range(3):  # sized on the whole (a unit alone runs faster on a warm cache)
        reps = max(1, round(reps * seconds / float(np.median([_seconds(work) for _ in range(30)]))))
    return work


def motion(robot: RobotModel, ticks: int, dt: float = 1e-3, first: int = 0) -> tuple[Array, Array, Array, Array]:
    """(t, q, dq, tau) of ``ticks`` samples from sample ``first`` on of the robot moving on slow
    sinusoids about a working posture (one motion, whatever the blocks it is made in), tau
    from Pinocchio's inverse dynamics (nothing touching it)."""
    import pinocchio as pin

    q0 = Q0[: robot.n] if robot.n <= len(Q0) else np.zeros(robot.n)
    t = (first + np.arange(ticks, dtype=float)) * dt
    w = 2 * np.pi * np.linspace(0.1, 0.4, robot.n)
    a = 0.3 * np.ones(robot.n)
    q = q0 + a * np.sin(w * t[:, None])
    dq = a * w * np.cos(w * t[:, None])
    ddq = -a * w**2 * np.sin(w * t[:, None])
    data = robot.pin.createData()
    tau = np.array([pin.rnea(robot.pin, data, q[k], dq[k], ddq[k]) for k in range(ticks)], dtype=float)
    return t, q, dq, tau


def _stats(seconds: list[float]) -> tuple[float, float]:
    us = 1e6 * np.asarray(seconds)
    return float(np.median(us)), float(np.percentile(us, 99))


def tick_figures(ticks: int = 3000) -> dict[str, Any]:
    """Per-tick costs on the moving LWR against the floor measured now (see the module doc)."""
    import pinocchio as pin

    from vfsensor.sensor import VirtualForceSensor

    robot = RobotModel("lwr4")
    t, q, dq, tau = motion(robot, ticks)
    m, d = robot.pin, robot.pin.createData()
    floor: list[float] = []  # every case's, interleaved with its ticks

    def floor_tick(k: int) -> float:
        t0 = time.perf_counter()
        pin.crba(m, d, q[k])
        pin.computeCoriolisMatrix(m, d, q[k], dq[k])
        pin.computeGeneralizedGravity(m, d, q[k])
        pin.computeJointJacobian(m, d, q[k], 4)
        return time.perf_counter() - t0

    out: dict[str, Any] = {}

    # the contact: 20 N into link 5's surface at a point fixed to it, from the first tick
    from vfsensor.perception.surface import surface_samples

    samples = surface_samples(robot, 0.02)
    points, normals = samples[5]
    local, normal = points[len(points) // 2], normals[len(points) // 2]
    state0 = robot.update(q[0], dq[0])
    touched = tau.copy()
    for k in range(ticks):
        s = robot.update(q[k], dq[k])
        force = -20.0 * s.rotations[5] @ normal
        touched[k] -= s.contact_jacobian(5, s.to_world(5, local)).T @ force  # M ddq + ... = tau + J^T F

    def run(sensor: Any, torques: Array, hands: Callable[[int], Any] | None = None,
            host: list[float] | None = None) -> tuple[list[float], float]:
        """The ticks' times past the start, and the median of the floor timed alongside: after
        every BLOCK ticks, the floor on the same configurations (each in a loop of its own,
        as fast as it gets; the host's speed drifts, so a ratio holds only against a floor
        measured in the same moments). ``host``: filled with the times of a fixed computation
        of the ticks' median length (sized on the ticks just before the end of the first tenth),
        timed as often after each later block, or after the run if it has no later block."""
        times: list[float] = []
        floors: list[float] = []
        fixed: Callable[[], None] | None = None
        gc.collect(1)  # the benchmark's own leftovers (its motion, its hands) old, as the sensor's are
        for start in range(0, ticks, BLOCK):
            block = range(start, min(start + BLOCK, ticks))
            for k in block:
                extra = {} if hands is None else {"hands": hands(k)}
                t0 = time.perf_counter()
                sensor.update(t[k], q[k], torques[k], dq[k], **extra)
                times.append(time.perf_counter() - t0)
            floors.extend(floor_tick(k) for k in block)
            if host is not None and fixed is not None:
                host.extend(_seconds(fixed) for _ in block)
            elif host is not None and len(times) >= ticks // 10:
                fixed = fixed_work(float(np.median(times[len(times) // 2:])))
        if host is not None and not host:  # a run of one block: the fixed computation after it
            fixed = fixed or fixed_work(float(np.median(times)))
            host.extend(_seconds(fixed) for _ in times)
        floor.extend(floors[ticks // 10:])
        return times[ticks // 10:], float(np.median(floors[ticks // 10:]))

    cases: dict[str, tuple[Any, Array, Any]] = {}
    cases["no_contact"] = (VirtualForceSensor(robot, gain=100.0), tau, None)
    carried = VirtualForceSensor(robot, gain=100.0)
    carried.attach(5, state0.to_world(5, local))
    cases["contact"] = (carried, touched, None)
    hand_sensor = VirtualForceSensor(robot, gain=100.0)

    def hand(k: int) -> Array:  # a palm 3 cm off the touched point
        s = robot.update(q[k], dq[k])
        return (s.to_world(5, local) + 0.03 * s.rotations[5] @ normal)[None]

    hand_positions = [hand(k) for k in range(ticks)]
    cases["hands"] = (hand_sensor, touched, lambda k: hand_positions[k])
    two = VirtualForceSensor(robot, gain=100.0)
    two.attach(5, state0.to_world(5, local))
    other = samples[3][0][len(samples[3][0]) // 2]
    two.attach(3, state0.to_world(3, other))
    cases["two_contacts"] = (two, touched, None)
    cases["residual"] = (VirtualForceSensor(robot, gain=100.0), touched, None)
    # a calibration's observer (friction, offsets, torque scale) and detector (thresholds that
    # follow the motion): the same ticks dearer by what they compute
    calibration, _ = _calibration(robot)
    # the torques the calibrated robot measures on the same motion (and under the same force)
    measured = (motion(calibration.model(robot), ticks)[3] + calibration.friction().torque(dq)) \
        / calibration.torque_scale
    cases["calibrated"] = (VirtualForceSensor(robot, gain=100.0, calibration=calibration), measured, None)
    calibrated = VirtualForceSensor(robot, gain=100.0, calibration=calibration)
    calibrated.attach(5, state0.to_world(5, local))
    cases["calibrated_contact"] = (calibrated, measured + (touched - tau) / calibration.torque_scale, None)
    host: list[float] = []  # beside the residual-located ticks
    for name, (sensor, torques, hands) in cases.items():
        times, case_floor = run(sensor, torques, hands, host if name == "residual" else None)
        median, p99 = _stats(times)
        out[f"tick_{name}_us"], out[f"tick_{name}_p99_us"] = median, p99
        out[f"tick_{name}_ratio"] = median / (1e6 * case_floor)
        if name == "residual":
            out["tick_residual_max_us"] = 1e6 * max(times)
    out["host_median_us"], out["host_max_us"] = 1e6 * float(np.median(host)), 1e6 * max(host)
    floor_us, floor_p99 = _stats(floor)
    out = {"floor_us": floor_us, "floor_p99_us": floor_p99} | out
    out["tick_ratio"] = out["tick_no_contact_ratio"]
    # each calibrated tick's ratio to its uncalibrated twin's, both against their own floors
    out["calibrated_cost"] = out["tick_calibrated_ratio"] / out["tick_no_contact_ratio"]
    out["calibrated_contact_cost"] = out["tick_calibrated_contact_ratio"] / out["tick_contact_ratio"]
    return out


def _calibration(robot: RobotModel, seconds: float = 10.0, seed: int = 1, gain: float = 100.0) -> tuple[Any, float]:
    """A calibration of an imperfect ``robot`` from ``seconds`` of its free motion at 1 kHz
    (drawn from ``seed``), and the seconds the fit took. For the ticks, 10 s: their speed, not
    the fit, is what they measure (the gain is theirs)."""
    import warnings

    from vfsensor.calibration import calibrate
    from vfsensor.sim.imperfect import Imperfections
    from vfsensor.sim.scenarios import free_motion
    from vfsensor.sim.world import SensorNoise

    rec = free_motion(seconds, SensorNoise.realistic(seed), robot=robot, imperfect=Imperfections.draw(robot, seed),
                      motion_seed=seed)
    start = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # (under 30 s: the short recording's notice)
        cal = calibrate(robot, rec.array("t"), rec.array("q"), rec.array("dq"), rec.array("tau"), gain=gain)
    return cal, time.perf_counter() - start


def calibration_figures(seconds: float = 60.0) -> dict[str, Any]:
    """Time [s] to calibrate from a recording of ``seconds`` of an imperfect LWR's free motion
    at 1 kHz (the fit and the thresholds' run over it), and the fit's own figure: the
    held-out residual RMS after over before (largest joint)."""
    cal, took = _calibration(RobotModel("lwr4"), seconds, seed=2, gain=50.0)
    return {"calibrate_s": took, "calibrate_minutes": seconds / 60.0,
            "calibrate_rms_ratio": float(np.max(cal.rms_after / cal.rms_before))}


# the command line in a child that prints its own peak resident memory [MB] last (a child's
# RUSAGE_CHILDREN figure would count the pages it shared with this process before exec)
_PEAK = ("import resource, sys\nfrom vfsensor.cli import main\ncode = main(sys.argv[1:])\n"
         "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)\nsys.exit(code)")


def offline_figures(minutes: float = 10.0) -> dict[str, Any]:
    """Samples per second and peak memory [MB] of ``vfsensor residual`` and ``estimate``
    (one known contact) over a log of ``minutes`` of 1 kHz signals (written first)."""
    from vfsensor.io.table import TableWriter

    robot = RobotModel("lwr4")
    samples = int(round(minutes * 60_000))
    out: dict[str, Any] = {"offline_minutes": minutes, "offline_samples": samples}
    with tempfile.TemporaryDirectory() as folder:
        log = Path(folder) / "log.csv"
        with TableWriter(log) as writer:
            block = 60_000
            for start in range(0, samples, block):
                t, q, dq, tau = motion(robot, min(block, samples - start), first=start)
                cols: dict[str, Any] = {"t": t}
                for name, arr in (("q", q), ("dq", dq), ("tau", tau)):
                    cols |= {f"{name}{j + 1}": arr[:, j] for j in range(robot.n)}
                writer.write(cols)
        from vfsensor.perception.surface import surface_samples

        points = surface_samples(robot, 0.02)[5][0]
        t, q, dq, _ = motion(robot, 1)
        point = robot.update(q[0], dq[0]).to_world(5, points[len(points) // 2])
        contact = "5:" + ",".join(repr(float(v)) for v in point)
        peaks = []
        for command, extra in (("residual", []), ("estimate", ["--contact", contact])):
            result = Path(folder) / f"{command}.csv"
            t0 = time.perf_counter()
            done = subprocess.run([sys.executable, "-c", _PEAK, command, str(log), "--robot", "lwr4", "--out",
                                   str(result), *extra],
                                  capture_output=True, text=True)
            elapsed = time.perf_counter() - t0
            if done.returncode != 0:
                raise InputError(f"benchmark {command} failed: {done.stderr.strip()}")
            out[f"offline_{command}_samples_per_s"] = samples / elapsed
            peaks.append(float(done.stdout.split()[-1]))
        out["offline_peak_mb"] = max(peaks)
    out["offline_samples_per_s"] = out["offline_residual_samples_per_s"]
    return out


def _frame_figures(robot: RobotModel, scenes: list[Any], suffix: str = "") -> dict[str, Any]:
    """Median milliseconds per frame of ``DepthPerception.process`` (depth only) and of its parts."""
    from vfsensor.perception.pipeline import DepthPerception

    perception = DepthPerception(robot, scenes[0].camera)
    parts: dict[str, list[float]] = {"self_filter": [], "human_extraction": []}
    whole = []
    try:
        for f in scenes:
            perception.process(f.q, f.depth)  # warm
            t0 = time.perf_counter()
            perception.process(f.q, f.depth)
            whole.append(time.perf_counter() - t0)
            for k in parts:
                parts[k].append(perception.last.timings[k])
    finally:
        perception.close()
    return {f"perception_frame_ms{suffix}": 1e3 * float(np.median(whole))} | {
        f"{k}_ms{suffix}": float(np.median(v)) for k, v in parts.items()}


def _hand_figures(robot: RobotModel, scenes: list[Any], floor: Callable[[Array, Array, Array], Any],
                  suffix: str = "") -> dict[str, Any]:
    """Microseconds of ``ContactLocalizer.locate`` for one tracked hand at a time (the link frames
    given, as the sensor does), against ``floor(x, R, p)`` called on the same hands and frames."""
    from vfsensor.perception.localization import ContactLocalizer

    localizer = ContactLocalizer(robot)
    cases = [(f.q, h, robot.link_placements(f.q)) for f in scenes for h in f.hands[f.truth_link > 0]]
    query, base = [], []
    for _ in range(20):
        for q, h, placements in cases:
            t0 = time.perf_counter()
            localizer.locate(q, h[None], placements)
            t1 = time.perf_counter()
            floor(h, *placements)
            query.append(t1 - t0)
            base.append(time.perf_counter() - t1)
    us, floor_us = 1e6 * float(np.median(query)), 1e6 * float(np.median(base))
    return {f"hand_query_us{suffix}": us, f"hand_query_floor_us{suffix}": floor_us,
            f"hand_query_ratio{suffix}": us / floor_us}


def _capsule_floor(robot: RobotModel) -> Callable[[Array, Array, Array], Any]:
    """One point's distance to one capsule of the arm (link 4's, radius 7 cm, half length 10 cm)
    in NumPy: into the link frame, clamped to the axis, a norm."""
    def floor(x: Array, R: Array, p: Array) -> float:
        local = (x - p[4]) @ R[4]
        return float(np.linalg.norm(local - [0.0, 0.0, np.clip(local[2], -0.1, 0.1)])) - 0.07
    return floor


def _coal_floor(robot: RobotModel) -> Callable[[Array, Array, Array], Any]:
    """One coal distance call from the point to the collision mesh of link 4 (Pinocchio's own
    geometry), the placements set, as the localizer needs at least once per hand."""
    import coal

    obj = next(g for g in robot.geometry_model.geometryObjects if g.parentJoint == 4)
    offset = obj.placement.homogeneous
    probe, at, pose = coal.Sphere(1e-9), coal.Transform3s(), coal.Transform3s()
    request, result = coal.DistanceRequest(), coal.DistanceResult()

    def floor(x: Array, R: Array, p: Array) -> float:
        at.setTranslation(x)
        pose.setRotation(R[4] @ offset[:3, :3])
        pose.setTranslation(R[4] @ offset[:3, 3] + p[4])
        result.clear()
        return coal.distance(probe, at, obj.geometry, pose, request, result)
    return floor


def perception_figures(frames: int = 30, seed: int = 0, progress: bool = False) -> dict[str, Any]:
    """The perception step on ``frames`` simulated 640x480 frames: the LWR with two hands
    touching, and (with example-robot-data installed) the Panda, meshes, with one (``_panda``
    figures). Per frame [ms]: the whole step and its self-filter and human extraction; the
    exact localization against the paper's Algorithm 1 on a 5 mm mesh; per tracked hand [us]:
    its closest surface point (``hand_query_us``) against its floor measured on the same
    hands: one capsule distance in NumPy on the LWR (whose 11 primitives it searches), one
    coal distance call to one link mesh on the Panda.
    """
    from vfsensor.perception.localization import Algorithm1Localizer, ContactLocalizer
    from vfsensor.robots import example_robot_data
    from vfsensor.sim.hands import simulate_touches

    def touching(robot: RobotModel, hands: int) -> list[Any]:
        scenes = simulate_touches(seed=seed, duration=max(1.5, frames / 30.0), hands=hands, robot=robot,
                                  progress=progress)
        return ([f for f in scenes if (f.truth_link > 0).any()] or scenes)[:frames]

    robot = RobotModel("lwr4")
    scenes = touching(robot, 2)
    out: dict[str, Any] = {"frames": len(scenes), "image": "640x480"} | _frame_figures(robot, scenes)
    fast, alg1 = ContactLocalizer(robot), Algorithm1Localizer(robot, spacing=0.005)
    f = scenes[len(scenes) // 2]
    loc_ms = min(_median_ms(lambda: fast.locate(f.q, f.hands), 200) for _ in range(3))
    alg_ms = min(_median_ms(lambda: alg1.locate(f.q, f.hands), 30) for _ in range(3))
    out |= {"localization_ms": loc_ms, "algorithm1_ms": alg_ms, "algorithm1_vertices": len(alg1.vertices),
            "localization_speedup_vs_algorithm1": alg_ms / loc_ms}
    out |= _hand_figures(robot, scenes, _capsule_floor(robot))
    if example_robot_data() is not None:
        panda = RobotModel("panda")
        scenes = touching(panda, 1)
        out |= _frame_figures(panda, scenes, "_panda") | _hand_figures(panda, scenes, _coal_floor(panda), "_panda")
    return out


def run_benchmark(frames: int = 30, ticks: int = 3000, offline_minutes: float = 10.0, seed: int = 0,
                  progress: bool = False) -> dict[str, Any]:
    """Ticks, a one-minute calibration, offline runs and perception, in that order (see the
    module doc)."""
    for name, value in (("frames", frames), ("ticks", ticks)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise InputError(f"{name} must be a positive integer, got {value!r}")
    if not offline_minutes >= 0:
        raise InputError(f"offline minutes must be >= 0, got {offline_minutes}")
    out = tick_figures(ticks) | calibration_figures()
    if offline_minutes > 0:
        out |= offline_figures(offline_minutes)
    return out | perception_figures(frames, seed, progress)


def format_figures(fig: dict[str, Any]) -> str:
    """The figures as aligned text lines."""
    return "\n".join(f"{k:38s} {v:10.3f}" if isinstance(v, float) else f"{k:38s} {v}" for k, v in fig.items())
