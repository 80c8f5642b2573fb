"""The virtual force sensor: one object, one ``update`` per tick, one ``Estimate`` out.

It owns the pipeline of the paper: momentum observer -> contact detection (with tare,
isolation and classification) -> contact point (given points, tracked hands, a depth
camera, or the residual alone) -> force estimation with its observability and uncertainty.
Every way vfsensor runs (the live API, the CLI over a log, the validation, the closed-loop
experiments) computes its ticks here.

A live loop must survive bad samples: a sample with non-finite or impossible values (beyond
ten times the URDF's velocity or effort limits, a joint jump no drive can make, a time stamp
that does not advance) is rejected before it touches any state and reported with
``valid=False``; the next good sample continues as if it had not come. A gap in time longer
than ``max_gap`` restarts the observer instead of integrating across it (the residual would
otherwise see the gap as a huge impulse, a false collision).
"""

from __future__ import annotations

import gc
import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from vfsensor._checks import real_array, scalar, vector
from vfsensor.detection import NO_CONTACT, ContactDetector, Detection
from vfsensor.errors import InputError, VfsensorWarning
from vfsensor.estimation import ForceEstimate, ForceEstimator, _identity
from vfsensor.model import ModelState, RobotModel
from vfsensor.observer import JointFriction, MomentumObserver

if TYPE_CHECKING:
    from vfsensor.calibration import Calibration
    from vfsensor.perception.camera import DepthCamera
    from vfsensor.perception.localization import ContactLocalizer, LocatedContact
    from vfsensor.proprioception import ResidualLocalizer

Array = NDArray[np.float64]
LIMIT_FACTOR = 10.0  # a reading beyond this many times the URDF's limit is no measurement
DEFAULT_RESIDUAL_STD = 0.05  # [Nm] assumed residual noise until a tare measures it
MIN_RESIDUAL_STD = 1e-3  # [Nm] a measured noise is not taken below this
POINT_STRIDE = 7  # ticks between refreshes of one axis of the force change a point's spread causes
SPREAD_RATIO = 2.0  # a spread changed by more than this factor (either way) measures its force change anew
LOCALIZER_STD = 0.02  # [Nm] the least residual noise the camera-free localizer assumes
FAR_FROM_SURFACE = 0.03  # [m] a given contact point farther than this from its link's surface is suspect


@dataclass(slots=True)
class EstimatedContact:
    """One contact as the sensor sees it.

    Attributes:
        link: touched link (1-based).
        point: (3,) contact point [m], base frame.
        force: (3,) estimated force [N], base frame (only its observable part).
        force_std: (3,) standard deviation [N] of each force component.
        kind: "intentional" or "collision"; "none" for a given point while the detector
            declares no contact (its force is estimated every tick all the same).
        observed_dims: how many independent force directions at this point reach the
            residual (0..3). A force along a line through a spherical shoulder, say, does
            no work on any joint and is not seen: links 2 and 3 of the LWR see only 2.
        source: how the point was found: "given" (attached by the user), "hands",
            "camera" or "residual".
        projector: (3, 3) orthogonal projector onto the observed force directions at this
            point: ``projector @ f`` is what the residual can reveal of a force f.
        moment: (3,) estimated moment [Nm] about the point with ``full_wrench``, else None.
        spread: radius [m] of the set of points that explain the residual as well as
            ``point`` (0 when the point comes from a camera, a tracker or the user).
        disagreement: with ``cross_check``, how far [m] a camera or tracker point lies
            outside the points the residual alone allows (its point and spread): 0 when
            they agree, large for a wrong sighting (a hand near the robot but not the one
            touching it) or a contact elsewhere; None without a cross-check.
    """

    link: int
    point: Array
    force: Array
    force_std: Array
    kind: str
    observed_dims: int
    source: str
    projector: Array = field(default_factory=lambda: np.eye(3))
    moment: Array | None = None
    spread: float = 0.0
    disagreement: float | None = None

    @property
    def observable(self) -> bool:
        """True when some of the force reaches the residual, so it can drive a controller."""
        return self.observed_dims > 0


@dataclass(slots=True)
class Estimate:
    """The sensor's output at one tick.

    Attributes:
        t: time [s]; residual: (n,) r with the tare bias removed [Nm].
        detection: detector verdict (contact, isolated link, class).
        contacts: the located contacts with their forces (empty without contact).
        forces: the full ForceEstimate (rank, condition, covariance, ...), or None.
        state: the tick's model update (None for a rejected sample).
        valid: False when this tick cannot be trusted: the sample was rejected, or the
            observer restarted after a gap and has not settled yet.
        fault: why the tick is not valid (None when it is).
    """

    t: float
    residual: Array
    detection: Detection
    contacts: list[EstimatedContact] = field(default_factory=list)
    forces: ForceEstimate | None = None
    state: ModelState | None = None
    valid: bool = True
    fault: str | None = None

    @property
    def contact(self) -> bool:
        """Whether a contact is in progress."""
        return self.detection.contact


@dataclass
class _Measured:
    """Where a located point's force change was last measured: its link and point [m] (link
    frame), and per axis the spread [m] it was measured at and the change (3, 3) [N]."""

    link: int
    local: Array
    spreads: list[float]
    change: Array


