"""The joint-signal log: a CSV or Parquet table (the suffix decides), or a ROS bag.

Columns: ``t`` [s], strictly increasing; joint positions [rad], optional velocities
[rad/s] and the joint torques applied by the drives [Nm], either numbered in the robot's
chain order (``q1..qn``, ``dq1..dqn``, ``tau1..taun``) or named by joint, in any order
(``q:<joint>``, ``dq:<joint>``, ``tau:<joint>``, matched to ``RobotModel.joint_names``).
Any other column (ground truth such as ``tau_ext1..n``) is carried along in ``Log.extra``.

Logs are read in chunks (``iter_log``), so memory stays flat whatever the length, and every
check runs across chunk boundaries too. Bad data (not a number, NaN, time going back,
positions outside the joint limits, impossible velocities or torques) is an error naming the
line and column, unless ``tolerate_faults``: then the sample is kept, marked in ``Log.fault``,
and must be skipped by the consumer. Suspect but possible data (gaps, rates under 100 Hz,
float32 time stamps, velocities far beyond the URDF's limits, dq that is not the derivative
of q) gets one VfsensorWarning per kind and file.
"""

from __future__ import annotations

import re
import warnings
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from vfsensor.errors import InputError, LogFormatError, VfsensorWarning
from vfsensor.io.table import Chunk, TableReader, TableWriter, read_table, table_format, write_table

if TYPE_CHECKING:
    from vfsensor.model import RobotModel

Array = NDArray[np.float64]
__all__ = ["Log", "TableWriter", "check_time", "iter_log", "read_log", "read_table", "write_table"]

BAG_SUFFIXES = (".mcap", ".db3", ".bag")
LIMIT_MARGIN = 0.05  # [rad] beyond a joint limit before a position is refused (encoder overshoot)
IMPOSSIBLE = 10.0  # x the URDF's velocity or effort limit: refused as bad data
FAR_BEYOND = 1.5  # x the limit: warned about
NO_LIMIT_DQ, NO_LIMIT_TAU = 1e3, 1e5  # [rad/s], [Nm]: impossible when the URDF gives no limit
MIN_RATE = 100.0  # [Hz]: slower logs are warned about (the observer's Euler step degrades)
GAP = 5.0  # x the median sample period: a time gap
RATE_SLACK = 1.001  # a median period this much over 1 / MIN_RATE is a slow log (jitter of a 100 Hz one is not)


@dataclass
class Log:
    """Joint signals of a run (or of a chunk of one).

    Attributes:
        t: (N,) [s]; q: (N, n) [rad]; tau: (N, n) [Nm]; dq: (N, n) [rad/s] or None;
        extra: other columns by name, each (N,);
        fault: (N,) True where a sample was bad and is to be skipped (only with
            ``tolerate_faults``; its values are as read, possibly NaN), else None.
    """

    t: Array
    q: Array
    tau: Array
    dq: Array | None = None
    extra: dict[str, Array] = field(default_factory=dict)
    fault: NDArray[np.bool_] | None = None

    @property
    def n(self) -> int:
        """Number of joints."""
        return int(self.q.shape[1])

    def __len__(self) -> int:
        return len(self.t)

    def columns(self) -> dict[str, Array]:
        """All columns by name (numbered joint columns), in the log's order."""
        cols = {"t": self.t}
        for name, arr in (("q", self.q), ("dq", self.dq), ("tau", self.tau)):
            if arr is not None:
                cols.update({f"{name}{j + 1}": arr[:, j] for j in range(self.n)})
        return cols | self.extra

    def extra_block(self, prefix: str) -> Array | None:
        """Extra columns ``prefix1..prefixn`` as (N, n), or None if absent (e.g. "tau_ext")."""
        names = [f"{prefix}{j + 1}" for j in range(self.n)]
        if not all(c in self.extra for c in names):
            return None
        return np.column_stack([self.extra[c] for c in names])


