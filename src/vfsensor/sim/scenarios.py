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
from vfsensor.sim.controllers import JointTracker, sinusoids
from vfsensor.sim.hands import simulate_touches
from vfsensor.sim.world import PointForce, Recording, SensorNoise, World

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
    """A named simulation: ``run(duration, noise, progress) -> Recording``."""

    description: str
    run: Callable[[float, SensorNoise | None, bool], Recording]
    duration: float


def moving_world(agents: list, noise: SensorNoise | None = None) -> tuple[World, JointTracker]:
    """The LWR tracking the smooth test motion, started on it (moving, not at rest)."""
    world = World("lwr4", agents=agents, noise=noise)
    trajectory = sinusoids(MOTION_Q0, MOTION_AMPLITUDE, MOTION_FREQUENCY, MOTION_PHASE)
    q0, dq0, _ = trajectory(0.0)
    world.reset(q0, dq0)
    return world, JointTracker(trajectory)


def push_point(world: World) -> np.ndarray:
    """Base-frame position [m] at reset of the push point on link 4."""
    R, p = world.link_pose(PUSH_LINK)
    return R @ PUSH_POINT_LOCAL + p


def push_link4(duration: float, noise: SensorNoise | None = None, progress: bool = False) -> Recording:
    """The LWR moving while a constant 20 N force pushes on link 4 from t = 1 s."""
    force = PointForce(PUSH_LINK, np.zeros(3), PUSH_FORCE, start=PUSH_START)
    world, tracker = moving_world([force], noise)
    force.point = push_point(world)
    force.bind(world)
    return world.run(duration, tracker, progress=progress)


def free_motion(duration: float, noise: SensorNoise | None = None, progress: bool = False) -> Recording:
    """The LWR moving with nothing touching it."""
    world, tracker = moving_world([], noise)
    return world.run(duration, tracker, progress=progress)


def record_touches(out_dir: str | Path, seed: int = 0, duration: float = 6.0, hands: int = 1,
                   noise: bool = True, episode: float = 1.5, fmt: str = "png", tracker_noise: float = 0.0,
                   progress: bool = False) -> Path:
    """Simulate hands touching links 3..7 of the LWR and write a recording with ground truth.

    The run is a series of episodes of ``episode`` seconds, each with a random arm
    configuration and ``hands`` hands touching random points of random links 3..7 (approach,
    press with 5-20 N, withdraw), seen by the world's Kinect (640x480 at 30 Hz). Besides the
    recording it writes ``hands.csv`` (the true palm centres, plus ``tracker_noise`` [m] of
    white noise; empty when a hand is out of the scene) and ``truth.csv``
    (t, h{k}_contact, h{k}_link, h{k}_px/_py/_pz contact point [m], h{k}_x/_y/_z force [N]).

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

    Returns:
        the recording folder.
    """
    frames = simulate_touches(seed=seed, duration=duration, hands=hands, noise=noise, episode=episode,
                              progress=progress)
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
    return folder


SCENARIOS = {
    "push-link4": Scenario("LWR moving, 20 N push on link 4 from t = 1 s", push_link4, 3.0),
    "free-motion": Scenario("LWR moving, no contact", free_motion, 3.0),
}


# Scenarios that write a recording folder (depth frames, hands, truth) rather than a log.
RECORDINGS = {
    "touches": "hands touching random points of links 3..7, seen by the Kinect (a recording folder)",
    "touches-2": "two hands at once, as 'touches'",
}


def scenario(name: str) -> Scenario:
    """The scenario called ``name``; InputError listing the valid ones otherwise."""
    if name not in SCENARIOS:
        raise InputError(f"unknown scenario {name!r}: valid scenarios are "
                         f"{', '.join([*SCENARIOS, *RECORDINGS])}")
    return SCENARIOS[name]
