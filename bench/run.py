"""``make bench``: the perception benchmark (same as ``vfsensor bench``), figures printed and
written to bench/results.json."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from vfsensor.benchmark import format_figures, run_benchmark

if __name__ == "__main__":
    figures = run_benchmark(frames=int(sys.argv[1]) if len(sys.argv) > 1 else 30)
    print(format_figures(figures))
    out = Path(__file__).with_name("results.json")
    out.write_text(json.dumps(figures, indent=2))
    print(f"written {out}")
