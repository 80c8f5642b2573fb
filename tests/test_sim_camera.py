"""The simulated Kinect: its depth is metric and consistent with the camera model (robot
pixels back-project onto the robot's surface), its noise follows the model."""

from __future__ import annotations

import numpy as np
import pytest

from vfsensor.perception.surface import RobotSurface
from vfsensor.sim.camera import DepthNoise, SimDepthCamera
from vfsensor.sim.hands import Hand
from vfsensor.sim.world import KINECT_POSITION, World

Q0 = np.array([0, np.pi / 2, -np.pi / 2, -np.pi / 4, np.pi / 2, 0, np.pi / 4])


@pytest.fixture(scope="module")
def scene():
    hand = Hand(4, [-0.5414, -0.1414, 0.40], start=0.0, end=5.0, approach=0.1, label="h1")
    world = World(agents=[hand])
    world.reset(Q0)
    cam = SimDepthCamera(world, noise=DepthNoise(seed=3))
    yield world, hand, cam, cam.frame()
    cam.close()


def test_intrinsics_and_extrinsics(scene) -> None:
    _, _, cam, _ = scene
    c = cam.camera
    assert (c.width, c.height) == (640, 480)
    assert c.fy == pytest.approx(240 / np.tan(np.radians(45.6 / 2)))
    np.testing.assert_allclose(c.position, KINECT_POSITION)
    # the optical axis (z) points at the look-at target
    target = np.array([-0.3, 0.0, 0.45]) - np.array(KINECT_POSITION)
    np.testing.assert_allclose(c.T_base_camera[:3, 2], target / np.linalg.norm(target), atol=1e-9)
    assert c.T_base_camera[2, 1] < 0  # image y (down) points down in the world


def test_robot_pixels_lie_on_the_robot_surface(scene) -> None:
    world, hand, cam, frame = scene
    robot = (frame.link >= 0) & (frame.clean > 0)
    assert robot.sum() > 1000
    pts, _, _ = cam.camera.to_points(frame.clean, robot)
    d = RobotSurface(world.robot).distance(world.q, pts)
    assert np.max(np.abs(d)) < 1.5e-3  # tessellated cylinders of the renderer
    palm = (frame.hand > 0) & (frame.clean > 0)
    pts, _, _ = cam.camera.to_points(frame.clean, palm)
    r = np.linalg.norm(pts - hand.hand_position(world), axis=1)
    assert np.sum(np.abs(r - hand.radius) < 1.5e-3) > 50  # the palm sphere is seen where it is


def test_noise_grows_with_depth_squared(scene) -> None:
    _, _, _, frame = scene
    both = (frame.clean > 0) & (frame.depth > 0)
    err = (frame.depth - frame.clean)[both]
    z = frame.clean[both]
    for lo, hi in ((2.0, 3.0), (4.0, 5.0)):
        sel = (z >= lo) & (z < hi)
        expected = np.sqrt(np.mean((1.5e-3 * z[sel] ** 2) ** 2) + 1e-6 / 12)
        assert np.std(err[sel]) == pytest.approx(expected, rel=0.1)
    lost = (frame.clean > 0) & (frame.depth == 0)
    assert 0.001 < lost.mean() < 0.05  # missing pixels, mostly at depth edges
