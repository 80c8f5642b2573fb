"""JointState messages -> joint samples by name -> the sensor -> the result messages.

One adapter for recorded bags and the live node: messages are read by attribute (rosbags'
and rclpy's classes both have ``header.stamp.sec``, ``name``, ``position``, ...) and built
through a factory ``make(msgtype, **fields)``, so nothing here needs ROS.

Topics out, stamped with the input's time, coordinates in the base link's frame, SI units:

- ``/vfsensor/residual`` (sensor_msgs/msg/JointState): effort = the residual r [Nm], by joint name;
- ``/vfsensor/detection`` (diagnostic_msgs/msg/DiagnosticArray): level 0 none, 1 intentional,
  2 collision; values contact, link (1-based, empty without contact), kind, valid;
- ``/vfsensor/contact_K/wrench`` (geometry_msgs/msg/WrenchStamped): contact K's force [N];
- ``/vfsensor/contact_K/point`` (geometry_msgs/msg/PointStamped): contact K's point [m];
- ``/vfsensor/contact_K/force_std`` (geometry_msgs/msg/Vector3Stamped): std of each force component [N];
- ``/vfsensor/contacts`` (visualization_msgs/msg/MarkerArray): DELETEALL, then an arrow per contact
  ending at its point, along the force, ``force_scale`` [m/N] long per newton (and, when the
  contact has a ``spread`` [m], a translucent sphere of that radius at the point);
- ``/robot_description`` (std_msgs/msg/String): the URDF, once at the start (latched), its
  meshes as ``file://`` URIs of the files they resolve to on the machine that wrote it;
- ``/tf_static`` (tf2_msgs/msg/TFMessage): parent link -> child link of every URDF joint the
  model does not move (fixed joints, locked fingers), once at the start (latched);
- ``/tf`` (tf2_msgs/msg/TFMessage): parent link -> child link of every moving joint, at ``tf_rate``;
- ``/vfsensor/robot`` (foxglove_msgs/msg/SceneUpdate): the robot's visuals, once at the start
  (latched): an entity per link in the link's frame, its meshes embedded as binary glTF and
  its boxes, cylinders and spheres as primitives, so that a viewer draws the robot from the
  file alone, on any machine.
"""

from __future__ import annotations

import struct
import xml.etree.ElementTree as ET
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from vfsensor.errors import LogFormatError, ModelError
from vfsensor.model import RobotModel

Array = NDArray[np.float64]
Make = Callable[..., Any]
"""``make(msgtype, **fields) -> message``; fields left out take their default values."""
Output = tuple[str, str, Any]
"""(topic, message type, message)."""

RESIDUAL = "/vfsensor/residual"
DETECTION = "/vfsensor/detection"
CONTACTS = "/vfsensor/contacts"
ROBOT_DESCRIPTION = "/robot_description"
TF = "/tf"
TF_STATIC = "/tf_static"
SCENE = "/vfsensor/robot"
LATCHED = frozenset({ROBOT_DESCRIPTION, TF_STATIC, SCENE})
"""Topics published once, to be kept for late subscribers (transient-local durability)."""
KIND_LEVEL = {"none": 0, "intentional": 1, "collision": 2}
JOINT_STATE_TYPES = ("sensor_msgs/msg/JointState", "sensor_msgs/JointState")


def contact_topic(k: int, what: str) -> str:
    """The topic of contact ``k`` (1-based): ``what`` is wrench, point or force_std."""
    return f"/vfsensor/contact_{k}/{what}"


# ----------------------------------------------------------------------------------------
# Joint states in


@dataclass(frozen=True)
class JointSample:
    """One complete joint sample in the robot's joint order.

    Attributes:
        stamp: time [ns]; q: (n,) [rad]; dq: (n,) [rad/s] or None; tau: (n,) [Nm];
        index: the index (from 0, in arrival order) of the message that completed it.
    """

    stamp: int
    q: Array
    dq: Array | None
    tau: Array
    index: int = -1


Fault = Callable[[str, int, str], None]
"""``on_fault(kind, message index, text)``: kind "joint" (a message lacking joints of the
robot that no other message completes) or "repeat" (a joint given twice for one stamp)."""


