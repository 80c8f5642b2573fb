"""The sensor over simulated recordings: the pipeline of every experiment.

Every run goes through the full pipeline a real robot would: the world records only the
sensor signals (t, q, dq, tau); ``VirtualForceSensor`` (through ``run_log``, as the CLI
does with a log file) turns them into residuals, detections and forces at the known
contact points, given in base-frame coordinates at the first sample and attached to their
links from then on. The simulator's ground truth is used for scoring only.

``noise="realistic"``: the sensors add SensorNoise.realistic() and the estimator uses a
perturbed model (``RobotModel(...).perturbed(seed)``: 3 % mass, 5 mm centre-of-mass error).
The robot is at rest before the load is applied, so the model's gravity error is a
constant residual bias: it is tared over the unloaded samples, as one zeroes a force
sensor.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vfsensor.detection import ContactDetector
from vfsensor.errors import InputError, VfsensorWarning
from vfsensor.io.log import Log
from vfsensor.model import RobotModel
from vfsensor.runner import run_log
from vfsensor.sensor import Estimate, VirtualForceSensor
from vfsensor.sim.controllers import JointTracker, hold
from vfsensor.sim.world import Recording, SensorNoise, World

Array = NDArray[np.float64]
NOISE = ("none", "realistic")
TARE_WINDOW = (0.1, 0.45)  # [s] unloaded samples used for the tare (loads start at 0.5 s)


def setup(noise: str, robot: str, seed: int) -> tuple[SensorNoise | None, RobotModel, tuple[float, float] | None]:
    """The sensor noise, the estimator's model and the tare window of a noise level."""
    if noise not in NOISE:
        raise InputError(f"noise must be one of {', '.join(NOISE)}, got {noise!r}")
    if noise == "none":
        return None, RobotModel(robot), None
    return SensorNoise.realistic(seed), RobotModel(robot).perturbed(seed), TARE_WINDOW


def hold_run(robot: str, q: Array, agents: list[Any], duration: float, sensor: SensorNoise | None,
             progress: bool) -> Recording:
    """A recording of the robot held at ``q`` [rad] for ``duration`` [s] while the agents act."""
    world = World(robot, agents, noise=sensor)
    world.reset(q)
    return world.run(duration, JointTracker(hold(q)), progress=progress)


def signals(rec: Recording) -> Log:
    """The sensor signals of a recording (t, q, dq, tau), as a log; ground truth left out."""
    return Log(t=rec.array("t"), q=rec.array("q"), tau=rec.array("tau"), dq=rec.array("dq"))


def run_sensor(rec: Recording, model: RobotModel, contacts: Sequence[tuple[int, Any]] = (), gain: float = 50.0,
               tare: tuple[float, float] | None = None, full_wrench: bool = False,
               detector: ContactDetector | None = None) -> list[Estimate]:
    """Every tick of a recording through ``VirtualForceSensor``.

    Args:
        rec: the recording (only t, q, dq, tau are read).
        model: the estimator's robot model.
        contacts: (link, base-frame point [m] at the first sample) of each known contact.
        gain: observer gain K_I [1/s].
        tare: optional (start, end) [s] window of unloaded samples whose mean residual is
            removed (the model-error bias at rest).
        full_wrench: estimate moments too.
        detector: the contact detector (default thresholds otherwise).
    """
    sensor = VirtualForceSensor(model, gain=gain, full_wrench=full_wrench, detector=detector)
    for link, point in contacts:
        sensor.attach(link, point)
    with warnings.catch_warnings():  # the paper's points lie on the links' axes, inside their shapes
        warnings.filterwarnings("ignore", "contact point .* inside the surface", VfsensorWarning)
        return list(run_log(sensor, signals(rec), tare=tare))


def mean_force(estimates: Sequence[Estimate], start: float, end: float, raw: bool = False) -> Array:
    """Per-contact force (k, 3) [N] averaged over the time window [start, end) [s]: each
    contact's reported force (its observed directions only), or with ``raw`` the
    pseudoinverse's estimate itself (what the paper's tables give, unobserved parts included)."""
    inside = [e for e in estimates if start - 1e-9 <= e.t < end - 1e-9]
    if not inside:
        raise InputError(f"no samples in the window {start}..{end} s")
    if raw:
        return np.mean([e.forces.forces for e in inside if e.forces is not None], axis=0)
    return np.mean([[c.force for c in e.contacts] for e in inside], axis=0)
