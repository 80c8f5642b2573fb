"""Options shared by several subcommands."""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

from vfsensor.errors import InputError, OutputError
from vfsensor.robots.source import RobotSource

if TYPE_CHECKING:  # the parser imports nothing heavy: the commands import what they run
    import numpy as np

    from vfsensor.model import RobotModel
    from vfsensor.runner import RunSummary
    from vfsensor.sensor import VirtualForceSensor


class _RobotOption(argparse.Action):
    """Stores its option and keeps ``args.robot`` a RobotSource carrying every robot option,
    whatever their order on the command line (None while no robot is named)."""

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
        name = namespace.robot_name
        namespace.robot = None if name is None else RobotSource(name, namespace.payload, namespace.package_dir,
                                                                 lock or None)


def add_robot(parser: argparse.ArgumentParser, default: str | None = None) -> None:
    """``--robot`` (a robot name or a URDF path), ``--package-dir``, ``--lock``, ``--payload``,
    ``--verbose``. Without a ``default`` the robot must be named: a log read with another
    robot's model gives plausible, wrong forces."""
    names = "lwr4, planar3r; with example-robot-data: panda, ur5, ur10, xarm7, kinova; see 'vfsensor robots'"
    parser.add_argument("--robot", default=None if default is None else RobotSource(default), action=_RobotOption,
                        help=f"robot name ({names}; any case) or path to a URDF or xacro file"
                             + (f" (default: {default})" if default else
                                " (required, unless the log is a bag that carries its /robot_description)"))
    parser.add_argument("--package-dir", default=[], action=_RobotOption, metavar="DIR",
                        help="folder holding the packages of package:// mesh URIs (repeatable; also searched: "
                             "ROS_PACKAGE_PATH, AMENT_PREFIX_PATH and the folders above the URDF)")
    parser.add_argument("--lock", default=[], action=_RobotOption, metavar="JOINT=VALUE",
                        help="lock a joint at a position [rad or m] (repeatable; joints off the arm's chain "
                             "of revolute joints are locked at 0 anyway)")
    parser.add_argument("--payload", default=None, action=_RobotOption, metavar="MASS[:X,Y,Z[:IXX,IYY,IZZ]]|none",
                        help="known load on the last link: mass [kg], centre of mass [m] in the last link's "
                             "frame, principal inertia about it [kg m^2]; 'none': a bare flange (what the URDF "
                             "fixes beyond the arm's last link, such as the Panda's hand, removed)")
    parser.add_argument("--verbose", action="store_true",
                        help="also print the model's notes (the joints locked because they are off the arm)")
    parser.set_defaults(robot_name=default)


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


def parse_payload(text: str) -> tuple[Any, ...] | str:
    """``MASS[:X,Y,Z[:IXX,IYY,IZZ]]`` as (mass, com[, inertia]); ``none``: a bare flange."""
    import numpy as np

    if text.strip().lower() == "none":
        return "none"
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
    """The robot the options describe, else that of a bag log's own ``/robot_description``;
    InputError listing the choices when there is neither."""
    import warnings

    from vfsensor.errors import VfsensorWarning
    from vfsensor.model import RobotModel
    from vfsensor.robots import choices

    source = args.robot
    if source is None and getattr(args, "log", None) is not None:
        urdf = bag_description(args.log)
        if urdf is not None:
            source = RobotSource(str(urdf), args.payload, args.package_dir,
                                 dict(parse_lock(text) for text in args.lock) or None)
    if source is None:
        raise InputError(f"--robot is required: a robot name ({choices()}; see 'vfsensor robots'), the path of "
                         "a URDF or xacro file, or robot = ... in the --config file (a bag log with a "
                         "/robot_description needs none)")
    robot = RobotModel.load(source)
    if source is not args.robot:
        warnings.warn(f"no --robot: the robot is {robot.name}, from {args.log}'s /robot_description",
                      VfsensorWarning, stacklevel=2)
    return robot


def bag_description(log: str, topic: str = "/robot_description") -> Path | None:
    """The URDF a bag log carries on ``topic`` (std_msgs/String), written to vfsensor's cache
    (named by its content), or None: the log is no bag, has no such topic, or cannot be read
    (the log's reader then says why)."""
    import hashlib

    from vfsensor.io.log import is_bag

    if not is_bag(log) or not Path(log).exists():
        return None
    try:
        from rosbags.highlevel import AnyReader

        from vfsensor.io.bag import TYPESTORE
        from vfsensor.io.log import check_bag_path
        from vfsensor.robots.description import CACHE

        check_bag_path(Path(log))
        with AnyReader([Path(log)], default_typestore=TYPESTORE) as reader:
            found = [c for c in reader.connections if c.topic == topic and c.msgtype == "std_msgs/msg/String"]
            text = next((str(getattr(reader.deserialize(raw, c.msgtype), "data", ""))
                         for c, _, raw in reader.messages(connections=found)), None)
    except Exception:  # any reader error: no description (the run's reader names the problem)
        return None
    if not text or "<robot" not in text:
        return None
    path = CACHE / "descriptions" / f"{hashlib.sha1(text.encode()).hexdigest()[:16]}.urdf"
    if not path.is_file():
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(text)
        tmp.replace(path)  # atomic: parallel runs never read half a file
    return path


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


