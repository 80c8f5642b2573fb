"""ROS bags in and out, without a ROS installation (the ``rosbags`` package).

In: ``sensor_msgs/JointState`` from a ROS 2 bag folder (MCAP or SQLite3 storage), a single
``.mcap`` or ``.db3`` file, or a ROS 1 ``.bag``, read in chunks of joint samples matched to
the robot by name (``iter_bag``). Out: JointState bags made from arrays
(``write_joint_states``), and the sensor's results as a ROS 2 bag folder with MCAP storage
(``BagWriter``) that Foxglove opens as a 3D view of the run. The topics and their messages
are those of ``vfsensor.ros.adapter``.

Viewing a result bag in Foxglove: open its ``.mcap``; in a 3D panel with the base link as
the display frame, turn on ``/vfsensor/robot`` (the robot's meshes, embedded in the file as
binary glTF, and its primitive shapes, one entity per link placed by ``/tf_static`` and
``/tf``: it shows on any machine, in the web app too) and ``/vfsensor/contacts`` (the force
arrows). ``/robot_description`` is the URDF, its meshes as ``file://`` URIs of the files on
the machine that wrote the bag (for URDF tools there, RViz say; a browser cannot read local
files, and a URDF layer shown as well draws a second robot). ``vfsensor plot BAG --scene
T,...`` draws the same view from the bag alone, T in seconds from its start.
"""

from __future__ import annotations

import os
import shutil
import struct
import tempfile
import warnings
from collections.abc import Iterator
from pathlib import Path
from types import SimpleNamespace, TracebackType
from typing import Any

import numpy as np
from numpy.typing import NDArray
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from vfsensor.errors import InputError, LogFormatError, OutputError, VfsensorWarning
from vfsensor.io.log import Log, _Checks, _Layout, check_time
from vfsensor.io.table import temporary_prefix
from vfsensor.model import RobotModel
from vfsensor.ros.adapter import (
    FOXGLOVE_MSGS,
    JOINT_STATE_TYPES,
    LATCHED,
    JointSample,
    JointStateMerger,
    Make,
    OutputMessages,
    seconds,
    stamp_ns,
)

Array = NDArray[np.float64]
TYPESTORE = get_typestore(Stores.ROS2_HUMBLE)
"""Message definitions written into bags, and used for old bags that carry none."""
for _name, _text in FOXGLOVE_MSGS.items():  # (not a ROS distribution's own: Foxglove's scene messages)
    TYPESTORE.register(get_types_from_msg(_text, f"foxglove_msgs/msg/{_name}"))
STORAGES = ("mcap", "sqlite3", "ros1")
_DTYPES = {"bool": np.bool_, "byte": np.uint8, "char": np.uint8, "octet": np.uint8, "float32": np.float32,
           "float64": np.float64, "int8": np.int8, "uint8": np.uint8, "int16": np.int16, "uint16": np.uint16,
           "int32": np.int32, "uint32": np.uint32, "int64": np.int64, "uint64": np.uint64}


def is_bag(path: str | Path) -> bool:
    """Whether ``path`` is to be read or written as a bag: anything but a ``.csv`` or
    ``.parquet`` table (a bag folder, a ``.mcap``, ``.db3`` or ROS 1 ``.bag`` file)."""
    path = Path(path)
    return path.is_dir() or path.suffix not in (".csv", ".parquet")


