"""Named runs of the MuJoCo world: what ``vfsensor simulate SCENARIO`` records."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vfsensor.errors import InputError
from vfsensor.io.log import write_table
from vfsensor.io.recording import write_recording
from vfsensor.model import RobotModel
from vfsensor.perception.surface import surface_samples
from vfsensor.sim.agents import PointForce
from vfsensor.sim.controllers import JointTracker, sinusoids
from vfsensor.sim.hands import simulate_touch_run
from vfsensor.sim.imperfect import Imperfections
from vfsensor.sim.world import Recording, SensorNoise, World

# A posture away from singularities and limits, and a motion with joint speeds up to 1 rad/s.
MOTION_Q0 = np.array([0.2, 0.6, -0.3, -1.2, 0.4, 0.8, 0.1])
MOTION_AMPLITUDE = np.array([0.40, 0.30, 0.40, 0.35, 0.50, 0.40, 0.50])  # [rad]
MOTION_FREQUENCY = np.array([2.5, 3.0, 2.0, 2.6, 2.0, 2.4, 2.0])  # [rad/s]: A w <= 1 rad/s
MOTION_PHASE = np.array([0.0, 1.0, 2.0, 0.5, 1.5, 2.5, 3.0])
# The push of the foundation check: 20 N on link 4, from t = 1 s.
PUSH_LINK = 4
PUSH_POINT_LOCAL = np.array([0.065, 0.12, 0.0])  # [m] on link 4's surface, link frame
PUSH_FORCE = 20.0 * np.array([0.6, 0.0, -0.8])  # [N], base frame
PUSH_START = 1.0


@dataclass(frozen=True)
class Scenario:
    """A named simulation: ``run(duration, noise, progress[, robot, link]) -> Recording``."""

    description: str
    run: Callable[..., Recording]
    duration: float


def motion(robot: RobotModel, seed: int | None = None) -> Callable[[float], tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """The smooth test motion for ``robot``: the LWR's, its first n joints for another arm,
    each joint's centre moved inside its limits by the amplitude and 0.1 rad. With a
    ``seed``, another motion of the same kind: two sinusoids per joint of random
    frequencies (1-3.5 rad/s) and phases, peak speed still about 1 rad/s (an excitation
    trajectory, as identification uses, and a different one for each seed)."""
    n = robot.n
    reps = -(-n // len(MOTION_Q0))
    amplitude, frequency, phase = (np.tile(a, reps)[:n] for a in (MOTION_AMPLITUDE, MOTION_FREQUENCY, MOTION_PHASE))
    q0 = np.tile(MOTION_Q0, reps)[:n]
    low, high = robot.lower + amplitude + 0.1, robot.upper - amplitude - 0.1  # +-inf: continuous joints
    q0 = np.clip(q0, low, high) if np.all(low <= high) else np.where(
        low <= high, np.clip(q0, low, high), (robot.lower + robot.upper) / 2)
    if seed is None:
        return sinusoids(q0, amplitude, frequency, phase)
    rng = np.random.default_rng(seed)
    w = rng.uniform(1.0, 3.5, (2, n))
    share = np.array([[0.65], [0.35]])  # of the amplitude, per harmonic: their sum stays inside the limits
    parts = [sinusoids(q0 if h == 0 else np.zeros(n), share[h] * amplitude * np.minimum(1.0, 2.5 / w[h]), w[h],
                       rng.uniform(0.0, 2 * np.pi, n)) for h in range(2)]

    def trajectory(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        (q1, dq1, ddq1), (q2, dq2, ddq2) = parts[0](t), parts[1](t)
        return q1 + q2, dq1 + dq2, ddq1 + ddq2

    return trajectory


def moving_world(agents: list, noise: SensorNoise | None = None,
                 robot: str | RobotModel = "lwr4", imperfect: Imperfections | None = None,
                 motion_seed: int | None = None) -> tuple[World, JointTracker]:
    """The robot tracking the smooth test motion (``motion``), started on it (moving, not at
    rest); ``imperfect``: the true robot's differences from its URDF."""
    world = World(robot, agents=agents, noise=noise, imperfect=imperfect)
    trajectory = motion(world.robot, motion_seed)
    q0, dq0, _ = trajectory(0.0)
    world.reset(q0, dq0)
    return world, JointTracker(trajectory)


def push_point(world: World, link: int = PUSH_LINK) -> np.ndarray:
    """Base-frame position [m] at reset of the push point: on the LWR's link 4 the
    foundation check's point; else the surface sample of ``link`` facing the push most."""
    R, p = world.link_pose(link)
    if world.robot.name == "lwr4" and link == PUSH_LINK:
        return R @ PUSH_POINT_LOCAL + p
    points, normals = surface_samples(world.robot, 0.01)[link]
    if not len(points):
        raise InputError(f"link {link} of {world.robot.name} has no collision geometry to push on")
    k = int(np.argmin(normals @ (R.T @ PUSH_FORCE)))
    return R @ points[k] + p


