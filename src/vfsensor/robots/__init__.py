"""The robots that ship with vfsensor, as URDF files beside this module."""

from __future__ import annotations

from pathlib import Path

from vfsensor.errors import ModelError

_HERE = Path(__file__).parent
BUNDLED = {"lwr4": "KUKA LWR IV (7 joints)", "planar3r": "planar 3R arm of the paper's Fig. 3"}


def bundled_urdf(name: str) -> Path:
    """Path of a bundled robot's URDF; ModelError naming the valid ones otherwise."""
    if name not in BUNDLED:
        raise ModelError(f"unknown robot {name!r}: bundled robots are {', '.join(BUNDLED)}, "
                         "or give the path of a .urdf file")
    return _HERE / f"{name}.urdf"
