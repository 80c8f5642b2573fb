"""The host's own pauses, which bound any call's maximum: ``python bench/host.py [--seconds 60]
[--json OUT.json]``.

Two measurements with no vfsensor code in them:

- **pauses**: the clock read in a tight loop for ``--seconds``; every gap between two reads
  longer than 50 us is a time the process did not run (the loop does nothing else), counted
  per minute above 0.1, 0.5 and 1 ms, with the longest.
- **slowdown**: a fixed NumPy computation (``vfsensor.benchmark.fixed_work``, small arrays as a
  tick's) of 100 and of 300 us, each timed as many times as fill ``--seconds`` / 4: its
  maximum over its median is what the host adds to a call of that length.

On a machine shared with other virtual machines both are far above a dedicated core's; the
maximum of a call of the camera-free search or of the residual-located tick cannot be below
the longest pause its calls happen to meet.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from vfsensor.benchmark import _stats, fixed_work

THRESHOLDS_MS = (0.1, 0.5, 1.0)


def pauses(seconds: float) -> dict[str, float]:
    """Gaps [ms] between clock reads of a loop that does nothing else, over ``seconds``."""
    clock = time.perf_counter
    gaps = []
    last = start = clock()
    end = start + seconds
    while last < end:
        now = clock()
        if now - last > 50e-6:
            gaps.append(now - last)
        last = now
    ms = 1e3 * np.array(gaps)
    minutes = (last - start) / 60.0
    out = {f"pauses_over_{t:g}_ms_per_min": float(np.sum(ms > t) / minutes) for t in THRESHOLDS_MS}
    return out | {"pause_max_ms": float(ms.max(initial=0.0))}


def slowdown(length_us: float, seconds: float) -> dict[str, float]:
    """Median and maximum [us] of a fixed computation of about ``length_us``, timed for ``seconds``."""
    work = fixed_work(length_us * 1e-6)
    times = []
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        t0 = time.perf_counter()
        work()
        times.append(time.perf_counter() - t0)
    median, p99 = _stats(times)
    key = f"fixed_{length_us:g}us"
    return {f"{key}_median_us": median, f"{key}_p99_us": p99, f"{key}_max_us": 1e6 * max(times)}


def main(argv: list[str] | None = None) -> dict[str, float]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0, help="length of the pause measurement [s]")
    parser.add_argument("--json", type=Path, help="write the figures to this file")
    args = parser.parse_args(argv)
    out = pauses(args.seconds)
    for length in (100.0, 300.0):
        out |= slowdown(length, args.seconds / 4)
    for key, value in out.items():
        print(f"{key:36s} {value:10.2f}")
    if args.json:
        args.json.write_text(json.dumps(out, indent=1) + "\n")
    return out


if __name__ == "__main__":
    main()
