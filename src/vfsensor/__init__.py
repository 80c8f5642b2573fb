"""vfsensor: a virtual force sensor for robot arms.

Where a robot is touched, anywhere along its structure, and with what force: from its
joint signals (momentum observer on a Pinocchio model) and an optional depth camera.

    from vfsensor import VirtualForceSensor
    sensor = VirtualForceSensor("lwr4", gain=100.0)
    estimate = sensor.update(t, q, tau, dq)          # every control tick

The names below are imported on first use, so ``import vfsensor`` (and the command line)
stays fast.
"""

from __future__ import annotations

import importlib
import os
from typing import TYPE_CHECKING, Any

# MuJoCo picks its OpenGL backend when first imported, by any module: headless CPU rendering
# (Mesa's EGL) unless the user chose another
os.environ.setdefault("MUJOCO_GL", "egl")

if TYPE_CHECKING:
    from vfsensor.control import AdmittanceController
    from vfsensor.detection import ContactDetector, Detection
    from vfsensor.errors import InputError, LogFormatError, ModelError, UnknownLinkError, VfsensorError
    from vfsensor.estimation import ContactPoint, ForceEstimate, estimate_forces
    from vfsensor.io.log import Log, read_log
    from vfsensor.model import ModelState, RobotModel
    from vfsensor.observer import JointFriction, MomentumObserver
    from vfsensor.perception.camera import DepthCamera
    from vfsensor.runner import run_log
    from vfsensor.sensor import Estimate, EstimatedContact, VirtualForceSensor

__version__: str  # declared for type checkers; __getattr__ reads it

_EXPORTS = {
    "AdmittanceController": "vfsensor.control",
    "ContactDetector": "vfsensor.detection",
    "Detection": "vfsensor.detection",
    "InputError": "vfsensor.errors",
    "LogFormatError": "vfsensor.errors",
    "ModelError": "vfsensor.errors",
    "UnknownLinkError": "vfsensor.errors",
    "VfsensorError": "vfsensor.errors",
    "ContactPoint": "vfsensor.estimation",
    "ForceEstimate": "vfsensor.estimation",
    "estimate_forces": "vfsensor.estimation",
    "Log": "vfsensor.io.log",
    "read_log": "vfsensor.io.log",
    "ModelState": "vfsensor.model",
    "RobotModel": "vfsensor.model",
    "JointFriction": "vfsensor.observer",
    "MomentumObserver": "vfsensor.observer",
    "DepthCamera": "vfsensor.perception.camera",
    "run_log": "vfsensor.runner",
    "Estimate": "vfsensor.sensor",
    "EstimatedContact": "vfsensor.sensor",
    "VirtualForceSensor": "vfsensor.sensor",
}
__all__ = [
    "AdmittanceController",
    "ContactDetector",
    "ContactPoint",
    "DepthCamera",
    "Detection",
    "Estimate",
    "EstimatedContact",
    "ForceEstimate",
    "InputError",
    "JointFriction",
    "Log",
    "LogFormatError",
    "ModelError",
    "ModelState",
    "MomentumObserver",
    "RobotModel",
    "UnknownLinkError",
    "VfsensorError",
    "VirtualForceSensor",
    "estimate_forces",
    "read_log",
    "run_log",
]



def __getattr__(name: str) -> Any:
    if name == "__version__":  # read on demand: importlib.metadata alone costs ~25 ms at start-up
        from importlib.metadata import PackageNotFoundError, version

        try:
            value = version("vfsensor")  # the single source is pyproject.toml
        except PackageNotFoundError:  # running from a source tree that was never installed
            value = "0+unknown"
        globals()[name] = value
        return value
    if name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'vfsensor' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__, "__version__"})
