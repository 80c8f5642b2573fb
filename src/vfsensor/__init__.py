"""vfsensor: a virtual force sensor for robot arms.

Where a robot is touched, anywhere along its structure, and with what force: from its
joint signals (momentum observer on a Pinocchio model) and an optional depth camera.
"""

from vfsensor.errors import InputError, LogFormatError, ModelError, UnknownLinkError, VfsensorError
from vfsensor.model import ModelState, RobotModel
from vfsensor.observer import JointFriction, MomentumObserver

__all__ = [
    "InputError",
    "JointFriction",
    "LogFormatError",
    "ModelError",
    "ModelState",
    "MomentumObserver",
    "RobotModel",
    "UnknownLinkError",
    "VfsensorError",
]
__version__ = "0.1.0"
