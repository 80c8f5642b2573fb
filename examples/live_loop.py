"""The sensor in a live loop: one ``update`` per control tick, here fed by the MuJoCo
simulation of the LWR (replace ``world.measure()`` by your robot's joint readings).

A hand pushes link 5 with 20 N from t = 0.5 s; no camera, so the contact point is located
from the residual alone.
"""

import numpy as np

from vfsensor import RobotModel, VirtualForceSensor
from vfsensor.sim.agents import PointForce
from vfsensor.sim.controllers import JointTracker, hold
from vfsensor.sim.sampling import surface_points
from vfsensor.sim.world import World

q0 = np.array([0.2, 0.6, -0.3, -1.2, 0.4, 0.8, 0.1])
points, normals = surface_points(RobotModel("lwr4"), q0, 5, 1, np.random.default_rng(1))
push = -20.0 * normals[0]  # 20 N into the surface
print(f"pushing link 5 at {np.round(points[0], 3)} m with {np.round(push, 1)} N")
world = World("lwr4", [PointForce(5, points[0], push, start=0.5)])
world.reset(q0)
hold_q0 = JointTracker(hold(q0))
sensor = VirtualForceSensor("lwr4", gain=100.0)

for _ in range(1000):  # 1 s at 1 kHz
    tau = hold_q0(world)
    world.tau = tau
    q, dq, tau_measured = world.measure()
    estimate = sensor.update(world.t, q, tau_measured, dq)
    world.step(tau)

# the detector isolates the most distal joint the residual loads: the contact is on that link or beyond it
print(f"t = {estimate.t:.3f} s, contact: {estimate.contact}, on link {estimate.detection.link} or beyond")
for c in estimate.contacts:
    print(f"link {c.link} at {np.round(c.point, 3)} m (spread {c.spread * 1e3:.0f} mm): force {np.round(c.force, 1)} N "
          f"(+- {np.round(c.force_std, 2)} N, {c.observed_dims} directions observed, from the {c.source})")
