"""ROS bags in and out: a simulated run through CSV and bags gives the same samples and
forces; joints are matched by name; the result bag reads back with its topics, types, stamps,
frames, and a /tf that reproduces Pinocchio's link placements."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin, Writer
from scipy.spatial.transform import Rotation

from vfsensor.errors import InputError, LogFormatError, OutputError, VfsensorWarning
from vfsensor.io.bag import TYPESTORE, BagWriter, iter_bag, read_bag, rosbags_factory, write_joint_states
from vfsensor.io.log import Log, read_log
from vfsensor.io.table import read_table, write_table
from vfsensor.model import RobotModel
from vfsensor.ros.adapter import stamp_ns
from vfsensor.sensor import VirtualForceSensor
from vfsensor.sim.scenarios import PUSH_START, scenario


@pytest.fixture(scope="module")
def csv_log(tmp_path_factory: pytest.TempPathFactory, lwr4: RobotModel) -> Log:
    """The LWR moving and pushed with 20 N on link 4 from t = 1 s, through its CSV.

    Its times are rounded to nanoseconds, as a recording's stamps are: the sensor relocates
    a contact every 50 ms by comparing times, so times that differ in the 16th digit would
    relocate at different ticks and the forces would not agree to 1e-9."""
    columns = scenario("push-link4").run(2.0, None, False).columns()
    columns["t"] = np.round(columns["t"] * 1e9) / 1e9
    path = tmp_path_factory.mktemp("run") / "push.csv"
    write_table(path, columns)
    return read_log(path, lwr4.n)


def shuffled_bag(path: Path, log: Log, robot: RobotModel, storage: str, drop: str | None = None,
                 velocities: bool = True) -> None:
    """The log as a JointState bag, joints in a random order plus a gripper joint."""
    order = np.random.default_rng(3).permutation(robot.n)
    names = [robot.joint_names[j] for j in order] + ["gripper_finger_joint"]
    gripper = np.full((len(log.t), 1), 0.02)
    q = np.hstack([log.q[:, order], gripper])
    tau = np.hstack([log.tau[:, order], gripper])
    dq = np.hstack([log.dq[:, order], gripper]) if velocities and log.dq is not None else None
    if drop is not None:
        keep = [i for i, nm in enumerate(names) if nm != drop]
        names, q, tau = [names[i] for i in keep], q[:, keep], tau[:, keep]
        dq = None if dq is None else dq[:, keep]
    write_joint_states(path, log.t, names, q, tau, dq, storage=storage)


def forces(robot: RobotModel, log: Log) -> tuple[np.ndarray, np.ndarray]:
    """Residuals (N, n) and the first contact's force (N, 3) (NaN without contact)."""
    sensor = VirtualForceSensor(robot)
    r, f = np.zeros((len(log.t), robot.n)), np.full((len(log.t), 3), np.nan)
    for i in range(len(log.t)):
        est = sensor.update(log.t[i], log.q[i], log.tau[i], None if log.dq is None else log.dq[i])
        r[i] = est.residual
        if est.contacts:
            f[i] = est.contacts[0].force
    return r, f


@pytest.mark.parametrize("storage", ["mcap", "sqlite3", "ros1"])
def test_round_trip_csv_bag_same_samples_and_forces(tmp_path: Path, lwr4: RobotModel, csv_log: Log,
                                                    storage: str) -> None:
    path = tmp_path / ("run.bag" if storage == "ros1" else "run")
    shuffled_bag(path, csv_log, lwr4, storage)
    chunks = list(iter_bag(path, lwr4, chunk_size=700))
    assert [len(c.t) for c in chunks] == [700, 700, len(csv_log.t) - 1400]
    bag = read_bag(path, lwr4)
    assert bag.dq is not None and csv_log.dq is not None
    for a, b in ((bag.t, csv_log.t), (bag.q, csv_log.q), (bag.dq, csv_log.dq), (bag.tau, csv_log.tau)):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-9)

    r_csv, f_csv = forces(lwr4, csv_log)
    r_bag, f_bag = forces(lwr4, bag)
    np.testing.assert_allclose(r_bag, r_csv, rtol=0, atol=1e-9)
    np.testing.assert_allclose(f_bag, f_csv, rtol=0, atol=1e-9, equal_nan=True)
    # Independent truth: the residual follows MuJoCo's external torque (joints mixed up by
    # the reader would break it), and a contact is estimated throughout the push.
    late = csv_log.t > PUSH_START + 0.5
    tau_ext = csv_log.extra_block("tau_ext")
    assert tau_ext is not None
    assert np.max(np.abs(r_bag[late] - tau_ext[late])) < 0.05 * np.max(np.abs(tau_ext[late]))
    assert np.all(np.isfinite(f_bag[late]))
    assert np.all(np.isnan(f_bag[csv_log.t < PUSH_START]))


