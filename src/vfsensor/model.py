"""The robot model (Pinocchio) and the once-per-tick model update, eq. (3) of the paper.

Conventions: base-frame coordinates, SI units. Links are numbered as in the paper:
link i (1-based) is the body moved by joint i, link 0 the fixed base. Each link's frame
is the frame of the joint that moves it (URDF convention: the child link frame).
"""

from __future__ import annotations

import copy
import logging
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from vfsensor._checks import vector
from vfsensor.errors import InputError, ModelError, UnknownLinkError
from vfsensor.robots import bundled_urdf, description
from vfsensor.robots.source import RobotSource

Array = NDArray[np.float64]
log = logging.getLogger("vfsensor")
_REVOLUTE = ("JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned")


@dataclass(frozen=True)
class LinkShape:
    """One collision shape of a link, in that link's frame.

    Attributes:
        link: 0 for the base, i for link i.
        kind: "sphere", "cylinder" (axis along the shape's local z), "capsule", "box" or "mesh".
        size: sphere/capsule/cylinder (radius, half_length); box (half_x, half_y, half_z);
            mesh (radius of its bounding sphere about the shape origin, 0) [m].
        placement: (4, 4) pose of the shape in the link frame.
        vertices: mesh only: (V, 3) vertices [m] (scale applied) in the shape frame.
        faces: mesh only: (F, 3) vertex indices of its triangles.
        source: mesh only: the mesh file it was read from.
    """

    link: int
    kind: str
    size: tuple[float, ...]
    placement: Array
    vertices: Array | None = None
    faces: NDArray[np.intp] | None = None
    source: str = ""


def _payload_inertia(payload: tuple[Any, ...]) -> pin.Inertia:
    """The payload (mass [kg], com (3,) [m][, inertia about the com (3,) or (3, 3) kg m^2])."""
    if len(payload) not in (2, 3):
        raise InputError(f"payload must be (mass, com) or (mass, com, inertia), got {len(payload)} items")
    mass = float(payload[0])
    if not np.isfinite(mass) or mass < 0:
        raise InputError(f"payload mass must be >= 0 kg, got {payload[0]}")
    com = vector(payload[1], 3, "payload centre of mass")
    inertia = np.zeros((3, 3))
    if len(payload) == 3:
        given = np.asarray(payload[2], dtype=float)
        inertia = np.diag(given) if given.shape == (3,) else given
        if inertia.shape != (3, 3) or not np.all(np.isfinite(inertia)) or not np.allclose(inertia, inertia.T) \
                or np.min(np.linalg.eigvalsh(inertia)) < 0:
            raise InputError("payload inertia must be 3 finite values >= 0 (IXX, IYY, IZZ) or a symmetric "
                             f"positive semi-definite (3, 3) matrix [kg m^2], got {payload[2]!r}")
    return pin.Inertia(mass, com, inertia)


_TOLD: set[tuple[str, str]] = set()  # (robot, link) whose carried tool was told of


