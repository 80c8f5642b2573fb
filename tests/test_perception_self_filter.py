"""The self-filter's rendering against the robot's own surface points projected by the
camera model (independent of MuJoCo), and its GL resources when filters come and go."""

from __future__ import annotations

import gc

import numpy as np
import pytest
from scipy import ndimage

from vfsensor.model import RobotModel
from vfsensor.perception.camera import DepthCamera
from vfsensor.perception.self_filter import SelfFilter
from vfsensor.perception.surface import RobotSurface, surface_samples

Q = np.array([0.3, 1.1, -0.2, -0.7, 0.4, 0.6, 0.0])
DOWN = [[1, 0, 0, 0.3], [0, -1, 0, 0.1], [0, 0, -1, 2.5], [0, 0, 0, 1]]  # 2.5 m above, looking down


@pytest.fixture(scope="module")
def scene(lwr4: RobotModel) -> tuple[DepthCamera, np.ndarray]:
    """The camera, and the z-buffered depth of dense surface points of the LWR at Q."""
    camera = DepthCamera.from_fovy(45.0, 160, 120, DOWN)
    R, p = lwr4.link_placements(Q)
    points = np.vstack([pts @ R[i].T + p[i] for i, (pts, _) in enumerate(surface_samples(lwr4, 0.004))])
    return camera, camera.depth_image(points)


@pytest.mark.parametrize("buffer", [None, (40, 40)], ids=["region", "reduced"])
def test_rendered_robot_matches_projected_surface(lwr4: RobotModel, scene, buffer) -> None:
    camera, truth = scene
    sf = SelfFilter(lwr4, camera, buffer=buffer)
    try:
        rendered, (r0, r1, c0, c1) = sf.render(Q, pad=0.0)
        # with no depth readings, every pixel of the rendered silhouette is the robot
        mask = sf.apply(Q, np.zeros(camera.shape), pad=0.0).robot
    finally:
        sf.close()
    seen = truth > 0
    assert seen.sum() > 300
    assert not seen[:r0].any() and not seen[r1:].any() and not seen[:, :c0].any() and not seen[:, c1:].any()
    # a sample marks the pixel it falls in, the renderer a pixel whose centre ray hits: the rim differs
    inner, outer = ndimage.binary_erosion(seen), ndimage.binary_dilation(seen, iterations=1 if buffer is None else 3)
    assert (inner & ~mask).sum() <= 0.005 * inner.sum()
    assert (mask & ~outer).sum() <= 0.005 * mask.sum()
    assert mask.sum() >= (0.8 if buffer is None else 1.0) * seen.sum()  # at reduced resolution, dilated
    # depth against the exact surface, sphere-traced along the pixels' centre rays (RobotSurface)
    rows, cols = np.nonzero(ndimage.binary_erosion(inner))
    origin = camera.position
    ray = camera.camera_to_base(camera.to_camera(np.ones(camera.shape), rows, cols)) - origin  # depth 1
    surface = RobotSurface(lwr4)
    z = np.full(len(rows), 0.5)
    for _ in range(60):
        z += surface.distance(Q, origin + z[:, None] * ray) / np.linalg.norm(ray, axis=1)
    hit = np.abs(surface.distance(Q, origin + z[:, None] * ray)) < 1e-5
    assert hit.mean() > 0.95
    err = (rendered[rows - r0, cols - c0] - z)[hit]
    if buffer is None:  # MuJoCo tessellates cylinders (0.5 mm off at most on the LWR's)
        assert np.percentile(np.abs(err), 95) < 0.002
    else:  # the nearest depth of a rendered pixel's neighbours: in front, never behind
        assert np.percentile(err, 95) < 0.002


def test_dropped_filters_leave_the_others_intact(lwr4: RobotModel, scene) -> None:
    """Each filter frees its GL objects in its own context (the ids are the same in all)."""
    camera, _ = scene
    first = SelfFilter(lwr4, camera)
    reference = first.apply(Q, np.zeros(camera.shape)).robot
    assert reference.sum() > 300
    for _ in range(3):
        current = SelfFilter(lwr4, camera)
        del first  # freed while ``current``'s context is the current one
        gc.collect()
        np.testing.assert_array_equal(current.apply(Q, np.zeros(camera.shape)).robot, reference)
        first = current
    first.close()
    first.close()  # twice is harmless