def test_a_missing_joint_is_named(tmp_path: Path, lwr4: RobotModel, csv_log: Log) -> None:
    shuffled_bag(tmp_path / "run", csv_log, lwr4, "mcap", drop="lwr_joint_5")
    with pytest.raises(LogFormatError, match=r"lwr_joint_5.*joints present: .*gripper_finger_joint"):
        list(iter_bag(tmp_path / "run", lwr4))


def test_no_effort_wrong_topic_and_no_velocities(tmp_path: Path, lwr4: RobotModel, csv_log: Log) -> None:
    n = lwr4.n
    write_joint_states(tmp_path / "a", csv_log.t[:5], lwr4.joint_names, csv_log.q[:5], csv_log.tau[:5], None)
    assert read_bag(tmp_path / "a", lwr4).dq is None  # velocities derived later from q
    with pytest.raises(LogFormatError, match=r"no topic '/other'.*/joint_states"):
        list(iter_bag(tmp_path / "a", lwr4, topic="/other"))
    # A JointState without effort, written by hand.
    make = rosbags_factory()
    with Writer(tmp_path / "b", version=9, storage_plugin=StoragePlugin.MCAP) as w:
        c = w.add_connection("/joint_states", "sensor_msgs/msg/JointState", typestore=TYPESTORE)
        msg = make("sensor_msgs/msg/JointState", name=lwr4.joint_names, position=np.zeros(n))
        w.write(c, 1, TYPESTORE.serialize_cdr(msg, "sensor_msgs/msg/JointState"))
    with pytest.raises(LogFormatError, match="no effort"):
        list(iter_bag(tmp_path / "b", lwr4))
    with pytest.raises(LogFormatError, match="bag not found"):
        list(iter_bag(tmp_path / "none", lwr4))


def test_split_publishers_merged_and_zero_stamps(tmp_path: Path, lwr4: RobotModel, csv_log: Log) -> None:
    """Joints 1-4 (with a gripper) and 5-7 in separate messages, the second part sometimes
    first, one part lost (named, or skipped when tolerated); header stamps zero in a second
    bag (receive time used)."""
    make, n, N = rosbags_factory(), lwr4.n, 50
    log = csv_log
    lost = 20

    def message(i: int, js: list[int], stamp: int, extra: bool) -> bytes:
        names = [lwr4.joint_names[j] for j in js] + (["gripper"] if extra else [])
        pad = [0.0] if extra else []
        header = make("std_msgs/msg/Header", stamp=make("builtin_interfaces/msg/Time", sec=stamp // 10**9,
                                                         nanosec=stamp % 10**9))
        msg = make("sensor_msgs/msg/JointState", header=header, name=names,
                   position=np.r_[log.q[i, js], pad], velocity=np.r_[log.dq[i, js], pad],
                   effort=np.r_[log.tau[i, js], pad])
        return TYPESTORE.serialize_cdr(msg, "sensor_msgs/msg/JointState")

    for name, zero in (("split", False), ("zero", True)):
        with Writer(tmp_path / name, version=9, storage_plugin=StoragePlugin.MCAP) as w:
            c = w.add_connection("/joint_states", "sensor_msgs/msg/JointState", typestore=TYPESTORE)
            for i in range(N):
                ns = stamp_ns(log.t[i]) + 10**9  # a zero stamp would mean 'no stamp'
                parts = [([0, 1, 2, 3], True), ([4, 5, 6], False)]
                if i % 3 == 1:
                    parts.reverse()
                if zero:
                    parts = [(list(range(n)), True)]
                for js, extra in parts:
                    if i == lost and not extra:
                        continue
                    w.write(c, ns + 1000, message(i, js, 0 if zero else ns, extra))
    with pytest.raises(LogFormatError, match=r"split /joint_states: message 40 \(t = 1\.020000000 s\) lacks "
                                             r"joint\(s\) lwr_joint_5, lwr_joint_6, lwr_joint_7 of the robot"):
        read_bag(tmp_path / "split", lwr4)
    with pytest.warns(VfsensorWarning, match=r"skipped 1 of 99 messages \(tolerated faults: 1 lacking a joint\)"):
        split = read_bag(tmp_path / "split", lwr4, tolerate_faults=True)
    keep = np.arange(N) != lost
    np.testing.assert_allclose(split.t, 1 + log.t[:N][keep], atol=1e-12)
    np.testing.assert_array_equal(split.q, log.q[:N][keep])
    np.testing.assert_array_equal(split.tau, log.tau[:N][keep])
    zero = read_bag(tmp_path / "zero", lwr4)
    np.testing.assert_allclose(zero.t, 1 + log.t[:N] + 1e-6, atol=1e-12)


