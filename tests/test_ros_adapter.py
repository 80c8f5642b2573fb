"""The ROS adapter the node and the bag path share: JointState by name -> samples, URDF
joint transforms against Pinocchio, and the node's message stream equal to a result bag's."""

from __future__ import annotations

import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from scipy.spatial.transform import Rotation

from vfsensor.errors import LogFormatError
from vfsensor.io.bag import TYPESTORE, BagWriter, iter_bag, rosbags_factory, write_joint_states
from vfsensor.model import RobotModel
from vfsensor.ros.adapter import JointChain, JointStateMerger, SensorAdapter
from vfsensor.ros.node import main as node_main
from vfsensor.sensor import VirtualForceSensor
from vfsensor.sim.scenarios import scenario

make = rosbags_factory()


def joint_state(stamp: int, names: list[str], q: list[float], dq: list[float] | None,
                tau: list[float] | None) -> object:
    """A rosbags JointState message (stamp [ns])."""
    header = make("std_msgs/msg/Header", stamp=make("builtin_interfaces/msg/Time", sec=stamp // 10**9,
                                                     nanosec=stamp % 10**9))
    return make("sensor_msgs/msg/JointState", header=header, name=names, position=np.array(q, dtype=float),
                velocity=np.array(dq or [], dtype=float), effort=np.array(tau or [], dtype=float))


def test_merger_matches_names_and_merges_parts() -> None:
    m = JointStateMerger(["a", "b", "c"], "test")
    (s,) = m.add(joint_state(10, ["c", "grip", "a", "b"], [3, 9, 1, 2], [30, 90, 10, 20], [-3, -9, -1, -2]))
    np.testing.assert_array_equal(s.q, [1, 2, 3])
    np.testing.assert_array_equal(s.dq, [10, 20, 30])  # type: ignore[arg-type]
    np.testing.assert_array_equal(s.tau, [-1, -2, -3])
    assert s.stamp == 10
    assert m.add(joint_state(10, ["a", "b", "c"], [1, 2, 3], [0, 0, 0], [0, 0, 0])) == []  # not later
    assert m.add(joint_state(20, ["grip"], [1], [1], [1])) == []  # nothing of the robot's
    assert m.add(joint_state(30, ["b"], [5], [0], [6])) == []
    assert m.add(joint_state(40, ["a", "c"], [4, 6], [0, 0], [0, 0])) == []  # another stamp: not merged
    (s,) = m.add(joint_state(30, ["c", "a"], [7, 8], [0, 0], [1, 2]))
    np.testing.assert_array_equal(s.q, [8, 5, 7])
    np.testing.assert_array_equal(s.tau, [2, 6, 1])
    assert m.skipped == 1
    # Within a tolerance, parts with different stamps make one sample, at the first stamp.
    m = JointStateMerger(["a", "b"], "test", tolerance=1e-6)
    assert m.add(joint_state(1000, ["a"], [1], None, [1])) == []
    (s,) = m.add(joint_state(1500, ["b"], [2], None, [2]))
    assert s.stamp == 1000 and s.dq is None
    with pytest.raises(LogFormatError, match="no effort"):
        m.add(joint_state(3000, ["a", "b"], [1, 2], None, None))


def test_merger_names_a_missing_joint_early() -> None:
    m = JointStateMerger(["a", "b", "c"], "test", max_pending=8)
    with pytest.raises(LogFormatError, match=r"joint\(s\) b of the robot \(joints present: a, c, grip\)"):
        for k in range(1, 20):
            m.add(joint_state(k, ["a", "c", "grip"], [0, 0, 0], None, [0, 0, 0]))


