"""``vfsensor bench [--json OUT.json]``: per-tick, offline and perception speed against
floors measured in the same run."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help="benchmark the ticks, offline runs and perception against measured floors",
                       description="Measures, in one run: the floor (the Pinocchio calls an observer tick needs) "
                                   "and every kind of sensor tick on a moving robot (median, p99, ratio to the "
                                   "floor); samples/s and peak memory of vfsensor residual and estimate over a "
                                   "long log; the perception step per 640x480 frame.")
    p.add_argument("--frames", type=int, default=30, help="simulated camera frames (default 30)")
    p.add_argument("--ticks", type=int, default=3000, help="sensor ticks per case (default 3000)")
    p.add_argument("--offline-minutes", type=float, default=10.0,
                   help="length of the offline log [min] (default 10; 0 skips the offline figures)")
    p.add_argument("--json", help="also write the figures to this JSON file")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> None:
    import json

    from vfsensor.benchmark import format_figures, run_benchmark
    from vfsensor.cli.common import check_json

    if args.json is not None:  # before the minutes of work, not after
        check_json(args.json)

    fig = run_benchmark(frames=args.frames, ticks=args.ticks, offline_minutes=args.offline_minutes, progress=True)
    print(format_figures(fig))
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(fig, indent=2))