def same_xml(a: str, b: str) -> bool:
    """Whether two XML texts are the same document (formatting and comments aside)."""
    import xml.etree.ElementTree as ET

    return ET.canonicalize(a, strip_text=True) == ET.canonicalize(b, strip_text=True)


def read_back(path: Path) -> dict[str, list[tuple[str, int, object]]]:
    """Every message of a bag by topic: (msgtype, log time [ns], message)."""
    out: dict[str, list[tuple[str, int, object]]] = {}
    with AnyReader([path]) as reader:
        for c, ns, raw in reader.messages():
            out.setdefault(c.topic, []).append((c.msgtype, ns, reader.deserialize(raw, c.msgtype)))
    return out


def test_result_bag_reads_back(tmp_path: Path, lwr4: RobotModel, csv_log: Log) -> None:
    log = csv_log
    sensor = VirtualForceSensor(lwr4)
    estimates = []
    with BagWriter(tmp_path / "out", lwr4, tf_rate=50.0) as writer:
        for i in range(len(log.t)):
            est = sensor.update(log.t[i], log.q[i], log.tau[i], log.dq[i] if log.dq is not None else None)
            estimates.append(est)
            writer.write(est)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # no temporary folder left
    topics = read_back(tmp_path / "out")
    types = {t: v[0][0] for t, v in topics.items()}
    assert types == {
        "/robot_description": "std_msgs/msg/String", "/vfsensor/residual": "sensor_msgs/msg/JointState",
        "/vfsensor/detection": "diagnostic_msgs/msg/DiagnosticArray",
        "/vfsensor/contact_1/wrench": "geometry_msgs/msg/WrenchStamped",
        "/vfsensor/contact_1/point": "geometry_msgs/msg/PointStamped",
        "/vfsensor/contact_1/force_std": "geometry_msgs/msg/Vector3Stamped",
        "/vfsensor/contacts": "visualization_msgs/msg/MarkerArray", "/tf": "tf2_msgs/msg/TFMessage",
        "/tf_static": "tf2_msgs/msg/TFMessage", "/vfsensor/robot": "foxglove_msgs/msg/SceneUpdate"}
    stamps = {e.t: e for e in estimates}
    by_ns = {stamp_ns(e.t): e for e in estimates}
    assert len(stamps) == len(log.t)

    def stamp(msg: object) -> int:
        s = msg.header.stamp  # type: ignore[attr-defined]
        return int(s.sec) * 10**9 + int(s.nanosec)

    # Residual: every tick, stamped like the input, by joint name.
    residual = topics["/vfsensor/residual"]
    assert [ns for _, ns, _ in residual] == [stamp_ns(t) for t in log.t]
    for _, ns, msg in residual[::97]:
        assert stamp(msg) == ns and list(msg.name) == lwr4.joint_names  # type: ignore[attr-defined]
        np.testing.assert_allclose(msg.effort, by_ns[ns].residual, atol=1e-12)  # type: ignore[attr-defined]
    # Detection: the detector's verdict.
    for _, ns, msg in topics["/vfsensor/detection"][::89]:
        status = msg.status[0]  # type: ignore[attr-defined]
        d = by_ns[ns].detection
        values = {kv.key: kv.value for kv in status.values}
        assert status.level == {"none": 0, "intentional": 1, "collision": 2}[d.kind]
        assert values["contact"] == str(d.contact).lower() and values["link"] == ("" if d.link is None
                                                                                  else str(d.link))
    # Contacts: SI, base frame, only while a contact is estimated.
    with_contact = [ns for ns, e in by_ns.items() if e.contacts]
    assert with_contact and [ns for _, ns, _ in topics["/vfsensor/contact_1/wrench"]] == with_contact
    for what in ("wrench", "point", "force_std"):
        for _, ns, msg in topics[f"/vfsensor/contact_1/{what}"][::53]:
            assert msg.header.frame_id == lwr4.link_names[0] and stamp(msg) == ns  # type: ignore[attr-defined]
            c = by_ns[ns].contacts[0]
            v = {"wrench": lambda m: m.wrench.force, "point": lambda m: m.point,
                 "force_std": lambda m: m.vector}[what](msg)
            expected = {"wrench": c.force, "point": c.point, "force_std": c.force_std}[what]
            np.testing.assert_allclose([v.x, v.y, v.z], expected, atol=1e-12)
    # Markers: a DELETEALL, then an arrow per contact ending at its point.
    markers = topics["/vfsensor/contacts"]
    for _, ns, msg in markers:
        ms = [m for m in msg.markers if m.ns == "vfsensor"]  # type: ignore[attr-defined]
        assert ms[0].action == 3 and len(ms) == 1 + len(by_ns[ns].contacts)
        for m, c in zip(ms[1:], by_ns[ns].contacts):
            assert m.type == 0 and m.header.frame_id == lwr4.link_names[0]
            tip, tail = m.points[1], m.points[0]
            np.testing.assert_allclose([tip.x, tip.y, tip.z], c.point, atol=1e-12)
            np.testing.assert_allclose(np.subtract([tip.x, tip.y, tip.z], [tail.x, tail.y, tail.z]),
                                       0.01 * c.force, atol=1e-12)
    # The URDF once, at the start, latched for late subscribers (the LWR's has no mesh to rewrite);
    # /tf_static once too: the flange, fixed to link 7.
    (_, ns0, description), = topics["/robot_description"]
    assert ns0 == stamp_ns(log.t[0])
    assert same_xml(description.data, lwr4.urdf_path.read_text())  # type: ignore[attr-defined]
    (_, ns0, static), = topics["/tf_static"]
    assert ns0 == stamp_ns(log.t[0])
    assert [(ts.header.frame_id, ts.child_frame_id) for ts in static.transforms] == [  # type: ignore[attr-defined]
        ("lwr_link_7", "lwr_flange")]
    # /tf at about 50 Hz; composing the joints' transforms gives Pinocchio's link frames.
    tf = topics["/tf"]
    assert abs(len(tf) - 50 * (log.t[-1] - log.t[0])) < 5
    for _, ns, msg in tf[::10]:
        state = by_ns[ns].state
        frames = {lwr4.link_names[0]: np.eye(4)}
        for ts in msg.transforms:  # type: ignore[attr-defined]
            assert stamp(ts) == ns
            T = np.eye(4)
            r = ts.transform.rotation
            T[:3, :3] = Rotation.from_quat([r.x, r.y, r.z, r.w]).as_matrix()
            T[:3, 3] = [ts.transform.translation.x, ts.transform.translation.y, ts.transform.translation.z]
            frames[ts.child_frame_id] = frames[ts.header.frame_id] @ T
        for i in range(1, lwr4.n + 1):
            F = frames[lwr4.link_names[i]]
            np.testing.assert_allclose(F[:3, :3], state.rotations[i], atol=1e-9)
            np.testing.assert_allclose(F[:3, 3], state.positions[i], atol=1e-9)


