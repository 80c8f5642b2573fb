"""``vfsensor simulate SCENARIO --out LOG.csv``: a log (or recording) from the MuJoCo world."""

from __future__ import annotations

import argparse
from pathlib import Path

from vfsensor.cli.common import add_robot, check_writable, inputs, load_robot, output_kind
from vfsensor.errors import InputError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("simulate", help="record joint signals (and ground truth) from the MuJoCo world",
                       description="Records a scenario ('vfsensor simulate list' lists them). The simulated "
                                   "robot is built from the same description as the model (--robot), so it "
                                   "is exactly the model.")
    p.add_argument("scenario", help="a scenario name, or 'list' to print them with what each does")
    p.add_argument("--out", help="output log (CSV or Parquet), or folder for the recording scenarios")
    add_robot(p, default="lwr4")
    p.add_argument("--link", default=None, help="the pushed link of 'push' (index or name; default 4)")
    p.add_argument("--duration", type=float, default=None,
                   help="seconds to simulate (default: the scenario's; touch recordings round up to whole "
                        "1.5 s episodes)")
    p.add_argument("--noise", choices=["none", "realistic"], default="none",
                   help="sensor imperfections: encoder quantization, velocity and torque noise, depth noise")
    p.add_argument("--seed", type=int, default=0, help="random seed")
    p.add_argument("--imperfect", type=int, default=None, metavar="SEED",
                   help="simulate a robot that differs from its URDF as a real one does (friction, links 10-20 %% "
                        "off, an unmodelled tool, torque offsets), drawn from SEED; the true values are written "
                        "beside the log as LOG.imperfect.toml")
    p.add_argument("--torque", choices=("sensor", "current"), default="sensor",
                   help="with --imperfect: joint torque sensors, or motor currents (rotor inertia and a torque "
                        "constant error too)")
    p.add_argument("--motion", type=int, default=None, metavar="SEED",
                   help="another smooth motion of the moving scenarios, drawn from SEED (an excitation for "
                        "calibration; default: the fixed test motion)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> None:
    from vfsensor._checks import scalar
    from vfsensor.io.table import refuse_overwriting_inputs, write_table
    from vfsensor.sim.scenarios import RECORDINGS, SCENARIOS, record_touches, scenario
    from vfsensor.sim.world import SensorNoise

    if args.scenario == "list":
        for name, s in SCENARIOS.items():
            print(f"{name:14s} {s.description}")
        for name, text in RECORDINGS.items():
            print(f"{name:14s} {text}")
        return
    if args.out is None:
        raise InputError("--out is required: the log (CSV or Parquet) or the recording folder to write")
    if args.duration is not None and scalar(args.duration, "--duration [s]", 0.0, strict=True) < 0.002:
        raise InputError(f"--duration must be at least 0.002 s (two samples at 1 kHz), got {args.duration}")
    if args.seed < 0:
        raise InputError(f"--seed must be >= 0, got {args.seed}")
    if args.scenario in RECORDINGS:
        check_writable(args.out, "--out")
        if Path(args.out).exists() and not Path(args.out).is_dir():
            raise InputError(f"--out {args.out}: a recording is a folder, and a file of that name exists")
    elif args.scenario in SCENARIOS:
        output_kind(args.out, bag=False)
        refuse_overwriting_inputs(args.out, inputs(args))  # the URDF, the --config file
    if args.payload is not None:
        raise InputError("--payload describes a load the real robot carries: the simulated robot has none")
    robot = load_robot(args)
    if args.scenario in RECORDINGS:
        folder = record_touches(args.out, seed=args.seed, duration=args.duration or 6.0,
                                hands=2 if args.scenario.endswith("-2") else 1,
                                noise=args.noise == "realistic", progress=True, robot=robot)
        print(f"wrote recording {folder}")
        return
    chosen = scenario(args.scenario)
    if args.link is not None and args.scenario != "push":
        raise InputError(f"--link is an option of the 'push' scenario, not of {args.scenario!r}")
    noise = SensorNoise.realistic(args.seed) if args.noise == "realistic" else None
    extra: dict = {"link": robot.link_index(args.link)} if args.link is not None else {}
    imperfect = None
    if args.imperfect is not None:
        from vfsensor.sim.imperfect import Imperfections

        if args.imperfect < 0:
            raise InputError(f"--imperfect must be a seed >= 0, got {args.imperfect}")
        imperfect = Imperfections.draw(robot, args.imperfect, current=args.torque == "current")
    elif args.torque != "sensor":
        raise InputError("--torque describes an --imperfect robot's torque sensing: give --imperfect SEED too")
    recording = chosen.run(args.duration or chosen.duration, noise, True, robot, imperfect=imperfect,
                           motion_seed=args.motion, **extra)
    write_table(args.out, recording.columns())
    print(f"wrote {len(recording.t)} samples of robot {args.robot} to {args.out}")
    if imperfect is not None:
        print(f"wrote the true robot's differences to {imperfect.save(f'{args.out}.imperfect.toml')}")
