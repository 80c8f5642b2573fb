"""Options shared by several subcommands."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING, Any

from vfsensor.errors import InputError
from vfsensor.robots.source import RobotSource

if TYPE_CHECKING:  # the parser imports nothing heavy: the commands import what they run
    import numpy as np

    from vfsensor.model import RobotModel
    from vfsensor.runner import RunSummary
    from vfsensor.sensor import VirtualForceSensor


class _RobotOption(argparse.Action):
    """Stores its option and keeps ``args.robot`` a RobotSource carrying every robot option,
    whatever their order on the command line."""

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace, values: Any,
                 option_string: str | None = None) -> None:
        try:
            if self.dest == "robot":
                namespace.robot_name = values
            elif self.dest == "payload":
                namespace.payload = parse_payload(values)
            else:  # repeatable (a new list: the default one is shared)
                setattr(namespace, self.dest, [*getattr(namespace, self.dest), values])
            lock = dict(parse_lock(text) for text in namespace.lock)
        except InputError as exc:
            raise argparse.ArgumentError(self, str(exc)) from None
        namespace.robot = RobotSource(namespace.robot_name, namespace.payload, namespace.package_dir, lock or None)


def add_robot(parser: argparse.ArgumentParser) -> None:
    """``--robot`` (a robot name or a URDF path), ``--package-dir``, ``--lock``, ``--payload``."""
    parser.add_argument("--robot", default=RobotSource("lwr4"), action=_RobotOption,
                        help="robot name (lwr4, planar3r; with example-robot-data: panda, ur5, ur10, xarm7, kinova; "
                             "see 'vfsensor robots') or path to a URDF or xacro file (default: lwr4)")
    parser.add_argument("--package-dir", default=[], action=_RobotOption, metavar="DIR",
                        help="folder holding the packages of package:// mesh URIs (repeatable; also searched: "
                             "ROS_PACKAGE_PATH, AMENT_PREFIX_PATH and the folders above the URDF)")
    parser.add_argument("--lock", default=[], action=_RobotOption, metavar="JOINT=VALUE",
                        help="lock a joint at a position [rad or m] (repeatable; joints off the arm's chain "
                             "of revolute joints are locked at 0 anyway)")
    parser.add_argument("--payload", default=None, action=_RobotOption, metavar="MASS[:X,Y,Z[:IXX,IYY,IZZ]]",
                        help="known load on the last link: mass [kg], centre of mass [m] in the last link's "
                             "frame, principal inertia about it [kg m^2]")
    parser.set_defaults(robot_name="lwr4")


def parse_lock(text: str) -> tuple[str, float]:
    """``NAME=VALUE`` as (name, value)."""
    import numpy as np

    name, sep, value = text.partition("=")
    try:
        number = float(value)
    except ValueError:
        number = np.nan
    if not sep or not name or not np.isfinite(number):
        raise InputError(f"--lock takes JOINT=VALUE (a joint name and a position in rad or m), got {text!r}")
    return name, number


def parse_payload(text: str) -> tuple[Any, ...]:
    """``MASS[:X,Y,Z[:IXX,IYY,IZZ]]`` as (mass, com[, inertia])."""
    import numpy as np

    parts = text.split(":")
    if len(parts) > 3:
        raise InputError(f"--payload takes MASS[:X,Y,Z[:IXX,IYY,IZZ]], got {text!r}")
    mass = floats(parts[0], "--payload mass")
    com = floats(parts[1], "--payload centre of mass") if len(parts) > 1 else np.zeros(3)
    if mass.size != 1 or com.size != 3:
        raise InputError(f"--payload takes MASS[:X,Y,Z[:IXX,IYY,IZZ]] (1, 3 and 3 numbers), got {text!r}")
    if len(parts) == 3:
        inertia = floats(parts[2], "--payload inertia")
        if inertia.size != 3:
            raise InputError(f"--payload inertia takes IXX,IYY,IZZ (3 numbers), got {parts[2]!r}")
        return float(mass[0]), com, inertia
    return float(mass[0]), com


def load_robot(args: argparse.Namespace) -> RobotModel:
    """The robot the options describe."""
    from vfsensor.model import RobotModel

    return RobotModel.load(args.robot)


def add_observer(parser: argparse.ArgumentParser) -> None:
    """The momentum observer's options."""
    parser.add_argument("--gain", default="50", help="observer gain K_I [1/s]: one value, or n comma-separated")
    parser.add_argument("--no-dq", action="store_true",
                        help="ignore logged velocities and derive them from q (encoder positions only)")
    parser.add_argument("--viscous", default="0", help="viscous friction [Nm s/rad], one or n values")
    parser.add_argument("--coulomb", default="0", help="Coulomb friction [Nm], one or n values")
    parser.add_argument("--joint-states", default="/joint_states", metavar="TOPIC",
                        help="the sensor_msgs/JointState topic when the log is a ROS bag (default /joint_states)")
    add_calibration(parser)
    parser.add_argument("--tolerate-faults", action="store_true",
                        help="skip samples with bad values in the log (marked valid = 0) instead of stopping")