TABLES = (".csv", ".parquet", ".pq")
OUT_FORMATS = ("a .csv or .parquet table, or a ROS 2 bag: a folder name without a suffix (or ending in /), "
               "which will hold metadata.yaml and the .mcap file")


def output_kind(text: str, option: str = "--out", bag: bool = True) -> Literal["table", "bag"]:
    """What an output path names: a table by its suffix, or (if ``bag``) a ROS 2 bag folder,
    named without a suffix or with a trailing slash. InputError for anything else (a typo
    such as ``x.txt`` would otherwise become a bag folder), for an empty path, and for
    ``.mcap`` (the bag is a folder; its .mcap file is inside). Checks the path can be written."""
    formats = OUT_FORMATS if bag else "a .csv or .parquet table"
    if not text.strip():
        raise InputError(f"{option} is empty: give {formats}")
    path = Path(text)
    suffix = path.suffix.lower()
    if suffix in TABLES:
        kind: Literal["table", "bag"] = "table"
        if path.is_dir():
            raise OutputError(f"cannot write {text} ({option}): it is a folder; give a file name ending in {suffix}")
    elif bag and (text.endswith(("/", os.sep)) or not suffix or path.is_dir()):
        kind = "bag"
        if path.exists() and not path.is_dir():
            raise OutputError(f"cannot write the bag {text} ({option}): a file of that name exists (a bag is a folder)")
    elif bag and suffix == ".mcap":
        raise InputError(f"{option} {text}: a result bag is a folder holding metadata.yaml and its .mcap file: "
                         f"give the folder's name, e.g. {option} {text[:-len(suffix)]}")
    else:
        raise InputError(f"{option} {text}: unknown output format {suffix!r}: give {formats}")
    check_writable(path, option)
    return kind


def check_writable(path: str | Path, option: str) -> None:
    """OutputError, before any work, if ``path`` cannot be created: a file where its folder
    should be, or a folder without write permission."""
    path = Path(path)
    folder = path.parent
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    if folder.exists() and not folder.is_dir():
        raise OutputError(f"cannot write {path} ({option}): {folder} is a file, not a folder")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise OutputError(f"cannot write {path} ({option}): permission denied in {folder}")


def check_json(text: str, option: str = "--json") -> None:
    """OutputError (InputError for an empty name) unless a JSON file can be written at ``text``."""
    if not text.strip():
        raise InputError(f"{option} is empty: give a file name, e.g. results.json")
    if Path(text).is_dir():
        raise OutputError(f"cannot write {text} ({option}): it is a folder")
    check_writable(text, option)


def inputs(args: argparse.Namespace) -> list[str]:
    """Every file and folder the command reads, whichever option names it: no output may
    replace one, lie inside an input folder, or be a folder that holds one."""
    found = [getattr(args, name, None) for name in ("log", "recording", "hands", "calibration", "config_file")]
    robot = getattr(args, "robot", None)
    if robot is not None and Path(robot).is_file():  # a URDF path, not a robot's name
        found.append(str(robot))
    return [str(f) for f in found if f]


def prepare_output(args: argparse.Namespace, option: str = "out", bag: bool = True) -> Literal["table", "bag"]:
    """Check ``args.<option>`` before the work starts (its format, that it can be written,
    that it is no input) and remove the temporary outputs killed runs left for it."""
    from vfsensor.io.table import refuse_overwriting_inputs, remove_stale

    text = getattr(args, option)
    kind = output_kind(text, f"--{option}", bag)
    refuse_overwriting_inputs(text, inputs(args))
    if kind == "bag":  # (a table's writer does this itself)
        remove_stale(Path(text).resolve())
    return kind


def run_to_table(args: argparse.Namespace, sensor: VirtualForceSensor, frames: Any = None,
                 **table: Any) -> RunSummary:
    """Run the sensor over ``args.log`` (with ``args.tare`` seconds of tare, and camera or
    tracker ``frames``) into ``args.out``, which the command checked with ``prepare_output``
    before its work."""
    from vfsensor.progress import expect, log_length
    from vfsensor.runner import run_file

    tare = (0.0, float(args.tare)) if args.tare > 0 else None
    with expect(log_length(args.log, args.joint_states)):
        return run_file(sensor, args.log, args.out, tare=tare, use_dq=not args.no_dq,
                        tolerate_faults=args.tolerate_faults, joint_states=args.joint_states, frames=frames,
                        **table)