class JointStateMerger:
    """JointState messages -> complete samples of the robot's joints, matched by name.

    Joints may come in any order; joints the robot does not have (a gripper) are ignored.
    Values are not checked here (``iter_bag`` checks them as a table's, the sensor checks a
    live sample). Messages that split the joints across publishers are merged when their
    stamps agree (within ``tolerance`` [s]). A message that lacks joints no other message
    completes before a later sample does, or that repeats a joint for a stamp, is a fault:
    passed to ``on_fault`` (which may raise), or without one counted in ``skipped``.

    Args:
        joint_names: the robot's joint names, in chain order.
        where: what to name in error messages (a file and topic).
        tolerance: largest stamp difference [s] of two parts of one sample.
        max_pending: incomplete stamps kept at once (memory stays bounded).
        on_fault: called for each fault, as ``on_fault(kind, index, text)``.
        ordered: skip (counting in ``skipped``) a sample not later than the last one, as a
            live sensor must; False passes every sample on, for the reader to check and name.
    """

    def __init__(self, joint_names: Sequence[str], where: str = "/joint_states", tolerance: float = 0.0,
                 max_pending: int = 64, on_fault: Fault | None = None, ordered: bool = True) -> None:
        self.joint_names = list(joint_names)
        self.n = len(self.joint_names)
        self.where = where
        self.tolerance = int(round(tolerance * 1e9))
        self.max_pending = max_pending
        self.on_fault = on_fault
        self.ordered = ordered
        self.skipped = 0
        self.emitted = 0
        self.merged = 0  # samples made of several messages: the publishers split the joints
        self.messages = 0  # messages seen (the next one's index)
        self.truncated = 0  # parts left incomplete at the end of a split recording
        self.use_dq: bool | None = None  # decided by the first complete sample
        self._index = {name: j for j, name in enumerate(self.joint_names)}
        self._plans: dict[tuple[str, ...], tuple[np.ndarray, np.ndarray, np.ndarray | None]] = {}
        self._pending: dict[int, list[Any]] = {}  # stamp -> [q, dq, tau, have, dq_ok, first message index]
        self._seen = np.zeros(self.n, dtype=bool)
        self._names_seen: set[str] = set()
        self._last = -(2**63)

    def _plan(self, names: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """(message indices, robot indices) of the robot's joints in a message, and when it
        has all of them, their message indices in chain order."""
        plan = self._plans.get(names)
        if plan is None:
            if len(set(names)) != len(names):
                raise LogFormatError(f"{self.where}: a JointState names a joint twice: {list(names)}")
            pairs = [(i, self._index[nm]) for i, nm in enumerate(names) if nm in self._index]
            src, dst = np.array([p[0] for p in pairs], dtype=int), np.array([p[1] for p in pairs], dtype=int)
            order = None
            if dst.size == self.n:
                order = np.empty(self.n, dtype=int)
                order[dst] = src
            plan = self._plans[names] = (src, dst, order)
            self._names_seen.update(names)
        return plan

    def _fault(self, kind: str, index: int, text: str) -> None:
        self.skipped += 1
        if self.on_fault is not None:
            self.on_fault(kind, index, text)

    def add(self, msg: Any, receive_stamp: int = 0) -> list[JointSample]:
        """Take one JointState (header stamp, or ``receive_stamp`` [ns] when the stamp is
        zero); return the samples it completes (none, or one)."""
        index = self.messages
        self.messages += 1
        names = tuple(msg.name)
        src, dst, order = self._plan(names)
        if src.size == 0:
            return []  # only joints the robot does not have
        stamp = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
        if stamp == 0:
            stamp = int(receive_stamp)
        m = len(names)
        position, velocity, effort = (np.asarray(v, dtype=float) for v in (msg.position, msg.velocity, msg.effort))
        if position.size != m:
            raise LogFormatError(f"{self.where}: message {index} (t = {stamp * 1e-9:.9f} s) has {position.size} "
                                 f"positions for {m} joint names")
        if effort.size != m:
            raise LogFormatError(
                f"{self.where}: message {index} (t = {stamp * 1e-9:.9f} s) has no effort for its joints "
                f"({effort.size} values for {m} names): vfsensor needs the torque the drives apply [Nm]; "
                "record the drivers' effort field")
        has_dq = velocity.size == m
        self._seen[dst] = True
        if order is not None:  # the usual case: one message carries every joint
            if self._pending:
                self._expire(stamp - self.tolerance)
            return self._emit(stamp, position[order], velocity[order] if has_dq else None, effort[order], index)
        key = self._group(stamp, dst)
        part = self._pending.get(key)
        if part is None:
            part = [np.zeros(self.n), np.zeros(self.n), np.zeros(self.n), np.zeros(self.n, dtype=bool), True, index]
            self._pending[key] = part
            if len(self._pending) > self.max_pending:
                self._overflow()
        q, dq, tau, have, dq_ok, _ = part
        if have[dst].any():
            twice = [self.joint_names[j] for j in dst[have[dst]]]
            self._fault("repeat", index, f"message {index} (t = {stamp * 1e-9:.9f} s) gives joint(s) "
                                         f"{', '.join(twice)} again for the sample at t = {key * 1e-9:.9f} s")
            return []
        q[dst], tau[dst] = position[src], effort[src]
        if has_dq:
            dq[dst] = velocity[src]
        part[4] = dq_ok and has_dq
        have[dst] = True
        if not have.all():
            return []
        del self._pending[key]
        self._expire(key)
        self.merged += 1
        return self._emit(key, q, dq if part[4] else None, tau, index)

    def _group(self, stamp: int, dst: np.ndarray) -> int:
        """The pending stamp this part belongs to (its own stamp when none matches)."""
        if self.tolerance == 0 or stamp in self._pending:
            return stamp
        for key, part in self._pending.items():
            if abs(key - stamp) <= self.tolerance and not part[3][dst].any():
                return key
        return stamp

    def _lacking(self, key: int, part: list[Any], why: str) -> None:
        missing = [nm for nm, h in zip(self.joint_names, part[3]) if not h]
        self._fault("joint", part[5], f"message {part[5]} (t = {key * 1e-9:.9f} s) lacks joint(s) "
                                      f"{', '.join(missing)} of the robot, {why}")

    def _expire(self, before: int) -> None:
        """Incomplete samples stamped before ``before`` [ns], now that a later one is
        complete: no message completed them in time."""
        for key in sorted(k for k in self._pending if k < before):
            self._lacking(key, self._pending.pop(key), "and no message at that stamp gives them")

    def _overflow(self) -> None:
        """Too many incomplete stamps: a joint is missing, or the parts never line up."""
        if not self._seen.all() and self.emitted == 0:
            raise self.missing_error()
        key = min(self._pending)
        self._lacking(key, self._pending.pop(key), f"and {self.max_pending} later stamps came before they did")

    def _emit(self, stamp: int, q: Array, dq: Array | None, tau: Array, index: int) -> list[JointSample]:
        """A complete sample (unless ``ordered`` and it is not later than the last one)."""
        if self.ordered and stamp <= self._last:
            self.skipped += 1
            return []
        if self.use_dq is None:
            self.use_dq = dq is not None
        elif self.use_dq and dq is None:
            raise LogFormatError(f"{self.where}: joint velocities stop at message {index} (t = {stamp * 1e-9:.9f} "
                                 "s); a recording must give them for every sample or for none")
        self._last = max(self._last, stamp)
        self.emitted += 1
        return [JointSample(stamp, q.copy(), dq.copy() if self.use_dq and dq is not None else None, tau.copy(),
                            index)]

    def missing_error(self) -> LogFormatError:
        """The error naming the robot's joints that no message gave."""
        missing = [nm for nm, seen in zip(self.joint_names, self._seen) if not seen]
        present = sorted(self._names_seen)
        return LogFormatError(f"{self.where}: no JointState gives joint(s) {', '.join(missing)} of the robot "
                              f"(joints present: {', '.join(present) or 'none'})")

    def finish(self) -> None:
        """At the end of the input: raise when no sample could be formed; incomplete parts
        left are faults, except in a recording whose publishers split the joints (it may
        stop between their messages: those are counted in ``truncated``)."""
        if not self.emitted:
            if not self._seen.all():
                raise self.missing_error()
            raise LogFormatError(f"{self.where}: the joints come in separate messages whose stamps never agree; "
                                 "no complete sample (allow a stamp tolerance)")
        for key in sorted(self._pending):
            part = self._pending.pop(key)
            if self.merged:
                self.truncated += 1
            else:
                self._lacking(key, part, "and the recording ends")



# ----------------------------------------------------------------------------------------
# Kinematics for /tf, as robot_state_publisher does it: from the URDF's joints.


@dataclass(frozen=True)
class JointChain:
    """The robot's movable URDF joints: parent and child link names, origins and axes.

    Attributes:
        parents, children: link names per joint (chain order).
        origins: (n, 4, 4) joint origin in the parent link frame; axes: (n, 3) unit axes.
    """

    parents: list[str]
    children: list[str]
    origins: Array
    axes: Array

    @classmethod
    def from_urdf(cls, urdf_text: str, joint_names: Sequence[str]) -> JointChain:
        try:
            root = ET.fromstring(urdf_text)
        except ET.ParseError as exc:
            raise ModelError(f"cannot parse the URDF text: {exc}") from exc
        joints = {j.get("name"): j for j in root.findall("joint")}  # (a <transmission> names joints too)
        parents, children, origins, axes = [], [], [], []
        for name in joint_names:
            j = joints.get(name)
            if j is None:
                raise ModelError(f"the URDF has no joint {name!r} (joints: {', '.join(map(str, joints))})")
            parent, child = j.find("parent"), j.find("child")
            if parent is None or child is None:
                raise ModelError(f"URDF joint {name!r} lacks its parent or child link")
            T = np.eye(4)
            T[:3, 3] = _triple(j.find("origin"), "xyz", "0 0 0")
            # URDF rpy: fixed-axis roll, pitch, yaw
            T[:3, :3] = Rotation.from_euler("xyz", _triple(j.find("origin"), "rpy", "0 0 0")).as_matrix()
            axis = _triple(j.find("axis"), "xyz", "1 0 0")
            parents.append(str(parent.get("link")))
            children.append(str(child.get("link")))
            origins.append(T)
            axes.append(axis / np.linalg.norm(axis))
        return cls(parents, children, np.array(origins), np.array(axes))

    def transforms(self, q: Array) -> tuple[Array, Array]:
        """Child link frames in their parent link frames at q [rad]: translations (n, 3) [m]
        and quaternions (n, 4), (x, y, z, w)."""
        R = self.origins[:, :3, :3] @ Rotation.from_rotvec(self.axes * np.asarray(q)[:, None]).as_matrix()
        return self.origins[:, :3, 3].copy(), Rotation.from_matrix(R).as_quat()


def _triple(element: ET.Element | None, attribute: str, default: str) -> Array:
    """Three numbers from a URDF attribute (``default`` when the element or attribute is absent)."""
    text = (element.get(attribute) if element is not None else None) or default
    try:
        values = np.array([float(v) for v in text.split()])
    except ValueError:
        values = np.zeros(0)
    if values.shape != (3,):
        raise ModelError(f"URDF {attribute}={text!r} must be three numbers")
    return values


def _origin(element: ET.Element | None) -> Array:
    """The 4x4 transform of a URDF ``<origin xyz rpy>`` (identity without one)."""
    T = np.eye(4)
    T[:3, 3] = _triple(element, "xyz", "0 0 0")
    T[:3, :3] = Rotation.from_euler("xyz", _triple(element, "rpy", "0 0 0")).as_matrix()  # fixed-axis r, p, y
    return T


# ----------------------------------------------------------------------------------------
# The robot as a viewer draws it, from the result alone: /tf_static and the meshes embedded


FOXGLOVE_MSGS = {
    # foxglove_msgs (ROS 2) as github.com/foxglove/schemas defines them: the names and fields
    # Foxglove recognizes; written into the bag with each message's schema.
    "Color": "float64 r\nfloat64 g\nfloat64 b\nfloat64 a\n",
    "KeyValuePair": "string key\nstring value\n",
    "ArrowPrimitive": "geometry_msgs/Pose pose\nfloat64 shaft_length\nfloat64 shaft_diameter\nfloat64 head_length\n"
                      "float64 head_diameter\nfoxglove_msgs/Color color\n",
    "CubePrimitive": "geometry_msgs/Pose pose\ngeometry_msgs/Vector3 size\nfoxglove_msgs/Color color\n",
    "SpherePrimitive": "geometry_msgs/Pose pose\ngeometry_msgs/Vector3 size\nfoxglove_msgs/Color color\n",
    "CylinderPrimitive": "geometry_msgs/Pose pose\ngeometry_msgs/Vector3 size\nfloat64 bottom_scale\n"
                         "float64 top_scale\nfoxglove_msgs/Color color\n",
    "LinePrimitive": "uint8 LINE_STRIP=0\nuint8 LINE_LOOP=1\nuint8 LINE_LIST=2\nuint8 type\ngeometry_msgs/Pose pose\n"
                     "float64 thickness\nbool scale_invariant\ngeometry_msgs/Point[] points\n"
                     "foxglove_msgs/Color color\nfoxglove_msgs/Color[] colors\nuint32[] indices\n",
    "TriangleListPrimitive": "geometry_msgs/Pose pose\ngeometry_msgs/Point[] points\nfoxglove_msgs/Color color\n"
                             "foxglove_msgs/Color[] colors\nuint32[] indices\n",
    "TextPrimitive": "geometry_msgs/Pose pose\nbool billboard\nfloat64 font_size\nbool scale_invariant\n"
                     "foxglove_msgs/Color color\nstring text\n",
    "ModelPrimitive": "geometry_msgs/Pose pose\ngeometry_msgs/Vector3 scale\nfoxglove_msgs/Color color\n"
                      "bool override_color\nstring url\nstring media_type\nuint8[] data\n",
    "SceneEntity": "builtin_interfaces/Time timestamp\nstring frame_id\nstring id\n"
                   "builtin_interfaces/Duration lifetime\nbool frame_locked\nfoxglove_msgs/KeyValuePair[] metadata\n"
                   "foxglove_msgs/ArrowPrimitive[] arrows\n"
                   "foxglove_msgs/CubePrimitive[] cubes\nfoxglove_msgs/SpherePrimitive[] spheres\n"
                   "foxglove_msgs/CylinderPrimitive[] cylinders\nfoxglove_msgs/LinePrimitive[] lines\n"
                   "foxglove_msgs/TriangleListPrimitive[] triangles\nfoxglove_msgs/TextPrimitive[] texts\n"
                   "foxglove_msgs/ModelPrimitive[] models\n",
    "SceneEntityDeletion": "builtin_interfaces/Time timestamp\nuint8 MATCHING_ID=0\nuint8 ALL=1\nuint8 type\n"
                           "string id\n",
    "SceneUpdate": "foxglove_msgs/SceneEntityDeletion[] deletions\nfoxglove_msgs/SceneEntity[] entities\n",
}
GLB_MEDIA_TYPE = "model/gltf-binary"
DEFAULT_RGBA = (0.88, 0.88, 0.9, 1.0)  # a link without a URDF material
# glTF is y-up, and Foxglove turns a glTF scene +90 deg about x into its z-up frame (as three.js
# loads it): a root node turned -90 deg about x keeps the vertices in the URDF's own axes.
_GLTF_ROOT = (-np.sqrt(0.5), 0.0, 0.0, np.sqrt(0.5))  # quaternion (x, y, z, w)


@dataclass
class Visual:
    """One ``<visual>`` of a URDF link.

    Attributes:
        link: the link's name; origin: (4, 4) the shape in the link frame [m];
        kind: "mesh", "box", "cylinder" or "sphere";
        size: (3,) [m]: the box's sides, the cylinder's diameter, diameter and length, the sphere's diameter;
        rgba: its colour (0..1); path: the mesh file (None for a primitive); scale: (3,) the mesh's scale.
    """

    link: str
    origin: Array
    kind: str
    size: Array
    rgba: tuple[float, float, float, float]
    path: Path | None = None
    scale: Array | None = None


def self_contained_urdf(robot: RobotModel, urdf_text: str | None = None) -> tuple[str, list[str]]:
    """The URDF as a result file carries it: every mesh as a ``file://`` URI of the absolute
    path it resolves to on this machine (``package://`` URIs resolve only inside a ROS
    workspace or with a viewer's package settings); a visual or collision whose mesh is found
    nowhere is left out. Returns the text and the meshes left out (as the URDF names them).

    Args:
        robot: whose URDF (its file, xacro expanded, unless ``urdf_text``) and package folders.
        urdf_text: a URDF text to use instead (its relative paths from the robot's file's folder).
    """
    import copy

    from vfsensor.robots import description

    if urdf_text is None:  # the tree the model was built from: xacro expanded, meshes found as it found them
        root = copy.deepcopy(robot._root)
    else:
        try:
            root = ET.fromstring(urdf_text)
        except ET.ParseError as exc:
            raise ModelError(f"cannot parse the URDF text: {exc}") from exc
    folders = description.search_folders(Path(robot.urdf_path))
    dropped = []
    for link in root.iter("link"):
        for kind in ("visual", "collision"):
            for element in list(link.findall(kind)):
                mesh = element.find("geometry/mesh")
                if mesh is None:
                    continue
                found = description.resolve_uri(mesh.get("filename", ""), Path(robot.urdf_path), folders)
                if found is None:
                    dropped.append(mesh.get("filename", ""))
                    link.remove(element)
                else:
                    mesh.set("filename", found.resolve().as_uri())
    return ET.tostring(root, encoding="unicode"), dropped


def visuals(urdf_text: str) -> list[Visual]:
    """The visuals of a URDF (as ``self_contained_urdf`` writes it: meshes as file:// URIs or
    absolute paths), with their colours (a link's own material, or one named at the top)."""
    root = ET.fromstring(urdf_text)
    named = {m.get("name"): m.find("color") for m in root.findall("material")}
    out = []
    for link in root.iter("link"):
        for v in link.findall("visual"):
            geometry = v.find("geometry")
            shape = geometry[0] if geometry is not None and len(geometry) else None
            if shape is None:
                continue
            material = v.find("material")
            color = None
            if material is not None:
                color = material.find("color")
                if color is None:
                    color = named.get(material.get("name"))
            rgba = DEFAULT_RGBA
            if color is not None:
                values = [float(c) for c in (color.get("rgba") or "").split()]
                rgba = (values[0], values[1], values[2], values[3]) if len(values) == 4 else DEFAULT_RGBA
            origin, name = _origin(v.find("origin")), str(link.get("name"))
            if shape.tag == "mesh":
                uri = shape.get("filename", "")
                path = Path(uri[len("file://"):] if uri.startswith("file://") else uri)
                scale = np.array([float(s) for s in (shape.get("scale") or "1 1 1").split()])
                out.append(Visual(name, origin, "mesh", np.zeros(3), rgba, path, scale))
            elif shape.tag == "box":
                out.append(Visual(name, origin, "box", _triple(shape, "size", "0 0 0"), rgba))
            elif shape.tag == "cylinder":
                d, length = 2 * float(shape.get("radius", 0)), float(shape.get("length", 0))
                out.append(Visual(name, origin, "cylinder", np.array([d, d, length]), rgba))
            elif shape.tag == "sphere":
                out.append(Visual(name, origin, "sphere", np.full(3, 2 * float(shape.get("radius", 0))), rgba))
    return out


def static_transforms(urdf_text: str, robot: RobotModel) -> list[tuple[str, str, Array]]:
    """The URDF joints that do not move in the sensor's model, as (parent link, child link,
    4x4 child in parent): fixed joints, and joints the model locks (a Panda's fingers), at
    their locked position. /tf_static carries them, as robot_state_publisher does."""
    root = ET.fromstring(urdf_text)
    moving = set(robot.joint_names)
    out = []
    for j in root.findall("joint"):
        name, kind = j.get("name"), j.get("type")
        parent, child = j.find("parent"), j.find("child")
        if name in moving or parent is None or child is None or kind in ("floating", "planar"):
            continue
        T = _origin(j.find("origin"))
        value = robot.locked.get(str(name), 0.0) if kind != "fixed" else 0.0
        if value:
            axis = _triple(j.find("axis"), "xyz", "1 0 0")
            axis = axis / np.linalg.norm(axis)
            M = np.eye(4)
            if kind == "prismatic":
                M[:3, 3] = axis * value
            else:  # revolute, continuous
                M[:3, :3] = Rotation.from_rotvec(axis * value).as_matrix()
            T = T @ M
        out.append((str(parent.get("link")), str(child.get("link")), T))
    return out


def glb(vertices: Any, faces: Any, rgba: tuple[float, float, float, float]) -> bytes:
    """A binary glTF 2.0 file of one triangle mesh in one colour: vertices (V, 3) [m] in the
    URDF link's axes, faces (F, 3) vertex indices. (glTF is what Foxglove's ModelPrimitive
    reads whatever the viewer's settings: STL and OBJ take an "up axis" setting.)"""
    import json

    v = np.ascontiguousarray(vertices, dtype="<f4").reshape(-1, 3)
    f = np.ascontiguousarray(faces, dtype="<u4").reshape(-1, 3)
    blob = v.tobytes() + f.tobytes()
    material: dict[str, Any] = {"pbrMetallicRoughness": {"baseColorFactor": [float(c) for c in rgba],
                                                         "metallicFactor": 0.0, "roughnessFactor": 0.8},
                                "doubleSided": True}
    if rgba[3] < 1:
        material["alphaMode"] = "BLEND"
    doc = {
        "asset": {"version": "2.0", "generator": "vfsensor"},
        "scene": 0, "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0, "rotation": list(_GLTF_ROOT)}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1, "material": 0, "mode": 4}]}],
        "materials": [material],
        "buffers": [{"byteLength": len(blob)}],
        "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": v.nbytes, "target": 34962},
                        {"buffer": 0, "byteOffset": v.nbytes, "byteLength": f.nbytes, "target": 34963}],
        "accessors": [{"bufferView": 0, "componentType": 5126, "count": len(v), "type": "VEC3",
                       "min": v.min(axis=0).tolist() if len(v) else [0, 0, 0],
                       "max": v.max(axis=0).tolist() if len(v) else [0, 0, 0]},
                      {"bufferView": 1, "componentType": 5125, "count": f.size, "type": "SCALAR"}],
    }
    text = json.dumps(doc, separators=(",", ":")).encode()
    text += b" " * (-len(text) % 4)
    blob += b"\0" * (-len(blob) % 4)
    chunks = struct.pack("<II", len(text), 0x4E4F534A) + text + struct.pack("<II", len(blob), 0x004E4942) + blob
    return struct.pack("<III", 0x46546C67, 2, 12 + len(chunks)) + chunks


