"""Running a recorded log through the sensor, with camera or tracker frames beside it."""

from __future__ import annotations

import numpy as np

from vfsensor.io.log import Log
from vfsensor.model import RobotModel
from vfsensor.runner import columns, run_log
from vfsensor.sensor import VirtualForceSensor
from vfsensor.sim.agents import PointForce
from vfsensor.sim.controllers import JointTracker, hold
from vfsensor.sim.sampling import surface_points
from vfsensor.sim.world import World

Q = np.array([0.3, 0.7, -0.2, -1.3, 0.4, 0.9, 0.2])


def test_tracker_frames_give_the_point_and_the_residual_takes_over_when_the_hand_is_lost() -> None:
    """A 15 N push on link 7 in MuJoCo, logged at 1 kHz; a tracker at 30 Hz sees the palm
    until 0.6 s, then loses it (NaN). With the frames, the contact is at the tracked point;
    once lost, the residual locates it; the force is right throughout."""
    robot = RobotModel("lwr4")
    points, normals = surface_points(robot, Q, 7, 1, np.random.default_rng(1))
    force = -15.0 * normals[0]
    world = World(robot, agents=[PointForce(7, points[0], force, start=0.2)])
    world.reset(Q)
    controller, rows = JointTracker(hold(world.q)), []
    for _ in range(round(1.0 / world.dt)):
        tau = controller(world)
        world.tau = tau
        q, dq, tau_m = world.measure()
        rows.append((world.t, q, dq, tau_m))
        world.step(tau)
    t = np.array([r[0] for r in rows])
    log = Log(t=t, q=np.array([r[1] for r in rows]), tau=np.array([r[3] for r in rows]),
              dq=np.array([r[2] for r in rows]))
    palm = points[0] + 0.01 * normals[0]
    frames = [(s, None, (palm if s < 0.6 else np.full(3, np.nan))[None]) for s in np.arange(0.0, 1.0, 1 / 30)]
    sensor = VirtualForceSensor(robot, gain=100.0, max_distance=0.05, cross_check=True)
    estimates = list(run_log(sensor, log, frames=frames))
    assert len(estimates) == len(t)
    seen = [e for e in estimates if 0.4 < e.t < 0.6]
    lost = [e for e in estimates if e.t > 0.9]
    assert all(e.contact and e.contacts[0].source == "hands" for e in seen)
    assert all(np.linalg.norm(e.contacts[0].point - points[0]) < 0.002 for e in seen)
    assert all(e.contacts[0].disagreement is not None and e.contacts[0].disagreement < 0.04 for e in seen)
    assert all(e.contact and e.contacts[0].source == "residual" for e in lost)
    for e in seen[-1:] + lost[-1:]:
        assert np.linalg.norm(e.contacts[0].force - force) < 0.1 * np.linalg.norm(force)
    cols = columns(estimates, robot.n, slots=1, located=True, cross_checked=True)
    disagreement = np.asarray(cols["c1_disagreement"])
    assert np.isfinite(disagreement[(t > 0.4) & (t < 0.6)]).all() and np.isnan(disagreement[t > 0.9]).all()
    assert set(np.asarray(cols["c1_source"], dtype=object)[t > 0.9]) == {"residual"}