def test_joint_transforms_compose_to_pinocchio(robot: RobotModel) -> None:
    chain = JointChain.from_urdf(robot.urdf_path.read_text(), robot.joint_names)
    rng = np.random.default_rng(11)
    for _ in range(5):
        q = rng.uniform(robot.lower, robot.upper)
        R, p = robot.link_placements(q)
        translations, quaternions = chain.transforms(q)
        frames = {robot.link_names[0]: np.eye(4)}
        for parent, child, t, quat in zip(chain.parents, chain.children, translations, quaternions):
            T = np.eye(4)
            T[:3, :3], T[:3, 3] = Rotation.from_quat(quat).as_matrix(), t
            frames[child] = frames[parent] @ T
        for i in range(1, robot.n + 1):
            np.testing.assert_allclose(frames[robot.link_names[i]][:3, :3], R[i], atol=1e-12)
            np.testing.assert_allclose(frames[robot.link_names[i]][:3, 3], p[i], atol=1e-12)


def test_joint_transforms_ignore_the_joints_a_transmission_names(lwr4: RobotModel) -> None:
    """A <transmission> names the joints it drives (UR, xArm, Kinova descriptions): only the
    robot's own <joint> elements make the chain."""
    text = lwr4.urdf_path.read_text()
    plain = JointChain.from_urdf(text, lwr4.joint_names)
    blocks = "".join(f'<transmission name="t{k}"><type>SimpleTransmission</type><joint name="{name}">'
                     "<hardwareInterface>EffortJointInterface</hardwareInterface></joint></transmission>"
                     for k, name in enumerate(lwr4.joint_names))
    with_transmissions = JointChain.from_urdf(text.replace("</robot>", blocks + "</robot>"), lwr4.joint_names)
    assert with_transmissions.parents == plain.parents and with_transmissions.children == plain.children
    np.testing.assert_array_equal(with_transmissions.origins, plain.origins)
    np.testing.assert_array_equal(with_transmissions.axes, plain.axes)


@pytest.mark.slow
def test_node_stream_equals_the_result_bag(tmp_path: Path, lwr4: RobotModel) -> None:
    """The messages the node would publish for a recording are, byte for byte, those the
    bag path (iter_bag -> sensor -> BagWriter) writes."""
    rec = scenario("push-link4").run(1.3, None, False)
    t = np.round(np.array(rec.t) * 1e9) / 1e9
    write_joint_states(tmp_path / "in", t, lwr4.joint_names, rec.q, rec.tau, rec.dq)
    sensor = VirtualForceSensor(lwr4)
    with BagWriter(tmp_path / "out", lwr4) as writer:
        for log in iter_bag(tmp_path / "in", lwr4, chunk_size=500):
            for i in range(len(log.t)):
                writer.write(sensor.update(log.t[i], log.q[i], log.tau[i], None if log.dq is None else log.dq[i]))
    with AnyReader([tmp_path / "out"]) as reader:
        bag = sorted((ns, c.topic, bytes(raw)) for c, ns, raw in reader.messages())

    adapter = SensorAdapter(VirtualForceSensor(lwr4), make)
    stream = []
    with AnyReader([tmp_path / "in"]) as reader:
        for c, ns, raw in reader.messages():
            for topic, msgtype, msg in adapter.on_joint_state(reader.deserialize(raw, c.msgtype), ns):
                # the input's stamps are its receive times: the output's log times
                stream.append((ns, topic, bytes(TYPESTORE.serialize_cdr(msg, msgtype))))
    assert len(stream) == len(bag) and {s[1] for s in stream} >= {"/tf", "/vfsensor/contact_1/wrench"}
    assert sorted(stream) == bag


def test_node_without_ros() -> None:
    """The adapter and the node module import without ROS; the node says what it needs."""
    code = ("import sys, vfsensor.ros.adapter, vfsensor.ros.node, vfsensor.io.bag; "
            "sys.exit('rclpy' in sys.modules)")
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0
    try:
        import rclpy  # noqa: F401
    except ImportError:
        assert node_main(["--robot", "lwr4"]) == 1


