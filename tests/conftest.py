"""Shared fixtures: models are loaded once per session."""

from __future__ import annotations

import os

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

from vfsensor.model import RobotModel


@pytest.fixture(scope="session", params=["lwr4", "planar3r"])
def robot(request: pytest.FixtureRequest) -> RobotModel:
    """Each bundled robot."""
    return RobotModel(request.param)


@pytest.fixture(scope="session")
def lwr4() -> RobotModel:
    """The KUKA LWR IV model."""
    return RobotModel("lwr4")
