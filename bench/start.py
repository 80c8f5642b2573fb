"""Start-up time of the command line: ``python bench/start.py [--repeat N] [--json OUT]``.

Times, each in a fresh process and wall clock, ``vfsensor --help`` and ``vfsensor residual``
over a 10-sample LWR log (its whole run, so the time to its first sample and a little more),
against the floor measured in the same rounds: ``python -c "import numpy, pinocchio"``, the
two imports the residual needs whatever the code around them. The commands take turns in
every round, so a busy machine slows them alike; prints the minimum and the median of each
[s], wall clock and CPU time (user + system: what a busy machine inflates less), and the
residual's ratio to the floor and its overhead over it [ms].

The processes run the vfsensor of this source tree with their bytecode cached in a temporary
folder (as an installed package has it), even if PYTHONDONTWRITEBYTECODE is set.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

SRC = Path(__file__).resolve().parents[1] / "src"
sys.path.insert(0, str(SRC))

from vfsensor.benchmark import motion  # noqa: E402
from vfsensor.io.table import TableWriter  # noqa: E402
from vfsensor.model import RobotModel  # noqa: E402


def tiny_log(path: Path, samples: int = 10) -> None:
    """``samples`` rows of the LWR moving (t, q1..q7, dq1..dq7, tau1..tau7)."""
    robot = RobotModel("lwr4")
    t, q, dq, tau = motion(robot, samples)
    cols = {"t": t}
    for name, block in (("q", q), ("dq", dq), ("tau", tau)):
        cols |= {f"{name}{j + 1}": block[:, j] for j in range(robot.n)}
    with TableWriter(path) as out:
        out.write(cols)


def timed(argv: list[str], env: dict[str, str]) -> tuple[float, float]:
    """(wall clock, CPU time) [s] of one process (which must succeed)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    subprocess.run(argv, env=env, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=20, help="rounds (default 20)")
    parser.add_argument("--json", help="also write the figures to this JSON file")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        log, out = Path(tmp) / "tiny.csv", Path(tmp) / "r.csv"
        tiny_log(log)
        env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
        env |= {"PYTHONPATH": os.pathsep.join([str(SRC), *filter(None, [env.get("PYTHONPATH")])]),
                "PYTHONPYCACHEPREFIX": str(Path(tmp) / "pycache")}
        commands = {
            "floor": [sys.executable, "-c", "import numpy, pinocchio"],
            "help": [sys.executable, "-m", "vfsensor", "--help"],
            "residual": [sys.executable, "-m", "vfsensor", "residual", str(log), "--robot", "lwr4", "--out",
                         str(out)],
        }
        for argv in commands.values():  # the bytecode is written here, not timed
            timed(argv, env)
        times: dict[str, list[tuple[float, float]]] = {name: [] for name in commands}
        for _ in range(args.repeat):
            for name, argv in commands.items():
                times[name].append(timed(argv, env))
    fig: dict[str, float] = {}
    for name, pairs in times.items():
        for k, clock in enumerate(("wall", "cpu")):
            seconds = [pair[k] for pair in pairs]
            fig[f"{name}_{clock}_min_s"], fig[f"{name}_{clock}_median_s"] = min(seconds), float(np.median(seconds))
        print(f"{name:9s} wall min {fig[f'{name}_wall_min_s']:.3f} s, median {fig[f'{name}_wall_median_s']:.3f} s; "
              f"CPU min {fig[f'{name}_cpu_min_s']:.3f} s, median {fig[f'{name}_cpu_median_s']:.3f} s")
    for clock in ("wall", "cpu"):
        for stat in ("min", "median"):
            floor, residual = fig[f"floor_{clock}_{stat}_s"], fig[f"residual_{clock}_{stat}_s"]
            fig[f"residual_ratio_{clock}_{stat}"] = residual / floor
            fig[f"residual_overhead_{clock}_{stat}_ms"] = 1e3 * (residual - floor)
            print(f"residual / floor ({clock}, {stat}): {fig[f'residual_ratio_{clock}_{stat}']:.2f}, "
                  f"overhead {fig[f'residual_overhead_{clock}_{stat}_ms']:.0f} ms")
    if args.json:
        Path(args.json).write_text(json.dumps(fig, indent=2) + "\n")


if __name__ == "__main__":
    main()
