"""The paper's control experiments (Sect. V-B, Figs. 10-13) as closed loops in MuJoCo.

Everything the robot does is driven by what the pipeline estimates: the joint signals
(with sensor noise) feed a ``VirtualForceSensor`` at 1 kHz, the simulated Kinect (or a
hand tracker) at 30 Hz gives the contact points, and the admittance controller commands
joint velocities every 5 ms to a position-mode robot. Ground truth (the hands' contact
forces and points) is recorded beside, for scoring only.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vfsensor.control import AdmittanceController
from vfsensor.errors import InputError
from vfsensor.experiments.runs import signals
from vfsensor.model import RobotModel
from vfsensor.progress import bar
from vfsensor.runner import run_log
from vfsensor.sensor import Estimate, VirtualForceSensor
from vfsensor.sim.controllers import JointTracker, VelocityServo, hold
from vfsensor.sim.hands import Hand, smoothstep
from vfsensor.sim.world import Agent, SensorNoise, World

Array = NDArray[np.float64]
CONTROL_PERIOD = 5e-3  # [s] the paper's cycle
CAMERA_PERIOD = 1 / 30  # [s] Kinect frame rate
# A working posture with links 3 and 6 in reach of a person standing in front (-x side).
Q0 = np.array([0.0, 0.55, 0.0, -1.35, 0.0, 0.75, 0.0])


def ramp(peak: float, start: float, end: float, rise: float = 0.3) -> Callable[[float], float]:
    """A push profile [N]: smooth rise to ``peak`` after ``start``, smooth fall before ``end``."""
    return lambda t: peak * smoothstep(min(t - start, end - t) / rise)


def surface_point(robot: RobotModel, q: Array, link: int, along: float, side: Array) -> Array:
    """A base-frame point on ``link``: ``along`` [m] down its segment, offset to ``side``."""
    state = robot.update(q, np.zeros(robot.n))
    start = state.positions[link]
    end = state.positions[link + 1] if link < robot.n else start + state.rotations[link][:, 2] * 0.078
    axis = end - start
    length = np.linalg.norm(axis)
    offset = along * axis / length if length > 1e-9 else np.zeros(3)  # joint housings: no segment
    return start + offset + 0.08 * np.asarray(side, float)


@dataclass
class Run:
    """Time series of a closed-loop run (all base frame, SI units)."""

    hands: list[Hand]
    t: list[float] = field(default_factory=list)
    residual: list[Array] = field(default_factory=list)
    tau_ext: list[Array] = field(default_factory=list)
    q: list[Array] = field(default_factory=list)
    command: list[Array] = field(default_factory=list)
    kind: list[str] = field(default_factory=list)
    mode: list[str] = field(default_factory=list)
    # per hand label: true force (and its observable part), true point, estimated force,
    # located point, p_c - p_d of the latched point
    true_force: dict[str, list[Array]] = field(default_factory=dict)
    seen_force: dict[str, list[Array]] = field(default_factory=dict)
    true_point: dict[str, list[Array]] = field(default_factory=dict)
    force: dict[str, list[Array]] = field(default_factory=dict)
    point: dict[str, list[Array]] = field(default_factory=dict)
    error: dict[str, list[Array]] = field(default_factory=dict)
    q_d: Array | None = None  # posture latched at the first contact [rad]
    latches: dict[str, tuple[Array, Array]] = field(default_factory=dict)  # label: (local point, p_d)
    # camera frames kept for figures: (t [s], q [rad], depth [m], true contact points [m])
    frames: list[tuple[float, Array, NDArray[np.floating], Array]] = field(default_factory=list)
    camera: Any = None  # the DepthCamera of those frames

    def array(self, name: str, label: str | None = None) -> Array:
        """A recorded series as an array, e.g. ``array("force", "h1")`` (N, 3)."""
        value = getattr(self, name)
        return np.array(value[label] if label is not None else value, dtype=float)


def _match(estimate: Estimate, hand: Hand, true_force: Array) -> tuple[Array, Array, Array]:
    """The estimated force and point of the contact on the hand's link, and the part of the
    true force the residual can see there (NaN where no contact is reported)."""
    for k, c in enumerate(estimate.contacts):
        if c.link == hand.link and estimate.forces is not None:
            P = estimate.forces.observable[3 * k: 3 * k + 3, 3 * k: 3 * k + 3]
            return c.force, c.point, P @ true_force
    nan = np.full(3, np.nan)
    return nan, nan, nan


def closed_loop(hands: list[Hand], duration: float, q0: Array = Q0, camera: bool = True,
                noise: SensorNoise | None = None, progress: bool = False, snapshots: tuple[float, ...] = (),
                sensor_options: dict[str, Any] | None = None, others: tuple[Agent, ...] = (),
                record: Callable[[Estimate], None] | None = None) -> Run:
    """Run admittance control at the contact point with the whole estimation pipeline.

    Args:
        hands: the people's hands (their force profiles and timing).
        duration: run time [s].
        q0: initial posture [rad].
        camera: True: contact points from the simulated Kinect's depth images; False:
            from a hand tracker (the hands' palm positions at 30 Hz).
        noise: joint sensor noise (default: realistic).
        snapshots: times [s] of the camera frames to keep for figures (the first frame at
            or after each).
        sensor_options: extra keyword arguments of ``VirtualForceSensor``.
        others: further agents acting on the robot (a collision, say), not scored as hands.
        record: called with every tick's Estimate (to write a bag, say).
    """
    if duration <= 0:
        raise InputError(f"duration must be > 0 s, got {duration}")
    world = World("lwr4", agents=[*hands, *others], dt=1e-3, noise=noise or SensorNoise.realistic(seed=7))
    world.reset(q0)
    sim_camera = None
    if camera:
        from vfsensor.sim.camera import DepthNoise, SimDepthCamera

        sim_camera = SimDepthCamera(world, noise=DepthNoise(seed=3))
    options: dict[str, Any] = {"max_distance": 0.08, **(sensor_options or {})}
    sensor = VirtualForceSensor(world.robot, camera=None if sim_camera is None else sim_camera.camera,
                                gain=100.0, **options)
    calibrate(sensor, q0, noise or SensorNoise.realistic(seed=7))
    controller = AdmittanceController(world.robot)
    run = Run(hands, camera=None if sim_camera is None else sim_camera.camera)
    pending = sorted(snapshots)
    latest: list[Estimate] = []

    def command(w: World) -> Array:
        return controller.react(latest[-1], CONTROL_PERIOD) if latest else np.zeros(w.n)

    servo = VelocityServo(q0, command, period=CONTROL_PERIOD)
    next_frame = 0.0
    steps = round(duration / world.dt)
    for _ in bar(range(steps), "closed loop", progress):
        tau = np.clip(servo(world), -world.robot.effort_limit, world.robot.effort_limit)
        world.tau = tau
        q, dq, tau_meas = world.measure()
        depth = hands_seen = None
        if world.t >= next_frame - 1e-9:
            next_frame += CAMERA_PERIOD
            if sim_camera is not None:
                depth = sim_camera.render()
            else:
                hands_seen = np.array([h.hand_position(world) for h in hands])
        est = sensor.update(world.t, q, tau_meas, dq, depth=depth, hands=hands_seen)
        latest[:] = [est]
        if record is not None:
            record(est)
        _record(run, world, est, controller, servo)
        if depth is not None and pending and world.t >= pending[0]:
            pending.pop(0)
            truth = np.array([p for h in hands if np.all(np.isfinite(p := h.contact(world)[1]))]).reshape(-1, 3)
            run.frames.append((world.t, q, depth, truth))
        world.step(tau)
    return run


def calibrate(sensor: VirtualForceSensor, q0: Array, noise: SensorNoise, duration: float = 0.6) -> None:
    """Tare the sensor as one does before an experiment: the robot held at ``q0`` with
    nobody near it (its own world, its own noise draw), the residual's bias and noise
    measured after the observer has settled."""
    world = World(sensor.robot, noise=dataclasses.replace(noise, seed=noise.seed + 1000))
    world.reset(q0)
    rec = world.run(duration, JointTracker(hold(q0)))
    for _ in run_log(sensor, signals(rec), tare=(0.1, duration - 0.01)):  # the tare, then the run at rest
        pass
    sensor.reset()


def _record(run: Run, world: World, est: Estimate, controller: AdmittanceController,
            servo: VelocityServo) -> None:
    run.t.append(world.t)
    run.residual.append(est.residual)
    run.tau_ext.append(world.external_torque())
    run.q.append(world.q)
    run.command.append(servo.dq_cmd.copy())
    run.kind.append(est.detection.kind)
    run.mode.append(controller.mode)
    for hand in run.hands:
        f_true, p_true, _ = hand.contact(world)
        f_est, p_est, f_seen = _match(est, hand, f_true)
        if hand.label not in run.latches and hand.link in controller.p_d:
            # the material point the controller latched, followed to the end of the run
            p_d = controller.p_d[hand.link]
            R, p = world.link_pose(hand.link)
            run.latches[hand.label] = (R.T @ (controller.points[hand.link] - p), p_d.copy())
            if run.q_d is None and controller.q_d is not None:
                run.q_d = controller.q_d.copy()
        err = np.full(3, np.nan)
        if hand.label in run.latches:
            local, p_d = run.latches[hand.label]
            R, p = world.link_pose(hand.link)
            err = R @ local + p - p_d
        for store, value in ((run.true_force, f_true), (run.seen_force, f_seen),
                             (run.true_point, p_true), (run.force, f_est),
                             (run.point, p_est), (run.error, err)):
            store.setdefault(hand.label, []).append(np.asarray(value, float))


def single_contact(camera: bool = True, progress: bool = False,
                   record: Callable[[Estimate], None] | None = None) -> Run:
    """Fig. 10-11: one hand pushes link 3 (25 N) from t = 0.1 s to 2.46 s."""
    robot = RobotModel("lwr4")
    point = surface_point(robot, Q0, 3, 0.32, np.array([0.0, -1.0, 0.0]))
    hand = Hand(3, point, direction=[0.0, 1.0, 0.0], force=ramp(25.0, 0.1, 2.46), start=0.1, end=2.46,
                approach=0.3, label="h1")
    return closed_loop([hand], 5.0, camera=camera, progress=progress, snapshots=(1.5,), record=record)


def double_contact(camera: bool = True, progress: bool = False,
                   record: Callable[[Estimate], None] | None = None) -> Run:
    """Fig. 12-13: a hand on link 6 from t = 0.2 s, a second on link 3 from t = 2 s (eq. (16))."""
    robot = RobotModel("lwr4")
    wrist = surface_point(robot, Q0, 6, 0.0, np.array([0.0, 1.0, 0.0]))
    arm = surface_point(robot, Q0, 3, 0.32, np.array([0.0, -1.0, 0.0]))
    hands = [Hand(6, wrist, direction=[0.0, -1.0, 0.0], force=ramp(20.0, 0.2, 4.6), start=0.2, end=4.6,
                  label="h1"),
             Hand(3, arm, direction=[0.0, 1.0, 0.0], force=ramp(5.0, 2.0, 3.4), start=2.0, end=3.4,
                  label="h2")]
    return closed_loop(hands, 7.5, camera=camera, progress=progress, snapshots=(1.5, 2.9), record=record)