def test_result_bag_is_atomic(tmp_path: Path, lwr4: RobotModel, csv_log: Log) -> None:
    log = csv_log
    sensor = VirtualForceSensor(lwr4)
    out = tmp_path / "out"
    with BagWriter(out, lwr4) as writer:
        for i in range(10):
            writer.write(sensor.update(log.t[i], log.q[i], log.tau[i], None))
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    with pytest.raises(RuntimeError, match="stop"), BagWriter(out, lwr4) as writer:
        for i in range(10, 20):
            writer.write(sensor.update(log.t[i], log.q[i], log.tau[i], None))
        raise RuntimeError("stop")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    with BagWriter(out, lwr4) as writer:  # a complete run replaces the previous bag
        for i in range(20, 25):
            writer.write(sensor.update(log.t[i], log.q[i], log.tau[i], None))
    assert len(read_back(out)["/vfsensor/residual"]) == 5
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_a_result_bag_replaces_only_a_bag_or_an_empty_folder(tmp_path: Path, lwr4: RobotModel,
                                                              csv_log: Log) -> None:
    """A bag folder is written by replacing what is at its path: a file, or a folder holding
    anything but a bag, is refused and left as it was."""
    sensor = VirtualForceSensor(lwr4)
    notes = tmp_path / "notes"
    notes.write_text("mine")
    project = tmp_path / "project"
    project.mkdir()
    (project / "a.py").write_text("x = 1")
    for path in (notes, project):
        with pytest.raises(OutputError, match="not a ROS 2 bag folder"), BagWriter(path, lwr4) as writer:
            writer.write(sensor.update(csv_log.t[0], csv_log.q[0], csv_log.tau[0], None))
    assert notes.read_text() == "mine" and [p.name for p in project.iterdir()] == ["a.py"]
    for path in (tmp_path / "empty", tmp_path / "empty"):  # an empty folder, then the bag written there
        path.mkdir(exist_ok=True)
        with BagWriter(path, lwr4) as writer:
            writer.write(sensor.update(csv_log.t[1], csv_log.q[1], csv_log.tau[1], None))
        assert len(read_back(path)["/vfsensor/residual"]) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["empty", "notes", "project"]  # no temporary left


