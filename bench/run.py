"""``make bench``: the perception benchmark (same as ``vfsensor bench``).

``python bench/run.py [FRAMES] [--json OUT.json]`` prints the figures (see
``vfsensor.benchmark``) and optionally writes them as JSON. Accuracy figures:
``python bench/accuracy.py``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from vfsensor.benchmark import format_figures, run_benchmark

if __name__ == "__main__":
    args = sys.argv[1:]
    out = None
    if "--json" in args:
        i = args.index("--json")
        out = Path(args[i + 1])
        del args[i: i + 2]
    figures = run_benchmark(frames=int(args[0]) if args else 30)
    print(format_figures(figures))
    if out is not None:
        out.write_text(json.dumps(figures, indent=2))
        print(f"written {out}")
