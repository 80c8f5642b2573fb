"""``vfsensor residual LOG.csv --robot R --gain K --out OUT.csv``: the residual r(t)."""

from __future__ import annotations

import argparse

from vfsensor.cli.common import add_observer, add_robot, make_observer
from vfsensor.io.log import read_log, write_table
from vfsensor.model import RobotModel


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("residual", help="external joint torque estimate (momentum observer) of a log")
    p.add_argument("log", help="joint-signal log (CSV: t, q1..qn, [dq1..dqn], tau1..taun)")
    add_robot(p)
    add_observer(p)
    p.add_argument("--out", required=True, help="output CSV: t, r1..rn [Nm]")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> None:
    robot = RobotModel.load(args.robot)
    log = read_log(args.log, robot.n)
    observer = make_observer(args, robot)
    r = observer.run(log.t, log.q, log.tau, None if args.no_dq else log.dq, progress=True)
    write_table(args.out, {"t": log.t} | {f"r{j + 1}": r[:, j] for j in range(robot.n)})