def test_the_cli_refuses_a_bag_output_that_holds_its_input(tmp_path: Path, csv_log: Log, capsys) -> None:
    from vfsensor.cli import main

    logs = tmp_path / "logs"
    logs.mkdir()
    write_table(logs / "run.csv", csv_log.columns())
    before = (logs / "run.csv").read_bytes()
    for out in (logs, tmp_path):
        assert main(["residual", str(logs / "run.csv"), "--robot", "lwr4", "--out", str(out)]) == 1
        assert "holds the input" in capsys.readouterr().err
    assert [p.name for p in logs.iterdir()] == ["run.csv"] and (logs / "run.csv").read_bytes() == before
    assert main(["residual", str(tmp_path / "none.csv"), "--robot", "lwr4", "--out", str(tmp_path)]) == 1
    assert "holds the input" not in capsys.readouterr().err  # a missing input is held by no folder


def test_a_joint_state_bag_of_nan_is_refused_before_it_is_written(tmp_path: Path, lwr4: RobotModel,
                                                                   csv_log: Log) -> None:
    q = csv_log.q[:5].copy()
    q[3, 2] = np.nan
    with pytest.raises(InputError, match="q has NaN or infinite values \\(first at sample 3\\)"):
        write_joint_states(tmp_path / "b", csv_log.t[:5], lwr4.joint_names, q, csv_log.tau[:5], None)
    assert not (tmp_path / "b").exists()


def test_csv_written_back(tmp_path: Path, lwr4: RobotModel, csv_log: Log) -> None:
    """A bag converts to the CSV log format and back without loss."""
    shuffled_bag(tmp_path / "run", csv_log, lwr4, "mcap")
    write_table(tmp_path / "run.csv", read_bag(tmp_path / "run", lwr4).columns())
    again = read_log(tmp_path / "run.csv", lwr4.n)
    np.testing.assert_array_equal(again.q, csv_log.q)
    np.testing.assert_array_equal(again.tau, csv_log.tau)


def test_fast_joint_state_decoder_agrees_with_rosbags() -> None:
    """The CDR fast path decodes what rosbags' generic deserializer decodes, for names and
    frame ids of every length modulo the alignments, and empty arrays."""
    from vfsensor.io.bag import _JointStateDecoder

    make, decode = rosbags_factory(), _JointStateDecoder()
    rng = np.random.default_rng(5)
    for k in range(40):
        m = int(rng.integers(0, 5))
        names = ["j" * int(rng.integers(1, 12)) + str(i) for i in range(m)]
        arrays = [rng.normal(size=m) if rng.random() < 0.7 else np.zeros(0) for _ in range(3)]
        header = make("std_msgs/msg/Header", frame_id="f" * (k % 9),
                      stamp=make("builtin_interfaces/msg/Time", sec=int(rng.integers(0, 2**31)),
                                 nanosec=int(rng.integers(0, 10**9))))
        msg = make("sensor_msgs/msg/JointState", header=header, name=names, position=arrays[0],
                   velocity=arrays[1], effort=arrays[2])
        raw = TYPESTORE.serialize_cdr(msg, "sensor_msgs/msg/JointState")
        ref, fast = TYPESTORE.deserialize_cdr(raw, "sensor_msgs/msg/JointState"), decode(raw)
        assert (fast.header.stamp.sec, fast.header.stamp.nanosec) == (ref.header.stamp.sec, ref.header.stamp.nanosec)
        assert list(fast.name) == list(ref.name)
        for a in ("position", "velocity", "effort"):
            np.testing.assert_array_equal(getattr(fast, a), getattr(ref, a))


