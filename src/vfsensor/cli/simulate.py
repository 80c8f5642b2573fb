"""``vfsensor simulate SCENARIO --out LOG.csv``: a log (or recording) from the MuJoCo world."""

from __future__ import annotations

import argparse

from vfsensor.io.log import write_table
from vfsensor.sim.scenarios import SCENARIOS, scenario
from vfsensor.sim.world import SensorNoise


def register(sub: argparse._SubParsersAction) -> None:
    listing = "; ".join(f"{name}: {s.description}" for name, s in SCENARIOS.items())
    p = sub.add_parser("simulate", help="record joint signals (and ground truth) from the MuJoCo world",
                       description=f"Scenarios: {listing}.")
    p.add_argument("scenario", help=f"one of: {', '.join(SCENARIOS)}")
    p.add_argument("--out", required=True, help="output log (CSV)")
    p.add_argument("--duration", type=float, default=None, help="seconds to simulate (default: the scenario's)")
    p.add_argument("--noise", choices=["none", "realistic"], default="none",
                   help="sensor imperfections: encoder quantization, velocity and torque noise")
    p.add_argument("--seed", type=int, default=0, help="random seed of the sensor noise")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> None:
    chosen = scenario(args.scenario)
    noise = SensorNoise.realistic(args.seed) if args.noise == "realistic" else None
    recording = chosen.run(args.duration or chosen.duration, noise, True)
    write_table(args.out, recording.columns())
    print(f"wrote {len(recording.t)} samples to {args.out}")