def is_bag(path: str | Path) -> bool:
    """Whether ``path`` names a ROS bag (a folder, ``.mcap``, ``.db3`` or ``.bag``) rather than a table."""
    path = Path(path)
    return path.is_dir() or path.suffix.lower() in BAG_SUFFIXES


def iter_log(path: str | Path, robot: RobotModel, *, chunk_size: int = 65536, use_dq: bool = True,
             tolerate_faults: bool = False, joint_states: str = "/joint_states",
             extra: bool = True) -> Iterator[Log]:
    """The log at ``path`` in chunks of about ``chunk_size`` samples, checked against ``robot``.

    Args:
        path: a ``.csv`` or ``.parquet`` table, or a ROS bag (folder, ``.mcap``, ``.db3``, ``.bag``).
        robot: the model whose joints the log holds (a RobotModel or its name; an int joint
            count checks the column layout only).
        chunk_size: samples per chunk.
        use_dq: read and check the velocity columns (False: ``Log.dq`` is None).
        tolerate_faults: mark bad samples in ``Log.fault`` instead of raising.
        joint_states: the JointState topic of a bag.
        extra: carry the other columns in ``Log.extra`` (False: leave them unread, which is faster).

    A bag is read by ``vfsensor.io.bag.iter_bag(path, robot, topic=joint_states,
    chunk_size=chunk_size, tolerate_faults=tolerate_faults, use_dq=use_dq)`` (faulty samples
    are skipped); ``extra`` applies to tables.

    Raises LogFormatError naming the file (and line and column) on bad input.
    """
    if isinstance(robot, str):  # a bundled robot's name or a URDF path
        from vfsensor.model import RobotModel

        robot = RobotModel.load(robot)
    if is_bag(path):
        check_bag_path(Path(path))
        try:
            from vfsensor.io.bag import iter_bag  # type: ignore[import-not-found,unused-ignore]
        except ImportError as exc:
            raise LogFormatError(f"{path}: reading ROS bags needs vfsensor.io.bag, which is not available "
                                 f"({exc}); convert the log to .csv or .parquet") from None
        return iter_bag(path, robot, topic=joint_states, chunk_size=chunk_size,  # type: ignore[no-any-return]
                        tolerate_faults=tolerate_faults, use_dq=use_dq)
    return _iter_table(Path(path), robot, chunk_size, use_dq, tolerate_faults, extra)


MAGIC = {b"\x89MCAP": ".mcap", b"SQLite format 3\x00": ".db3", b"#ROSBAG": ".bag"}  # file starts by format
FORMATS = {".mcap": "an MCAP file (ROS 2)", ".db3": "a SQLite3 bag (ROS 2)", ".bag": "a ROS 1 bag"}


def check_bag_path(path: Path) -> None:
    """LogFormatError saying what ``path`` is when it cannot be the bag it looks like: a
    folder without ``metadata.yaml`` (a ROS 2 bag folder has one), or a file whose content is
    not what its suffix says (an MCAP file renamed ``.bag``, say)."""
    if path.is_dir():
        if (path / "metadata.yaml").is_file():
            return
        inside = sorted(p.name for p in path.iterdir() if p.suffix.lower() in (*BAG_SUFFIXES, ".csv", ".parquet"))
        hint = f"; give one of its files instead ({', '.join(inside[:3])})" if inside else ""
        raise LogFormatError(f"cannot read bag {path}: a folder without metadata.yaml is not a ROS 2 bag folder (a "
                             f"bag folder holds metadata.yaml beside its .mcap or .db3 files){hint}")
    if not path.is_file():
        return  # the reader names a missing bag
    try:
        with path.open("rb") as fh:
            head = fh.read(16)
    except OSError:
        return
    if not head:
        raise LogFormatError(f"cannot read bag {path}: the file is empty")
    found = next((suffix for magic, suffix in MAGIC.items() if head.startswith(magic)), None)
    named = path.suffix.lower()
    if found == named:
        return
    if found is not None:
        raise LogFormatError(f"cannot read bag {path}: named {named} but it is {FORMATS[found]}: rename it "
                             f"{path.stem}{found}")
    raise LogFormatError(f"cannot read bag {path}: not {FORMATS.get(named, 'a bag')} (its first bytes are "
                         f"{head[:8]!r}); a log is a .csv or .parquet table or a ROS bag (.mcap, .db3, .bag or a "
                         "bag folder)")