def iter_bag(path: str | Path, robot: RobotModel, *, topic: str = "/joint_states", chunk_size: int = 65536,
             tolerance: float = 0.0, tolerate_faults: bool = False, use_dq: bool = True) -> Iterator[Log]:
    """The joint signals of a bag, as consecutive logs of at most ``chunk_size`` samples.

    The samples are checked as a table's rows are (``vfsensor.io.log``): finite values,
    positions within the joint limits, possible velocities and torques, stamps increasing
    strictly, at least two samples; and every message must complete a sample (a message
    lacking a joint of the robot that no other message at its stamp gives is a fault). A
    fault is a LogFormatError naming the message (its index from 0 among the topic's
    messages, and its stamp), unless ``tolerate_faults``: then the faulty samples are
    skipped, and counted in one VfsensorWarning at the end.

    Args:
        path: a ROS 2 bag folder (MCAP or SQLite3), a ``.mcap``/``.db3`` file, or a ROS 1 ``.bag``.
        robot: the model whose joints to read, matched by name (extra joints are ignored).
        topic: the ``sensor_msgs/JointState`` topic.
        chunk_size: samples per yielded log (memory stays flat in the bag's length).
        tolerance: largest stamp difference [s] of messages that split one sample's joints.
        tolerate_faults: skip faulty samples instead of raising.
        use_dq: read and check the velocities (False: ``Log.dq`` is None, as for a table).

    Yields:
        ``Log(t (N,) [s], q (N, n) [rad], tau (N, n) [Nm], dq (N, n) [rad/s] or None)``; the
        time is the header stamp (the receive time when the stamp is zero), as float seconds:
        exact to the nanosecond for stamps below 10^6 s (time from start), to 0.24 us for today's
        epoch stamps.

    Raises:
        LogFormatError: an unreadable bag, no such topic, a joint of the robot missing (named),
        no effort, or a faulty message (named by index and stamp).
    """
    path = Path(path)
    where = f"{path} {topic}"
    if chunk_size < 1:
        raise InputError(f"chunk_size must be >= 1, got {chunk_size}")
    if not path.exists():
        raise LogFormatError(f"bag not found: {path} (give a ROS 2 bag folder, a .mcap or .db3 file, "
                             "or a ROS 1 .bag)")
    faults = _Faults(where, tolerate_faults)
    merger = JointStateMerger(robot.joint_names, where, tolerance, on_fault=faults.merger, ordered=False)
    checks = _BagChecks(path, topic, robot, tolerate_faults, use_dq)
    ready: Log | None = None  # a checked chunk, held until the next one (a lone sample is refused)
    samples = 0
    try:
        with AnyReader([path], default_typestore=TYPESTORE) as reader:
            connections = [c for c in reader.connections if c.topic == topic]
            if not connections:
                found = ", ".join(f"{c.topic} ({c.msgtype})" for c in reader.connections) or "none"
                raise LogFormatError(f"{path}: no topic {topic!r} (topics: {found})")
            wrong = [c.msgtype for c in connections if c.msgtype not in JOINT_STATE_TYPES]
            if wrong:
                raise LogFormatError(f"{where}: is {wrong[0]}, expected sensor_msgs/msg/JointState")
            chunk = _Chunk(chunk_size, robot.n)
            decode = _JointStateDecoder() if reader.is2 else None
            for connection, receive, raw in reader.messages(connections=connections):
                msg = decode(raw) if decode is not None else None
                if msg is None:
                    msg = reader.deserialize(raw, connection.msgtype)
                for s in merger.add(msg, receive):
                    chunk.add(s)
                if chunk.size == chunk_size:
                    samples += chunk.size
                    log = checks.log(chunk, faults)
                    if ready is not None:
                        yield ready
                    ready, chunk = log, _Chunk(chunk_size, robot.n)
            merger.finish()
            samples += chunk.size
            if chunk.size or ready is None:
                log = checks.log(chunk, faults)
                if ready is not None:
                    yield ready
                ready = log
            faults.check()
            if samples < 2:
                raise LogFormatError(f"{where}: the bag has only {samples} sample; the observer needs at least two "
                                     "(it integrates over time)")
            checks.finish()
            if len(ready):
                yield ready
            faults.report(merger.messages, merger.truncated)
    except (AnyReaderError, KeyError, ValueError, AssertionError, struct.error) as exc:
        raise LogFormatError(f"cannot read bag {path}: {exc}") from exc
    except FileNotFoundError as exc:  # a folder without the bag's metadata.yaml, say
        raise LogFormatError(f"cannot read bag {path}: {exc} (a ROS 2 bag folder holds metadata.yaml)") from exc


FAULT_KINDS = {"joint": "lacking a joint", "repeat": "giving a joint twice", "time": "with a stamp not after the last",
               "value": "with bad values"}