def read_glb(data: bytes) -> tuple[Array, NDArray[np.int64], tuple[float, ...]]:
    """The triangles of a binary glTF as a z-up viewer places them: vertices (V, 3) [m]
    (each node's transform applied, then glTF's y-up turned to z-up as Foxglove does),
    faces (F, 3), and the first material's colour. For the files ``glb`` writes (one buffer,
    float positions, integer indices; node matrices and TRS)."""
    import json

    data = bytes(data)
    magic, version, length = struct.unpack_from("<III", data, 0)
    if magic != 0x46546C67 or version != 2 or length != len(data):
        raise LogFormatError(f"not a binary glTF 2.0 model ({len(data)} bytes)")
    pos, doc, blob = 12, None, b""
    while pos < length:
        size, kind = struct.unpack_from("<II", data, pos)
        body = data[pos + 8:pos + 8 + size]
        if kind == 0x4E4F534A:
            doc = json.loads(body)
        elif kind == 0x004E4942:
            blob = body
        pos += 8 + size
    if doc is None:
        raise LogFormatError("a binary glTF without its JSON chunk")
    types = {5126: "<f4", 5125: "<u4", 5123: "<u2", 5121: "u1"}
    widths = {"SCALAR": 1, "VEC3": 3}

    def accessor(i: int) -> Any:
        a = doc["accessors"][i]
        view = doc["bufferViews"][a["bufferView"]]
        start = view.get("byteOffset", 0) + a.get("byteOffset", 0)
        return np.frombuffer(blob, types[a["componentType"]], a["count"] * widths[a["type"]], start).reshape(
            a["count"], widths[a["type"]])

    up = np.eye(4)
    up[:3, :3] = Rotation.from_euler("x", 90, degrees=True).as_matrix()  # y-up -> z-up
    vertices: list[Array] = []
    faces: list[NDArray[np.int64]] = []
    for node in doc.get("nodes", []):
        if "mesh" not in node:
            continue
        T = np.eye(4)
        if "matrix" in node:
            T = np.array(node["matrix"], dtype=float).reshape(4, 4).T  # (column-major)
        else:
            R = Rotation.from_quat(node.get("rotation", [0, 0, 0, 1])).as_matrix()
            T[:3, :3] = R * np.asarray(node.get("scale", [1, 1, 1]), dtype=float)
            T[:3, 3] = node.get("translation", [0, 0, 0])
        T = up @ T
        for p in doc["meshes"][node["mesh"]]["primitives"]:
            v = accessor(p["attributes"]["POSITION"]).astype(float)
            f = accessor(p["indices"]).reshape(-1, 3).astype(np.int64)
            faces.append(f + sum(int(len(x)) for x in vertices))
            vertices.append(v @ T[:3, :3].T + T[:3, 3])
    rgba = tuple(doc.get("materials", [{}])[0].get("pbrMetallicRoughness", {}).get("baseColorFactor", DEFAULT_RGBA))
    return np.concatenate(vertices), np.concatenate(faces), rgba