def add_calibration(parser: argparse.ArgumentParser) -> None:
    """``--calibration CAL.toml`` (from ``vfsensor calibrate``)."""
    parser.add_argument("--calibration", default=None, metavar="CAL.toml",
                        help="a calibration of this robot from free motion (vfsensor calibrate): its model, friction, "
                             "offsets and thresholds")


def load_calibration(args: argparse.Namespace, robot: RobotModel) -> Any:
    """The Calibration of ``--calibration`` checked against ``robot``, or None."""
    if getattr(args, "calibration", None) is None:
        return None
    from vfsensor.calibration import Calibration

    cal = Calibration.load(args.calibration)
    cal.check(robot)
    return cal


def floats(text: str, name: str) -> np.ndarray:
    """Comma-separated numbers, as an array; InputError naming the option otherwise."""
    import numpy as np

    try:
        return np.array([float(v) for v in text.split(",")])
    except ValueError:
        raise InputError(f"{name} must be numbers separated by commas, got {text!r}") from None


def per_joint(text: str, name: str, n: int, positive: bool = False) -> np.ndarray:
    """An option of 1 or n finite values >= 0 (> 0 if ``positive``), as an (n,) array."""
    import numpy as np

    values = floats(text, name)
    if (values.size not in (1, n) or not np.all(np.isfinite(values)) or np.any(values < 0)
            or (positive and np.any(values == 0))):
        raise InputError(f"{name} takes 1 or {n} finite values {'>' if positive else '>='} 0, got {text!r}")
    return values if values.size == n else np.full(n, values[0])


def make_sensor(args: argparse.Namespace, robot: RobotModel, **options: Any) -> VirtualForceSensor:
    """The sensor the observer options describe (``options``: further VirtualForceSensor arguments)."""
    import numpy as np

    from vfsensor.observer import JointFriction
    from vfsensor.sensor import VirtualForceSensor

    viscous = per_joint(args.viscous, "--viscous", robot.n)
    coulomb = per_joint(args.coulomb, "--coulomb", robot.n)
    friction = JointFriction(viscous, coulomb) if np.any(viscous) or np.any(coulomb) else None
    gain = per_joint(args.gain, "--gain", robot.n, positive=True)
    calibration = options.pop("calibration", None) or load_calibration(args, robot)
    if calibration is not None and friction is not None:
        raise InputError("--viscous and --coulomb come from --calibration: give one or the other")
    return VirtualForceSensor(robot, gain=gain, friction=friction, calibration=calibration, **options)


def run_to_table(args: argparse.Namespace, sensor: VirtualForceSensor, frames: Any = None,
                 **table: Any) -> RunSummary:
    """Run the sensor over ``args.log`` (with ``args.tare`` seconds of tare, and camera or
    tracker ``frames``) into ``args.out``."""
    from vfsensor.runner import run_file

    tare = (0.0, float(args.tare)) if args.tare > 0 else None
    return run_file(sensor, args.log, args.out, tare=tare, use_dq=not args.no_dq,
                    tolerate_faults=args.tolerate_faults, joint_states=args.joint_states, frames=frames, **table)
