"""The pinhole depth camera: projection and back-projection, invalid pixels, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from vfsensor.errors import InputError
from vfsensor.perception.camera import DepthCamera


@pytest.fixture(scope="module")
def camera() -> DepthCamera:
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("xyz", [0.3, -0.2, 0.5]).as_matrix()
    T[:3, 3] = [1.0, -0.5, 2.0]
    return DepthCamera(580.0, 575.0, 321.3, 238.7, 640, 480, T, min_depth=0.4, max_depth=6.0)


def test_project_back_project_round_trip(camera: DepthCamera) -> None:
    rng = np.random.default_rng(0)
    pc = np.column_stack([rng.uniform(-1, 1, 200), rng.uniform(-0.8, 0.8, 200), rng.uniform(1, 5, 200)])
    base = camera.camera_to_base(pc)
    uv, z = camera.project(base)
    np.testing.assert_allclose(z, pc[:, 2], atol=1e-12)
    # closed form of the pinhole model
    np.testing.assert_allclose(uv[:, 0], 580.0 * pc[:, 0] / pc[:, 2] + 321.3, atol=1e-9)
    depth = np.zeros(camera.shape)
    rows, cols = np.array([10, 200, 479]), np.array([0, 320, 639])
    depth[rows, cols] = [1.0, 2.5, 5.9]
    pts, r, c = camera.to_points(depth)
    uv2, z2 = camera.project(pts)
    np.testing.assert_allclose(uv2, np.column_stack([c, r]), atol=1e-9)
    np.testing.assert_allclose(z2, [1.0, 2.5, 5.9], atol=1e-12)


def test_invalid_pixels_are_skipped(camera: DepthCamera) -> None:
    depth = np.full(camera.shape, 2.0, dtype=np.float32)
    depth[0, :4] = [0.0, np.nan, np.inf, 7.0]  # no reading, NaN, inf, beyond range
    depth[1, 0] = 0.2  # closer than the minimum range
    valid = camera.valid(depth)
    assert valid.sum() == depth.size - 5
    pts, _, _ = camera.to_points(depth)
    assert len(pts) == depth.size - 5 and np.all(np.isfinite(pts))


def test_scaled_camera_sees_points_at_scaled_pixels(camera: DepthCamera) -> None:
    small = camera.scaled(2)
    p = camera.camera_to_base(np.array([[0.3, -0.2, 2.0]]))
    uv, _ = camera.project(p)
    uv2, _ = small.project(p)
    np.testing.assert_allclose((uv2 + 0.5) * 2 - 0.5, uv, atol=1e-9)  # pixel centres consistent


def test_depth_image_of_points(camera: DepthCamera) -> None:
    near = camera.camera_to_base(np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 3.0]]))
    img = camera.depth_image(near)
    assert img.max() == pytest.approx(1.0)  # nearest wins


@pytest.mark.parametrize("kw", [dict(fx=-1.0), dict(width=0), dict(T_base_camera=np.ones((4, 4))),
                                dict(T_base_camera=np.eye(3)), dict(cx=np.nan), dict(min_depth=9.0)])
def test_bad_calibration(kw: dict) -> None:
    args = dict(fx=500.0, fy=500.0, cx=319.5, cy=239.5, width=640, height=480, T_base_camera=np.eye(4))
    args.update(kw)
    with pytest.raises(InputError):
        DepthCamera(**args)


def test_bad_depth_shape(camera: DepthCamera) -> None:
    with pytest.raises(InputError, match="480x640"):
        camera.valid(np.zeros((240, 320)))