"""The faults of a bag's messages, by kind, as the warning of a tolerated bag counts them."""


class _Faults:
    """The faults of a bag: the first one raised (unless tolerated), all counted by kind."""

    def __init__(self, where: str, tolerate: bool) -> None:
        self.where, self.tolerate = where, tolerate
        self.counts = dict.fromkeys(FAULT_KINDS, 0)
        self.first: tuple[int, str] | None = None  # (message index, text) of the earliest fault

    def add(self, kind: str, index: int, text: str, count: int = 1) -> None:
        self.counts[kind] += count
        if self.first is None or index < self.first[0]:
            self.first = (index, text)

    def merger(self, kind: str, index: int, text: str) -> None:
        self.add(kind, index, text)

    def check(self) -> None:
        """Raise the earliest fault so far, unless tolerated (called as each chunk is checked,
        so that the error names the first faulty message)."""
        if self.first is not None and not self.tolerate:
            raise LogFormatError(f"{self.where}: {self.first[1]}")

    def report(self, messages: int, truncated: int) -> None:
        """The one warning of a tolerated bag's skipped samples (and of a split recording's last
        incomplete ones)."""
        skipped = sum(self.counts.values())
        if skipped:
            kinds = ", ".join(f"{k} {FAULT_KINDS[name]}" for name, k in self.counts.items() if k)
            first = self.first[1] if self.first is not None else ""
            warnings.warn(f"{self.where}: skipped {skipped} of {messages} messages (tolerated faults: {kinds}); "
                          f"the first: {first}", VfsensorWarning, stacklevel=3)
        if truncated:
            warnings.warn(f"{self.where}: the recording ends within a sample split across publishers: its last "
                          f"{truncated} incomplete message(s) are left out", VfsensorWarning, stacklevel=3)


class _MessageChecks(_Checks):
    """A table's checks, on a bag's samples: they name the message (index, stamp) for a line."""

    def at(self, chunk: Any, i: int) -> str:
        return f"message {int(chunk.index[i])} (t = {int(chunk.t[i]) * 1e-9:.9f} s)"


class _BagChecks:
    """``vfsensor.io.log``'s checks of a table, run on each chunk of a bag's samples."""

    def __init__(self, path: Path, topic: str, robot: RobotModel, tolerate: bool, use_dq: bool) -> None:
        self.where = Path(f"{path} {topic}")  # (named in the checks' warnings)
        self.robot, self.tolerate, self.use_dq = robot, tolerate, use_dq
        self._checks: _MessageChecks | None = None

    def log(self, chunk: _Chunk, faults: _Faults) -> Log:
        """The chunk's samples as a log, checked; faulty samples noted in ``faults`` and left out."""
        k = chunk.size
        t, q, tau = seconds(chunk.t[:k]), chunk.q[:k], chunk.tau[:k]
        dq = chunk.dq[:k] if chunk.has_dq and self.use_dq else None
        if self._checks is None:  # (velocities or none: known from the first sample)
            names = self.robot.joint_names
            layout = _Layout([f"q:{nm}" for nm in names], [f"tau:{nm}" for nm in names],
                             [f"dq:{nm}" for nm in names] if dq is not None else None, [])
            self._checks = _MessageChecks(self.where, "message", self.robot, layout, self.tolerate)
        checks = self._checks
        fault = np.zeros(k, dtype=bool)
        checks.errors = []
        rows: Any = chunk  # (what the checks' at() reads: index and t, as a table's line numbers)
        checks.values(rows, t, q, dq, tau, fault)
        values = int(fault.sum())
        checks.time(rows, t, fault)
        faults.counts["value"] += values
        faults.counts["time"] += int(fault.sum()) - values
        for row, text in checks.errors:
            faults.add("value", int(chunk.index[row]), text, count=0)
        faults.check()
        if dq is not None and not checks.dq_checked:
            checks.derivative(t, q, dq, fault)
        checks.good += int((~fault).sum())
        if fault.any():
            keep = ~fault
            t, q, tau, dq = t[keep], q[keep], tau[keep], None if dq is None else dq[keep]
        return Log(t=t, q=q, tau=tau, dq=dq, extra={})

    def finish(self) -> None:
        if self._checks is not None:
            self._checks.finish()


