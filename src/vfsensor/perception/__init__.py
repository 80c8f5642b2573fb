"""Depth-camera perception (paper Sect. IV, Fig. 4, Algorithm 1): camera model, robot
self-filter, human points near the robot, and the contact points on the robot surface.

The plotting helper lives in ``vfsensor.perception.figure`` (imports matplotlib).
"""

from vfsensor.perception.camera import DepthCamera
from vfsensor.perception.humans import HumanCluster, HumanExtractor, tracked_hands
from vfsensor.perception.localization import Algorithm1Localizer, ContactLocalizer, LocatedContact
from vfsensor.perception.pipeline import DepthPerception, FrameInfo
from vfsensor.perception.self_filter import FilterResult, SelfFilter
from vfsensor.perception.surface import RobotSurface, SurfaceQuery, sample_surface

__all__ = [
    "Algorithm1Localizer",
    "ContactLocalizer",
    "DepthCamera",
    "DepthPerception",
    "FilterResult",
    "FrameInfo",
    "HumanCluster",
    "HumanExtractor",
    "LocatedContact",
    "RobotSurface",
    "SelfFilter",
    "SurfaceQuery",
    "sample_surface",
    "tracked_hands",
]