def test_contact_spread_drawn_as_a_sphere(lwr4: RobotModel) -> None:
    """A contact located along a line (``spread`` > 0) gets a translucent sphere of that radius."""
    from types import SimpleNamespace

    from vfsensor.ros.adapter import OutputMessages

    outputs = OutputMessages(lwr4, make)
    contact = SimpleNamespace(link=4, point=np.array([0.1, 0.2, 0.5]), force=np.array([0.0, 0.0, -10.0]),
                              force_std=np.ones(3), kind="intentional", spread=0.03)
    detection = SimpleNamespace(contact=True, link=4, kind="intentional")
    est = SimpleNamespace(t=1.0, residual=np.zeros(lwr4.n), detection=detection, contacts=[contact], state=None)
    (markers,) = [msg for topic, _, msg in outputs.tick(est) if topic == "/vfsensor/contacts"]
    (sphere,) = [m for m in markers.markers if m.ns == "vfsensor/spread"]
    assert sphere.type == 2 and sphere.scale.x == pytest.approx(0.06) and sphere.pose.position.z == 0.5


@pytest.mark.parametrize("name", ["ur5", "xarm7", "panda"])
def test_tf_joins_every_link_to_the_frame_the_contacts_are_stamped_in(name: str) -> None:
    """UR5's and xArm7's URDFs fix their base link to a 'world' link, the Panda's hand and
    fingers hang on fixed and locked joints: /tf_static carries those, /tf the moving joints,
    so that every URDF link composes, from the wrenches' and points' frame, to where Pinocchio
    puts it; a full-wrench contact's moment is the wrench's torque."""
    import pinocchio as pin

    from vfsensor.ros.adapter import OutputMessages
    from vfsensor.sensor import VirtualForceSensor

    robot = RobotModel(name)
    q = np.random.default_rng(5).uniform(np.maximum(robot.lower, -2), np.minimum(robot.upper, 2))
    sensor = VirtualForceSensor(robot, full_wrench=True, locate=False)
    state = robot.update(q, np.zeros(robot.n))
    sensor.attach(robot.n, state.positions[robot.n] + [0.0, 0.0, 0.05])
    tau = state.gravity + np.linspace(0.5, 2.0, robot.n)  # an external torque the contact explains
    for k in range(5):
        est = sensor.update(0.001 * k, q, tau, np.zeros(robot.n))
    out = {topic: msg for topic, _, msg in OutputMessages(robot, make).tick(est)}
    base = out["/vfsensor/contact_1/wrench"].header.frame_id
    frames = {base: np.eye(4)}
    pending = list(out["/tf_static"].transforms) + list(out["/tf"].transforms)
    moving = {ts.child_frame_id for ts in out["/tf"].transforms}
    assert moving.isdisjoint(ts.child_frame_id for ts in out["/tf_static"].transforms)
    while pending:  # compose parents before children, whatever their order
        ts = next(t for t in pending if t.header.frame_id in frames)
        pending.remove(ts)
        T = np.eye(4)
        r, p = ts.transform.rotation, ts.transform.translation
        T[:3, :3], T[:3, 3] = Rotation.from_quat([r.x, r.y, r.z, r.w]).as_matrix(), [p.x, p.y, p.z]
        frames[ts.child_frame_id] = frames[ts.header.frame_id] @ T
    data = robot.pin.createData()
    pin.framesForwardKinematics(robot.pin, data, q)
    placement = {f.name: data.oMf[i].homogeneous for i, f in enumerate(robot.pin.frames)
                 if f.type == pin.FrameType.BODY}
    links = [str(link.get("name")) for link in ET.parse(robot.urdf_path).getroot().iter("link")]
    assert set(links) <= set(frames) and set(links) <= set(placement)
    for link in links:  # every link, on the chain or fixed to it
        np.testing.assert_allclose(frames[link], np.linalg.inv(placement[base]) @ placement[link], atol=1e-12)
    torque = out["/vfsensor/contact_1/wrench"].wrench.torque
    assert est.contacts[0].moment is not None and np.linalg.norm(est.contacts[0].moment) > 0
    np.testing.assert_allclose([torque.x, torque.y, torque.z], est.contacts[0].moment)