def mesh_triangles(path: Path, scale: Any) -> tuple[Array, NDArray[np.int64]]:
    """A mesh file's triangles, read as Pinocchio reads them (coal, through assimp: DAE, STL,
    OBJ, ...): vertices (V, 3) [m] scaled, faces (F, 3)."""
    import coal

    try:
        mesh = coal.MeshLoader().load(str(path), np.asarray(scale, dtype=float))
    except (RuntimeError, ValueError) as exc:
        raise ModelError(f"cannot read mesh {path}: {str(exc).splitlines()[0] if str(exc) else exc}") from None
    vertices = np.array(mesh.vertices(), dtype=float).reshape(-1, 3)
    faces = np.array([[t[0], t[1], t[2]] for t in (mesh.tri_indices(k) for k in range(mesh.num_tris))],
                     dtype=np.int64).reshape(-1, 3)
    return vertices, faces


# ----------------------------------------------------------------------------------------
# Results out


def stamp_ns(t: float) -> int:
    """A time [s] as integer nanoseconds."""
    return int(round(float(t) * 1e9))


def seconds(stamp: Any) -> Any:
    """Integer nanoseconds (scalar or array) as seconds, correctly rounded: a stamp written as
    a decimal in a CSV reads back as the same float, so every path sees the same times."""
    return stamp / 1e9