class _JointStateDecoder:
    """``sensor_msgs/msg/JointState`` from little-endian CDR, three times faster than the
    generic deserializer (which stays the fallback: None for any other encoding)."""

    def __init__(self) -> None:
        self._names: dict[bytes, list[str]] = {}

    def __call__(self, raw: Any) -> Any:
        data = memoryview(raw)
        if len(data) < 16 or data[1] != 1:
            return None
        buf = data[4:]  # CDR aligns relative to the end of the encapsulation header
        sec, nanosec, length = struct.unpack_from("<iII", buf, 0)
        pos = 12 + length
        pos += -pos % 4
        start = pos
        (count,) = struct.unpack_from("<I", buf, pos)
        pos += 4
        for _ in range(count):
            pos += -pos % 4
            pos += 4 + struct.unpack_from("<I", buf, pos)[0]
        key = bytes(buf[start:pos])
        names = self._names.get(key)
        if names is None:
            names = self._names[key] = _names(buf, start, count)
        arrays = []
        for _ in range(3):
            pos += -pos % 4
            (size,) = struct.unpack_from("<I", buf, pos)
            pos += 4
            if size:
                pos += -pos % 8
            arrays.append(np.frombuffer(buf, "<f8", size, pos))
            pos += 8 * size
        return SimpleNamespace(header=SimpleNamespace(stamp=SimpleNamespace(sec=sec, nanosec=nanosec)),
                               name=names, position=arrays[0], velocity=arrays[1], effort=arrays[2])


def _names(buf: memoryview, pos: int, count: int) -> list[str]:
    """``count`` CDR strings from ``pos`` (after the sequence length)."""
    names = []
    pos += 4
    for _ in range(count):
        pos += -pos % 4
        (length,) = struct.unpack_from("<I", buf, pos)
        names.append(bytes(buf[pos + 4:pos + 3 + length]).decode())
        pos += 4 + length
    return names


class _Chunk:
    """Samples gathered into preallocated arrays (a few bytes of overhead per sample)."""

    def __init__(self, capacity: int, n: int) -> None:
        self.t = np.empty(capacity, dtype=np.int64)  # [ns]
        self.index = np.empty(capacity, dtype=np.int64)  # the message that completed each sample
        self.q, self.dq, self.tau = np.empty((capacity, n)), np.empty((capacity, n)), np.empty((capacity, n))
        self.size, self.has_dq = 0, True

    def add(self, s: JointSample) -> None:
        k = self.size
        self.t[k], self.index[k], self.q[k], self.tau[k] = s.stamp, s.index, s.q, s.tau
        if s.dq is None:
            self.has_dq = False
        else:
            self.dq[k] = s.dq
        self.size += 1


def read_bag(path: str | Path, robot: RobotModel, **kwargs: Any) -> Log:
    """A whole bag as one log (``iter_bag``'s chunks joined): for short recordings."""
    chunks = list(iter_bag(path, robot, **kwargs))
    dq = None if chunks[0].dq is None else np.concatenate([c.dq for c in chunks if c.dq is not None])
    return Log(t=np.concatenate([c.t for c in chunks]), q=np.concatenate([c.q for c in chunks]),
               tau=np.concatenate([c.tau for c in chunks]), dq=dq, extra={})


def rosbags_factory(typestore: Typestore = TYPESTORE) -> Make:
    """``make(msgtype, **fields)`` for rosbags' message classes; fields left out get their
    defaults (zeros, empty strings and sequences), as rclpy's classes do."""
    def default(spec: tuple[Any, Any]) -> Any:
        kind, detail = spec
        if kind == 1:  # base type
            name = detail[0]
            return "" if name in ("string", "wstring") else False if name == "bool" else \
                0.0 if name.startswith("float") else 0
        if kind == 2:  # a message
            return make(detail)
        sub, length = detail
        if kind == 3:  # fixed-size array
            if sub[0] == 1 and sub[1][0] in _DTYPES:
                return np.zeros(length, dtype=_DTYPES[sub[1][0]])
            return [default(sub) for _ in range(length)]
        if sub[0] == 1 and sub[1][0] in _DTYPES:  # sequence
            return np.zeros(0, dtype=_DTYPES[sub[1][0]])
        return []

    def make(msgtype: str, **fields: Any) -> Any:
        cls = typestore.types[msgtype]
        for name, spec in typestore.fielddefs[msgtype][1]:
            if name not in fields:
                fields[name] = default((int(spec[0]), spec[1]))
            elif isinstance(fields[name], np.ndarray) and int(spec[0]) in (3, 4):  # serialized from its buffer
                fields[name] = np.ascontiguousarray(fields[name], dtype=_DTYPES.get(spec[1][0][1][0]))
        return cls(**fields)

    return make


