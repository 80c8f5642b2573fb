"""The robot model (Pinocchio) and the once-per-tick model update, eq. (3) of the paper.

Conventions: base-frame coordinates, SI units. Links are numbered as in the paper:
link i (1-based) is the body moved by joint i, link 0 the fixed base. Each link's frame
is the frame of the joint that moves it (URDF convention: the child link frame).
"""

from __future__ import annotations

import copy
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from vfsensor._checks import vector
from vfsensor.errors import InputError, ModelError, UnknownLinkError
from vfsensor.robots import bundled_urdf

Array = NDArray[np.float64]
_REVOLUTE = ("JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned")


@dataclass(frozen=True)
class LinkShape:
    """One collision primitive of a link, in that link's frame.

    Attributes:
        link: 0 for the base, i for link i.
        kind: "sphere", "cylinder" (axis along the shape's local z), "capsule" or "box".
        size: sphere/capsule/cylinder (radius, half_length); box (half_x, half_y, half_z) [m].
        placement: (4, 4) pose of the shape in the link frame.
    """

    link: int
    kind: str
    size: tuple[float, ...]
    placement: Array


class RobotModel:
    """A serial robot with revolute joints, loaded from a URDF into Pinocchio.

    Args:
        urdf: a bundled robot name (``"lwr4"``, ``"planar3r"``) or a path to a URDF file.
        payload: optional known load rigidly fixed to the last link:
            (mass [kg], centre of mass (3,) [m] in the last link's frame).
    """

    def __init__(self, urdf: str | Path, payload: tuple[float, Any] | None = None) -> None:
        path = bundled_urdf(str(urdf)) if not Path(urdf).suffix else Path(urdf)
        if not path.is_file():
            raise ModelError(f"URDF file not found: {path}")
        try:
            ET.parse(path)  # urdfdom aborts badly on some malformed files: check first
            self.pin = pin.buildModelFromUrdf(str(path))
            self.geometry_model = pin.buildGeomFromUrdf(self.pin, str(path), pin.GeometryType.COLLISION)
        except (ET.ParseError, ValueError, RuntimeError) as exc:
            raise ModelError(f"cannot load URDF {path}: {str(exc).splitlines()[0]}") from exc
        self.urdf_path = path
        self.name = self.pin.name
        bad = [self.pin.names[j] for j in range(1, self.pin.njoints)
               if self.pin.joints[j].shortname() not in _REVOLUTE or self.pin.parents[j] != j - 1]
        if bad or self.pin.nq != self.pin.nv or self.pin.nq == 0:
            raise ModelError(f"{path}: vfsensor needs a serial chain of revolute joints; "
                             f"unsupported joints: {bad or 'none movable'}")
        self.n: int = self.pin.nq
        self.joint_names = [self.pin.names[j] for j in range(1, self.n + 1)]
        self.link_names = [self._body_frame_name(j) for j in range(self.n + 1)]
        self.lower = np.array(self.pin.lowerPositionLimit, dtype=float)
        self.upper = np.array(self.pin.upperPositionLimit, dtype=float)
        self.velocity_limit = np.array(self.pin.velocityLimit, dtype=float)
        self.effort_limit = np.array(self.pin.effortLimit, dtype=float)
        self.payload = payload
        if payload is not None:
            mass, com = payload
            if not np.isfinite(mass) or mass < 0:
                raise InputError(f"payload mass must be >= 0 kg, got {mass}")
            self.pin.inertias[self.n] = self.pin.inertias[self.n] + pin.Inertia(
                float(mass), vector(com, 3, "payload centre of mass"), np.zeros((3, 3)))
        self.shapes = self._shapes()
        self.data = self.pin.createData()

    def _body_frame_name(self, joint: int) -> str:
        for frame in self.pin.frames:
            if frame.parentJoint == joint and frame.type == pin.FrameType.BODY:
                return str(frame.name)
        return self.pin.names[joint]

    def _shapes(self) -> list[LinkShape]:
        shapes = []
        for obj in self.geometry_model.geometryObjects:
            geo, kind = obj.geometry, type(obj.geometry).__name__.lower()
            if kind in ("sphere",):
                size: tuple[float, ...] = (float(geo.radius), 0.0)
            elif kind in ("cylinder", "capsule"):
                size = (float(geo.radius), float(geo.halfLength))
            elif kind == "box":
                size = tuple(float(h) for h in geo.halfSide)
            else:
                continue  # meshes: not used by the bundled robots
            shapes.append(LinkShape(int(obj.parentJoint), kind, size,
                                    np.array(obj.placement.homogeneous)))
        return shapes

    @classmethod
    def load(cls, robot: str | Path | RobotModel) -> RobotModel:
        """Return ``robot`` if it is a model already, else load it by name or path."""
        return robot if isinstance(robot, RobotModel) else cls(robot)

    def link_index(self, link: int | str) -> int:
        """The 1-based index of a link given by index or URDF name; raises UnknownLinkError."""
        if isinstance(link, (int, np.integer)) and not isinstance(link, bool):
            if 1 <= int(link) <= self.n:
                return int(link)
        elif isinstance(link, str):
            if link.isdigit() and 1 <= int(link) <= self.n:
                return int(link)
            if link in self.link_names[1:]:
                return self.link_names.index(link)
        raise UnknownLinkError(f"unknown link {link!r} for robot {self.name}: valid links are "
                               f"1..{self.n} or {', '.join(self.link_names[1:])}")

    def check_q(self, q: Any, name: str = "q") -> Array:
        """``q`` as a finite (n,) vector, or InputError."""
        return vector(q, self.n, name)

    def update(self, q: Any, dq: Any) -> ModelState:
        """Run the model once at (q [rad], dq [rad/s]) and return every quantity of the tick."""
        return ModelState(self, self.check_q(q), self.check_q(dq, "dq"))

    def perturbed(self, seed: int, mass_rel: float = 0.03, com_abs: float = 0.005) -> RobotModel:
        """A copy with masses scaled by 1 + N(0, mass_rel) and centres of mass moved by
        N(0, com_abs) [m] per axis: the model error a real identification leaves."""
        rng = np.random.default_rng(seed)
        other = copy.copy(self)
        other.pin = self.pin.copy()
        for j in range(1, self.n + 1):
            inertia = self.pin.inertias[j]
            scale = max(0.2, 1.0 + rng.normal(0.0, mass_rel))
            other.pin.inertias[j] = pin.Inertia(inertia.mass * scale,
                                                inertia.lever + rng.normal(0.0, com_abs, 3),
                                                inertia.inertia * scale)
        other.data = other.pin.createData()
        return other

    def mass_matrix(self, q: Any) -> Array:
        """M(q) [kg m^2], (n, n)."""
        M = pin.crba(self.pin, self.data, self.check_q(q))
        return np.triu(M) + np.triu(M, 1).T

    def gravity(self, q: Any) -> Array:
        """g(q) [Nm], (n,)."""
        return np.array(pin.computeGeneralizedGravity(self.pin, self.data, self.check_q(q)))

    def link_placements(self, q: Any) -> tuple[Array, Array]:
        """Link frames at q: rotations (n+1, 3, 3) and origins (n+1, 3) [m], base first."""
        pin.forwardKinematics(self.pin, self.data, self.check_q(q))
        R = np.array([self.data.oMi[j].rotation for j in range(self.n + 1)])
        p = np.array([self.data.oMi[j].translation for j in range(self.n + 1)])
        return R, p