class OutputMessages:
    """The result topics of a run, tick by tick: what BagWriter writes and the node publishes.

    Args:
        robot: the sensor's robot.
        make: the message factory (rosbags or rclpy classes).
        urdf_text: the URDF for ``/robot_description`` and ``/tf`` (default: the robot's file).
        tf_rate: rate [Hz] of ``/tf`` and ``/vfsensor/contacts`` (also sent when the number of
            contacts changes), so that files stay small.
        force_scale: arrow length per force [m/N].
        scene: publish ``/vfsensor/robot`` (needs the foxglove_msgs types).
    """

    def __init__(self, robot: RobotModel, make: Make, urdf_text: str | None = None, tf_rate: float = 50.0,
                 force_scale: float = 0.01, scene: bool = True) -> None:
        self.robot, self.make = robot, make
        self.urdf_text, self.dropped = self_contained_urdf(robot, urdf_text)
        self.chain = JointChain.from_urdf(self.urdf_text, robot.joint_names)
        self.base = robot.link_names[0]
        self._static = static_transforms(self.urdf_text, robot)
        self.scene = scene
        self.period = 1e9 / tf_rate if tf_rate > 0 else 0.0
        self.force_scale = force_scale
        self._next_view = -(2**63)
        self._shown = -1  # contacts shown by the last marker array
        self._started = False

    def _header(self, ns: int, frame_id: str | None = None) -> Any:
        m = self.make
        return m("std_msgs/msg/Header", stamp=m("builtin_interfaces/msg/Time", sec=ns // 1_000_000_000,
                                                nanosec=ns % 1_000_000_000),
                 frame_id=self.base if frame_id is None else frame_id)

    def _vector(self, msgtype: str, v: Any) -> Any:
        return self.make(msgtype, x=float(v[0]), y=float(v[1]), z=float(v[2]))

    def tick(self, estimate: Any) -> list[Output]:
        """The messages of one sensor tick: an ``Estimate``, or anything with ``t`` [s] and
        ``residual`` (n,) [Nm] (``detection``, ``contacts`` and ``state`` are optional: a
        residual-only run writes the residual and, with a state, /tf)."""
        m, ns = self.make, stamp_ns(estimate.t)
        contacts = getattr(estimate, "contacts", None) or []
        out: list[Output] = []
        if not self._started:
            out.append((ROBOT_DESCRIPTION, "std_msgs/msg/String", m("std_msgs/msg/String", data=self.urdf_text)))
            out.append((TF_STATIC, "tf2_msgs/msg/TFMessage", self._transforms(self._static, ns)))
            if self.scene:
                out.append((SCENE, "foxglove_msgs/msg/SceneUpdate", self._scene(ns)))
            self._started = True
        out.append((RESIDUAL, "sensor_msgs/msg/JointState",
                    m("sensor_msgs/msg/JointState", header=self._header(ns, ""), name=list(self.robot.joint_names),
                      effort=np.asarray(estimate.residual, dtype=float))))
        if getattr(estimate, "detection", None) is not None:
            out.append((DETECTION, "diagnostic_msgs/msg/DiagnosticArray", self._detection(estimate, ns)))
        for k, c in enumerate(contacts, start=1):
            header = self._header(ns)
            moment = np.zeros(3) if getattr(c, "moment", None) is None else c.moment  # about the point
            wrench = m("geometry_msgs/msg/Wrench", force=self._vector("geometry_msgs/msg/Vector3", c.force),
                       torque=self._vector("geometry_msgs/msg/Vector3", moment))
            out.append((contact_topic(k, "wrench"), "geometry_msgs/msg/WrenchStamped",
                        m("geometry_msgs/msg/WrenchStamped", header=header, wrench=wrench)))
            out.append((contact_topic(k, "point"), "geometry_msgs/msg/PointStamped",
                        m("geometry_msgs/msg/PointStamped", header=header,
                          point=self._vector("geometry_msgs/msg/Point", c.point))))
            out.append((contact_topic(k, "force_std"), "geometry_msgs/msg/Vector3Stamped",
                        m("geometry_msgs/msg/Vector3Stamped", header=header,
                          vector=self._vector("geometry_msgs/msg/Vector3", c.force_std))))
        if ns >= self._next_view or len(contacts) != self._shown:
            if hasattr(estimate, "contacts"):
                out.append((CONTACTS, "visualization_msgs/msg/MarkerArray", self._markers(contacts, ns)))
            self._shown = len(contacts)
            state = getattr(estimate, "state", None)
            if state is not None:
                out.append((TF, "tf2_msgs/msg/TFMessage", self._tf(state.q, ns)))
            self._next_view = ns + int(self.period)
        return out

    def _detection(self, estimate: Any, ns: int) -> Any:
        m, d = self.make, estimate.detection
        values = {"contact": str(bool(d.contact)).lower(), "link": "" if d.link is None else str(int(d.link)),
                  "kind": d.kind, "valid": str(bool(getattr(estimate, "valid", True))).lower()}
        status = m("diagnostic_msgs/msg/DiagnosticStatus", level=KIND_LEVEL.get(d.kind, 0),
                   name="vfsensor/detection", message=d.kind, hardware_id=self.robot.name,
                   values=[m("diagnostic_msgs/msg/KeyValue", key=k, value=v) for k, v in values.items()])
        return m("diagnostic_msgs/msg/DiagnosticArray", header=self._header(ns), status=[status])

    def _markers(self, contacts: list[Any], ns: int) -> Any:
        """DELETEALL, then an arrow per contact ending at the point, along the force."""
        m = self.make
        markers = [m("visualization_msgs/msg/Marker", header=self._header(ns), ns="vfsensor", id=0, action=3)]
        for k, c in enumerate(contacts, start=1):
            point, force = np.asarray(c.point, dtype=float), np.asarray(c.force, dtype=float)
            color = (1.0, 0.1, 0.1) if c.kind == "collision" else (0.1, 0.8, 0.2)
            markers.append(m(
                "visualization_msgs/msg/Marker", header=self._header(ns), ns="vfsensor", id=k, type=0, action=0,
                pose=m("geometry_msgs/msg/Pose", position=self._vector("geometry_msgs/msg/Point", np.zeros(3)),
                       orientation=m("geometry_msgs/msg/Quaternion", x=0.0, y=0.0, z=0.0, w=1.0)),
                points=[self._vector("geometry_msgs/msg/Point", point - self.force_scale * force),
                        self._vector("geometry_msgs/msg/Point", point)],
                scale=self._vector("geometry_msgs/msg/Vector3", (0.012, 0.025, 0.04)),
                color=m("std_msgs/msg/ColorRGBA", r=color[0], g=color[1], b=color[2], a=1.0),
                text=f"{np.linalg.norm(force):.1f} N"))
            spread = float(getattr(c, "spread", 0.0) or 0.0)
            if spread > 0:  # how far along its line of action the point is uncertain [m]
                markers.append(m(
                    "visualization_msgs/msg/Marker", header=self._header(ns), ns="vfsensor/spread", id=k, type=2,
                    action=0, pose=m("geometry_msgs/msg/Pose", position=self._vector("geometry_msgs/msg/Point", point),
                                     orientation=m("geometry_msgs/msg/Quaternion", x=0.0, y=0.0, z=0.0, w=1.0)),
                    scale=self._vector("geometry_msgs/msg/Vector3", np.full(3, 2 * spread)),
                    color=m("std_msgs/msg/ColorRGBA", r=color[0], g=color[1], b=color[2], a=0.25)))
        return m("visualization_msgs/msg/MarkerArray", markers=markers)

    def _tf(self, q: Array, ns: int) -> Any:
        translations, quaternions = self.chain.transforms(q)
        T = np.tile(np.eye(4), (len(translations), 1, 1))
        T[:, :3, :3], T[:, :3, 3] = Rotation.from_quat(quaternions).as_matrix(), translations
        return self._transforms(list(zip(self.chain.parents, self.chain.children, T)), ns)

    def _transforms(self, edges: list[tuple[str, str, Array]], ns: int) -> Any:
        """A TFMessage of (parent, child, 4x4 child in parent) edges."""
        m = self.make
        return m("tf2_msgs/msg/TFMessage", transforms=[
            m("geometry_msgs/msg/TransformStamped", header=self._header(ns, parent), child_frame_id=child,
              transform=m("geometry_msgs/msg/Transform", rotation=self._quaternion(T),
                          translation=self._vector("geometry_msgs/msg/Vector3", T[:3, 3])))
            for parent, child, T in edges])

    def _quaternion(self, T: Array) -> Any:
        x, y, z, w = Rotation.from_matrix(T[:3, :3]).as_quat()
        return self.make("geometry_msgs/msg/Quaternion", x=float(x), y=float(y), z=float(z), w=float(w))

    def _pose(self, T: Array) -> Any:
        return self.make("geometry_msgs/msg/Pose", position=self._vector("geometry_msgs/msg/Point", T[:3, 3]),
                         orientation=self._quaternion(T))

    def _scene(self, ns: int) -> Any:
        """The robot's visuals: an entity per link, in its frame and following it (frame_locked),
        meshes as embedded binary glTF (each file read once), primitives as Foxglove's."""
        m = self.make
        models: dict[tuple[str, tuple[float, ...]], Any] = {}
        by_link: dict[str, dict[str, list[Any]]] = {}
        for v in visuals(self.urdf_text):
            shapes = by_link.setdefault(v.link, {"models": [], "cubes": [], "cylinders": [], "spheres": []})
            color = m("foxglove_msgs/msg/Color", r=v.rgba[0], g=v.rgba[1], b=v.rgba[2], a=v.rgba[3])
            pose = self._pose(v.origin)
            if v.kind == "mesh":
                assert v.path is not None and v.scale is not None
                key = (str(v.path), tuple(float(s) for s in v.scale))
                if key not in models:
                    models[key] = np.frombuffer(glb(*mesh_triangles(v.path, v.scale), v.rgba), dtype=np.uint8)
                shapes["models"].append(m("foxglove_msgs/msg/ModelPrimitive", pose=pose, color=color,
                                          scale=self._vector("geometry_msgs/msg/Vector3", np.ones(3)),
                                          media_type=GLB_MEDIA_TYPE, data=models[key]))
            else:
                size = self._vector("geometry_msgs/msg/Vector3", v.size)
                if v.kind == "cylinder":
                    shapes["cylinders"].append(m("foxglove_msgs/msg/CylinderPrimitive", pose=pose, size=size,
                                                 bottom_scale=1.0, top_scale=1.0, color=color))
                else:
                    shapes[f"{'cube' if v.kind == 'box' else 'sphere'}s"].append(
                        m(f"foxglove_msgs/msg/{'Cube' if v.kind == 'box' else 'Sphere'}Primitive", pose=pose,
                          size=size, color=color))
        stamp = self._header(ns).stamp
        entities = [m("foxglove_msgs/msg/SceneEntity", timestamp=stamp, frame_id=link, id=f"vfsensor/robot/{link}",
                      frame_locked=True, **shapes) for link, shapes in by_link.items()]
        return m("foxglove_msgs/msg/SceneUpdate", entities=entities)


class SensorAdapter:
    """JointState messages in, result messages out: the live node's and the bag path's loop.

    Args:
        sensor: a ``VirtualForceSensor``.
        make: the message factory.
        tolerance: stamp tolerance [s] when joints come in separate messages.
        kwargs: passed to ``OutputMessages`` (urdf_text, tf_rate, force_scale).
    """

    def __init__(self, sensor: Any, make: Make, where: str = "/joint_states", tolerance: float = 0.0,
                 **kwargs: Any) -> None:
        self.sensor = sensor
        self.merger = JointStateMerger(sensor.robot.joint_names, where, tolerance)
        self.outputs = OutputMessages(sensor.robot, make, **kwargs)

    def on_joint_state(self, msg: Any, receive_stamp: int = 0) -> list[Output]:
        """One JointState message -> the messages of the sensor ticks it completes."""
        out: list[Output] = []
        for s in self.merger.add(msg, receive_stamp):
            estimate = self.sensor.update(seconds(s.stamp), s.q, s.tau, s.dq)
            out.extend(self.outputs.tick(estimate))
        return out