def test_residual_only_result(tmp_path: Path, lwr4: RobotModel) -> None:
    """``vfsensor residual`` writes a bag of the residual alone (no detection, no contacts)."""
    from types import SimpleNamespace

    r = np.random.default_rng(2).normal(size=(30, lwr4.n))
    with BagWriter(tmp_path / "r", lwr4) as writer:
        for i in range(30):
            writer.write(SimpleNamespace(t=1.0 + i * 1e-3, residual=r[i]))
    topics = read_back(tmp_path / "r")
    assert set(topics) == {"/robot_description", "/tf_static", "/vfsensor/robot", "/vfsensor/residual"}
    np.testing.assert_array_equal([m.effort for _, _, m in topics["/vfsensor/residual"]], r)  # type: ignore


def test_result_mcap_decodes_with_foxglove_mcap_library(tmp_path: Path, lwr4: RobotModel, csv_log: Log) -> None:
    """Foxglove's own MCAP reader and ROS 2 decoder (what its viewer does) read the result:
    profile ros2, ros2msg schemas, CDR messages, zstd chunks."""
    mcap_reader = pytest.importorskip("mcap.reader")
    decoder = pytest.importorskip("mcap_ros2.decoder")
    log, sensor = csv_log, VirtualForceSensor(lwr4)
    with BagWriter(tmp_path / "out", lwr4) as writer:
        for i in range(1000, 1100):
            writer.write(sensor.update(log.t[i], log.q[i], log.tau[i], log.dq[i] if log.dq is not None else None))
    with (tmp_path / "out" / "out.mcap").open("rb") as fh:
        reader = mcap_reader.make_reader(fh, decoder_factories=[decoder.DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
        assert {c.message_encoding for c in summary.channels.values()} == {"cdr"}
        assert {c.compression for c in summary.chunk_indexes} == {"zstd"}
        decoded = {}
        for _, channel, message, msg in reader.iter_decoded_messages():
            decoded.setdefault(channel.topic, []).append((message.log_time, msg))
    assert same_xml(decoded["/robot_description"][0][1].data, lwr4.urdf_path.read_text())
    assert [ns for ns, _ in decoded["/vfsensor/residual"]] == [stamp_ns(t) for t in log.t[1000:1100]]
    tf = decoded["/tf"][0][1].transforms
    assert [(ts.header.frame_id, ts.child_frame_id) for ts in tf] == list(zip(lwr4.link_names[:-1],
                                                                              lwr4.link_names[1:]))


@pytest.mark.slow
@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_cli_reads_a_bag_as_it_reads_the_csv(tmp_path: Path, lwr4: RobotModel, csv_log: Log, storage: str) -> None:
    """``vfsensor estimate BAG`` and ``vfsensor estimate CSV`` of the same run write the same
    result; ``--out`` a folder writes the result as a bag."""
    from vfsensor.cli import main

    csv_path = tmp_path / "run.csv"
    write_table(csv_path, csv_log.columns())
    shuffled_bag(tmp_path / "run", csv_log, lwr4, storage)
    point = "4:" + ",".join(repr(float(v)) for v in lwr4.update(csv_log.q[0], csv_log.dq[0]).positions[4])
    outs = {}
    for name, source in (("csv", csv_path), ("bag", tmp_path / "run")):
        outs[name] = tmp_path / f"{name}.csv"
        assert main(["estimate", str(source), "--robot", "lwr4", "--contact", point, "--out", str(outs[name])]) == 0
    a, b = read_table(outs["csv"], text=["kind"]), read_table(outs["bag"], text=["kind"])
    assert a.keys() == b.keys()
    for key in a:
        if key == "kind":
            assert list(a[key]) == list(b[key])
        else:
            np.testing.assert_allclose(a[key], b[key], rtol=0, atol=1e-9, equal_nan=True)
    assert main(["estimate", str(tmp_path / "run"), "--robot", "lwr4",
                 "--contact", point, "--out", str(tmp_path / "result")]) == 0
    with AnyReader([tmp_path / "result"]) as reader:
        topics = {c.topic for c in reader.connections}
    assert {"/vfsensor/residual", "/vfsensor/contact_1/wrench", "/tf", "/robot_description"} <= topics