def read_log(path: str | Path, robot: RobotModel | int | None = None, **options: Any) -> Log:
    """The whole log at ``path`` (small logs, tests); ``robot`` a model, a joint count or None
    (inferred from the columns); ``options`` as for ``iter_log``."""
    chunks = list(iter_log(path, robot, **options))  # type: ignore[arg-type]
    if not chunks:
        raise LogFormatError(f"{path}: no samples")
    extra = {k: np.concatenate([c.extra[k] for c in chunks]) for k in chunks[0].extra}
    dq = None if chunks[0].dq is None else np.concatenate([c.dq for c in chunks if c.dq is not None])
    fault = None if chunks[0].fault is None else np.concatenate([c.fault for c in chunks if c.fault is not None])
    return Log(t=np.concatenate([c.t for c in chunks]), q=np.concatenate([c.q for c in chunks]),
               tau=np.concatenate([c.tau for c in chunks]), dq=dq, extra=extra, fault=fault)


@dataclass
class _Layout:
    """Which table columns hold t, q, dq and tau, in the robot's joint order."""

    q: list[str]
    tau: list[str]
    dq: list[str] | None
    extra: list[str]


_NAMED = re.compile(r"^(q|dq|tau):(.+)$")


def _layout(names: list[str], robot: RobotModel | int | None, where: str, use_dq: bool) -> _Layout:
    n = robot if isinstance(robot, int) or robot is None else robot.n
    joints = None if isinstance(robot, int) or robot is None else list(robot.joint_names)

    def expects() -> str:
        if joints is None:
            return f"{n} joints"
        return f"{n} joints: {', '.join(joints)}"

    if "t" not in names:
        raise LogFormatError(f"{where}: missing column 't' (columns: {', '.join(map(repr, names[:12]))}"
                             f"{', ...' if len(names) > 12 else ''})")
    named: dict[str, dict[str, str]] = {"q": {}, "dq": {}, "tau": {}}
    for col in names:
        m = _NAMED.match(col)
        if m:
            named[m.group(1)][m.group(2).strip()] = col
    numbered = 0
    while f"q{numbered + 1}" in names:
        numbered += 1
    if named["q"] and numbered:
        raise LogFormatError(f"{where}: columns name joints both by number (q1..) and by name (q:<joint>); use one")
    if named["q"]:
        if joints is None:  # file order would be a guess
            raise LogFormatError(f"{where}: the columns name joints (q:<joint>); matching them to the robot's "
                                 "joints needs its model (a RobotModel, not a joint count)")
        order = joints
        cols: dict[str, list[str] | None] = {}
        for prefix in ("q", "tau", "dq"):
            missing = [j for j in order if j not in named[prefix]]
            if prefix == "dq" and len(missing) == len(order):
                cols["dq"] = None
                continue
            if missing:
                raise LogFormatError(f"{where}: no column {prefix}:{missing[0]}"
                                     + (f" (nor for {len(missing) - 1} more joints)" if len(missing) > 1 else "")
                                     + f"; the robot has {expects()}")
            cols[prefix] = [named[prefix][j] for j in order]
        q, tau, dq = cols["q"], cols["tau"], cols["dq"]
    else:
        if numbered == 0:
            raise LogFormatError(f"{where}: no joint position columns (q1..qn or q:<joint>); "
                                 + (f"the robot has {expects()}" if n is not None else f"columns: {', '.join(names)}"))
        if n is None:
            n = numbered
        if numbered != n:
            if f"q{numbered + 2}" in names:  # a gap in the numbering: one column is missing
                raise LogFormatError(f"{where}: no column q{numbered + 1} (the log has q{numbered + 2}); "
                                     f"the robot has {expects()}")
            raise LogFormatError(f"{where}: the log has {numbered} joint columns q1..q{numbered}, "
                                 f"the robot has {expects()}")
        missing = [f"tau{j + 1}" for j in range(n) if f"tau{j + 1}" not in names]
        if missing or f"tau{n + 1}" in names:
            raise LogFormatError(f"{where}: need columns tau1..tau{n} [Nm]; "
                                 + (f"missing {', '.join(missing)}" if missing else f"found tau{n + 1}"))
        has_dq = [f"dq{j + 1}" in names for j in range(n)]
        if any(has_dq) and not all(has_dq):
            raise LogFormatError(f"{where}: dq columns must be all of dq1..dq{n} or none")
        q = [f"q{j + 1}" for j in range(n)]
        tau = [f"tau{j + 1}" for j in range(n)]
        dq = [f"dq{j + 1}" for j in range(n)] if all(has_dq) else None
    assert q is not None and tau is not None
    used = {"t", *q, *tau, *(dq or ())}
    return _Layout(q, tau, dq if use_dq else None, [c for c in names if c not in used])


