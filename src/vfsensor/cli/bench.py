"""``vfsensor bench [--json OUT.json]``: speed of the perception step (and estimation)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from vfsensor.benchmark import format_figures, run_benchmark


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help="benchmark the perception step on simulated 640x480 frames")
    p.add_argument("--frames", type=int, default=30, help="simulated frames (default 30)")
    p.add_argument("--json", help="also write the figures to this JSON file")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> None:
    fig = run_benchmark(frames=args.frames, progress=True)
    print(format_figures(fig))
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(fig, indent=2))
