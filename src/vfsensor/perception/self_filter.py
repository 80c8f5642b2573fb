"""The robot self-filter (paper Sect. IV, after the realtime URDF filter [19]): remove the
robot from a depth image by rendering its own model at the measured joint positions.

A robot-only MuJoCo model is built from ``RobotModel.shapes`` (one mocap body per link;
MuJoCo is used purely as an offscreen depth renderer, nothing of a simulator is needed),
with a camera of the depth camera's K and E. Each frame the link poses are set, the
robot's depth R is rendered (optionally at a reduced resolution, then dilated by one
low-resolution pixel so the silhouette is never too small), and a pixel of the measured
depth D is the robot when it lies inside the rendered silhouette and

    R - m(R) <= D <= R_far + m(R) + thickness,     m(z) = margin + k_sigma * sigma_coef * z^2,

i.e. it is not clearly in front of the robot (a hand is) nor clearly behind it (the
background seen through the dilated border); R_far is the farthest rendered depth of the
pixel's neighbourhood when the silhouette is dilated or rendered at reduced resolution, so
the far side of an occluding edge of the robot stays the robot. Pixels without a reading inside the
silhouette are the robot too. Only the image region of the rendered robot is processed.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray
from scipy import ndimage
from scipy.spatial.transform import Rotation

from vfsensor.errors import InputError
from vfsensor.model import RobotModel
from vfsensor.perception.camera import DepthCamera

Array = NDArray[np.float64]
_FAR = 50.0  # [m] the renderer's far plane: background depth
_PX = 1e-3  # MuJoCo sensor length per pixel (any unit: only ratios matter)


@dataclass
class FilterResult:
    """The self-filter's output for one frame.

    Attributes:
        robot: (H, W) bool, pixels that are the robot (to remove).
        rendered: (h, w) float32 rendered robot depth [m] in the ROI (inf: no robot),
            at full resolution (upsampled and dilated when rendering at reduced resolution).
        roi: (row0, row1, col0, col1) the image region [px] holding the rendered robot
            (grown by the requested pad; all zeros when the robot is not in view).
    """

    robot: NDArray[np.bool_]
    rendered: NDArray[np.float32]
    roi: tuple[int, int, int, int]


def simplified(vertices: Array, faces: NDArray[np.intp], cell: float) -> tuple[Array, NDArray[np.intp]]:
    """A mesh with its vertices merged per ``cell`` [m] cube (vertex clustering): its
    surface stays within about a cell of the original's, with far fewer triangles to render."""
    key = np.floor(vertices / cell).astype(np.int64)
    _, cluster, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    cluster = cluster.ravel()
    merged = np.zeros((len(counts), 3))
    np.add.at(merged, cluster, vertices)
    merged /= counts[:, None]
    tri = cluster[faces]
    tri = tri[(tri[:, 0] != tri[:, 1]) & (tri[:, 1] != tri[:, 2]) & (tri[:, 0] != tri[:, 2])]
    return merged, np.unique(tri, axis=0) if len(tri) else tri


def robot_spec(robot: RobotModel, cell: float = 0.004) -> mujoco.MjSpec:
    """A MuJoCo spec with only the robot's collision shapes, one mocap body per link (meshes
    simplified to ``cell`` [m], well inside the filter's margin)."""
    spec = mujoco.MjSpec()
    kinds = {"sphere": mujoco.mjtGeom.mjGEOM_SPHERE, "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER,
             "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE, "box": mujoco.mjtGeom.mjGEOM_BOX,
             "mesh": mujoco.mjtGeom.mjGEOM_MESH}
    for i in range(robot.n + 1):
        body = spec.worldbody.add_body(name=f"link{i}", mocap=True)
        for k, shape in enumerate(s for s in robot.shapes if s.link == i):
            quat = Rotation.from_matrix(shape.placement[:3, :3]).as_quat()
            size = list(shape.size) + [0.0] * (3 - len(shape.size))
            geom = body.add_geom(type=kinds[shape.kind], size=size[:3], pos=list(shape.placement[:3, 3]),
                                 quat=[quat[3], quat[0], quat[1], quat[2]], contype=0, conaffinity=0)
            if shape.kind == "mesh":
                assert shape.vertices is not None and shape.faces is not None
                vertices, faces = simplified(shape.vertices, shape.faces, cell)
                mesh = spec.add_mesh(name=f"link{i}_mesh{k}", uservert=vertices.ravel().tolist(),
                                     userface=faces.ravel().tolist())
                mesh.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL  # rendered only: any mesh will do
                geom.meshname = mesh.name
    return spec