def _iter_table(path: Path, robot: RobotModel | int | None, chunk_size: int, use_dq: bool,
                tolerate: bool, extra: bool) -> Iterator[Log]:
    try:
        table_format(path)
    except InputError:
        raise LogFormatError(f"{path}: a log must be a .csv or .parquet table, or a ROS bag "
                             f"(folder, .mcap, .db3, .bag)") from None
    reader = TableReader(path)
    layout = _layout(reader.names, robot, str(path), use_dq)
    if not extra:
        layout.extra = []
    checks = _Checks(path, reader.unit, robot, layout, tolerate)
    wanted = ["t", *layout.q, *(layout.dq or ()), *layout.tau, *layout.extra]
    keep = set(wanted)
    chunks = reader.chunks(chunk_size, [c for c in reader.names if c in keep], tolerate)
    try:  # the reader is closed on every way out (a bad line, the consumer stopping), not at exit
        pending = next(chunks, None)
        if pending is None:
            raise LogFormatError(f"{path}: no data rows (only a header)")
        first = True
        while pending is not None:
            log = checks.log(pending)  # before reading on: the first bad line is the one named
            following = next(chunks, None)
            if first and following is None and len(pending) < 2:
                raise LogFormatError(f"{path}: the log has only {len(pending)} sample; the observer needs at "
                                     "least two (it integrates over time)")
            first = False
            yield log
            pending = following
        checks.finish()
    finally:
        chunks.close()
        reader.close()