@dataclass(frozen=True)
class _Point:
    """A contact point held in its link's frame between sightings."""

    link: int
    local: Array  # (3,) [m], link frame
    source: str
    spread: float = 0.0


class VirtualForceSensor:
    """Where the robot is touched and how hard, from joint signals (and a camera).

    Args:
        robot: bundled name, URDF path or RobotModel.
        camera: the depth camera (intrinsics and pose in the base frame), if any.
        gain: observer gain K_I [1/s], scalar or (n,).
        detector: the contact detector; default thresholds from ``ContactDetector``.
        friction: joint friction model for the observer, if known.
        residual_std: residual noise level [Nm], scalar or (n,): it sets the regularization
            of the force estimate and is propagated to its covariance. None (default): 0.05 Nm
            until ``tare`` measures it (the largest joint's noise at rest).
        max_distance: a hand farther than this from the surface [m] is not touching.
        observable_level: a force direction counts as observed when the observable
            projector's block of the contact has an eigenvalue above this level there (in [0, 1)).
        full_wrench: estimate a moment at each contact too (6 unknowns each, eq. (4)).
        max_gap: a time step longer than this [s] restarts the observer.
        locate: locate contacts that are not given (from tracked hands, the camera or the
            residual); False builds no localizer (a residual-only run starts faster).
        method: force estimation, ``"map"`` (regularization from ``residual_std`` and
            ``force_scale``: exact on noise-free data however near a singularity) or
            ``"damped"`` (the paper's damped least squares), see ``estimate_forces``.
        force_scale: the size [N] of the forces one expects (the prior of ``"map"``).
        cross_check: while the camera or tracker gives the contact point, locate it from the
            residual too and report how far apart the two are (``disagreement``); it also
            keeps the camera-free fallback warm for an occlusion. It adds the localizer's
            cost (under 1 ms) to those ticks.
        contact_friction: friction coefficient mu of the contacts the residual locates: a
            force within atan(mu) of the surface's inward normal (0.5: 27 degrees). A push
            further off the normal fits no point near the truth and is located elsewhere, its
            spread not covering the truth: raise it for grippy contacts (skin on rubber: 1).
        calibration: a Calibration (or the path of its CAL.toml) of this robot from free
            motion: the observer runs on its model, friction, offsets and torque scale, the
            detector on its thresholds that follow the motion (unless ``detector`` is given),
            and its residual spread is the noise level (unless ``residual_std`` is given).
    """

    def __init__(self, robot: str | RobotModel, camera: DepthCamera | None = None, gain: Any = 50.0,
                 detector: ContactDetector | None = None, friction: JointFriction | None = None,
                 residual_std: Any = None, max_distance: float = 0.07, observable_level: float = 0.5,
                 full_wrench: bool = False, max_gap: float = 0.1,
                 method: str = "map", force_scale: float = 50.0, locate: bool = True,
                 cross_check: bool = False, contact_friction: float = 0.5,
                 calibration: Calibration | str | Path | None = None) -> None:
        self.robot = RobotModel.load(robot)
        self.calibration = _calibration(calibration)
        scale: Any = 1.0
        if self.calibration is not None:
            cal = self.calibration
            if friction is not None:
                raise InputError("friction comes from the calibration: give friction or calibration, not both")
            self.robot, friction, scale = cal.model(self.robot), cal.friction(), cal.torque_scale
            if detector is None:
                detector = cal.detector()
            if residual_std is None:
                residual_std = cal.residual_std.copy()
            if not np.allclose(gain, cal.gain):
                warnings.warn(f"the observer gain {gain} is not the calibration's {cal.gain:g} 1/s its thresholds "
                              "were measured with: they may be too tight or too loose", VfsensorWarning, stacklevel=2)
        self.observer = MomentumObserver(self.robot, gain, friction, torque_scale=scale)
        if detector is not None and not isinstance(detector, ContactDetector):
            raise InputError(f"detector must be a ContactDetector or None, got {detector!r}")
        for name, flag in (("full_wrench", full_wrench), ("locate", locate), ("cross_check", cross_check)):
            if not isinstance(flag, (bool, np.bool_)):
                raise InputError(f"{name} must be True or False, got {flag!r}")
        self.detector = detector or ContactDetector(self.robot.n)
        if self.detector.n != self.robot.n:
            raise InputError(f"the detector is for {self.detector.n} joints, robot {self.robot.name} has "
                             f"{self.robot.n}")
        self.localizer: ContactLocalizer | None = None
        self.fallback: ResidualLocalizer | None = None  # built below, once the noise level is known
        if locate:
            from vfsensor.perception.humans import tracked_hands
            from vfsensor.perception.localization import ContactLocalizer

            self.localizer = ContactLocalizer(self.robot, max_distance)
            self._tracked_hands = tracked_hands
        self.camera = camera
        self.perception: Any = None
        if camera is not None:
            from vfsensor.perception.pipeline import DepthPerception

            self.perception = DepthPerception(self.robot, camera, max_distance=max_distance)
        self._measure_std = residual_std is None
        self.observable_level = scalar(observable_level, "observable_level", 0.0)
        if self.observable_level >= 1.0:  # a projector's eigenvalues are at most 1: nothing would count
            raise InputError(f"observable_level must be in [0, 1), got {observable_level!r}")
        self.full_wrench = bool(full_wrench)
        if method not in ("map", "damped"):
            raise InputError(f"method must be 'map' or 'damped', got {method!r}")
        self.method, self.force_scale = method, scalar(force_scale, "force_scale [N]", 0.0, strict=True)
        self._given: list[tuple[int, Array, Array | None]] = []  # (link, point, q at which it is given)
        self.residual_std = DEFAULT_RESIDUAL_STD if residual_std is None else residual_std
        contact_friction = scalar(contact_friction, "contact_friction (mu)", 0.0)
        if locate:  # the camera-free localizer, built now: no stall at the first contact
            from vfsensor.proprioception import ResidualLocalizer

            self.fallback = ResidualLocalizer(self.robot, residual_std=self._localizer_std(),
                                              friction=contact_friction, force_scale=self.force_scale,
                                              lag=1.0 / self.observer.gain)
        self.max_gap = scalar(max_gap, "max_gap [s]", 0.0, strict=True)
        self.cross_check = bool(cross_check)
        self._settle = 3.0 / float(np.min(self.observer.gain))  # [s] after a restart
        r, huge = self.robot, 1e30  # readings beyond these bounds (|q|, |tau|, |dq|) are no measurement
        self._bounds = np.concatenate((np.full(r.n, huge),
                                       np.where(r.effort_limit > 0, LIMIT_FACTOR * r.effort_limit, huge),
                                       np.where(r.velocity_limit > 0, LIMIT_FACTOR * r.velocity_limit, huge)))
        self._limits_key: tuple[int, float] | None = None
        self._limits_now = self._bounds
        self.reset()
        # the build's objects to the oldest generation now: left young, the first gen-1
        # collection during the ticks traverses them all (measured: 0.7 ms, in a tick 3 s
        # into a residual-located contact)
        gc.collect(1)

    # -- set-up ---------------------------------------------------------------------------
    @property
    def residual_std(self) -> float | Array:
        """The residual noise level [Nm], scalar or (n,), that the force estimates assume."""
        return self._residual_std

    @residual_std.setter
    def residual_std(self, value: Any) -> None:
        self._estimator = ForceEstimator(self.robot.n, value, self.method, force_scale=self.force_scale,
                                         full_wrench=self.full_wrench)
        if self.localizer is not None or self._given:  # forces will be estimated: no stall on SciPy then
            self._estimator.prepare()
        self._residual_std = value
        self._measured: list[_Measured | None] = []  # per located point: where its force change was measured

    def reset(self) -> None:
        """Start again (the tare bias and the attached points are kept)."""
        self.observer.reset()
        self.detector.reset()
        self._seen: list[_Point] = []  # located contacts, in link frames
        self._attached: list[_Point] | None = None  # given points, once resolved to link frames
        self._locating = False  # the camera-free localizer holds a contact's evidence
        self._cross: list[tuple[Array, float]] = []  # with cross_check: the residual's points and spreads [m]
        self._measured = []
        self._point_ticks = 0
        self.explained = True  # whether the residual-located contacts explain r within the noise
        if self.fallback is not None:
            self.fallback.reset()
        self._t: float | None = None
        self._q: Array | None = None
        self._valid_from = -np.inf
        self._hold_until = -np.inf  # no contact is declared before this time [s]: the observer settles
        self._leap_from: float | None = None  # the time before the gap the last sample opened
        self._reopen = False  # that sample was out of sequence: restart at this one
        self._jumped = False  # the last sample was rejected for a joint jump
        self._last = np.zeros(self.robot.n)

    @property
    def settle_time(self) -> float:
        """[s] how long the observer takes to settle after a (re)start (3 / K_I): no contact
        is declared before it has."""
        return self._settle

    def hold_detection(self, until: float) -> None:
        """Declare no contact before time ``until`` [s] (a tare window, say: the robot is
        known to be untouched there, and the observer may still be settling)."""
        self._hold_until = max(self._hold_until, scalar(until, "until [s]"))

    def tare(self, residuals: Any) -> None:
        """Record the residual bias from (N, n) samples [Nm] at rest with nothing touching (and,
        unless ``residual_std`` was given, the residual noise per joint). The samples are the
        observer's own residual, bias included: ``Estimate.residual`` has the current bias
        removed, so re-taring from it needs ``estimate.residual + sensor.detector.bias``."""
        self.detector.tare(residuals)
        if self._measure_std:
            # one level for all joints, the noisiest's: at rest the distal joints are far quieter
            # than the model and lag errors they see in motion, so weighting them by their rest
            # noise would trust them too much
            self.residual_std = max(float(np.max(self.detector.noise_std)), MIN_RESIDUAL_STD)
        if self.fallback is not None:
            self.fallback.set_noise(self._localizer_std())

    def _localizer_std(self) -> float:
        """The noise level the camera-free localizer scores with: never below LOCALIZER_STD,
        since the residual of a moving arm carries model and lag errors beyond its noise."""
        return max(float(np.max(self.residual_std)), LOCALIZER_STD)

    def attach(self, link: int | str, point: Any, q: Any = None) -> None:
        """A known contact point: forces are estimated there at every tick from now on.

        Args:
            link: the link it is fixed to (1-based index or URDF name).
            point: (3,) [m] base-frame point at configuration ``q``, carried with its link.
            q: (n,) [rad] the configuration at which ``point`` is given; None: the first
                tick's configuration.
        """
        i = self.robot.link_index(link)
        p = vector(point, 3, "contact point")
        q0 = None if q is None else self.robot.check_q(q)
        self._given.append((i, p, q0))
        self._attached = None
        self._estimator.prepare()  # no first estimate waits for SciPy

    # -- the tick -------------------------------------------------------------------------
    def update(self, t: float, q: Any, tau: Any, dq: Any = None, depth: Any = None,
               hands: Any = None) -> Estimate:
        """One tick.

        Args:
            t: time [s], strictly increasing; q: (n,) [rad]; tau: (n,) applied torque [Nm];
            dq: (n,) [rad/s] or None to derive it from q.
            depth: (H, W) depth image [m] from the camera, when a new frame arrived.
            hands: (k, 3) tracked hand positions [m] (one hand: (3,) too), base frame, when the tracker gave them
                (rows of NaN: hands the tracker lost).

        Raises:
            InputError: arrays of the wrong shape or type (a programming error). Values that
                are non-finite or impossible are not raised: the tick is rejected and the
                returned Estimate has ``valid=False`` and says why in ``fault``.
        """
        frame = depth is not None or hands is not None
        if frame:
            depth, hands = self._check_frame(depth, hands)
        sample = self._sample(t, q, tau, dq)
        if isinstance(sample, str):
            t_val = _float(t)
            # the detector's verdict stands across a rejected sample (a contact goes on)
            return Estimate(t_val if math.isfinite(t_val) else np.nan, self._last.copy(), self.detector.detection,
                            valid=False, fault=sample)
        return self._tick(*sample, depth, hands)

    def update_many(self, t: Any, q: Any, tau: Any, dq: Any = None) -> list[Estimate]:
        """The ticks of a block of samples: what ``update`` gives for each in turn, with
        the block's inputs checked at once (the fast path of offline runs).

        Args:
            t: (N,) [s]; q: (N, n) [rad]; tau: (N, n) [Nm]; dq: (N, n) [rad/s] or None.

        Returns:
            N estimates. A block holding a bad sample or a gap is run sample by sample, so
            its faults are reported exactly as ``update`` reports them.
        """
        n = self.robot.n
        try:
            t_arr = np.asarray(t, dtype=float)
        except (TypeError, ValueError) as exc:
            raise InputError(f"time stamps t [s] must be numbers, got {type(t).__name__}") from exc
        if t_arr.ndim != 1:
            raise InputError(f"time stamps t [s] must be one-dimensional (N,), got shape {t_arr.shape}")
        arrays = [_block(q, "q", len(t_arr), n), _block(tau, "tau", len(t_arr), n)]
        if dq is not None:
            arrays.append(_block(dq, "dq", len(t_arr), n))
        dq_rows = arrays[2] if dq is not None else [None] * len(t_arr)
        if self._jumped and len(t_arr):  # the first sample says whether a rejected jump stayed (``_leapt``)
            first = self.update(t_arr[0], arrays[0][0], arrays[1][0], dq_rows[0])
            rest = None if dq is None else arrays[2][1:]
            return [first, *self.update_many(t_arr[1:], arrays[0][1:], arrays[1][1:], rest)]
        if not self._clean(t_arr, arrays):
            return [self.update(tk, qk, tauk, dqk) for tk, qk, tauk, dqk in zip(t_arr, arrays[0], arrays[1], dq_rows)]
        values = np.concatenate(arrays, axis=1)  # one copy of the caller's block
        q_b, tau_b = values[:, :n], values[:, n: 2 * n]
        given = bool(self._given)  # the forces at given points: for the whole block at once
        if dq is None:
            out = [self._tick(tk, qk, tauk, None, None, None, given)
                   for tk, qk, tauk in zip(t_arr.tolist(), q_b, tau_b)]
        else:  # the observer's balance for the whole block at once (no gap, no pending jump: no restart)
            if self._t is None:  # the observer starts: no contact until it has settled
                self.hold_detection(float(t_arr[0]) + self._settle)
            raws, states = self.observer.step_many(t_arr, q_b, tau_b, values[:, 2 * n:])
            out = [self._verdict(tk, raw, state, "settling after a restart" if tk < self._valid_from else None,
                                 None, None, given) for tk, raw, state in zip(t_arr.tolist(), raws, states)]
            self._t, self._q = float(t_arr[-1]), q_b[-1]
        if given:
            self._estimate_given([e for e in out if e.state is not None])
        return out

    def _clean(self, t: Array, arrays: list[Array]) -> bool:
        """Whether every sample of a block passes ``_sample``'s checks and no step is a gap."""
        if not len(t) or not np.isfinite(t).all():
            return False
        steps = np.diff(t, prepend=t[0] if self._t is None else self._t)
        if self._t is None:
            steps = steps[1:]
        if not ((steps > 0) & (steps <= self.max_gap)).all():
            return False
        n = self.robot.n
        bounds = self._bounds[: len(arrays) * n]
        if not (np.abs(np.concatenate(arrays, axis=1)) <= bounds).all():
            return False
        q = arrays[0]
        moved = np.abs(np.diff(q, axis=0, prepend=q[:1] if self._q is None else self._q[None]))
        if self._q is None:
            moved = moved[1:]
        return bool((moved <= self._reach(steps[:, None])).all())

    def _tick(self, t: float, q: Array, tau: Array, dq: Array | None, depth: Any, hands: Any,
              defer: bool = False) -> Estimate:
        """One tick of checked inputs (see ``update``); ``defer`` leaves the forces at the
        given points to ``_estimate_given``."""
        fault = None
        if self._t is None:  # the observer starts: no contact until it has settled
            self.hold_detection(t + self._settle)
        leap = self._leap_from
        self._leap_from = None  # a gap is confirmed by the sample after it
        if self._reopen:
            self._reopen = False
            fault = "restarted after a time stamp out of sequence"
        elif self._t is not None and t - self._t > self.max_gap:
            fault = f"restarted after a {t - self._t:.3f} s gap"
            self._leap_from = self._t if leap is None else leap
        elif self._jumped and self._leapt(q):
            fault = "restarted where the joints jumped to"
        if fault is not None:
            self.observer.reset()
            self.observer.residual = self.detector.bias.copy()  # restart at the known bias, not at 0
            self.detector.reset()
            self._seen = []
            self._valid_from = t + self._settle
            self.hold_detection(self._valid_from)
        elif t < self._valid_from:
            fault = "settling after a restart"
        self._t, self._q = t, q
        raw = self.observer.step(t, q, tau, dq)
        return self._verdict(t, raw, self.observer.state, fault, depth, hands, defer)

    def _verdict(self, t: float, raw: Array, state: ModelState | None, fault: str | None, depth: Any,
                 hands: Any, defer: bool) -> Estimate:
        """The rest of a tick once the observer has stepped: detection, contact points, forces."""
        residual = raw - self.detector.bias
        self._last = residual
        detection = self.detector.step(t, raw, residual, None if state is None else state.dq)
        if t < self._hold_until and detection is not NO_CONTACT:
            self.detector.hold()
            detection = NO_CONTACT
        valid = fault is None
        if state is None:  # positions-only observer: no model update yet
            return Estimate(t, residual, detection, valid=valid, fault=fault)
        if depth is not None or hands is not None:
            self._look(state, depth, hands)
        points = self._points(t, state, residual, detection)
        if not points or defer:
            return Estimate(t, residual, detection, [], None, state, valid, fault)
        contacts, forces = self._estimate(state, residual, detection, points)
        return Estimate(t, residual, detection, contacts, forces, state, valid, fault)

    def _estimate_given(self, estimates: list[Estimate]) -> None:
        """The forces at the given points for many ticks at once (``update_many``): their
        Jacobians gathered per tick, the estimates in one batch."""
        if not estimates:
            return
        from vfsensor.model import lever_jacobian

        points = self._attached or []  # resolved by the ticks
        states = [e.state for e in estimates if e.state is not None]
        blocks, world = [], []
        for p in points:
            frames = [s.frame(p.link) for s in states]
            J = np.array([s.jacobian(p.link) for s in states])  # (N, 6, n)
            lever = np.array([R for R, _ in frames]) @ p.local  # (N, 3) [m]
            world.append(lever + np.array([o for _, o in frames]))
            linear = lever_jacobian(J, lever)
            blocks.append(np.concatenate([linear, J[:, 3:]], axis=1) if self.full_wrench else linear)
        A = np.concatenate(blocks, axis=1).transpose(0, 2, 1)  # (N, n, m)
        forces = self._estimator.estimate_many(A, np.array([e.residual for e in estimates]))
        for k, (e, f) in enumerate(zip(estimates, forces)):
            e.contacts = self._contacts(e.detection, points, [w[k] for w in world], f, f.force_std())
            e.forces = f

    def _sample(self, t: Any, q: Any, tau: Any, dq: Any) -> tuple[float, Array, Array, Array | None] | str:
        """The sample as arrays of the sensor's own, or the reason it is rejected (the tick's
        state is not changed either way; a joint jump's rejection is noted for ``_leapt``)."""
        n = self.robot.n
        parts = [_array(q, "q", n), _array(tau, "tau", n)]
        if dq is not None:
            parts.append(_array(dq, "dq", n))
        t_val = float(t) if isinstance(t, (float, int)) and not isinstance(t, bool) else _float(t)
        if t_val != t_val and not isinstance(t, (float, np.floating)):  # NaN from a non-number
            raise InputError(f"time stamp t [s] must be a number, got {t!r}")
        if not math.isfinite(t_val):
            return f"time stamp {t!r} is not a finite number"
        if self._t is not None and t_val <= self._t:
            if self._leap_from is None or t_val <= self._leap_from:
                return f"time stamp {t_val} does not follow {self._t}"
            # the sample that opened a gap came from the future (t + 1 s, a clock's glitch):
            # the genuine ones go on after the time before it; the observer restarts there
            self._t, self._q, self._jumped = self._leap_from, None, False
            self._leap_from, self._reopen = None, True
        # One copy (the caller may refill its arrays in place) and one comparison for all:
        # finite, within the bounds (NaN compares False), q no farther than the drives reach.
        stepping = self._q is not None and self._t is not None and t_val - self._t <= self.max_gap
        if stepping:
            parts.append(parts[0] - self._q)  # type: ignore[operator]
        values = np.concatenate(parts)
        bounds = self._limits(len(parts), t_val - self._t if stepping else 0.0)  # type: ignore[operator]
        q_arr, tau_arr = values[:n], values[n: 2 * n]
        dq_arr = values[2 * n: 3 * n] if dq is not None else None
        if np.count_nonzero(np.abs(values) <= bounds) < len(values):  # (a third of .all()'s cost)
            if stepping and (np.abs(values[:-n]) <= bounds[:-n]).all():
                step, dt = np.abs(values[-n:]), t_val - self._t  # type: ignore[operator]
                j = int(np.argmax(step - bounds[-n:]))
                self._jumped = True
                return f"q[{j}] jumped {step[j]:.4g} rad in {dt:.4g} s"
            return self._why(q_arr, tau_arr, dq_arr)
        return t_val, q_arr, tau_arr, dq_arr

    def _leapt(self, q: Array) -> bool:
        """After samples rejected for a joint jump, whether this accepted one is where the jump
        went (a spliced log, a re-homed robot) rather than back where the joints were: the
        step is beyond what the drives reach in one sample period. Integrating across it
        would look like a collision: the observer restarts there instead (called only after
        such a rejection)."""
        if self._q is None:
            return False
        self._jumped = False
        period = self.observer.period
        return bool(np.isfinite(period) and (np.abs(q - self._q) > self._reach(period)).any())

    def _reach(self, dt: Any) -> Array:
        """How far [rad] the drives can move each joint in ``dt`` [s] (scalar, or (N, 1) for
        a block): ten times the URDF velocity limit, plus encoder slack."""
        return self._bounds[2 * self.robot.n:] * dt + 1e-3

    def _limits(self, parts: int, dt: float) -> Array:
        """The bounds of ``_sample``'s comparison for ``parts`` (n,) blocks (q, tau[, dq][,
        the step of q over ``dt`` [s], > 0]); kept while the sample period holds (to 0.1 %:
        the reach is a sanity bound, and stamps jitter)."""
        key = self._limits_key
        if key is None or key[0] != parts or abs(dt - key[1]) > 1e-3 * dt:
            n, has_dq = self.robot.n, parts == 4 or (parts == 3 and dt == 0.0)
            blocks = [self._bounds[: 3 * n if has_dq else 2 * n]]
            if dt > 0.0:
                blocks.append(self._reach(dt))
            self._limits_key, self._limits_now = (parts, dt), np.concatenate(blocks)
        return self._limits_now

    def _why(self, q: Array, tau: Array, dq: Array | None) -> str:
        """Why a sample is out of bounds (the slow path of ``_sample``)."""
        values = (q, tau) if dq is None else (q, tau, dq)
        for name, v in zip(("q", "tau", "dq"), values):
            if not np.isfinite(v).all():
                return f"{name} has non-finite values"
        robot, n = self.robot, self.robot.n
        for name, arr, bound, limit in (("tau", tau, self._bounds[n: 2 * n], robot.effort_limit),
                                        ("dq", dq, self._bounds[2 * n:], robot.velocity_limit)):
            if arr is not None and (np.abs(arr) > bound).any():
                j = int(np.argmax(np.abs(arr) - bound))
                return f"{name}[{j}] = {arr[j]:.4g} is beyond {LIMIT_FACTOR:g}x the URDF limit {limit[j]:.4g}"
        return "values out of range"

    def _check_frame(self, depth: Any, hands: Any) -> tuple[Any, Any]:
        """Validate a camera frame and tracker reading before the tick changes any state."""
        if depth is not None:
            if self.camera is None:
                raise InputError("a depth image was given but the sensor has no camera: "
                                 "build VirtualForceSensor(robot, camera=DepthCamera(...))")
            depth = self.camera.check_depth(depth)
        if hands is not None:
            if self.localizer is None:
                raise InputError("hand positions were given but the sensor was built with locate=False")
            hands = self._tracked_hands(hands)
        return depth, hands

    def _points(self, t: float, state: ModelState, residual: Array, detection: Detection) -> list[_Point]:
        """The contact points of this tick, in link frames."""
        if self._given:
            if self._attached is None:
                self._attached = [_Point(link, self._local(link, point, q0, state), "given")
                                  for link, point, q0 in self._given]
            return self._attached
        if not detection.contact:
            if self._seen and self._seen[0].source == "residual":
                self._seen = []  # a residual-located contact ends with the contact
                self._measured = []  # and its points' force change
            self._cross = []
            if self.fallback is not None and self.detector.pending and (not self._seen or self.cross_check):
                # a contact may be declared within min_duration: its evidence and search start
                # now, so that the contact's first tick finds the answer under way
                link = self.detector.isolate(residual)
                if link is not None:
                    self._locating = True
                    self.fallback.locate(state, residual, link, t, answer=False)
                    return []
            if self._locating:
                self._locating = False
                if self.fallback is not None:
                    self.fallback.reset()
            return []
        if not self._seen or self._seen[0].source == "residual":
            self._from_residual(t, state, residual, detection)
        elif self.cross_check and self.fallback is not None and detection.link is not None:
            self._locating = True  # the residual's own answer, to compare (and warm for an occlusion)
            self._cross = [(state.link_point(link, local), spread)
                           for link, local, spread in self.fallback.locate(state, residual, detection.link, t)]
        return self._seen

    def _local(self, link: int, point: Array, q0: Array | None, state: ModelState) -> Array:
        at = state if q0 is None else self.robot.update(q0, np.zeros(self.robot.n))
        if any(s.link == link for s in self.robot.shapes):
            from vfsensor.perception.surface import RobotSurface

            gap = float(RobotSurface(self.robot, links=[link]).query(
                at.q, point[None], (at.rotations, at.positions)).distance[0])
            if abs(gap) > FAR_FROM_SURFACE:
                warnings.warn(f"contact point {np.round(point, 4).tolist()} m is {abs(gap) * 100:.1f} cm "
                              f"{'outside' if gap > 0 else 'inside'} the surface of link {link} "
                              f"({self.robot.link_names[link]}): check the link and the coordinates (base frame, "
                              "at the first sample)", VfsensorWarning, stacklevel=2)
        return at.to_local(link, point)

    def _estimate(self, state: ModelState, residual: Array, detection: Detection,
                  points: list[_Point]) -> tuple[list[EstimatedContact], ForceEstimate]:
        links, local = [p.link for p in points], [p.local for p in points]
        world = [state.link_point(link, x) for link, x in zip(links, local)]  # the points, base frame, this tick
        forces = self._estimator.estimate(state, residual, links, world, local)
        std, point_cov = forces.force_std(), None
        if points[0].source == "residual" and any(p.spread > 0 for p in points):
            point_cov = self._point_covariance(state, residual, points, world, forces.forces)
            std = np.sqrt(std**2 + np.diagonal(point_cov, axis1=1, axis2=2))
        return self._contacts(detection, points, world, forces, std, point_cov), forces

    def _contacts(self, detection: Detection, points: list[_Point], world: list[Array], forces: ForceEstimate,
                  std: Array, point_cov: Array | None = None) -> list[EstimatedContact]:
        """The tick's contacts from its points (base frame) and their force estimate;
        ``point_cov``: (k, 3, 3) force covariance [N^2] from the points' own uncertainty, if any. A force
        direction whose total std exceeds half the force scale is not counted as observed."""
        block = forces.block
        kind = detection.kind
        contacts = []
        full_rank = forces.rank == block * len(points)  # every block of the projector is the identity
        for k, (p, w) in enumerate(zip(points, world)):
            if len(points) == 1 and block == 3:  # the block is the whole projector: its rank
                P, dims = forces.observable, forces.rank
            elif full_rank:
                P, dims = forces.observable[:3, :3], 3
            else:  # the contact's block of the stacked projector is no projector: its directions observed enough
                b = block * k
                values, vectors = _eigh(forces.observable[b: b + 3, b: b + 3])
                observed = vectors[:, values > self.observable_level]
                dims = observed.shape[1]
                P = _identity(3) if dims == 3 else observed @ observed.T
            force = forces.forces[k] if dims == 3 or P is forces.observable else P @ forces.forces[k]
            if point_cov is not None and p.spread > 0:
                b = block * k
                total = forces.covariance[b: b + 3, b: b + 3] + point_cov[k]
                P, dims, force = _well_determined(P, dims, total, force, (0.5 * self.force_scale) ** 2)
            moment = None if forces.moments is None else forces.moments[k]
            apart = None
            if self._cross and p.source in ("camera", "hands"):
                apart = min(max(float(np.linalg.norm(w - c)) - spread, 0.0) for c, spread in self._cross)
            contacts.append(EstimatedContact(p.link, w, force, std[k], kind, dims, p.source, P,
                                             moment, p.spread, apart))
        return contacts

    def _point_covariance(self, state: ModelState, residual: Array, points: list[_Point],
                          world: list[Array], at: Array) -> Array:
        """(k, 3, 3) force covariance [N^2] from the uncertainty of residual-located points: a
        point anywhere within its spread s (variance s^2/5 per axis) moves the force by about
        s dF/dp, taken per axis as the larger of the changes from the point's force ``at``
        (k, 3) [N] to the estimates at +-s (a central difference would cancel where the force
        peaks at the point, near a singular Jacobian, and call a phantom force certain).

        Each axis's change is measured at a spread, then scaled up with a spread that grows
        (the change is about s dF/dp) and kept while it shrinks, and measured anew every
        POINT_STRIDE ticks in turn (the geometry changes slowly; two estimates in a tick
        instead of six keep the tick's time even), when the spread has moved from the one it
        was measured at by more than SPREAD_RATIO either way, and on all three axes when a
        contact starts, changes link or moves farther than its spread from where it was
        measured: near a singular Jacobian the force is far from linear in the point (a 15 cm
        spread that shrank to 8 mm, its change scaled down, once kept a 12 N std on a 0.75 kN
        force)."""
        self._point_ticks += 1
        turn = (self._point_ticks // POINT_STRIDE) % 3 if self._point_ticks % POINT_STRIDE == 0 else None
        if len(self._measured) != len(points):
            self._measured = [None] * len(points)
        links = [p.link for p in points]
        change = np.zeros((len(points), 3, 3))
        for k, p in enumerate(points):
            spread = p.spread if p.source == "residual" else 0.0
            m = self._measured[k]
            if spread <= 0:
                self._measured[k] = None
                continue
            if m is None or m.link != p.link or float((p.local - m.local) @ (p.local - m.local)) > spread * spread:
                m = self._measured[k] = _Measured(p.link, p.local, [0.0, 0.0, 0.0], np.zeros((3, 3)))
            for a in range(3):
                ratio = spread / m.spreads[a] if m.spreads[a] > 0 else 0.0
                if a == turn or not 1 / SPREAD_RATIO <= ratio <= SPREAD_RATIO:
                    ends = []
                    for sign in (1.0, -1.0):
                        moved = list(world)
                        moved[k] = world[k] + sign * spread * _AXES[a]
                        ends.append(sign * (self._estimator.estimate(state, residual, links, moved).forces[k] - at[k]))
                    m.change[a], m.spreads[a], ratio = max(ends, key=lambda d: float(d @ d)), spread, 1.0
                # kept while the spread shrinks: scaled down, it could hide a steeper force
                change[k, a] = max(ratio, 1.0) * m.change[a]
        return change.transpose(0, 2, 1) @ change / 5

    def _from_residual(self, t: float, state: ModelState, residual: Array, detection: Detection) -> None:
        """No camera or tracker contact: locate from the residual, every tick of the contact
        (the localizer accumulates the evidence of the robot's motion)."""
        if detection.link is None or self.fallback is None:
            return
        self._locating = True
        found = self.fallback.locate(state, residual, detection.link, t)
        self.explained = self.fallback.explained
        # no invented contacts: a point and force only when they explain the residual within
        # the noise and model error; else "contact, not located" (the joint torques stand)
        self._seen = [_Point(link, local, "residual", spread) for link, local, spread in found] \
            if self.explained else []

    def _look(self, state: ModelState, depth: Any, hands: Any) -> None:
        """Refresh the located contacts from a new camera frame or tracker reading."""
        found: list[LocatedContact] | None = None
        source = "hands"
        if depth is not None and self.perception is not None:
            found = self.perception.process(state.q, depth, hands)
            source = "camera"
        elif hands is not None and self.localizer is not None:
            found = self.localizer.nearest(hands, state.placements)
        if found is not None:
            self._seen = [_Point(c.link, state.to_local(c.link, c.point), source) for c in found]


def _calibration(value: Any) -> Calibration | None:
    """A Calibration, or one loaded from the path of its CAL.toml, or None."""
    from vfsensor.calibration import Calibration

    if value is None or isinstance(value, Calibration):
        return value
    if isinstance(value, (str, Path)):
        return Calibration.load(value)
    raise InputError(f"calibration must be a Calibration, the path of a CAL.toml or None, got {value!r}")


def _array(value: Any, name: str, n: int) -> Array:
    """``value`` as an (n,) float array (not yet checked for finiteness, maybe the caller's
    own), or InputError."""
    if type(value) is np.ndarray and value.shape == (n,) and value.dtype.char == "d":
        return value
    return vector(value, n, name, finite=False)


_AXES = np.eye(3)


def _well_determined(P: Array, dims: int, total: Array, force: Array,
                     limit: float) -> tuple[Array, int, Array]:
    """Of a contact's observed force directions (the range of its projector P (3, 3), of
    rank ``dims``), those whose total variance (``total`` (3, 3) [N^2]: the noise's and the
    point's uncertainty's) is under ``limit`` [N^2]: their projector, their number and the
    force (3,) [N] in them. A point that may lie anywhere within a wide spread moves the force
    along some directions by more than forces are large: the force there is not known, and
    reporting it would pass a phantom force on (to an admittance controller, say)."""
    if dims == 3:  # P is the identity
        if _below(total, limit):
            return P, 3, force
        observed = _AXES
    else:
        values, vectors = _eigh(P)
        observed = vectors[:, values > 0.5]
        if not observed.shape[1]:
            return P, 0, force
    variances, axes = _eigh(observed.T @ total @ observed)
    keep = variances < limit
    if keep.all():
        return P, int(observed.shape[1]), force
    known = observed @ axes[:, keep]
    P = known @ known.T
    return P, int(np.count_nonzero(keep)), P @ force


def _below(S: Array, limit: float) -> bool:
    """Whether every eigenvalue of a symmetric (3, 3) S is under ``limit``: whether
    limit I - S is positive definite, by its leading minors (Sylvester's criterion; in plain
    floats, a fraction of an eigendecomposition's cost)."""
    (a, b, c), (_, d, e), (_, _, f) = (-S).tolist()
    a, d, f = a + limit, d + limit, f + limit
    return a > 0 and a * d - b * b > 0 and a * (d * f - e * e) - b * (b * f - c * e) + c * (b * e - c * d) > 0


def _eigh(S: Array) -> tuple[Array, Array]:
    """Eigenvalues (ascending) and eigenvectors of a small symmetric matrix (LAPACK directly:
    numpy's wrapper costs three times the decomposition)."""
    from scipy.linalg.lapack import dsyevd

    values, vectors, info = dsyevd(S, compute_v=1)
    if info != 0:
        values, vectors = np.linalg.eigh(S)
    return values, vectors


def _block(value: Any, name: str, rows: int, n: int) -> Array:
    """``value`` as an (rows, n) float array (maybe the caller's own), or InputError."""
    arr = real_array(value, name, lambda v: type(v).__name__)
    if arr.shape != (rows, n):
        raise InputError(f"{name} must have shape ({rows}, {n}) for {rows} time stamps, got {arr.shape}")
    return arr


def _float(value: Any) -> float:
    """A time stamp as a float, NaN when it is not a number."""
    if isinstance(value, (bool, np.bool_)):
        return np.nan
    try:
        return float(value)
    except (TypeError, ValueError):
        return np.nan
