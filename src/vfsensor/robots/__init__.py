"""The robots vfsensor knows by name: the two it bundles, and the arms of
example-robot-data (``pip install example-robot-data``), loaded from their published files."""

from __future__ import annotations

from pathlib import Path

from vfsensor.errors import ModelError

_HERE = Path(__file__).parent
BUNDLED = {"lwr4": "KUKA LWR IV (7 joints)", "planar3r": "planar 3R arm of the paper's Fig. 3"}


class NamedRobot:
    """An arm of example-robot-data.

    Attributes:
        path: its URDF, relative to example-robot-data's ``robots`` folder.
        description: what it is.
    """

    def __init__(self, path: str, description: str) -> None:  # not a dataclass: `vfsensor --help` loads this
        self.path, self.description = path, description


NAMED = {
    "panda": NamedRobot("panda_description/urdf/panda.urdf", "Franka Emika Panda with its hand"),
    "ur5": NamedRobot("ur_description/urdf/ur5_robot.urdf", "Universal Robots UR5"),
    "ur10": NamedRobot("ur_description/urdf/ur10_robot.urdf", "Universal Robots UR10"),
    "xarm7": NamedRobot("xarm_description/urdf/xarm7.urdf", "UFactory xArm7"),
    "kinova": NamedRobot("kinova_description/robots/kinova.urdf", "Kinova Jaco2 j2s6s200 (fingers fixed in the file)"),
}


def example_robot_data() -> Path | None:
    """example-robot-data's ``robots`` folder, or None if the package is not installed."""
    from importlib import metadata  # here: it costs ~25 ms, and the bundled robots do without it

    try:
        dist = metadata.distribution("example-robot-data")
    except metadata.PackageNotFoundError:
        return None
    folder = Path(str(dist.locate_file("cmeel.prefix/share/example-robot-data/robots")))
    return folder if folder.is_dir() else None


def choices() -> str:
    """The robot names ``--robot`` takes, for messages."""
    return ", ".join([*BUNDLED, *NAMED])


def bundled_urdf(name: str) -> Path:
    """Path of a bundled or named robot's URDF (the name in any case: ``Panda`` is ``panda``);
    ModelError naming the valid ones otherwise."""
    name = name.lower()
    if name in BUNDLED:
        return _HERE / f"{name}.urdf"
    if name in NAMED:
        folder = example_robot_data()
        if folder is None:
            raise ModelError(f"robot {name!r} comes from example-robot-data: pip install example-robot-data")
        return folder / NAMED[name].path
    raise ModelError(f"unknown robot {name!r}: named robots are {choices()}, or give the path of a URDF file")
