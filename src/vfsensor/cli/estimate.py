"""``vfsensor estimate LOG.csv [--contact LINK:X,Y,Z ...] --out OUT.csv``: contact
detection, isolation, classification and, at given contact points, the contact forces."""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

from vfsensor.cli.common import add_observer, add_robot, floats, make_observer, per_joint
from vfsensor.detection import MODES, ContactDetector
from vfsensor.errors import InputError
from vfsensor.estimation import ContactPoint, estimate_forces
from vfsensor.io.log import read_log, write_table
from vfsensor.model import RobotModel
from vfsensor.progress import bar


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("estimate", help="contact detection, isolation, class and contact forces of a log",
                       description=(
                           "Runs the momentum observer over a joint-signal log, detects contacts (isolated link, "
                           "intentional touch or collision) and, for each --contact, estimates the force at that "
                           "point by the damped pseudo-inverse of eq. (10)/(11). A contact point is given in "
                           "base-frame coordinates at the first sample and moves with its link from then on."))
    p.add_argument("log", help="joint-signal log (CSV: t, q1..qn, [dq1..dqn], tau1..taun)")
    add_robot(p)
    add_observer(p)
    p.add_argument("--contact", action="append", default=[], metavar="LINK:X,Y,Z",
                   help="a contact point: link (1-based index or URDF name) and base-frame point [m] at the "
                        "first sample; repeat for several contacts")
    p.add_argument("--full-wrench", action="store_true", help="estimate a moment at each contact too (6 unknowns)")
    p.add_argument("--residual-std", default="0",
                   help="residual noise std [Nm], one or n values: adds f{k}_x_std.. columns when > 0")
    p.add_argument("--threshold", type=float, default=1.0, help="detection threshold r_t [Nm] (default 1.0)")
    p.add_argument("--mode", choices=MODES, default="norm", help="threshold the residual norm or each joint")
    p.add_argument("--collision-threshold", type=float, default=2.0,
                   help="high-pass residual norm [Nm] above which a contact is a collision (default 2.0)")
    p.add_argument("--highpass", type=float, default=15.0, help="classification high-pass cut-off [Hz] (default 15)")
    p.add_argument("--tare", type=float, default=0.0, metavar="SECONDS",
                   help="tare the detector on the first SECONDS of the log (robot at rest, untouched)")
    p.add_argument("--out", required=True, help="output CSV")
    p.set_defaults(run=run)


def parse_contact(text: str, robot: RobotModel) -> tuple[int, np.ndarray]:
    """``LINK:X,Y,Z`` -> (1-based link, base-frame point (3,) [m]); InputError otherwise."""
    link, sep, coords = text.partition(":")
    if not sep or not link.strip():
        raise InputError(f"--contact must be LINK:X,Y,Z (e.g. 4:-0.54,-0.14,0.33), got {text!r}")
    point = floats(coords, f"--contact {text!r} point")
    if point.shape != (3,) or not np.all(np.isfinite(point)):
        raise InputError(f"--contact point must be three finite numbers X,Y,Z [m], got {coords!r}")
    return robot.link_index(link.strip()), point


def run(args: argparse.Namespace) -> None:
    robot = RobotModel.load(args.robot)
    contacts = [parse_contact(c, robot) for c in args.contact]
    std = per_joint(args.residual_std, "--residual-std", robot.n)
    log = read_log(args.log, robot.n)
    observer = make_observer(args, robot)
    detector = ContactDetector(robot.n, args.threshold if args.mode == "norm" else np.full(robot.n, args.threshold),
                               mode=args.mode, collision_threshold=args.collision_threshold,
                               highpass_cutoff=args.highpass)
    dq = None if args.no_dq else log.dq
    if not (np.isfinite(args.tare) and 0 <= args.tare < log.t[-1] - log.t[0]):
        raise InputError(f"--tare must be >= 0 s and shorter than the log ({log.t[-1] - log.t[0]:.3f} s), "
                         f"got {args.tare}")
    if args.tare > 0:  # the residual at rest first: the detector needs its bias from the start
        rest = log.t < log.t[0] + args.tare
        detector.tare(observer.run(log.t[rest], log.q[rest], log.tau[rest], None if dq is None else dq[rest]))
        observer.reset()

    # Contact points: base frame at the first sample -> link frame (kinematics need q only).
    first = robot.update(log.q[0], np.zeros(robot.n))
    local = [(link, first.to_local(link, p)) for link, p in contacts]
    block = 6 if args.full_wrench else 3
    k = len(contacts)
    est = np.full((len(log.t), k, block), np.nan)
    stds = np.full((len(log.t), k, 3), np.nan)
    rank = np.full(len(log.t), np.nan)
    r = np.zeros((len(log.t), robot.n))
    contact, link, kind = [], [], []
    for i in bar(range(len(log.t)), "estimate", True):
        r[i] = observer.update(log.t[i], log.q[i], log.tau[i], None if dq is None else dq[i])
        d = detector.update(float(log.t[i]), r[i])
        contact.append(int(d.contact))
        link.append(d.link)
        kind.append(d.kind)
        if k:
            state = observer.state if observer.state is not None else robot.update(log.q[i], np.zeros(robot.n))
            points = [ContactPoint(j, state.to_world(j, pl)) for j, pl in local]
            e = estimate_forces(state, r[i], points, full_wrench=args.full_wrench, residual_std=std)
            est[i] = e.stacked.reshape(k, block)
            stds[i] = e.force_std()
            rank[i] = e.rank
    cols: dict[str, Any] = {"t": log.t} | {f"r{j + 1}": r[:, j] for j in range(robot.n)}
    cols |= {"contact": contact, "link": link, "kind": kind}
    for c in range(k):
        cols |= {f"f{c + 1}_{a}": est[:, c, j] for j, a in enumerate("xyz")}
        if args.full_wrench:
            cols |= {f"m{c + 1}_{a}": est[:, c, 3 + j] for j, a in enumerate("xyz")}
        if np.any(std > 0):
            cols |= {f"f{c + 1}_{a}_std": stds[:, c, j] for j, a in enumerate("xyz")}
    if k:
        cols["rank"] = [int(v) for v in rank]
    write_table(args.out, cols)
    events = sum(1 for a, b in zip([0, *contact], contact) if b and not a)
    print(f"wrote {len(log.t)} samples to {args.out}: {events} contact(s) detected"
          + (f", forces at {k} point(s)" if k else ""))