def write_joint_states(path: str | Path, t: Any, joint_names: list[str], q: Any, tau: Any, dq: Any = None,
                       storage: str = "mcap", topic: str = "/joint_states") -> None:
    """A ``sensor_msgs/JointState`` bag from arrays: one message per sample, stamped with t.

    Args:
        path: the bag to create (a folder for ROS 2 storage, a ``.bag`` file for "ros1").
        t: (N,) time [s], >= 0, strictly increasing; joint_names: the m names of the columns.
        q, tau: (N, m) positions [rad] and efforts [Nm]; dq: (N, m) [rad/s] or None.
        storage: "mcap" or "sqlite3" (ROS 2), or "ros1".
    """
    if storage not in STORAGES:
        raise InputError(f"storage must be one of {', '.join(STORAGES)}, got {storage!r}")
    t = np.asarray(t, dtype=float)
    m = len(joint_names)
    arrays = {"q": np.asarray(q, dtype=float), "tau": np.asarray(tau, dtype=float)}
    if dq is not None:
        arrays["dq"] = np.asarray(dq, dtype=float)
    for name, a in arrays.items():
        if a.shape != (t.size, m):
            raise InputError(f"{name} must be ({t.size}, {m}) for {t.size} samples of {m} joints, got {a.shape}")
        bad = ~np.isfinite(a).all(axis=1)  # (a bag that read_bag would then refuse)
        if bad.any():
            raise InputError(f"{name} has NaN or infinite values (first at sample {int(np.argmax(bad))})")
    check_time(t, "write_joint_states", first_line=None)
    if t.size and t[0] < 0:
        raise InputError(f"bag time stamps must be >= 0 s, got t[0] = {t[0]}")
    path = Path(path)
    if path.exists():
        raise InputError(f"{path} exists already: a bag is never overwritten")
    empty = np.zeros(0)
    ros1 = storage == "ros1"
    store = get_typestore(Stores.ROS1_NOETIC) if ros1 else TYPESTORE
    make = rosbags_factory(store)
    msgtype = "sensor_msgs/msg/JointState"
    writer: Any = Writer1(path) if ros1 else Writer(
        path, version=9, storage_plugin=StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3)
    serialize = store.serialize_ros1 if ros1 else store.serialize_cdr
    with writer:
        connection = writer.add_connection(topic, msgtype, typestore=store)
        for i in range(t.size):
            ns = stamp_ns(t[i])
            header = make("std_msgs/msg/Header", stamp=make("builtin_interfaces/msg/Time", sec=ns // 1_000_000_000,
                                                             nanosec=ns % 1_000_000_000))
            msg = make(msgtype, header=header, name=list(joint_names), position=arrays["q"][i],
                       velocity=arrays["dq"][i] if dq is not None else empty, effort=arrays["tau"][i])
            writer.write(connection, ns, serialize(msg, msgtype))


_LATCHED_QOS = Qos(QosHistory.KEEP_LAST, 1, QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL,
                   QosTime(0, 0), QosTime(0, 0), QosLiveliness.AUTOMATIC, QosTime(0, 0), False)


