"""Your own robot: any URDF of a serial arm with revolute joints.

Here the bundled planar 3R arm of the paper's Fig. 3 stands in for your file: pass its
path (``RobotModel("path/to/arm.urdf")``) and the rest is the same.
"""

import numpy as np

from vfsensor import RobotModel, VirtualForceSensor
from vfsensor.robots import bundled_urdf
from vfsensor.sim.agents import PointForce
from vfsensor.sim.controllers import JointTracker, hold
from vfsensor.sim.world import World

robot = RobotModel(bundled_urdf("planar3r"))
print(f"{robot.name}: {robot.n} joints {robot.joint_names}, links {robot.link_names[1:]}")
q0 = np.array([0.0, 0.0, np.pi / 4])
world = World(robot, [PointForce(2, [1.5, 0.05, 0.0], [0.0, -1.0, 0.0], start=0.1)])  # on the surface, into it
world.reset(q0)
hold_q0 = JointTracker(hold(q0))
sensor = VirtualForceSensor(robot, gain=100.0)
sensor.attach(2, [1.5, 0.05, 0.0])
for _ in range(500):
    tau = hold_q0(world)
    world.tau = tau
    q, dq, tau_measured = world.measure()
    estimate = sensor.update(world.t, q, tau_measured, dq)
    world.step(tau)
print(f"force on link 2: {np.round(estimate.contacts[0].force, 3)} N (applied [0, -1, 0] N)")
