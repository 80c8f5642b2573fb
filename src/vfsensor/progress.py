"""Progress bars for long offline runs (tqdm on stderr, silent when not wanted).

A bar shows the count done, the total and the time left whenever the total is known: from
``len(items)``, from ``total``, or, for a stream whose length only the file tells (a log read
in chunks), from ``expect``, which the command that opens the file sets around the run.
"""

from __future__ import annotations

import contextlib
import shutil
import sys
from collections.abc import Callable, Iterable, Iterator
from contextvars import ContextVar
from pathlib import Path
from typing import TypeVar

T = TypeVar("T")
WIDTH = 100  # [characters]: the bar's width when the terminal's is unknown, and at most
UNITS = {"samples": "sample", "localize": "frame", "simulate": "step", "touch episodes": "episode",
         "closed loop": "step", "residual": "sample"}

_expected: ContextVar[Callable[[], int | None] | None] = ContextVar("expected", default=None)


@contextlib.contextmanager
def expect(total: Callable[[], int | None]) -> Iterator[None]:
    """Within the block, a bar over items without a length takes its total from ``total()``
    (called only when a bar is shown: counting costs a pass over the file's metadata or bytes)."""
    token = _expected.set(total)
    try:
        yield
    finally:
        _expected.reset(token)


def bar(items: Iterable[T], label: str, show: bool = True, total: int | None = None) -> Iterator[T]:
    """Iterate ``items`` with a progress bar named ``label`` when ``show`` is true and stderr
    is a terminal (no bar in logs, pipes, CI). ``total``: the number of items, if ``items``
    has no length (else the ``expect``-ed one, if any)."""
    if not show or not sys.stderr.isatty():  # tqdm's own test, without importing it (and multiprocessing)
        yield from items
        return
    if total is None:
        try:
            total = len(items)  # type: ignore[arg-type]
        except TypeError:
            counter = _expected.get()
            total = counter() if counter is not None else None
    from tqdm import tqdm

    # the size given, not tqdm's own guess: a terminal that reports 0 x 0 (a pty nobody sized, as
    # under `script` or some CI runners) made tqdm hide the bar as if it were below the screen
    size = shutil.get_terminal_size((WIDTH, 24))
    yield from tqdm(items, desc=label, total=total, unit=UNITS.get(label, "step"), unit_scale=True, leave=False,
                    mininterval=0.5, ncols=min(size.columns or WIDTH, WIDTH), nrows=size.lines or 24,
                    dynamic_ncols=False)


def log_length(path: str | Path, topic: str = "/joint_states") -> Callable[[], int | None]:
    """A counter of the samples in the log at ``path``, for ``expect``: the rows of a Parquet
    file (its metadata), the non-blank lines after a CSV's header, the messages on a bag's
    ``topic`` (several joint messages may make one sample: an upper bound). None if unknown."""
    def count() -> int | None:
        file = Path(path)
        suffix = file.suffix.lower()
        try:
            if suffix in (".parquet", ".pq"):
                import pyarrow.parquet as pq

                return int(pq.ParquetFile(file).metadata.num_rows)
            if suffix == ".csv":
                lines, last = 0, b"\n"
                with file.open("rb") as fh:
                    while block := fh.read(1 << 24):
                        lines += block.count(b"\n")
                        last = block
                return max(lines + (not last.endswith(b"\n")) - 1, 0)  # the last line may lack its \n; the header
            from rosbags.highlevel import AnyReader

            with AnyReader([file]) as reader:
                return sum(c.msgcount for c in reader.connections if c.topic == topic) or None
        except Exception:  # a bar without its total, never a failed run: the reader names the problem
            return None
    return count
