"""A simulated depth camera (the paper's Kinect) for a ``World``: metric depth images
rendered headless on the CPU with ``mujoco.Renderer``, optional sensor noise, and a
ground-truth segmentation (which pixel is which robot link, which hand) for scoring.

The world's camera "kinect" looks along its -z axis with y up (MuJoCo); its optical frame
(OpenCV: x right, y down, z forward) is the MuJoCo frame turned by pi about x. Intrinsics
follow from the camera's fovy with square pixels and a centred principal point.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from vfsensor.errors import InputError
from vfsensor.perception.camera import DepthCamera
from vfsensor.sim.world import ROBOT_CONTYPE, World

Array = NDArray[np.float64]
KINECT_RATE = 30.0  # [Hz]


@dataclass(frozen=True)
class DepthNoise:
    """What a structured-light depth sensor does to a perfect depth image.

    Attributes:
        sigma_coef: depth noise std = sigma_coef * z^2 [m] (Kinect: about 1.5e-3 1/m).
        quantum: depth quantization step [m] (1 mm, as the 16-bit PNGs store it).
        edge_jump: a pixel whose 3x3 neighbourhood spans more than this depth [m] is at a
            depth edge ...
        edge_dropout: ... and is lost with this probability (shadowing / mixed pixels).
        dropout: probability that any pixel is lost.
        seed: random seed.
    """

    sigma_coef: float = 1.5e-3
    quantum: float = 1e-3
    edge_jump: float = 0.05
    edge_dropout: float = 0.5
    dropout: float = 0.002
    seed: int = 0

    def sigma(self, z: NDArray[np.floating]) -> NDArray[np.floating]:
        """Noise std [m] at depth z [m]."""
        return self.sigma_coef * np.square(z)


@dataclass
class SimFrame:
    """One simulated camera frame.

    Attributes:
        t: time [s]; depth: (H, W) float32 [m] as the sensor gives it (0 = no reading);
        clean: (H, W) float32 [m] noise-free depth (0 = nothing within range);
        link: (H, W) int16 robot link seen at each pixel (-1: not robot; 0 base .. n);
        hand: (H, W) int16 hand seen at each pixel (0: none, k: the k-th Hand agent, 1-based).
    """

    t: float
    depth: NDArray[np.float32]
    clean: NDArray[np.float32]
    link: NDArray[np.int16]
    hand: NDArray[np.int16]


class SimDepthCamera:
    """Depth images of a world from one of its cameras.

    Args:
        world: the world (its model must contain ``camera``).
        width, height: image size [px].
        noise: sensor imperfections, or None for perfect depth.
        camera: MuJoCo camera name.
        min_depth, max_depth: the sensor range [m]; outside it pixels read 0.
    """

    def __init__(self, world: World, width: int = 640, height: int = 480, noise: DepthNoise | None = None,
                 camera: str = "kinect", min_depth: float = 0.5, max_depth: float = 6.0) -> None:
        self.world, self.noise, self.name = world, noise, camera
        m = world.model
        try:
            self.cam_id = m.camera(camera).id
        except KeyError:
            raise InputError(f"world has no camera {camera!r}; cameras: "
                             f"{[m.camera(i).name for i in range(m.ncam)]}") from None
        mujoco.mj_kinematics(m, world.data)
        R_mj = np.array(world.data.cam_xmat[self.cam_id]).reshape(3, 3)
        T = np.eye(4)
        T[:3, :3] = R_mj @ np.diag([1.0, -1.0, -1.0])  # MuJoCo (y up, looks -z) -> OpenCV axes
        T[:3, 3] = world.data.cam_xpos[self.cam_id]
        self.camera = DepthCamera.from_fovy(float(m.cam_fovy[self.cam_id]), width, height, T,
                                            min_depth=min_depth, max_depth=max_depth)
        self.renderer = mujoco.Renderer(m, height, width)
        self._rng = np.random.default_rng(noise.seed if noise else 0)
        # geom -> robot link / hand, for the segmentation
        self.geom_link = np.full(m.ngeom + 1, -1, dtype=np.int16)
        self.geom_hand = np.zeros(m.ngeom + 1, dtype=np.int16)
        body_link = {b: i for i, b in enumerate(world.link_body)}
        for g in range(m.ngeom):
            if m.geom_contype[g] == ROBOT_CONTYPE and int(m.geom_bodyid[g]) in body_link:
                self.geom_link[g] = body_link[int(m.geom_bodyid[g])]
        k = 0
        for agent in world.agents:
            geoms = getattr(agent, "geoms", None)
            if geoms is not None:
                k += 1
                for g in geoms:
                    self.geom_hand[g] = k

    def close(self) -> None:
        """Release the renderer."""
        self.renderer.close()

    def clean_depth(self) -> NDArray[np.float32]:
        """The noise-free metric depth (H, W) [m] of the world now; 0 outside the range."""
        r = self.renderer
        r.enable_depth_rendering()
        r.update_scene(self.world.data, camera=self.cam_id)
        z = np.array(r.render(), dtype=np.float32)
        r.disable_depth_rendering()
        z[(z < self.camera.min_depth) | (z > self.camera.max_depth)] = 0.0
        return z

    def segmentation(self) -> tuple[NDArray[np.int16], NDArray[np.int16]]:
        """Ground truth (link (H, W), hand (H, W)) as in ``SimFrame``."""
        r = self.renderer
        r.enable_segmentation_rendering()
        r.update_scene(self.world.data, camera=self.cam_id)
        seg = r.render()
        r.disable_segmentation_rendering()
        ids = np.where(seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM), seg[..., 0], -1)
        return self.geom_link[ids], self.geom_hand[ids]

    def add_noise(self, clean: NDArray[np.float32]) -> NDArray[np.float32]:
        """The sensor's reading of a perfect depth image (0 stays 0)."""
        nz = self.noise
        if nz is None:
            return clean.copy()
        rng = self._rng
        valid = clean > 0
        z = clean.astype(np.float64)
        z = z + rng.standard_normal(z.shape) * nz.sigma(z)
        if nz.quantum > 0:
            z = np.round(z / nz.quantum) * nz.quantum
        lost = rng.random(z.shape) < nz.dropout
        if nz.edge_dropout > 0:
            big = np.where(valid, clean, self.camera.max_depth * 2)
            span = ndimage.maximum_filter(big, 3) - ndimage.minimum_filter(big, 3)
            lost |= (span > nz.edge_jump) & (rng.random(z.shape) < nz.edge_dropout)
        z[~valid | lost] = 0.0
        z[(z < self.camera.min_depth) | (z > self.camera.max_depth)] = 0.0
        return z.astype(np.float32)

    def render(self) -> NDArray[np.float32]:
        """The depth image (H, W) [m] the sensor gives now (0 = no reading)."""
        return self.add_noise(self.clean_depth())

    def frame(self, segmentation: bool = True) -> SimFrame:
        """Depth, noise-free depth and (optionally) the ground-truth segmentation now."""
        clean = self.clean_depth()
        shape = clean.shape
        link, hand = self.segmentation() if segmentation else (np.full(shape, -1, np.int16),
                                                                np.zeros(shape, np.int16))
        return SimFrame(self.world.t, self.add_noise(clean), clean, link, hand)
