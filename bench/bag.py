"""Reading long JointState recordings: samples per second and peak memory.

``python bench/bag.py [--minutes M] [--process S] [--out FILE]``: writes, in a temporary
folder, a JointState MCAP of the LWR (7 arm joints and a gripper joint, joints in a shuffled
order, positions, velocities and efforts) of M minutes (default 60) at 1 kHz, and a 10-minute
one; reads each with ``iter_bag`` in a fresh process, measuring samples per second and the
peak resident memory (equal peaks for 10 and M minutes: memory flat in the bag's length); and
runs the first S seconds (default 20) through the whole sensor and ``BagWriter``, ticks per
second and output size. The efforts are smooth signals, not the arm's dynamics, so the
sensor reports a contact throughout: every topic on every tick, the largest output.
The figures are printed as JSON and, with ``--out``, written to FILE.

``python bench/bag.py --figures DIR``: instead, a Panda result bag (a push recorded as a
JointState bag, run through ``vfsensor estimate``), its time plot and 3D view drawn by
``vfsensor plot`` into DIR/bag_result.png and DIR/bag_scene.png, and what Foxglove's MCAP
reader finds in it printed as JSON: topics and types, /tf_static and /tf frames, whether
every mesh of /robot_description resolves, the embedded meshes (each read back by assimp).
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer

from vfsensor.io.bag import TYPESTORE, BagWriter, iter_bag, rosbags_factory, write_joint_states
from vfsensor.model import RobotModel
from vfsensor.sensor import VirtualForceSensor

RATE = 1000  # [Hz]
CHUNK = 60_000  # samples generated at once


def write_recording(path: Path, minutes: float, robot: RobotModel) -> int:
    """A JointState MCAP of a smooth motion: one CDR template, its stamp and arrays patched
    per sample (serializing each message would dominate the benchmark's time)."""
    order = np.random.default_rng(0).permutation(robot.n)
    names = [robot.joint_names[j] for j in order] + ["gripper_joint"]
    m = len(names)
    make = rosbags_factory()
    marks = [np.arange(m) + 0.25 + 10 * k for k in range(3)]  # distinct values to find in the template
    msg = make("sensor_msgs/msg/JointState", name=names, position=marks[0], velocity=marks[1], effort=marks[2],
               header=make("std_msgs/msg/Header", stamp=make("builtin_interfaces/msg/Time", sec=7, nanosec=11)))
    template = np.frombuffer(bytes(TYPESTORE.serialize_cdr(msg, "sensor_msgs/msg/JointState")), np.uint8)
    offsets = [bytes(template).find(v.tobytes()) for v in marks]
    assert min(offsets) > 0 and bytes(template[4:12]) == np.array([7, 11], np.uint32).tobytes()
    total = int(round(minutes * 60 * RATE))
    w = 2 * np.pi * np.array([0.11, 0.13, 0.07, 0.17, 0.19, 0.23, 0.29, 0.5])[:m]
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection("/joint_states", "sensor_msgs/msg/JointState", typestore=TYPESTORE)
        for start in range(0, total, CHUNK):
            k = np.arange(start, min(start + CHUNK, total))
            t = k / RATE
            ns = k * (1_000_000_000 // RATE) + 1_000_000_000  # from t = 1 s: a zero stamp means none
            buf = np.tile(template, (k.size, 1))
            buf[:, 4:8] = (ns // 1_000_000_000).astype(np.uint32)[:, None].view(np.uint8)
            buf[:, 8:12] = (ns % 1_000_000_000).astype(np.uint32)[:, None].view(np.uint8)
            values = (0.5 * np.sin(w * t[:, None]), 0.5 * w * np.cos(w * t[:, None]), 10 * np.sin(w * t[:, None]))
            for off, v in zip(offsets, values):
                buf[:, off:off + 8 * m] = np.ascontiguousarray(v).view(np.uint8)
            for i in range(k.size):
                writer.write(conn, int(ns[i]), buf[i].tobytes())
    return total


def read(path: Path) -> dict[str, float]:
    """Read a bag with iter_bag: samples, seconds, samples/s, peak resident memory [MiB]."""
    robot = RobotModel("lwr4")
    usage = resource.getrusage(resource.RUSAGE_SELF)
    cpu0 = usage.ru_utime + usage.ru_stime  # CPU time: steadier than wall time on a shared machine
    start = time.perf_counter()
    samples, last = 0, -np.inf
    for log in iter_bag(path, robot):
        samples += len(log.t)
        assert log.t[0] > last and log.dq is not None
        last = log.t[-1]
    seconds = time.perf_counter() - start
    usage = resource.getrusage(resource.RUSAGE_SELF)
    cpu = usage.ru_utime + usage.ru_stime - cpu0
    return {"samples": samples, "seconds": round(seconds, 2), "samples_per_s": round(samples / seconds),
            "samples_per_cpu_s": round(samples / cpu), "peak_rss_mib": round(usage.ru_maxrss / 1024, 1)}


def process(path: Path, seconds: float, out: Path) -> dict[str, float]:
    """The first ``seconds`` of a bag through the sensor and BagWriter: ticks per second."""
    robot = RobotModel("lwr4")
    sensor = VirtualForceSensor(robot)
    usage = resource.getrusage(resource.RUSAGE_SELF)
    cpu0 = usage.ru_utime + usage.ru_stime
    ticks, start = 0, time.perf_counter()
    with BagWriter(out, robot) as writer:
        for log in iter_bag(path, robot, chunk_size=5000):
            for i in range(len(log.t)):
                writer.write(sensor.update(log.t[i], log.q[i], log.tau[i], None if log.dq is None else log.dq[i]))
            ticks += len(log.t)
            if ticks >= seconds * RATE:
                break
    elapsed = time.perf_counter() - start
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return {"ticks": ticks, "ticks_per_s": round(ticks / elapsed),
            "ticks_per_cpu_s": round(ticks / (usage.ru_utime + usage.ru_stime - cpu0)),
            "output_mib": round(sum(f.stat().st_size for f in out.iterdir()) / 2**20, 2)}


def figures(out_dir: Path) -> dict[str, object]:
    """A Panda's push (``push-link4`` on the Panda, 20 N on its link 4 from t = 1 s) recorded
    as a JointState bag with wall-clock stamps and run through ``vfsensor estimate
    --localize residual`` into a result bag; its time plot and its 3D view drawn from the bag
    alone (``vfsensor plot``); and what an independent reader finds in it (``inspect``)."""
    from vfsensor.cli import main as cli
    from vfsensor.sim.scenarios import scenario

    robot = RobotModel("panda")
    run = scenario("push-link4").run(3.0, None, False, robot, 4)
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        joints, bag = Path(tmp) / "joints", Path(tmp) / "panda-push"
        write_joint_states(joints, 1_766_000_000.0 + np.asarray(run.t), robot.joint_names, run.q, run.tau, run.dq)
        assert cli(["estimate", str(joints), "--robot", "panda", "--localize", "residual", "--out", str(bag)]) == 0
        assert cli(["plot", str(bag), "--out", str(out_dir / "bag_result.png"),
                    "--title", "Panda push (result bag): 20 N on link 4 from t = 1 s"]) == 0
        assert cli(["plot", str(bag), "--scene", "0.9,1.5,2.5", "--out", str(out_dir / "bag_scene.png")]) == 0
        return inspect(bag)


def inspect(bag: Path) -> dict[str, object]:
    """A result bag as Foxglove's MCAP library and ROS 2 decoder read it: its topics (type,
    messages), the frames of /tf_static and /tf, whether every mesh of /robot_description
    resolves on this machine, and the embedded glTF models (each read back by assimp)."""
    import xml.etree.ElementTree as ET

    import coal
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    topics: dict[str, dict[str, object]] = {}
    first: dict[str, object] = {}
    with (bag / f"{bag.name}.mcap").open("rb") as fh:
        for schema, channel, _, msg in make_reader(fh, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            entry = topics.setdefault(channel.topic, {"type": schema.name, "messages": 0})
            entry["messages"] = int(entry["messages"]) + 1  # type: ignore[call-overload]
            first.setdefault(channel.topic, msg)
    uris = [m.get("filename", "") for m in ET.fromstring(first["/robot_description"].data).iter("mesh")]  # type: ignore
    resolved = [u for u in uris if u.startswith("file://") and Path(u[len("file://"):]).is_file()]
    models, read = 0, 0
    with tempfile.TemporaryDirectory() as tmp:
        for entity in first["/vfsensor/robot"].entities:  # type: ignore[attr-defined]
            for model in entity.models:
                models += 1
                (Path(tmp) / "m.glb").write_bytes(bytes(model.data))
                read += coal.MeshLoader().load(str(Path(tmp) / "m.glb"), np.ones(3)).num_tris > 0
    edges = {name: [f"{ts.header.frame_id} -> {ts.child_frame_id}" for ts in first[name].transforms]  # type: ignore
             for name in ("/tf_static", "/tf")}
    return {"topics": topics, "tf_static": edges["/tf_static"], "tf": edges["/tf"],
            "robot_description_meshes": {"total": len(uris), "resolve": len(resolved),
                                         "package_uris": sum(u.startswith("package://") for u in uris)},
            "embedded_models": {"count": models, "read_by_assimp": int(read),
                                "links": [e.frame_id for e in first["/vfsensor/robot"].entities]},  # type: ignore
            "bag_mib": round(sum(f.stat().st_size for f in bag.iterdir()) / 2**20, 2)}


def in_fresh_process(*args: str) -> dict[str, float]:
    """Run this script's ``--read`` or ``--process`` step alone, so its peak memory is its own."""
    done = subprocess.run([sys.executable, __file__, *args], check=True, capture_output=True, text=True)
    return json.loads(done.stdout)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=60.0)
    parser.add_argument("--process", type=float, default=20.0, metavar="SECONDS")
    parser.add_argument("--out")
    parser.add_argument("--figures", metavar="DIR",
                        help="instead, a Panda result bag's figures, and what an independent reader finds in it")
    parser.add_argument("--read", help=argparse.SUPPRESS)
    parser.add_argument("--run", nargs=3, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.read:
        print(json.dumps(read(Path(args.read))))
        return
    if args.run:
        print(json.dumps(process(Path(args.run[0]), float(args.run[1]), Path(args.run[2]))))
        return
    if args.figures:
        print(json.dumps(figures(Path(args.figures)), indent=2))
        return
    robot = RobotModel("lwr4")
    results: dict[str, object] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for label, minutes in (("10min", 10.0), (f"{args.minutes:g}min", args.minutes)):
            path = Path(tmp) / label
            start = time.perf_counter()
            write_recording(path, minutes, robot)
            size = sum(f.stat().st_size for f in path.iterdir()) / 2**20
            results[label] = {"bag_mib": round(size, 1), "write_s": round(time.perf_counter() - start, 1)}
            results[label] |= in_fresh_process("--read", str(path))  # type: ignore[operator]
            print(label, results[label], file=sys.stderr)
        results["sensor_and_bag_writer"] = in_fresh_process("--run", str(Path(tmp) / "10min"), str(args.process),
                                                            str(Path(tmp) / "result"))
    text = json.dumps(results, indent=2)
    print(text)
    if args.out:
        Path(args.out).write_text(text + "\n")


if __name__ == "__main__":
    main()