class SelfFilter:
    """Removes the robot from depth images of one calibrated camera.

    Rendering is restricted to the image region of the robot: the links' bounding spheres
    are projected, and a viewport of that region alone is rendered, at full resolution
    (at 1/2, 1/3, ... resolution, then dilated by one rendered pixel, only when the
    region is larger than ``buffer``).

    Args:
        robot: the robot model (its collision shapes are rendered).
        camera: the depth camera (K, E, image size).
        margin: depth tolerance [m] around the rendered surface (model and calibration error).
        sigma_coef: the sensor's depth noise std per z^2 [1/m] (0 for perfect depth).
        k_sigma: noise stds added to the margin.
        thickness: how far behind the rendered surface [m] a pixel can still be the robot.
        dilate: extra silhouette dilation [px] (calibration error).
        buffer: (width, height) [px], the largest rendered viewport (default: the image's).
    """

    def __init__(self, robot: RobotModel, camera: DepthCamera, margin: float = 0.005,
                 sigma_coef: float = 1.5e-3, k_sigma: float = 2.5, thickness: float = 0.1, dilate: int = 0,
                 buffer: tuple[int, int] | None = None) -> None:
        if margin < 0 or sigma_coef < 0 or k_sigma < 0 or thickness < 0 or dilate < 0:
            raise InputError("self-filter margin, sigma_coef, k_sigma, thickness and dilate must be >= 0")
        self.robot, self.camera = robot, camera
        self.margin, self.sigma_coef, self.k_sigma, self.thickness = margin, sigma_coef, k_sigma, thickness
        self.dilate = int(dilate)
        buffer = buffer or (camera.width, camera.height)
        self.buffer = (min(int(buffer[0]), camera.width), min(int(buffer[1]), camera.height))
        spec = robot_spec(robot)
        T = camera.T_base_camera
        R_mj = T[:3, :3] @ np.diag([1.0, -1.0, -1.0])  # OpenCV -> MuJoCo camera axes
        q = Rotation.from_matrix(R_mj).as_quat()
        spec.worldbody.add_camera(name="depth", pos=list(T[:3, 3]), quat=[q[3], q[0], q[1], q[2]])
        spec.visual.global_.offwidth, spec.visual.global_.offheight = self.buffer
        self.model = spec.compile()
        m = self.model
        m.stat.extent = 1.0
        m.vis.map.znear, m.vis.map.zfar = 0.05, _FAR
        m.vis.quality.offsamples = 0  # no multisampling: one depth sample per pixel is what is read
        self.data = mujoco.MjData(m)
        # MuJoCo's own offscreen context; not mujoco.Renderer, whose viewport is fixed: only
        # the robot's region is rasterized and read back (the cost goes with the pixels)
        self._gl: Any = mujoco.GLContext(*self.buffer)
        self._gl.make_current()
        self._scene = mujoco.MjvScene(m, maxgeom=10_000)
        self._context = mujoco.MjrContext(m, mujoco.mjtFontScale.mjFONTSCALE_150)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._context)
        self._context.readDepthMap = mujoco.mjtDepthMap.mjDEPTH_ZEROFAR  # reversed z: precise far away
        self._scene.flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = True  # flat colours: no lighting work
        self._scene.flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = True
        self._opt = mujoco.MjvOption()
        self._cam = mujoco.MjvCamera()
        self._cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._cam.fixedcamid = 0
        # window depth w (1 at the near plane, 0 at the far one) -> metric: z = d / (w + c)
        near, far = np.float32(m.vis.map.znear), np.float32(_FAR)
        self._c = np.float32(0.5) * (far + near) / (far - near) - np.float32(0.5)
        self._d = far * near / (far - near)
        # per primitive: bounding sphere (centre in the link frame, radius) for the region
        self._bs_link = np.array([s.link for s in robot.shapes], dtype=np.intp)
        self._bs_centre = np.array([s.placement[:3, 3] for s in robot.shapes]).reshape(-1, 3)
        self._bs_radius = np.array([np.linalg.norm(s.size) if s.kind == "box" else s.size[0] + s.size[1]
                                    for s in robot.shapes])

    def close(self) -> None:
        """Release the renderer."""
        if getattr(self, "_gl", None) is None:
            return
        with self._gl.as_current():  # MuJoCo's GL objects are freed in whatever context is current
            self._context.free()
        self._gl.free()
        self._gl = None

    def __del__(self) -> None:
        self.close()

    def region(self, placements: tuple[Array, Array], pad: float = 0.0) -> tuple[int, int, int, int] | None:
        """The image region (row0, row1, col0, col1) [px] holding the robot grown by ``pad`` [m]
        around every primitive, or None if out of view."""
        R, p = placements
        if not len(self._bs_link):
            return None  # a robot without collision geometry: nothing to filter
        centres = np.einsum("pij,pj->pi", R[self._bs_link], self._bs_centre) + p[self._bs_link]
        pc = self.camera.base_to_camera(centres)
        z = pc[:, 2]
        ahead = z > 1e-3
        if not ahead.any():
            return None
        cam = self.camera
        pc, z, rad = pc[ahead], z[ahead], self._bs_radius[ahead]
        zn = np.maximum(z - rad, 1e-3)  # near side of the sphere: largest image footprint
        u, v = cam.fx * pc[:, 0] / z + cam.cx, cam.fy * pc[:, 1] / z + cam.cy
        ru, rv = cam.fx * (rad + pad) / zn + 2, cam.fy * (rad + pad) / zn + 2
        # a sphere's image centre moves by up to r / z_near of its apparent size: be generous
        shift_u, shift_v = np.abs(pc[:, 0]) * rad / (z * zn) * cam.fx, np.abs(pc[:, 1]) * rad / (z * zn) * cam.fy
        r0 = int(np.floor(max(0.0, np.min(v - rv - shift_v))))
        r1 = int(np.ceil(min(float(cam.height), np.max(v + rv + shift_v) + 1)))
        c0 = int(np.floor(max(0.0, np.min(u - ru - shift_u))))
        c1 = int(np.ceil(min(float(cam.width), np.max(u + ru + shift_u) + 1)))
        if r1 <= r0 or c1 <= c0:
            return None
        return r0, r1, c0, c1

    def render(self, q: Any, placements: tuple[Array, Array] | None = None,
               pad: float = 0.0) -> tuple[NDArray[np.float32], tuple[int, int, int, int]]:
        """The robot's rendered depth [m] at full resolution in its image region; inf where no robot.

        Returns:
            (rows, cols) float32 depth of the region, and the region (row0, row1, col0, col1).
        """
        near, _, roi = self._render(q, placements, pad)
        return near, roi

    def _render(self, q: Any, placements: tuple[Array, Array] | None,
                pad: float) -> tuple[NDArray[np.float32], NDArray[np.float32], tuple[int, int, int, int]]:
        """``render``'s depth, the farthest rendered depth around each pixel (where a
        dilated silhouette or a reduced resolution blurs an occluding edge: the far side
        is the robot too), and the region."""
        placements = placements if placements is not None else self.robot.link_placements(self.robot.check_q(q))
        roi = self.region(placements, pad)
        if roi is None:
            return np.zeros((0, 0), np.float32), np.zeros((0, 0), np.float32), (0, 0, 0, 0)
        r0, r1, c0, c1 = roi
        R, p = placements
        quat = Rotation.from_matrix(R).as_quat()
        self.data.mocap_pos[:] = p
        self.data.mocap_quat[:] = quat[:, [3, 0, 1, 2]]
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_camlight(self.model, self.data)  # camera poses are not part of mj_kinematics
        bw, bh = self.buffer
        s = int(max(np.ceil((c1 - c0) / bw), np.ceil((r1 - r0) / bh)))
        w, h = -(-(c1 - c0) // s), -(-(r1 - r0) // s)
        cam, m = self.camera, self.model
        # a camera whose viewport is the region, at 1/s resolution (pixel centres consistent)
        fx, fy = cam.fx / s, cam.fy / s
        cx, cy = (cam.cx + 0.5 - c0) / s - 0.5, (cam.cy + 0.5 - r0) / s - 0.5
        m.cam_resolution[0] = [w, h]
        m.cam_sensorsize[0] = [w * _PX, h * _PX]
        m.cam_intrinsic[0] = [fx * _PX, fy * _PX, ((w - 1) / 2 - cx) * _PX, ((h - 1) / 2 - cy) * _PX]
        self._gl.make_current()
        mujoco.mjv_updateScene(m, self.data, self._opt, None, self._cam, mujoco.mjtCatBit.mjCAT_ALL, self._scene)
        rect = mujoco.MjrRect(0, 0, w, h)
        mujoco.mjr_render(rect, self._scene, self._context)
        z = np.empty((h, w), dtype=np.float32)
        mujoco.mjr_readPixels(None, z, rect, self._context)
        z = self._d / (z[::-1] + self._c)  # OpenGL rows run bottom-up
        low = np.where(z < 0.9 * _FAR, z, np.inf).astype(np.float32)
        high = low
        if s > 1:  # the silhouette at reduced resolution can miss up to a rendered pixel
            high = ndimage.maximum_filter(np.where(np.isfinite(low), low, -np.inf), size=3, mode="nearest")
            low = ndimage.minimum_filter(low, size=3, mode="nearest")
            low = np.repeat(np.repeat(low, s, axis=0), s, axis=1)
            high = np.repeat(np.repeat(high, s, axis=0), s, axis=1)
        out, far = low[: r1 - r0, : c1 - c0], high[: r1 - r0, : c1 - c0]
        if self.dilate:
            out = ndimage.minimum_filter(out, size=2 * self.dilate + 1, mode="nearest")
            far = ndimage.maximum_filter(np.where(np.isfinite(far), far, -np.inf), size=2 * self.dilate + 1,
                                         mode="nearest")
        return out, far, roi

    def margin_at(self, z: NDArray[np.floating]) -> NDArray[np.floating]:
        """The depth tolerance m(z) [m] at depth z [m]."""
        return self.margin + self.k_sigma * self.sigma_coef * np.square(z)

    def apply(self, q: Any, depth: Any, placements: tuple[Array, Array] | None = None,
              pad: float = 0.0) -> FilterResult:
        """Which pixels of ``depth`` (H, W) [m] are the robot at joint positions ``q`` [rad].

        Args:
            q: (n,) measured joint positions [rad].
            depth: (H, W) depth image [m] of the camera (0/NaN/out of range: no reading).
            placements: link frames at q if already computed.
            pad: grow the processed region ``roi`` by this distance [m] around the robot.
        """
        D = self.camera.check_depth(depth)
        if placements is None:
            placements = self.robot.link_placements(self.robot.check_q(q))
        R, far, roi = self._render(q, placements, pad)
        mask = np.zeros(self.camera.shape, dtype=bool)
        r0, r1, c0, c1 = roi
        if R.size == 0:
            return FilterResult(mask, R, roi)
        Dr = D[r0:r1, c0:c1]
        sil = np.isfinite(R)
        m = self.margin_at(np.where(sil, R, 0.0))
        with np.errstate(invalid="ignore"):
            valid = (Dr >= self.camera.min_depth) & (Dr <= self.camera.max_depth)
            near = (Dr >= R - m) & (Dr <= np.maximum(far, R) + m + self.thickness)
        mask[r0:r1, c0:c1] = sil & (near | ~valid)
        return FilterResult(mask, R, roi)