class BagWriter:
    """The sensor's results as a ROS 2 bag folder with MCAP storage, one ``write`` per tick.

    The topics are ``vfsensor.ros.adapter``'s: residual, detection, per contact its wrench,
    point and force std, an arrow marker per contact, ``/robot_description``, ``/tf_static``,
    ``/tf`` and the robot's meshes (``/vfsensor/robot``), so that Foxglove's 3D panel shows
    the robot moving with its force arrows from the file alone. The bag is
    written into a temporary folder and renamed at the end: an exception leaves no partial
    output, and a previous bag at ``path`` intact until the new one is complete.

    Args:
        path: the bag folder to write (replacing a previous bag or an empty folder; any
            other file or folder there is refused).
        robot: the sensor's robot.
        urdf_text: the URDF for ``/robot_description`` (default: the robot's file).
        kwargs: ``tf_rate`` [Hz], ``force_scale`` [m/N] (see ``OutputMessages``).
    """

    def __init__(self, path: str | Path, robot: RobotModel, urdf_text: str | None = None, **kwargs: Any) -> None:
        self.path = Path(path).resolve()  # (a name to write under even for ".")
        self.robot = robot
        self.outputs = OutputMessages(robot, rosbags_factory(), urdf_text, **kwargs)
        self._tmp: Path | None = None
        self._writer: Writer | None = None
        self._connections: dict[str, Any] = {}

    def __enter__(self) -> BagWriter:
        self.open()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()

    def open(self) -> None:
        """Start writing (into a temporary folder beside ``path``); OutputError if ``path`` is
        there and is neither an empty folder nor a ROS 2 bag (replaced, it would be lost)."""
        if not _replaceable(self.path):
            raise OutputError(f"output {self.path} exists and is not a ROS 2 bag folder (only a bag or an "
                              "empty folder is replaced): choose another output path, or a .csv or .parquet file")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._tmp = Path(tempfile.mkdtemp(prefix=temporary_prefix(self.path), dir=self.path.parent))
        self._writer = Writer(self._tmp / self.path.name, version=9, storage_plugin=StoragePlugin.MCAP)
        # zstd chunks (which Foxglove reads): the residual's names and the detection's strings
        # repeat every tick and shrink the file about tenfold
        self._writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        self._writer.open()

    def write(self, estimate: Any) -> None:
        """Write one tick's messages: an ``Estimate``, or for a residual-only run anything with
        ``t`` [s] and ``residual`` (n,) [Nm] (see ``OutputMessages.tick``)."""
        if self._writer is None:
            raise InputError("BagWriter is not open: use it as a context manager")
        ns = stamp_ns(estimate.t)
        for topic, msgtype, msg in self.outputs.tick(estimate):
            connection = self._connections.get(topic)
            if connection is None:
                qos = [_LATCHED_QOS] if topic in LATCHED else []
                connection = self._writer.add_connection(topic, msgtype, typestore=TYPESTORE,
                                                         offered_qos_profiles=qos)
                self._connections[topic] = connection
            self._writer.write(connection, ns, TYPESTORE.serialize_cdr(msg, msgtype))

    def close(self) -> None:
        """Finish the bag and move it to ``path`` (replacing a previous one)."""
        if self._writer is None or self._tmp is None:
            return
        self._writer.close()
        self._writer = None
        if self.path.exists():  # the previous bag goes into the folder that is removed
            os.replace(self.path, self._tmp / (self.path.name + ".old"))
        os.replace(self._tmp / self.path.name, self.path)
        shutil.rmtree(self._tmp, ignore_errors=True)
        self._tmp = None

    def abort(self) -> None:
        """Drop what was written; ``path`` is left as it was."""
        if self._writer is not None:
            self._writer.abort()
            self._writer = None
        if self._tmp is not None:
            shutil.rmtree(self._tmp, ignore_errors=True)
            self._tmp = None


def _replaceable(path: Path) -> bool:
    """Whether a new bag may replace what is at ``path``: nothing, an empty folder, or a bag
    folder (its metadata.yaml and storage files, nothing else)."""
    if not path.exists():
        return True
    if not path.is_dir():
        return False
    entries = list(path.iterdir())
    return not entries or ((path / "metadata.yaml").is_file() and all(
        e.is_file() and (e.name == "metadata.yaml" or e.suffix in (".mcap", ".db3")) for e in entries))
