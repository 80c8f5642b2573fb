"""``vfsensor calibrate LOG --robot R --out CAL.toml``: the robot as it is, from free motion."""

from __future__ import annotations

import argparse

from vfsensor.cli.common import add_robot, inputs, load_robot


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("calibrate", help="fit payload, friction, offsets (and more) from a recording of free motion",
                       description="Fits the corrections a URDF model needs to match the real robot (payload, "
                                   "link inertias toward the URDF, friction, torque offsets; torque scale and rotor "
                                   "inertia with --torque current) from a minute of free motion with nothing "
                                   "touching the robot, checks them on the recording's last quarter, and measures "
                                   "the residual's spread for the detection thresholds. Use the result with "
                                   "--calibration CAL.toml.")
    p.add_argument("log", help="joint-signal log of free motion: CSV or Parquet, or a ROS bag of JointState")
    add_robot(p)
    p.add_argument("--out", required=True, help="the calibration file to write (TOML)")
    p.add_argument("--torque", choices=("sensor", "current"), default="sensor",
                   help="what the logged torque is: 'sensor' (joint torque sensors) or 'current' (motor current "
                        "times a nominal constant: also fits a torque scale and rotor inertia per joint)")
    p.add_argument("--no-links", action="store_true",
                   help="fit the last link's inertia (the payload) only, not corrections of every link's")
    p.add_argument("--gain", type=float, default=50.0,
                   help="observer gain K_I [1/s] the thresholds are measured with: use the same later (default 50)")
    p.add_argument("--false-alarms", type=float, default=1.0, metavar="PER_HOUR",
                   help="false contacts per hour the thresholds allow, for Gaussian residuals (default 1)")
    p.add_argument("--no-dq", action="store_true", help="ignore logged velocities and derive them from q")
    p.add_argument("--joint-states", default="/joint_states", metavar="TOPIC",
                   help="the sensor_msgs/JointState topic when the log is a ROS bag (default /joint_states)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> None:
    from pathlib import Path

    from vfsensor._checks import scalar
    from vfsensor.calibration import calibrate
    from vfsensor.io.log import read_log
    from vfsensor.io.table import refuse_overwriting_inputs

    gain = scalar(args.gain, "--gain [1/s]", 0.0, strict=True)
    rate = scalar(args.false_alarms, "--false-alarms [1/h]", 0.0, strict=True)
    refuse_overwriting_inputs(args.out, inputs(args))
    robot = load_robot(args)
    log = read_log(args.log, robot, use_dq=not args.no_dq, joint_states=args.joint_states, extra=False)
    cal = calibrate(robot, log.t, log.q, None if args.no_dq else log.dq, log.tau, torque=args.torque,
                    links=not args.no_links, gain=gain, recording=Path(args.log).name, false_alarm_rate=rate,
                    progress=True)
    cal.save(args.out)
    before, after = cal.rms_before, cal.rms_after
    print(f"wrote {args.out}: held-out residual RMS per joint [Nm] "
          + ", ".join(f"{b:.3g} -> {a:.3g}" for b, a in zip(before, after)))
    for note in cal.notes:
        print(f"note: {note}")