class _Checks:
    """Every check of a log, with the state that carries them across chunks."""

    def __init__(self, path: Path, unit: str, robot: RobotModel | int | None, layout: _Layout,
                 tolerate: bool) -> None:
        self.path, self.unit, self.layout, self.tolerate = path, unit, layout, tolerate
        self.robot = None if isinstance(robot, int) or robot is None else robot
        self.warned: set[str] = set()
        self.t_last: float | None = None  # the last good time stamp [s]
        self.period: float | None = None  # median sample period [s], from the first chunk
        self.good = 0
        self.first_fault: str | None = None
        self.dq_checked = False
        self.gaps = 0  # time gaps seen, the largest [s] and where it is
        self.largest_gap: tuple[float, str] = (0.0, "")

    def warn(self, kind: str, message: str) -> None:
        if kind not in self.warned:
            self.warned.add(kind)
            warnings.warn(f"{self.path}: {message}", VfsensorWarning, stacklevel=4)

    def bad(self, fault: NDArray[np.bool_], rows: Any, message: str) -> None:
        """Mark ``rows`` ((N,) bool) faulty, ``message`` being about the first of them; unless
        tolerated, the chunk's earliest such message is raised once every check has run."""
        if not np.any(rows):
            return
        self.errors.append((int(np.flatnonzero(rows)[0]), message))
        if self.first_fault is None:
            self.first_fault = message
        fault |= rows

    def log(self, chunk: Chunk) -> Log:
        c, lay = chunk.columns, self.layout
        t = c["t"]
        q = np.column_stack([c[k] for k in lay.q])
        tau = np.column_stack([c[k] for k in lay.tau])
        dq = None if lay.dq is None else np.column_stack([c[k] for k in lay.dq])
        fault = np.zeros(len(t), dtype=bool) if chunk.unreadable is None else chunk.unreadable.copy()
        self.errors: list[tuple[int, str]] = []
        self.values(chunk, t, q, dq, tau, fault)
        self.time(chunk, t, fault)
        if self.errors and not self.tolerate:
            raise LogFormatError(f"{self.path}: {min(self.errors)[1]}")
        if dq is not None and not self.dq_checked:
            self.derivative(t, q, dq, fault)
        self.good += int((~fault).sum())
        return Log(t=t, q=q, tau=tau, dq=dq, extra={k: c[k] for k in lay.extra},
                   fault=fault if self.tolerate else None)

    def at(self, chunk: Chunk, i: int) -> str:
        return f"{self.unit} {int(chunk.lines[i])}"

    def values(self, chunk: Chunk, t: Array, q: Array, dq: Array | None, tau: Array,
               fault: NDArray[np.bool_]) -> None:
        blocks = [("t", t[:, None], ["t"]), ("q", q, self.layout.q), ("tau", tau, self.layout.tau)]
        if dq is not None and self.layout.dq is not None:
            blocks.append(("dq", dq, self.layout.dq))
        for _, arr, names in blocks:
            if np.isfinite(arr).all():  # the common case, in one pass
                continue
            bad = ~np.isfinite(arr) & ~fault[:, None]
            if bad.any():
                i, j = np.argwhere(bad)[0]
                self.bad(fault, bad.any(axis=1),
                         f"{self.at(chunk, i)}, column {names[j]!r} has missing, NaN or infinite values")
        if self.robot is None:
            return
        robot = self.robot
        lo, hi = robot.lower - LIMIT_MARGIN, robot.upper + LIMIT_MARGIN
        with np.errstate(invalid="ignore"):
            inside = bool(np.all(np.fmin.reduce(q, axis=0) >= lo) and np.all(np.fmax.reduce(q, axis=0) <= hi))
            out = np.zeros_like(q, dtype=bool) if inside else ((q < lo) | (q > hi)) & ~fault[:, None]
        if out.any():
            i, j = np.argwhere(out)[0]
            if np.nanmax(np.abs(q[~fault])) > 2 * np.pi + LIMIT_MARGIN:
                hint = "the positions look like degrees: vfsensor needs radians"
            else:
                hint = f"check the joint order: the robot expects {', '.join(robot.joint_names)}"
            self.bad(fault, out.any(axis=1),
                     f"{self.at(chunk, i)}, column {self.layout.q[j]!r}: {q[i, j]:.6g} rad is outside joint "
                     f"{robot.joint_names[j]}'s limits [{robot.lower[j]:.4g}, {robot.upper[j]:.4g}] rad; {hint}")
        specs: list[tuple[str, Array | None, list[str] | None, Array, float, str]] = [
                ("velocity", dq, self.layout.dq, robot.velocity_limit, NO_LIMIT_DQ, "rad/s"),
                ("torque", tau, self.layout.tau, robot.effort_limit, NO_LIMIT_TAU, "Nm")]
        for name, sig, cols, limit, fallback, unit in specs:
            if sig is None or cols is None:
                continue
            has = np.isfinite(limit) & (limit > 0)
            bound = np.where(has, IMPOSSIBLE * np.where(has, limit, 1.0), fallback)
            with np.errstate(invalid="ignore"):
                peak = np.fmax.reduce(np.abs(sig), axis=0)  # NaN-blind, without a warning
                if np.all(peak <= bound) and not np.any((peak > FAR_BEYOND * limit) & has):
                    continue
                absurd = (np.abs(sig) > bound) & ~fault[:, None]
                if absurd.any():
                    i, j = np.argwhere(absurd)[0]
                    self.bad(fault, absurd.any(axis=1),
                             f"{self.at(chunk, i)}, column {cols[j]!r}: {sig[i, j]:.6g} {unit} is impossible "
                             f"(over {bound[j]:.4g} {unit}, {IMPOSSIBLE:g}x the URDF's {name} limit; "
                             "units or joint order?)")
                high = (np.abs(sig) > FAR_BEYOND * limit) & has & ~fault[:, None]
            if high.any():
                i, j = np.argwhere(high)[0]
                self.warn(name, f"{self.at(chunk, i)}, column {cols[j]!r}: {sig[i, j]:.4g} {unit} is far beyond "
                                f"the URDF's {name} limit {limit[j]:.4g} {unit} (units or joint order?)")

    def time(self, chunk: Chunk, t: Array, fault: NDArray[np.bool_]) -> None:
        good = np.flatnonzero(~fault)
        if not good.size:
            return
        tg = t[good]
        before = -np.inf if self.t_last is None else self.t_last
        # A sample is out of order if it does not follow every good sample before it, or (when
        # tolerated) if it alone jumps ahead of the next one, which would otherwise be blamed.
        ahead = np.maximum.accumulate(np.concatenate([[before], tg]))[:-1]
        back = tg <= ahead
        if self.tolerate:
            after = np.concatenate([tg[1:], [np.inf]])
            back = (tg >= after) & (np.concatenate([[before], tg[:-1]]) < after)
            ahead = np.maximum.accumulate(np.concatenate([[before], np.where(back, -np.inf, tg)]))[:-1]
            back |= tg <= ahead
        if back.any():
            k = int(np.flatnonzero(back)[0])
            hint = ""
            if self._float32(tg):
                hint = (f" (the time stamps look like float32, whose resolution at t = {tg[k]:.6g} s is "
                        f"{np.spacing(np.float32(abs(tg[k]))):.3g} s: store them as float64)")
            rows = np.zeros(len(t), dtype=bool)
            rows[good[back]] = True
            self.bad(fault, rows, f"{self.at(chunk, int(good[k]))}: time stamps must increase strictly; "
                                  f"t = {float(tg[k])!r} follows t = {float(ahead[k])!r}{hint}")
            good = np.flatnonzero(~fault)
            tg = t[good]
            if not good.size:
                return
        dt = np.diff(np.concatenate([[] if self.t_last is None else [self.t_last], tg]))
        if self.period is None and dt.size:
            self.period = float(_median(dt))
            if self.period > RATE_SLACK / MIN_RATE:  # (a 100 Hz log's jitter is not a slow log)
                self.warn("rate", f"the sample rate is {1 / self.period:.4g} Hz, slower than the {MIN_RATE:g} Hz "
                                  "the observer is made for: its discretisation error grows with the sample period")
        if self.period is not None and dt.size:
            gap = np.flatnonzero(dt > GAP * self.period)
            if gap.size:  # counted over the whole file, warned about at its end
                self.gaps += int(gap.size)
                i = int(gap[np.argmax(dt[gap])])
                if dt[i] > self.largest_gap[0]:
                    k = i + (1 if self.t_last is None else 0)
                    self.largest_gap = (float(dt[i]), self.at(chunk, int(good[k])))
            if "float32" not in self.warned and self._float32(tg) and dt.size > 1 and np.ptp(dt) > 0:
                res = float(np.spacing(np.float32(np.max(np.abs(tg)))))
                if res > 0.01 * self.period:
                    self.warn("float32", f"the time stamps look like float32: their resolution at t = "
                                         f"{np.max(np.abs(tg)):.6g} s is {res:.3g} s, {res / self.period:.0%} of "
                                         "the sample period; store them as float64")
        self.t_last = float(tg[-1])

    @staticmethod
    def _float32(t: Array) -> bool:
        return bool(np.all(t.astype(np.float32).astype(np.float64) == t)) and bool(np.any(t != np.round(t)))

    def derivative(self, t: Array, q: Array, dq: Array, fault: NDArray[np.bool_]) -> None:
        """Warn if dq is not the time derivative of q (units, order, or a sign)."""
        good = ~fault[1:] & ~fault[:-1]
        dt = np.diff(t)
        if self.period is not None:
            good &= dt < GAP * self.period
        if good.sum() < 20:
            return
        fd = np.diff(q, axis=0)[good] / dt[good, None]
        mid = 0.5 * (dq[1:] + dq[:-1])[good]
        speed = _median(np.abs(fd))
        moving = speed > 0.02  # [rad/s]: slower joints are all encoder noise
        if not moving.any():
            return
        self.dq_checked = True
        mismatch = _median(np.abs(mid - fd))
        wrong = moving & (mismatch > 0.3 * speed + 0.01)
        if wrong.any():
            names = [self.layout.dq[j] for j in np.flatnonzero(wrong)] if self.layout.dq else []
            j = int(np.flatnonzero(wrong)[0])
            self.warn("dq", f"{', '.join(names)} do not match the time derivative of q (median mismatch "
                            f"{mismatch[j]:.3g} rad/s at a median speed of {speed[j]:.3g} rad/s): check their "
                            "units and order, or let vfsensor derive velocities from q (--no-dq)")

    def finish(self) -> None:
        if self.gaps:
            size, where = self.largest_gap
            what = "a time gap" if self.gaps == 1 else f"{self.gaps} time gaps"
            self.warn("gap", f"{what} over {GAP:g} sample periods ({self.period:.3g} s), the largest {size:.4g} s at "
                             f"{where}: the residual is not reliable across {'it' if self.gaps == 1 else 'them'}")
        if self.good < 2:
            raise LogFormatError(f"{self.path}: fewer than two usable samples"
                                 + (f"; the first fault: {self.first_fault}" if self.first_fault else ""))


