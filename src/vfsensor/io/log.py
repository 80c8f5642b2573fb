"""The joint-signal log: CSV with a header.

Columns: ``t`` [s], strictly increasing; ``q1..qn`` [rad]; optional ``dq1..dqn`` [rad/s];
``tau1..taun`` [Nm], the joint torque applied by the drives. Any other column (ground
truth such as ``tau_ext1..n``) is carried along and ignored by the estimator.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vfsensor.errors import LogFormatError

Array = NDArray[np.float64]


@dataclass
class Log:
    """Joint signals of a run.

    Attributes:
        t: (N,) [s]; q: (N, n) [rad]; tau: (N, n) [Nm]; dq: (N, n) [rad/s] or None;
        extra: other columns by name, each (N,).
    """

    t: Array
    q: Array
    tau: Array
    dq: Array | None = None
    extra: dict[str, Array] = field(default_factory=dict)

    @property
    def n(self) -> int:
        """Number of joints."""
        return int(self.q.shape[1])

    def columns(self) -> dict[str, Array]:
        """All columns by name, in the log's order."""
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


def read_table(path: str | Path) -> dict[str, Array]:
    """A numeric CSV with a header, as named float columns; empty cells become NaN."""
    path = Path(path)
    try:
        with path.open(newline="") as fh:
            rows = list(csv.reader(fh))
    except (OSError, UnicodeDecodeError) as exc:
        raise LogFormatError(f"cannot read {path}: {exc}") from exc
    if not rows or not rows[0]:
        raise LogFormatError(f"{path}: empty file, expected a CSV header line")
    header = [h.strip() for h in rows[0]]
    if len(set(header)) != len(header):
        raise LogFormatError(f"{path}: duplicate column names in header {header}")
    body = [r for r in rows[1:] if r]
    if not body:
        raise LogFormatError(f"{path}: no data rows")
    data = np.full((len(body), len(header)), np.nan)
    for i, row in enumerate(body):
        if len(row) != len(header):
            raise LogFormatError(f"{path}: line {i + 2} has {len(row)} fields, header has {len(header)}")
        for j, cell in enumerate(row):
            cell = cell.strip()
            if cell:
                try:
                    data[i, j] = float(cell)
                except ValueError:
                    raise LogFormatError(f"{path}: line {i + 2}, column {header[j]!r}: "
                                         f"{cell!r} is not a number") from None
    return {h: data[:, j] for j, h in enumerate(header)}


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


def read_log(path: str | Path, n: int | None = None) -> Log:
    """Read and check a log; ``n`` is the robot's joint count, or None to infer it."""
    cols = read_table(path)
    where = str(path)
    if "t" not in cols:
        raise LogFormatError(f"{where}: missing column 't' (columns: {', '.join(cols)})")
    found = 0
    while f"q{found + 1}" in cols:
        found += 1
    if n is None:
        n = found
    if found != n:
        raise LogFormatError(f"{where}: the log has {found} joint columns q1..q{found}, "
                             f"the robot has {n} joints")
    if n == 0:
        raise LogFormatError(f"{where}: no joint position columns q1..qn")
    missing = [f"tau{j + 1}" for j in range(n) if f"tau{j + 1}" not in cols]
    if missing or f"tau{n + 1}" in cols:
        raise LogFormatError(f"{where}: need columns tau1..tau{n}; "
                             + (f"missing {', '.join(missing)}" if missing else f"found tau{n + 1}"))
    has_dq = [f"dq{j + 1}" in cols for j in range(n)]
    if any(has_dq) and not all(has_dq):
        raise LogFormatError(f"{where}: dq columns must be all of dq1..dq{n} or none")
    check_time(cols["t"], where)
    used = ["t"] + [f"{s}{j + 1}" for s in ("q", "tau") + (("dq",) if all(has_dq) else ()) for j in range(n)]
    for name in used:
        bad = np.flatnonzero(~np.isfinite(cols[name]))
        if bad.size:
            raise LogFormatError(f"{where}: column {name!r} has missing, NaN or infinite values "
                                 f"at lines {(bad[:5] + 2).tolist()}")

    def block(prefix: str) -> Array:
        return np.column_stack([cols[f"{prefix}{j + 1}"] for j in range(n)])

    return Log(t=cols["t"], q=block("q"), tau=block("tau"), dq=block("dq") if all(has_dq) else None,
               extra={k: v for k, v in cols.items() if k not in used})


def write_table(path: str | Path, columns: dict[str, Any]) -> None:
    """Write named columns (equal lengths) as CSV; NaN and None cells are left empty."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    names = list(columns)
    arrays = [np.asarray(columns[c], dtype=object) for c in names]
    lengths = {len(a) for a in arrays}
    if len(lengths) > 1:
        raise LogFormatError(f"columns of unequal lengths for {path}: {dict(zip(names, map(len, arrays)))}")

    def cell(v: Any) -> str:
        if v is None or (isinstance(v, float) and np.isnan(v)):
            return ""
        if isinstance(v, (float, np.floating)):
            return repr(float(v))
        return str(v)

    with path.open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(names)
        for row in zip(*arrays):
            writer.writerow([cell(v) for v in row])


def write_log(path: str | Path, log: Log) -> None:
    """Write a log in the documented format."""
    write_table(path, log.columns())