class RobotModel:
    """A serial arm with revolute joints, loaded from its URDF into Pinocchio.

    The arm is the chain of revolute (and continuous) joints from the base to the leaf with
    the most of them; every other movable joint (gripper fingers, prismatic or mimic
    joints) is locked at 0 (or at its ``lock`` value) and its links become part of the link
    that carries them, as fixed links (a tool) are.

    Args:
        urdf: a robot name (``"lwr4"``, ``"planar3r"``, or with example-robot-data
            ``"panda"``, ``"ur5"``, ...) or the path of a URDF (any suffix) or ``.xacro`` file.
        payload: optional known load rigidly fixed to the last link: (mass [kg], centre of
            mass (3,) [m] in the last link's frame[, inertia about the centre of mass,
            (3,) principal moments or (3, 3), kg m^2]); or ``"none"``: a bare flange, every
            link the URDF fixes beyond the arm's last link (a hand, a tool) removed, its mass
            and its surface alike.
        package_dirs: folders holding the packages of ``package://`` URIs (searched first).
        lock: {joint name: position [rad or m]} of joints to lock (beyond the automatic ones).
    """

    def __init__(self, urdf: str | Path, payload: tuple[Any, ...] | str | None = None,
                 package_dirs: Any = (), lock: dict[str, float] | None = None) -> None:
        if not isinstance(urdf, (str, os.PathLike)):
            raise ModelError(f"robot must be a bundled name, a URDF path or a RobotModel, got {urdf!r}")
        given = Path(urdf)
        named = not given.is_file() and not given.suffix and len(given.parts) == 1
        path = bundled_urdf(str(urdf)) if named else given
        if not path.is_file():
            raise ModelError(f"URDF file not found: {path}")
        dirs = [package_dirs] if isinstance(package_dirs, (str, Path)) else list(package_dirs)
        root, problems = description.parse(path, dirs)
        removed: list[str] = []
        if isinstance(payload, str):
            if payload != "none":
                raise InputError(f"payload must be (mass, com[, inertia]), 'none' or None, got {payload!r}")
            last = str(RobotModel(urdf, None, package_dirs, lock).link_names[-1])
            removed = description.prune_below(root, last)
        text, continuous = description.pinocchio_text(root)
        try:  # urdfdom and assimp print their own lines on a bad file: captured, the error says it once
            with description.native_stderr() as said:
                full = pin.buildModelFromXML(text)
                geometry = pin.buildGeomFromUrdfString(full, text, pin.GeometryType.COLLISION)
        except (ValueError, RuntimeError) as exc:
            raise ModelError(description.load_error(path, root, exc, said)) from exc
        for line in said:  # what the native parsers said of a file they loaded: a note (--verbose)
            log.info("vfsensor: %s: %s", path.name, line)
        self.urdf_path, self.name, self._root = path, full.name, root
        self.locked = self._locks(full, root, dict(lock or {}), path)
        ids = [full.getJointId(name) for name in self.locked]
        reference = pin.neutral(full)
        for name, value in self.locked.items():
            j = full.getJointId(name)
            if full.joints[j].nq == 1:
                reference[full.joints[j].idx_q] = value
        self.pin, self.geometry_model = (pin.buildReducedModel(full, geometry, ids, reference) if ids
                                         else (full, geometry))
        asked = dict(lock or {})
        # the joints off the arm (a gripper's fingers) are locked on every load: a note, not a
        # warning (the command line shows it with --verbose; 'vfsensor robots' lists them)
        for what, names, level in (("as asked", [k for k in self.locked if k in asked], logging.WARNING),
                                   ("not joints of the arm", [k for k in self.locked if k not in asked],
                                    logging.INFO)):
            if names:
                log.log(level, "vfsensor: %s: locked %s (%s)", self.name,
                        ", ".join(f"{k}={self.locked[k]:g}" for k in names), what)
        self.n: int = self.pin.nq
        self.joint_names = [self.pin.names[j] for j in range(1, self.n + 1)]
        self.link_names: list[str] = [self._body_frame_name(j) for j in range(self.n + 1)]
        # every URDF link on the arm, by the link that carries it (a tool or gripper fixed to it)
        self._carrier = {str(f.name): int(f.parentJoint) for f in self.pin.frames
                         if f.type == pin.FrameType.BODY and f.parentJoint >= 1}
        for j in range(1, self.n + 1):
            if not self.pin.inertias[j].mass > 0:
                raise ModelError(f"{path}: link {self.link_names[j]} moves with joint {self.joint_names[j - 1]} "
                                 f"but has no mass ({self.pin.inertias[j].mass} kg)")
        self.lower = np.array(self.pin.lowerPositionLimit, dtype=float)
        self.upper = np.array(self.pin.upperPositionLimit, dtype=float)
        for k, name in enumerate(self.joint_names):
            if name in continuous:
                self.lower[k], self.upper[k] = -np.inf, np.inf
        self.velocity_limit = np.array(self.pin.velocityLimit, dtype=float)
        self.effort_limit = np.array(self.pin.effortLimit, dtype=float)
        self.payload = payload
        if payload is not None and not isinstance(payload, str):
            self.pin.inertias[self.n] = self.pin.inertias[self.n] + _payload_inertia(tuple(payload))
        if removed:
            log.info("vfsensor: %s: a bare flange: %s removed", self.name, ", ".join(removed))
        elif payload is None:
            self._tell_tool(root)
        self.shapes = self._shapes(problems)
        bare = [self.link_names[i] for i in range(1, self.n + 1) if not any(s.link == i for s in self.shapes)]
        if bare:
            problems.append(f"links {', '.join(bare)} have no collision geometry: contacts on them cannot be located")
        for problem in problems:
            log.warning("vfsensor: %s: %s", self.name, problem)
        self.data = self.pin.createData()
        self._kinematics_of: ModelState | None = None  # whose frames self.data holds now
        self._zeros = np.zeros(self.n)  # a zero joint vector, for rnea at rest
        self._placement = pin.SE3.Identity()  # a point's placement on its link, set per Jacobian (as data is shared)

    def _tell_tool(self, root: ET.Element) -> None:
        """One notice per robot and process when the URDF fixes massive links beyond the arm's
        last link (a hand): the model assumes the robot carries them."""
        last = self.link_names[self.n]
        carried = [name for name, j in self._carrier.items() if j == self.n and name != last]
        own = root.find(f"link[@name='{last}']/inertial/mass")
        mass = self.pin.inertias[self.n].mass - (float(own.get("value", 0.0)) if own is not None else 0.0)
        if carried and mass > 1e-3 and (self.name, last) not in _TOLD:
            _TOLD.add((self.name, last))
            log.warning("vfsensor: %s: the model's link %d carries %s (%.2f kg): a bare flange or another tool "
                        "is --payload none", self.name, self.n, ", ".join(carried), mass)

    @staticmethod
    def _locks(full: pin.Model, root: ET.Element, lock: dict[str, float], path: Path) -> dict[str, float]:
        """The joints to lock and their positions: ``lock``, and every movable joint off the arm."""
        movable = [full.names[j] for j in range(1, full.njoints)]
        unknown = [name for name in lock if name not in movable]
        if unknown:
            raise InputError(f"cannot lock {', '.join(unknown)}: the movable joints of {path.name} are "
                             f"{', '.join(movable) or 'none'}")
        for name, value in lock.items():  # a finite position within the joint's limits
            j = full.getJointId(name)
            try:
                v = float(value)
            except (TypeError, ValueError):
                raise InputError(f"cannot lock {name} at {value!r}: the position must be a number") from None
            lo, hi = (full.lowerPositionLimit[full.joints[j].idx_q], full.upperPositionLimit[full.joints[j].idx_q]) \
                if full.joints[j].nq == 1 else (-np.inf, np.inf)
            if not np.isfinite(v) or (lo < hi and not lo - 1e-9 <= v <= hi + 1e-9):
                raise InputError(f"cannot lock {name} at {v}: the position must be finite and within its limits "
                                 f"[{lo:g}, {hi:g}]")
        mimic = {str(j.get("name")) for j in root.findall("joint") if j.find("mimic") is not None}

        def arm_joint(j: int) -> bool:
            return (full.joints[j].shortname() in _REVOLUTE and full.joints[j].nq == 1
                    and full.names[j] not in mimic and full.names[j] not in lock)

        children = set(full.parents[1:])
        best: list[int] = []
        for leaf in (j for j in range(1, full.njoints) if j not in children):
            chain: list[int] = []
            j = leaf
            while j > 0:
                if arm_joint(j):
                    chain.insert(0, j)
                j = full.parents[j]
            if len(chain) > len(best):
                best = chain
        if not best:
            kinds = ", ".join(f"{full.names[j]} ({full.joints[j].shortname()[10:]})" for j in range(1, full.njoints))
            raise ModelError(f"{path}: no chain of revolute joints found (joints: {kinds or 'none'})")
        return {name: float(lock.get(name, 0.0)) for j, name in enumerate(full.names)
                if j > 0 and j not in best}

    def _body_frame_name(self, joint: int) -> str:
        for frame in self.pin.frames:
            if frame.parentJoint == joint and frame.type == pin.FrameType.BODY:
                return str(frame.name)
        return self.pin.names[joint]

    def _shapes(self, problems: list[str]) -> list[LinkShape]:
        shapes = []
        for obj in self.geometry_model.geometryObjects:
            geo, kind = obj.geometry, type(obj.geometry).__name__.lower()
            placement, link = np.array(obj.placement.homogeneous), int(obj.parentJoint)
            if kind in ("sphere",):
                size: tuple[float, ...] = (float(geo.radius), 0.0)
            elif kind in ("cylinder", "capsule"):
                size = (float(geo.radius), float(geo.halfLength))
            elif kind == "box":
                size = tuple(float(h) for h in geo.halfSide)
            elif hasattr(geo, "num_tris") and geo.num_tris > 0:
                vertices = np.array(geo.vertices(), dtype=float).reshape(-1, 3)
                faces = np.array([[t[0], t[1], t[2]] for t in (geo.tri_indices(k) for k in range(geo.num_tris))],
                                 dtype=np.intp)
                shapes.append(LinkShape(link, "mesh", (float(np.max(np.linalg.norm(vertices, axis=1))), 0.0),
                                        placement, vertices, faces, str(obj.meshPath)))
                continue
            else:
                problems.append(f"collision shape {obj.name} ({type(geo).__name__}) is not supported and is ignored")
                continue
            shapes.append(LinkShape(link, kind, size, placement))
        return shapes

    def mujoco_urdf(self) -> str:
        """The description as MuJoCo should load it: locked joints fixed, meshes MuJoCo
        cannot read converted to STL (cached), no joint damping or friction."""
        meshes = {s.source: description.mujoco_mesh(s.source, s.vertices, s.faces)
                  for s in self.shapes if s.kind == "mesh" and s.vertices is not None and s.faces is not None}
        return description.mujoco_text(self._root, self.locked, meshes)

    @classmethod
    def load(cls, robot: str | Path | RobotModel) -> RobotModel:
        """Return ``robot`` if it is a model already, else load it by name or path (a
        ``RobotSource`` brings its loading options along)."""
        if isinstance(robot, RobotModel):
            return robot
        if isinstance(robot, RobotSource):
            return cls(str(robot), robot.payload, robot.package_dirs, robot.lock)
        return cls(robot)

    def link_index(self, link: int | str, fixed: bool = True) -> int:
        """The 1-based index of a link given by index or URDF name; a link fixed to an arm
        link, such as a gripper's, gives that arm link (unless ``fixed`` is False: where
        coordinates are in the link's own frame, the arm link's frame is not the fixed
        one's). Raises UnknownLinkError."""
        if isinstance(link, (int, np.integer)) and not isinstance(link, bool):
            if 1 <= int(link) <= self.n:
                return int(link)
        elif isinstance(link, str):
            if link.isdigit() and 1 <= int(link) <= self.n:
                return int(link)
            if link in self.link_names[1:]:
                return self.link_names.index(link)
            if link in self._carrier:  # fixed to an arm link (a hand, a tool flange): that link
                if not fixed:
                    carrier = self._carrier[link]
                    raise UnknownLinkError(f"link {link!r} is fixed to link {carrier} ({self.link_names[carrier]}), "
                                           f"whose frame is not its own: use that link and its frame here")
                return self._carrier[link]
        raise UnknownLinkError(f"unknown link {link!r} for robot {self.name}: valid links are "
                               f"1..{self.n} or {', '.join(self.link_names[1:])} (or a link fixed to one)")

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
        inertias = []
        for j in range(1, self.n + 1):
            inertia = self.pin.inertias[j]
            scale = max(0.2, 1.0 + rng.normal(0.0, mass_rel))
            inertias.append(pin.Inertia(inertia.mass * scale, inertia.lever + rng.normal(0.0, com_abs, 3),
                                        inertia.inertia * scale))
        return self.with_inertias(inertias)

    def with_inertias(self, inertias: list[pin.Inertia]) -> RobotModel:
        """A copy whose n links have these inertias (``pin.Inertia`` each, in the joint frames)."""
        if len(inertias) != self.n:
            raise InputError(f"with_inertias needs {self.n} inertias, got {len(inertias)}")
        other = copy.copy(self)
        other.pin = self.pin.copy()
        for j, inertia in enumerate(inertias, start=1):
            other.pin.inertias[j] = inertia
        other.data = other.pin.createData()
        other._kinematics_of = None
        return other

    def mass_matrix(self, q: Any) -> Array:
        """M(q) [kg m^2], (n, n)."""
        self._kinematics_of = None  # the shared Pinocchio data is about to change
        M = pin.crba(self.pin, self.data, self.check_q(q))
        return np.triu(M) + np.triu(M, 1).T

    def gravity(self, q: Any) -> Array:
        """g(q) [Nm], (n,)."""
        self._kinematics_of = None
        return np.array(pin.computeGeneralizedGravity(self.pin, self.data, self.check_q(q)))

    def link_placements(self, q: Any) -> tuple[Array, Array]:
        """Link frames at q: rotations (n+1, 3, 3) and origins (n+1, 3) [m], base first."""
        self._kinematics_of = None
        pin.forwardKinematics(self.pin, self.data, self.check_q(q))
        R = np.array([self.data.oMi[j].rotation for j in range(self.n + 1)])
        p = np.array([self.data.oMi[j].translation for j in range(self.n + 1)])
        return R, p


