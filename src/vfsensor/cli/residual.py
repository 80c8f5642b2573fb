"""``vfsensor residual LOG --robot R --gain K --out OUT.csv``: the residual r(t)."""

from __future__ import annotations

import argparse

from vfsensor.cli.common import add_observer, add_robot, load_robot, make_sensor, prepare_output, run_to_table


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("residual", help="external joint torque estimate (momentum observer) of a log")
    p.add_argument("log", help="joint-signal log: CSV or Parquet (t, q1..qn or q:<joint>, [dq..], tau..), "
                                "or a ROS bag of JointState")
    add_robot(p)
    add_observer(p)
    p.add_argument("--out", required=True,
                   help="output: a .csv or .parquet table (t, r1..rn [Nm], valid), or a ROS 2 bag (MCAP) folder: "
                        "a name without a suffix")
    p.set_defaults(run=run, tare=0.0)


def run(args: argparse.Namespace) -> None:
    prepare_output(args)
    robot = load_robot(args)
    summary = run_to_table(args, make_sensor(args, robot, locate=False), residual_only=True)
    print(f"wrote {summary.samples} samples to {args.out}")
