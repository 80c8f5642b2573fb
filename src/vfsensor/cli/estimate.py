"""``vfsensor estimate LOG [--contact LINK:X,Y,Z ...] --out OUT.csv``: contact detection,
isolation, classification and the contact forces, at given points or located ones."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING, Any

from vfsensor.cli.common import (
    add_observer,
    add_robot,
    floats,
    load_robot,
    make_sensor,
    per_joint,
    prepare_output,
    run_to_table,
)
from vfsensor.errors import InputError

if TYPE_CHECKING:
    from vfsensor.model import RobotModel

MAX_REACH = 100.0  # [m] from the base: farther is no point on an arm (a unit or a typo)
MODES = ("norm", "joint")  # ContactDetector's modes (kept here: the parser imports nothing heavy)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("estimate", help="contact detection, isolation, class and contact forces of a log",
                       description=(
                           "Runs the virtual force sensor over a joint-signal log: the momentum observer, contact "
                           "detection (isolated link, intentional touch or collision) and the contact forces by "
                           "the pseudo-inverse of eq. (10)/(11). With --contact, forces are estimated at those "
                           "points at every sample (a point is given in base-frame coordinates at the first "
                           "sample and moves with its link); without, --localize residual locates each detected "
                           "contact from the residual (c1_link, c1_x.., c1_spread), --recording or --hands from a "
                           "camera or a hand tracker; with none of these, contacts are detected only."))
    p.add_argument("log", help="joint-signal log: CSV or Parquet (t, q1..qn or q:<joint>, [dq..], tau..), "
                                "or a ROS bag of JointState")
    add_robot(p)
    add_observer(p)
    p.add_argument("--contact", action="append", default=[], metavar="LINK:X,Y,Z",
                   help="a contact point: link (1-based index or URDF name) and base-frame point [m] at the "
                        "first sample; repeat for several contacts")
    p.add_argument("--localize", choices=("none", "residual"), default="none",
                   help="without --contact: 'residual' locates each detected contact from the residual alone and "
                        "writes c{k}_link, c{k}_x..z, c{k}_spread beside f{k}_x..z; 'none' (default) detects only")
    p.add_argument("--contact-friction", type=float, default=0.5, metavar="MU",
                   help="friction coefficient of the contacts --localize residual locates: a push within "
                        "atan(MU) of the surface normal (default 0.5, 27 degrees; 1 for grippy contacts)")
    p.add_argument("--recording", metavar="DIR",
                   help="a depth recording of the same run (camera.json, frames.csv, depth files): each frame "
                        "locates the contacts at its time stamp; the residual locates them while the camera sees "
                        "none, and c{k}_disagreement [m] says how far the residual's point is from the camera's")
    p.add_argument("--hands", metavar="HANDS.csv",
                   help="tracked hand positions (t, h1_x..h1_z[, h2_x..h2_z], base frame) locating the contacts "
                        "as --recording does (with --recording: instead of its own hands.csv)")
    p.add_argument("--full-wrench", action="store_true", help="estimate a moment at each contact too (6 unknowns)")
    p.add_argument("--residual-std", default=None,
                   help="residual noise std [Nm], one or n values: sets the force estimate's regularization and "
                        "adds f{k}_x_std.. columns (default: measured by --tare, else 0.05)")
    p.add_argument("--method", choices=("map", "damped"), default="map",
                   help="force estimation: 'map' regularizes from the residual noise and --force-scale (exact on "
                        "noise-free data near singular configurations), 'damped' is the paper's damped least "
                        "squares (default map)")
    p.add_argument("--force-scale", type=float, default=50.0,
                   help="size of the forces one expects [N], the prior of --method map (default 50)")
    p.add_argument("--threshold", type=float, default=None,
                   help="detection threshold r_t [Nm] (default 1.0; with --calibration, its thresholds)")
    p.add_argument("--mode", choices=MODES, default=None,
                   help="threshold the residual norm or each joint (default norm; with --calibration, joint)")
    p.add_argument("--collision-threshold", type=float, default=2.0,
                   help="high-pass residual norm [Nm] above which a contact is a collision (default 2.0)")
    p.add_argument("--highpass", type=float, default=15.0, help="classification high-pass cut-off [Hz] (default 15)")
    p.add_argument("--tare", type=float, default=0.0, metavar="SECONDS",
                   help="remove the residual bias measured over the first SECONDS of the log (robot at rest, "
                        "untouched), from detection and forces alike")
    p.add_argument("--out", required=True,
                   help="output: a .csv or .parquet table, or a ROS 2 bag (MCAP) folder: a name without a suffix")
    p.set_defaults(run=run)


def parse_contact(text: str, robot: RobotModel) -> tuple[int, Any]:
    """``LINK:X,Y,Z`` -> (1-based link, base-frame point (3,) [m]); InputError otherwise."""
    link, sep, coords = text.partition(":")
    if not sep or not link.strip():
        raise InputError(f"--contact must be LINK:X,Y,Z (e.g. 4:-0.54,-0.14,0.33), got {text!r}")
    import numpy as np

    point = floats(coords, f"--contact {text!r} point")
    if point.shape != (3,) or not np.all(np.isfinite(point)):
        raise InputError(f"--contact point must be three finite numbers X,Y,Z [m], got {coords!r}")
    if np.max(np.abs(point)) > MAX_REACH:  # (1e308 overflows the geometry; no arm is that large)
        raise InputError(f"--contact point {coords!r} is over {MAX_REACH:g} m from the base: a point on the robot is "
                         "nearer (base-frame coordinates in metres)")
    return robot.link_index(link.strip()), point


def run(args: argparse.Namespace) -> None:
    import numpy as np

    from vfsensor._checks import scalar
    from vfsensor.cli.common import load_calibration
    from vfsensor.detection import ContactDetector

    prepare_output(args)
    robot = load_robot(args)
    calibration = load_calibration(args, robot)
    contacts = [parse_contact(c, robot) for c in args.contact]
    std = None if args.residual_std is None else per_joint(args.residual_std, "--residual-std", robot.n)
    if not (np.isfinite(args.tare) and args.tare >= 0):
        raise InputError(f"--tare must be a duration >= 0 s, got {args.tare}")
    classes = {"collision_threshold": args.collision_threshold, "highpass_cutoff": args.highpass}
    if calibration is None:
        threshold, mode = 1.0 if args.threshold is None else args.threshold, args.mode or "norm"
        detector = ContactDetector(robot.n, threshold if mode == "norm" else np.full(robot.n, threshold),
                                   mode=mode, **classes)
    elif args.threshold is not None or args.mode not in (None, "joint"):
        raise InputError("--calibration sets the detection thresholds (per joint, following the motion): "
                         "give --threshold and --mode without it")
    else:
        detector = calibration.detector(**classes)
    seeing = args.recording is not None or args.hands is not None
    if contacts and (args.localize != "none" or seeing):
        raise InputError("--localize, --recording and --hands locate contacts when no --contact is given; "
                         "give one or the other")
    camera, frames = _frames(args, robot) if seeing else (None, None)
    sensor = make_sensor(args, robot, detector=detector, residual_std=std, calibration=calibration,
                         full_wrench=args.full_wrench,
                         method=args.method, force_scale=args.force_scale, camera=camera, cross_check=seeing,
                         locate=seeing or args.localize == "residual",
                         contact_friction=scalar(args.contact_friction, "--contact-friction", 0.0))
    for link, point in contacts:
        sensor.attach(link, point)
    # a slot per contact the sensor can report: the camera's two hands, the residual's one or two points
    located = sensor.fallback.max_contacts if sensor.fallback is not None and args.localize == "residual" else 0
    slots = len(contacts) or (2 if seeing else located)
    try:
        summary = run_to_table(args, sensor, slots=slots, full_wrench=args.full_wrench, with_std=std is not None,
                               located=not contacts, cross_checked=seeing, frames=frames)
    finally:
        if sensor.perception is not None:
            sensor.perception.close()
    what = f", forces at {len(contacts)} point(s)" if contacts else ""
    print(f"wrote {summary.samples} samples to {args.out}: {summary.events} contact(s) detected{what}")


def _frames(args: argparse.Namespace, robot: RobotModel) -> tuple[Any, Any]:
    """The camera of ``--recording`` (or None) and its frames (t, depth, hands) in time order,
    the depth images read as they are reached."""
    from vfsensor.io.recording import read_hand_track, read_recording

    if args.recording is None:
        t, hands = read_hand_track(args.hands)
        return None, ((float(s), None, h) for s, h in zip(t, hands))
    rec = read_recording(args.recording, robot.n, hands=args.hands)
    tracked = rec.hands
    return rec.camera, ((float(rec.t[i]), rec.depth(i), None if tracked is None else tracked[i])
                        for i in range(len(rec)))
