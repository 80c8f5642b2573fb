"""Named runs of the MuJoCo world: what ``vfsensor simulate SCENARIO`` records."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from vfsensor.errors import InputError
from vfsensor.sim.controllers import JointTracker, sinusoids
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


SCENARIOS = {
    "push-link4": Scenario("LWR moving, 20 N push on link 4 from t = 1 s", push_link4, 3.0),
    "free-motion": Scenario("LWR moving, no contact", free_motion, 3.0),
}


def scenario(name: str) -> Scenario:
    """The scenario called ``name``; InputError listing the valid ones otherwise."""
    if name not in SCENARIOS:
        raise InputError(f"unknown scenario {name!r}: valid scenarios are {', '.join(SCENARIOS)}")
    return SCENARIOS[name]