def push(duration: float, noise: SensorNoise | None = None, progress: bool = False,
         robot: str | RobotModel = "lwr4", link: int | str = PUSH_LINK, imperfect: Imperfections | None = None,
         motion_seed: int | None = None) -> Recording:
    """The robot moving while a constant 20 N force pushes on ``link`` from t = 1 s."""
    model = RobotModel.load(robot)
    index = model.link_index(link)
    force = PointForce(index, np.zeros(3), PUSH_FORCE, start=PUSH_START)
    world, tracker = moving_world([force], noise, model, imperfect, motion_seed)
    force.point = push_point(world, index)
    force.bind(world)
    return world.run(duration, tracker, progress=progress)


def push_link4(duration: float, noise: SensorNoise | None = None, progress: bool = False,
               robot: str | RobotModel = "lwr4", link: int | str = PUSH_LINK, imperfect: Imperfections | None = None,
               motion_seed: int | None = None) -> Recording:
    """The LWR (or ``robot``) moving while a constant 20 N force pushes on link 4 from t = 1 s."""
    return push(duration, noise, progress, robot, link, imperfect, motion_seed)


def free_motion(duration: float, noise: SensorNoise | None = None, progress: bool = False,
                robot: str | RobotModel = "lwr4", link: int | str | None = None,
                imperfect: Imperfections | None = None, motion_seed: int | None = None) -> Recording:
    """The robot moving with nothing touching it."""
    world, tracker = moving_world([], noise, robot, imperfect, motion_seed)
    return world.run(duration, tracker, progress=progress)


def record_touches(out_dir: str | Path, seed: int = 0, duration: float = 6.0, hands: int = 1,
                   noise: bool = True, episode: float = 1.5, fmt: str = "png", tracker_noise: float = 0.0,
                   progress: bool = False, robot: str | RobotModel = "lwr4") -> Path:
    """Simulate hands touching links 3..n of the robot and write a recording with ground truth.

    The run is a series of episodes of ``episode`` seconds, each with a random arm
    configuration and ``hands`` hands touching random points of random links 3..7 (approach,
    press with 5-20 N, withdraw), seen by the world's Kinect (640x480 at 30 Hz). Besides the
    recording it writes ``hands.csv`` (the true palm centres, plus ``tracker_noise`` [m] of
    white noise; empty when a hand is out of the scene), ``truth.csv``
    (t, h{k}_contact, h{k}_link, h{k}_px/_py/_pz contact point [m], h{k}_x/_y/_z force [N])
    and ``joints.csv``, the joint-signal log of the run at 1 kHz (t, q, dq, tau measured,
    tau_ext true), for ``vfsensor estimate joints.csv --recording FOLDER``.

    Args:
        out_dir: output folder.
        seed: random seed (configurations, points, noise).
        duration: total length [s].
        hands: 1 or 2 simultaneous hands.
        noise: Kinect-like depth noise (else perfect depth).
        episode: length of each episode [s].
        fmt: depth file format, "png" or "npy".
        tracker_noise: std [m] of the noise added to the tracked hand positions.
        progress: show a progress bar.
        robot: the robot (name, URDF path or model).

    Returns:
        the recording folder.
    """
    frames, joints = simulate_touch_run(seed=seed, duration=duration, hands=hands, noise=noise, episode=episode,
                                        progress=progress, robot=robot)
    rng = np.random.default_rng(seed + 7919)
    t = np.array([f.t for f in frames])
    hand_pos = np.array([f.hands for f in frames])
    if tracker_noise > 0:
        hand_pos = hand_pos + rng.normal(0.0, tracker_noise, hand_pos.shape)
    folder = write_recording(out_dir, frames[0].camera, t, np.array([f.q for f in frames]),
                             (f.depth for f in frames), hand_pos, fmt)
    truth: dict[str, Any] = {"t": t}
    for k in range(hands):
        truth[f"h{k + 1}_contact"] = [f.truth_link[k] > 0 for f in frames]
        truth[f"h{k + 1}_link"] = [f.truth_link[k] for f in frames]
        for j, a in enumerate("xyz"):
            truth[f"h{k + 1}_p{a}"] = [f.truth_point[k][j] for f in frames]
        for j, a in enumerate("xyz"):
            truth[f"h{k + 1}_{a}"] = [f.truth_force[k][j] for f in frames]
    truth = {k: np.asarray(v, dtype=float) for k, v in truth.items()}
    write_table(folder / "truth.csv", truth)
    write_table(folder / "joints.csv", joints)
    return folder


SCENARIOS = {
    "push": Scenario("the robot moving, 20 N push on --link (default 4) from t = 1 s", push, 3.0),
    "push-link4": Scenario("the robot moving, 20 N push on link 4 from t = 1 s", push_link4, 3.0),
    "free-motion": Scenario("the robot moving, no contact", free_motion, 3.0),
}


# Scenarios that write a recording folder (depth frames, hands, truth) rather than a log.
RECORDINGS = {
    "touches": "hands touching random points of links 3..n, seen by the Kinect (a recording folder)",
    "touches-2": "two hands at once, as 'touches'",
}


def scenario(name: str) -> Scenario:
    """The scenario called ``name``; InputError listing the valid ones otherwise."""
    if name not in SCENARIOS:
        raise InputError(f"unknown scenario {name!r}: valid scenarios are "
                         f"{', '.join([*SCENARIOS, *RECORDINGS])}")
    return SCENARIOS[name]