class ModelState:
    """Everything the model gives at one (q, dq): computed once per tick, read by all.

    Attributes:
        q, dq: (n,) joint positions [rad] and velocities [rad/s].
        M: (n, n) inertia matrix [kg m^2].
        coriolis_t_dq: (n,) C^T(q, dq) dq [Nm], the term of the momentum observer.
        gravity: (n,) g(q) [Nm].
        rotations, positions: (n+1, 3, 3), (n+1, 3) link frames in the base frame (base first).
        jacobians: (n+1, 6, n) geometric Jacobians of the link frame origins, linear rows
            first, base-frame axes (eq. (1)).
    """

    def __init__(self, robot: RobotModel, q: Array, dq: Array) -> None:
        m, d = robot.pin, robot.data
        self.robot, self.q, self.dq = robot, q, dq
        pin.computeAllTerms(m, d, q, dq)  # M, nle, g, placements, Jacobians
        self.M = np.triu(d.M) + np.triu(d.M, 1).T
        self.gravity = np.array(d.g)
        self.coriolis_t_dq = np.array(pin.computeCoriolisMatrix(m, d, q, dq)).T @ dq
        frame = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        self.rotations = np.array([d.oMi[j].rotation for j in range(robot.n + 1)])
        self.positions = np.array([d.oMi[j].translation for j in range(robot.n + 1)])
        self.jacobians = np.array([pin.getJointJacobian(m, d, j, frame) for j in range(robot.n + 1)])

    @property
    def momentum(self) -> Array:
        """Generalized momentum p = M(q) dq [Nm s], (n,)."""
        return self.M @ self.dq

    def to_local(self, link: int | str, point: Any) -> Array:
        """A base-frame point [m] expressed in the frame of ``link``."""
        i = self.robot.link_index(link)
        return self.rotations[i].T @ (vector(point, 3, "point") - self.positions[i])

    def to_world(self, link: int | str, point: Any) -> Array:
        """A point [m] given in the frame of ``link``, in the base frame."""
        i = self.robot.link_index(link)
        return self.rotations[i] @ vector(point, 3, "point") + self.positions[i]

    def contact_jacobian(self, link: int | str, point: Any,
                         part: Literal["linear", "full"] = "linear") -> Array:
        """Eq. (3): Jacobian of a base-frame ``point`` [m] fixed to ``link``.

        Returns J_L,c (3, n) for ``part="linear"``, or J_c (6, n) (linear rows, then angular).
        """
        i = self.robot.link_index(link)
        linear = self.point_jacobians(i, vector(point, 3, "contact point")[None, :])[0]
        return linear if part == "linear" else np.vstack([linear, self.jacobians[i][3:]])

    def point_jacobians(self, link: int, points: Array) -> Array:
        """J_L,c of eq. (3) for many base-frame points (m, 3) [m] on one link: (m, 3, n)."""
        J = self.jacobians[link]
        levers = points - self.positions[link]
        return J[None, :3, :] - np.cross(levers[:, :, None], J[None, 3:, :], axis=1)  # v - S(p_ic) w
