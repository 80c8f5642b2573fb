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
- ``/robot_description`` (std_msgs/msg/String): the URDF, once at the start (latched);
- ``/tf`` (tf2_msgs/msg/TFMessage): parent link -> child link of every joint, at ``tf_rate``.
"""

from __future__ import annotations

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
LATCHED = frozenset({ROBOT_DESCRIPTION})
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
    """

    def __init__(self, robot: RobotModel, make: Make, urdf_text: str | None = None, tf_rate: float = 50.0,
                 force_scale: float = 0.01) -> None:
        self.robot, self.make = robot, make
        self.urdf_text = urdf_text if urdf_text is not None else Path(robot.urdf_path).read_text()
        self.chain = JointChain.from_urdf(self.urdf_text, robot.joint_names)
        self.base = robot.link_names[0]
        self._fixed = _fixed_links(robot, self.base, self.chain)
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
        m = self.make
        translations, quaternions = self.chain.transforms(q)
        transforms = [
            m("geometry_msgs/msg/TransformStamped", header=self._header(ns, parent), child_frame_id=child,
              transform=m("geometry_msgs/msg/Transform",
                          translation=self._vector("geometry_msgs/msg/Vector3", p),
                          rotation=m("geometry_msgs/msg/Quaternion", x=float(r[0]), y=float(r[1]),
                                     z=float(r[2]), w=float(r[3]))))
            for parent, child, p, r in [*zip(self.chain.parents, self.chain.children, translations, quaternions),
                                        *self._fixed]]
        return m("tf2_msgs/msg/TFMessage", transforms=transforms)


def _fixed_links(robot: RobotModel, base: str, chain: JointChain) -> list[tuple[str, str, Array, Array]]:
    """The fixed transforms /tf needs besides the movable joints': from the base frame, or a
    joint's child link, to the next joint's parent link where the URDF has fixed joints
    between them (UR5's world -> base_link), as (parent, child, translation [m], quaternion
    x, y, z, w), from Pinocchio's frames (both links ride on the same joint)."""
    import pinocchio as pin

    out = []
    for i, parent in enumerate(chain.parents):
        before = base if i == 0 else chain.children[i - 1]
        if parent == before or not (robot.pin.existFrame(before) and robot.pin.existFrame(parent)):
            continue
        a, b = (robot.pin.frames[robot.pin.getFrameId(name)] for name in (before, parent))
        if a.parentJoint != b.parentJoint:
            continue
        T: pin.SE3 = a.placement.inverse() * b.placement
        out.append((before, parent, np.array(T.translation), Rotation.from_matrix(T.rotation).as_quat()))
    return out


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
