"""The virtual force sensor: one object, one ``update`` per tick, one ``Estimate`` out.

It owns the pipeline of the paper: momentum observer -> contact detection (with tare,
isolation and classification) -> contact point (tracked hands, a depth camera, or the
residual alone) -> force estimation with its observability and uncertainty.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vfsensor.detection import ContactDetector, Detection
from vfsensor.errors import InputError
from vfsensor.estimation import ContactPoint, ForceEstimate, estimate_forces
from vfsensor.model import ModelState, RobotModel
from vfsensor.observer import JointFriction, MomentumObserver
from vfsensor.perception.camera import DepthCamera
from vfsensor.perception.humans import tracked_hands
from vfsensor.perception.localization import ContactLocalizer, LocatedContact
from vfsensor.proprioception import ProprioceptiveLocalizer

Array = NDArray[np.float64]


@dataclass(frozen=True)
class EstimatedContact:
    """One contact as the sensor sees it.

    Attributes:
        link: touched link (1-based).
        point: (3,) contact point [m], base frame.
        force: (3,) estimated force [N], base frame (only its observable part).
        force_std: (3,) standard deviation [N] of each force component.
        kind: "intentional" or "collision".
        observed_dims: how many independent force directions at this point reach the
            residual (0..3). A force along a line through a spherical shoulder, say, does
            no work on any joint and is not seen: links 2 and 3 of the LWR see only 2.
        source: "hands", "camera" or "residual": how the point was found.
    """

    link: int
    point: Array
    force: Array
    force_std: Array
    kind: str
    observed_dims: int
    source: str

    @property
    def observable(self) -> bool:
        """True when some of the force reaches the residual, so it can drive a controller."""
        return self.observed_dims > 0


@dataclass(frozen=True)
class Estimate:
    """The sensor's output at one tick.

    Attributes:
        t: time [s]; residual: (n,) r with the tare bias removed [Nm].
        detection: detector verdict (contact, isolated link, class).
        contacts: the located contacts with their forces (empty without contact).
        forces: the full ForceEstimate (rank, condition, covariance, ...), or None.
        state: the tick's model update.
    """

    t: float
    residual: Array
    detection: Detection
    contacts: list[EstimatedContact] = field(default_factory=list)
    forces: ForceEstimate | None = None
    state: ModelState | None = None

    @property
    def contact(self) -> bool:
        """Whether a contact is in progress."""
        return self.detection.contact


class VirtualForceSensor:
    """Where the robot is touched and how hard, from joint signals (and a camera).

    Args:
        robot: bundled name, URDF path or RobotModel.
        camera: the depth camera (intrinsics and pose in the base frame), if any.
        gain: observer gain K_I [1/s], scalar or (n,).
        detector: the contact detector; default thresholds from ``ContactDetector``.
        friction: joint friction model for the observer, if known.
        residual_std: residual noise level [Nm] propagated to the force covariance.
        max_distance: a hand farther than this from the surface [m] is not touching.
        observable_level: a force direction counts as observed when the observable
            projector's block of the contact has an eigenvalue above this level there.
        relocate_period: how often [s] a contact located from the residual alone is located
            again while it lasts.
    """

    def __init__(self, robot: str | RobotModel, camera: DepthCamera | None = None, gain: Any = 50.0,
                 detector: ContactDetector | None = None, friction: JointFriction | None = None,
                 residual_std: float = 0.05, max_distance: float = 0.07, observable_level: float = 0.5,
                 relocate_period: float = 0.05) -> None:
        self.robot = RobotModel.load(robot)
        self.observer = MomentumObserver(self.robot, gain, friction)
        self.detector = detector or ContactDetector(self.robot.n)
        self.localizer = ContactLocalizer(self.robot, max_distance)
        self.fallback: ProprioceptiveLocalizer | None = None
        self.camera = camera
        self.perception: Any = None
        if camera is not None:
            from vfsensor.perception.pipeline import DepthPerception

            self.perception = DepthPerception(self.robot, camera, max_distance=max_distance)
        self.residual_std, self.observable_level = residual_std, observable_level
        self.relocate_period = relocate_period
        self.reset()

    def reset(self) -> None:
        """Start again (the tare bias is kept)."""
        self.observer.reset()
        self.detector.reset()
        self._seen: list[tuple[int, Array, str]] = []  # located contacts in link frames
        self._relocate = -np.inf

    def tare(self, residuals: Any) -> None:
        """Record the residual bias from (N, n) samples at rest with nothing touching."""
        self.detector.tare(residuals)

    def update(self, t: float, q: Any, tau: Any, dq: Any = None, depth: Any = None,
               hands: Any = None) -> Estimate:
        """One tick.

        Args:
            t: time [s], strictly increasing; q: (n,) [rad]; tau: (n,) applied torque [Nm];
            dq: (n,) [rad/s] or None to derive it from q.
            depth: (H, W) depth image [m] from the camera, when a new frame arrived.
            hands: (k, 3) tracked hand positions [m], base frame, when the tracker gave them
                (rows of NaN: hands the tracker lost).
        """
        depth, hands = self._check_frame(depth, hands)  # before anything advances
        raw = self.observer.update(t, q, tau, dq)
        state = self.observer.state
        residual = raw - self.detector.bias
        detection = self.detector.update(t, raw)
        if state is None:  # positions-only observer: no model update yet
            return Estimate(float(t), residual, detection)
        self._look(state, depth, hands)
        if not detection.contact:
            if self._seen and self._seen[0][2] == "residual":
                self._seen = []  # a residual-located contact ends with the contact
            return Estimate(float(t), residual, detection, state=state)
        if not self._seen or (self._seen[0][2] == "residual" and t >= self._relocate):
            self._from_residual(t, state, residual, detection)
        located = [(link, state.to_world(link, local), source) for link, local, source in self._seen]
        if not located:
            return Estimate(float(t), residual, detection, state=state)
        points = [ContactPoint(link, point) for link, point, _ in located]
        forces = estimate_forces(state, residual, points, residual_std=self.residual_std)
        std = forces.force_std()
        contacts = []
        for k, (link, point, source) in enumerate(located):
            block = forces.observable[3 * k: 3 * k + 3, 3 * k: 3 * k + 3]
            dims = int(np.sum(np.linalg.eigvalsh(block) > self.observable_level))
            kind = detection.kind if detection.kind != "none" else "intentional"
            contacts.append(EstimatedContact(link, point, forces.forces[k], std[k], kind, dims, source))
        return Estimate(float(t), residual, detection, contacts, forces, state)

    def _check_frame(self, depth: Any, hands: Any) -> tuple[Any, Any]:
        """Validate a camera frame and tracker reading before the tick changes any state."""
        if depth is not None:
            if self.camera is None:
                raise InputError("a depth image was given but the sensor has no camera: "
                                 "build VirtualForceSensor(robot, camera=DepthCamera(...))")
            depth = self.camera.check_depth(depth)
        if hands is not None:
            hands = tracked_hands(hands)
        return depth, hands

    def _from_residual(self, t: float, state: ModelState, residual: Array, detection: Detection) -> None:
        """No camera or tracker contact: locate from the residual (refreshed every
        ``relocate_period``, the point carried on its link in between)."""
        if detection.link is None:
            return
        if self.fallback is None:
            self.fallback = ProprioceptiveLocalizer(self.robot)
        link, point, _ = self.fallback.locate(state, residual, detection.link)
        self._seen = [(link, state.to_local(link, point), "residual")]
        self._relocate = t + self.relocate_period

    def _look(self, state: ModelState, depth: Any, hands: Any) -> None:
        """Refresh the located contacts from a new camera frame or tracker reading."""
        found: list[LocatedContact] | None = None
        source = "hands"
        placements = (state.rotations, state.positions)
        if depth is not None and self.perception is not None:
            found = self.perception.process(state.q, depth, hands)
            source = "camera"
        elif hands is not None:
            found = self.localizer.locate(state.q, hands, placements)
        if found is not None:
            self._seen = [(c.link, state.to_local(c.link, c.point), source) for c in found]