class ModelState:
    """Everything the model gives at one (q, dq): computed once per tick, read by all.

    The dynamics terms of the observer are computed at once; the link frames and Jacobians,
    which only a contact needs, on first use (and then kept).

    Attributes:
        q, dq: (n,) joint positions [rad] and velocities [rad/s].
        M: (n, n) inertia matrix [kg m^2] (on first use).
        momentum: (n,) generalized momentum p = M(q) dq [Nm s].
        coriolis_t_dq: (n,) C^T(q, dq) dq [Nm], the term of the momentum observer.
        gravity: (n,) g(q) [Nm].
        rotations, positions: (n+1, 3, 3), (n+1, 3) link frames in the base frame (base first).
        jacobians: (n+1, 6, n) geometric Jacobians of the link frame origins, linear rows
            first, base-frame axes (eq. (1)); ``jacobian(i)`` gives one.
    """

    __slots__ = ("_M", "_frames", "_jacobians", "_placements", "coriolis_t_dq", "dq", "gravity", "momentum", "q",
                 "robot")  # one made every tick: no per-instance dict

    def __init__(self, robot: RobotModel, q: Array, dq: Array) -> None:
        m, d = robot.pin, robot.data
        self.robot, self.q, self.dq = robot, q, dq
        robot._kinematics_of = None  # the shared Pinocchio data is about to change
        self.coriolis_t_dq = dq @ pin.computeCoriolisMatrix(m, d, q, dq)  # C^T dq
        self.gravity = pin.computeGeneralizedGravity(m, d, q)  # Pinocchio returns copies
        # p = M dq without forming M: inverse dynamics at zero velocity with dq as the
        # acceleration gives M dq + g
        self.momentum = pin.rnea(m, d, q, robot._zeros, dq) - self.gravity
        self._M: Array | None = None
        self._placements: tuple[Array, Array] | None = None
        self._frames: dict[int, tuple[Array, Array]] = {}
        self._jacobians: dict[int, Array] = {}

    @property
    def M(self) -> Array:
        """(n, n) inertia matrix [kg m^2] (computed on first use)."""
        if self._M is None:
            robot = self.robot
            robot._kinematics_of = None
            M = np.array(pin.crba(robot.pin, robot.data, self.q))  # upper triangle only
            lower = _lower_indices(robot.n)
            M[lower] = M.T[lower]
            self._M = M
        return self._M

    def _kinematics(self) -> None:
        """Make the shared Pinocchio data hold this state's frames and joint Jacobians."""
        robot = self.robot
        if robot._kinematics_of is not self:
            pin.computeJointJacobians(robot.pin, robot.data, self.q)
            robot._kinematics_of = self

    def _index(self, link: Any) -> int:
        """``link`` as a link index 0..n (0 = base), or UnknownLinkError (Pinocchio would read
        past its arrays)."""
        n = self.robot.n
        if type(link) is int and 0 <= link <= n:  # (every tick: the plain case first)
            return link
        if isinstance(link, (int, np.integer)) and not isinstance(link, bool) and 0 <= int(link) <= n:
            return int(link)
        raise UnknownLinkError(f"link must be an index 0..{n} (0 = the base) of robot {self.robot.name}, got "
                               f"{link!r} (to_world, to_local and contact_jacobian also take link names)")

    def frame(self, link: int) -> tuple[Array, Array]:
        """Rotation (3, 3) and origin (3,) [m] of link ``link`` (0 = base), base frame."""
        out = self._frames.get(link)
        if out is None:
            link = self._index(link)
            self._kinematics()
            H = self.robot.data.oMi[link].homogeneous  # a copy: one conversion for both parts
            out = self._frames[link] = (H[:3, :3], H[:3, 3])
        return out

    def jacobian(self, link: int) -> Array:
        """(6, n) geometric Jacobian of link ``link``'s frame origin, linear rows first, base axes."""
        out = self._jacobians.get(link)
        if out is None:
            link = self._index(link)
            self._kinematics()
            out = self._jacobians[link] = pin.getJointJacobian(self.robot.pin, self.robot.data, link,
                                                               pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        return out

    @property
    def placements(self) -> tuple[Array, Array]:
        """Every link frame at once: rotations (n+1, 3, 3) and origins (n+1, 3) [m], base first."""
        if self._placements is None:
            self._kinematics()
            oMi, T = self.robot.data.oMi, np.empty((self.robot.n + 1, 4, 4))
            for j in range(len(T)):  # indexing Pinocchio's vector beats iterating it
                T[j] = oMi[j].homogeneous
            self._placements = (T[:, :3, :3], T[:, :3, 3])
        return self._placements

    @property
    def rotations(self) -> Array:
        """(n+1, 3, 3) link rotations, base first."""
        return self.placements[0]

    @property
    def positions(self) -> Array:
        """(n+1, 3) link origins [m], base first."""
        return self.placements[1]

    @property
    def jacobians(self) -> Array:
        """(n+1, 6, n) Jacobians of every link frame origin."""
        return np.array([self.jacobian(j) for j in range(self.robot.n + 1)])

    def to_local(self, link: int | str, point: Any) -> Array:
        """A base-frame point [m] expressed in the frame of ``link`` (an arm link)."""
        R, p = self.frame(self.robot.link_index(link, fixed=False))
        return R.T @ (vector(point, 3, "point") - p)

    def to_world(self, link: int | str, point: Any) -> Array:
        """A point [m] given in the frame of ``link`` (an arm link), in the base frame."""
        R, p = self.frame(self.robot.link_index(link, fixed=False))
        return R @ vector(point, 3, "point") + p

    def contact_jacobian(self, link: int | str, point: Any,
                         part: Literal["linear", "full"] = "linear") -> Array:
        """Eq. (3): Jacobian of a base-frame ``point`` [m] fixed to ``link``.

        Returns J_L,c (3, n) for ``part="linear"``, or J_c (6, n) (linear rows, then angular).
        """
        if part not in ("linear", "full"):
            raise InputError(f"part must be 'linear' or 'full', got {part!r}")
        J = self.point_jacobian(self.robot.link_index(link), vector(point, 3, "contact point"))
        return J[:3] if part == "linear" else J

    def point_jacobian(self, link: int, point: Array) -> Array:
        """(6, n) Jacobian of a base-frame point (3,) [m] fixed to link ``link`` (a valid index):
        its velocity (eq. (3)), then the link's angular velocity, base axes."""
        R, o = self.frame(link)
        return self.link_point_jacobian(link, R.T @ (point - o))

    def link_point(self, link: int, local: Array) -> Array:
        """A point (3,) float array [m] given in the frame of link ``link`` (a valid index), in
        the base frame."""
        try:  # (the checks only when it fails: this runs every tick)
            frame = self._frames.get(link)
            if frame is not None:
                return frame[0] @ local + frame[1]
            if link < 0:  # (Pinocchio's vector would count from its end)
                raise IndexError(link)
            self._kinematics()
            return self.robot.data.oMi[link].act(local)  # one call: no frame taken out for it
        except (TypeError, ValueError, IndexError):
            return self.link_point(self._index(link), vector(local, 3, "point"))

    def link_point_jacobian(self, link: int, local: Array) -> Array:
        """``point_jacobian`` of a point (3,) float array [m] given in the frame of link ``link``
        (Pinocchio's frame Jacobian at the point's placement on the link)."""
        robot = self.robot
        try:  # (the checks only when it fails: this runs every tick)
            if link < 0:
                raise IndexError(link)
            self._kinematics()
            robot._placement.translation = local
            return pin.getFrameJacobian(robot.pin, robot.data, link, robot._placement,
                                        pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        except (TypeError, ValueError, IndexError, OverflowError):
            return self.link_point_jacobian(self._index(link), vector(local, 3, "point"))


def lever_jacobian(J: Array, lever: Array) -> Array:
    """Eq. (3): the linear Jacobian J_v - S(l) J_w (..., 3, n) of points at levers l (..., 3)
    [m] from the origin of a frame with geometric Jacobian J (..., 6, n), broadcast over the
    leading axes (one frame and many points, or one point per configuration); the cross
    product written out (np.cross costs more than all the rest)."""
    lx, ly, lz = lever[..., 0, None], lever[..., 1, None], lever[..., 2, None]
    wx, wy, wz = J[..., 3, :], J[..., 4, :], J[..., 5, :]
    out = np.empty((*np.broadcast_shapes(lever.shape[:-1], J.shape[:-2]), 3, J.shape[-1]))
    out[..., 0, :] = J[..., 0, :] - (ly * wz - lz * wy)
    out[..., 1, :] = J[..., 1, :] - (lz * wx - lx * wz)
    out[..., 2, :] = J[..., 2, :] - (lx * wy - ly * wx)
    return out


_LOWER: dict[int, tuple[NDArray[np.intp], NDArray[np.intp]]] = {}


def _lower_indices(n: int) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """Indices of the strict lower triangle of an (n, n) matrix (cached)."""
    if n not in _LOWER:
        _LOWER[n] = np.tril_indices(n, -1)
    return _LOWER[n]
