"""Progress bars for long offline runs (tqdm on stderr, silent when not wanted)."""

from __future__ import annotations

import sys
from collections.abc import Iterable, Iterator
from typing import TypeVar

T = TypeVar("T")


def bar(items: Iterable[T], label: str, show: bool = True) -> Iterator[T]:
    """Iterate ``items`` with a progress bar named ``label`` when ``show`` is true and stderr
    is a terminal (no bar in logs, pipes, CI)."""
    if not show or not sys.stderr.isatty():  # tqdm's own test, without importing it (and multiprocessing)
        yield from items
        return
    from tqdm import tqdm

    yield from tqdm(items, desc=label, unit="tick", leave=False, mininterval=0.5)
