"""The pinhole depth camera (paper Sect. IV, Fig. 4): intrinsics K, extrinsics E.

Conventions: OpenCV optical axes (x right, y down, z forward); pixel (u, v) = (column,
row) with pixel centres at integer coordinates, so a centred optical axis has
cx = (width - 1) / 2. ``T_base_camera`` maps camera coordinates to the base frame. A
depth image holds, per pixel, the z coordinate [m] of the seen point in the camera
frame (not the ray length), as Kinect and RealSense drivers give it; 0, NaN, inf and
values outside [min_depth, max_depth] are "no reading".
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vfsensor.errors import InputError

Array = NDArray[np.float64]


@dataclass(frozen=True)
class DepthCamera:
    """A calibrated depth camera.

    Attributes:
        fx, fy: focal lengths [px]; cx, cy: principal point [px].
        width, height: image size [px].
        T_base_camera: (4, 4) pose of the optical frame in the robot base frame.
        min_depth, max_depth: the sensor's valid range [m]; readings outside are invalid.
    """

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int
    T_base_camera: Array = field(default_factory=lambda: np.eye(4))
    min_depth: float = 0.3
    max_depth: float = 8.0

    def __post_init__(self) -> None:
        for name in ("fx", "fy", "cx", "cy", "min_depth", "max_depth"):
            value = getattr(self, name)
            if not isinstance(value, (int, float, np.floating, np.integer)) or not np.isfinite(value):
                raise InputError(f"camera {name} must be a finite number, got {value!r}")
        if not (self.fx > 0 and self.fy > 0):
            raise InputError(f"camera focal lengths must be > 0 px, got fx={self.fx}, fy={self.fy}")
        if int(self.width) != self.width or int(self.height) != self.height or self.width < 1 or self.height < 1:
            raise InputError(f"camera width and height must be positive integers, got {self.width}x{self.height}")
        if not 0 <= self.min_depth < self.max_depth:
            raise InputError(f"need 0 <= min_depth < max_depth, got {self.min_depth}, {self.max_depth}")
        try:
            T = np.asarray(self.T_base_camera, dtype=float)
        except (TypeError, ValueError):
            raise InputError(f"T_base_camera must be a 4x4 matrix of numbers, got {self.T_base_camera!r}") from None
        if T.shape != (4, 4):
            raise InputError(f"T_base_camera must be a 4x4 matrix, got shape {T.shape}")
        if not np.all(np.isfinite(T)):
            bad = "NaN" if np.any(np.isnan(T)) else "infinite values"
            raise InputError(f"T_base_camera holds {bad} (at {np.argwhere(~np.isfinite(T))[0].tolist()}): "
                             "it must be a finite 4x4 rigid transform")
        R = T[:3, :3]
        if not (np.allclose(R.T @ R, np.eye(3), atol=1e-6) and np.linalg.det(R) > 0
                and np.allclose(T[3], [0, 0, 0, 1])):
            raise InputError("T_base_camera must be a rigid transform (rotation with det +1, last row 0 0 0 1)")
        object.__setattr__(self, "T_base_camera", T)
        object.__setattr__(self, "width", int(self.width))
        object.__setattr__(self, "height", int(self.height))

    @classmethod
    def from_fovy(cls, fovy_deg: float, width: int, height: int, T_base_camera: Any, **kw: Any) -> DepthCamera:
        """A centred camera with square pixels and vertical field of view ``fovy_deg`` [deg]."""
        f = (height / 2.0) / np.tan(np.radians(fovy_deg) / 2.0)
        return cls(f, f, (width - 1) / 2.0, (height - 1) / 2.0, width, height, np.asarray(T_base_camera, float), **kw)

    @property
    def shape(self) -> tuple[int, int]:
        """Image shape (height, width)."""
        return self.height, self.width

    @property
    def position(self) -> Array:
        """Optical centre (3,) in the base frame [m]."""
        return self.T_base_camera[:3, 3].copy()

    def scaled(self, factor: int) -> DepthCamera:
        """The same camera with images ``factor`` times smaller (pixel centres kept consistent)."""
        if factor < 1 or self.width % factor or self.height % factor:
            raise InputError(f"scale factor must divide {self.width}x{self.height}, got {factor}")
        return DepthCamera(self.fx / factor, self.fy / factor, (self.cx + 0.5) / factor - 0.5,
                           (self.cy + 0.5) / factor - 0.5, self.width // factor, self.height // factor,
                           self.T_base_camera, self.min_depth, self.max_depth)

    def check_depth(self, depth: Any) -> NDArray[np.floating]:
        """``depth`` as a float array of the camera's shape, or InputError."""
        arr = np.asarray(depth)
        if arr.shape != self.shape or not np.issubdtype(arr.dtype, np.floating):
            raise InputError(f"depth image must be a float {self.height}x{self.width} array (rows x columns) "
                             f"in metres, got shape {arr.shape} dtype {arr.dtype} (a 16-bit image in "
                             "millimetres: read it with vfsensor.io.recording.read_depth, or divide by 1000)")
        return arr

    def valid(self, depth: Any) -> NDArray[np.bool_]:
        """(H, W) mask of pixels with a reading in [min_depth, max_depth] (NaN, inf, 0 excluded)."""
        d = self.check_depth(depth)
        with np.errstate(invalid="ignore"):
            return (d >= self.min_depth) & (d <= self.max_depth)  # NaN compares False

    def to_camera(self, depth: Any, rows: Any, cols: Any) -> Array:
        """Points (N, 3) [m] in the camera frame of pixels (rows, cols) at their depths."""
        z = np.asarray(depth)[rows, cols].astype(float)  # the pixels only: a float32 image stays as it is
        x = (np.asarray(cols, dtype=float) - self.cx) * z / self.fx
        y = (np.asarray(rows, dtype=float) - self.cy) * z / self.fy
        return np.column_stack([x, y, z])

    def to_points(self, depth: Any, mask: Any = None) -> tuple[Array, NDArray[np.intp], NDArray[np.intp]]:
        """Back-project the valid pixels (optionally only where ``mask``) to the base frame.

        Returns:
            points (N, 3) [m] in the base frame, and their pixel rows (N,) and columns (N,).
        """
        ok = self.valid(depth)
        if mask is not None:
            ok &= np.asarray(mask, dtype=bool)
        rows, cols = np.nonzero(ok)
        return self.camera_to_base(self.to_camera(depth, rows, cols)), rows, cols

    def camera_to_base(self, points: Any) -> Array:
        """Camera-frame points (N, 3) [m] in the base frame."""
        p = np.asarray(points, dtype=float).reshape(-1, 3)
        return p @ self.T_base_camera[:3, :3].T + self.T_base_camera[:3, 3]

    def base_to_camera(self, points: Any) -> Array:
        """Base-frame points (N, 3) [m] in the camera frame."""
        p = np.asarray(points, dtype=float).reshape(-1, 3)
        return (p - self.T_base_camera[:3, 3]) @ self.T_base_camera[:3, :3]

    def project(self, points: Any) -> tuple[Array, Array]:
        """Base-frame points (N, 3) -> pixel coordinates (N, 2) as (u, v) and depths z (N,) [m].

        Points behind the camera (z <= 0) get NaN pixel coordinates.
        """
        pc = self.base_to_camera(points)
        z = pc[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = np.column_stack([self.fx * pc[:, 0] / z + self.cx, self.fy * pc[:, 1] / z + self.cy])
        uv[z <= 0] = np.nan
        return uv, z

    def depth_image(self, points: Any) -> NDArray[np.float32]:
        """A depth image (H, W) [m] of base-frame points (z-buffered, nearest wins; 0 = no point)."""
        uv, z = self.project(points)
        ok = np.isfinite(uv).all(axis=1) & (z > 0)
        u = np.rint(uv[ok, 0]).astype(int)
        v = np.rint(uv[ok, 1]).astype(int)
        z = z[ok]
        inside = (u >= 0) & (u < self.width) & (v >= 0) & (v < self.height)
        img = np.full(self.shape, np.inf)
        np.minimum.at(img, (v[inside], u[inside]), z[inside])
        img[~np.isfinite(img)] = 0.0
        return img.astype(np.float32)

    def to_dict(self) -> dict[str, Any]:
        """The calibration as plain JSON-able values."""
        return {"fx": self.fx, "fy": self.fy, "cx": self.cx, "cy": self.cy, "width": self.width,
                "height": self.height, "T_base_camera": self.T_base_camera.tolist(),
                "min_depth": self.min_depth, "max_depth": self.max_depth}