def _median(x: Array) -> Array:
    """The median along axis 0 of finite values: np.median would import numpy.ma (~8 ms at
    start-up) to look for masked arrays."""
    s = np.sort(x, axis=0)
    return 0.5 * (s[(len(s) - 1) // 2] + s[len(s) // 2])


def check_time(t: Array, where: str, first_line: int | None = 2) -> None:
    """Raise LogFormatError unless time stamps are finite and strictly increasing.

    Args:
        t: (N,) time stamps [s].
        where: what to name in the message (a file, a table).
        first_line: the file line of sample 0 (2: after a header), or None for arrays held
            in memory, whose samples are named by index.
    """
    def at(k: np.ndarray | int) -> str:
        k = np.asarray(k)
        return f"lines {(k + first_line).tolist()}" if first_line is not None else f"samples {k.tolist()}"

    bad = np.flatnonzero(~np.isfinite(t))
    if bad.size:
        raise LogFormatError(f"{where}: column 't' has missing or non-finite values at {at(bad[:5])}")
    back = np.flatnonzero(np.diff(t) <= 0)
    if back.size:
        k = int(back[0])
        raise LogFormatError(f"{where}: time stamps must increase strictly; t = {t[k + 1]} "
                             f"follows t = {t[k]} ({at(np.array([k + 1]))})")
