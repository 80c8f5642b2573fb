"""Contact detection, isolation and classification from the residual (Sect. III-A).

* Detection: a contact starts when the (tared) residual exceeds its threshold, either in
  norm (``mode="norm"``: |r| > r_t, the paper's test) or on any joint
  (``mode="joint"``: |r_j| > r_t,j), continuously for ``min_duration``; it ends when the
  residual falls below ``release_ratio`` times the threshold (hysteresis), so noise near
  the threshold does not chatter.
* Isolation: a force on link i moves only joints 1..i, so the most distal joint with a
  significant residual (|r_j| > ``isolation_threshold``_j) is the first link that can be in
  contact (the contact is on that link or a more distal one). It is held at its most
  distal value over the contact event.
* Classification: a first-order high-pass filter of the residual (cut-off
  ``highpass_cutoff``) is excited only by hard and fast contacts. A contact whose
  high-pass residual norm exceeds ``collision_threshold`` is a ``"collision"``, otherwise
  an ``"intentional"`` touch; the collision class latches until the contact ends.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vfsensor._checks import positive, time_stamp, vector
from vfsensor.errors import InputError

Array = NDArray[np.float64]
MODES = ("norm", "joint")


@dataclass(frozen=True)
class Detection:
    """The detector's verdict at one tick.

    Attributes:
        contact: whether a contact is in progress.
        link: 1-based first link that can be in contact (most distal joint with a
            significant residual), None without contact.
        kind: "none", "intentional" or "collision".
        onset: time [s] the current contact started (the residual first crossed the
            threshold), None without contact.
    """

    contact: bool
    link: int | None
    kind: str
    onset: float | None


NO_CONTACT = Detection(False, None, "none", None)


@dataclass(frozen=True)
class Envelope:
    """Per-joint detection thresholds that follow the motion (from a calibration):
    ``a + b |dq| + c |ddq| + stiction (1 - |tanh(dq / smoothing)|)`` [Nm], where ddq is the
    backward difference of dq low-passed at the observer's pole exp(-rate dt), as the model
    error reaches the residual. A contact ends when the residual falls below the stiction's
    part plus ``release_ratio`` times the rest (stiction holds what a push leaves behind).

    Attributes:
        a: (n,) [Nm]; b: (n,) [Nm s/rad]; c: (n,) [Nm s^2/rad]; stiction: (n,) [Nm] (the
            spread only a joint near rest shows: stiction, which a smooth model cannot
            know); smoothing: [rad/s], scalar or (n,);
        rate: the observer gain K_I [1/s] the acceleration is filtered with.
    """

    a: Array
    b: Array
    c: Array
    stiction: Array
    smoothing: Any
    rate: float

    def at_rest(self) -> Array:
        """(n,) the thresholds [Nm] of a robot at rest."""
        return self.a + self.stiction

    def parts(self, dq: Array, ddq: Array) -> tuple[Array, Array]:
        """The thresholds' noise part and stiction part [Nm] at joint velocities dq [rad/s] and
        (low-passed) accelerations ddq [rad/s^2], each (n,) or (N, n) as they are."""
        speed = np.abs(dq)
        return (self.a + self.b * speed + self.c * np.abs(ddq),
                self.stiction * (1.0 - np.tanh(speed / self.smoothing)))


class ContactDetector:
    """Residual thresholding with hysteresis, link isolation and collision classification.

    Args:
        n: number of joints.
        threshold: r_t [Nm]: the norm threshold (``mode="norm"``, scalar) or per-joint
            thresholds (``mode="joint"``, scalar or (n,)). Default 1.0 Nm.
        mode: "norm" (|r| > r_t) or "joint" (any |r_j| > r_t,j).
        release_ratio: the contact ends when the residual falls below this fraction of the
            threshold, in (0, 1]. Default 0.5.
        min_duration: the threshold must be exceeded this long [s] before a contact is
            declared (its onset is still the first crossing). Default 0.004 s.
        highpass_cutoff: cut-off frequency [Hz] of the classification filter. Default 15 Hz.
        collision_threshold: norm of the high-pass residual [Nm] above which a contact is
            a collision. Default 2.0 Nm. At the cut-off's time constant tau = 1/(2 pi f_c)
            a smooth push reads about tau * d|r|/dt, so with the defaults a touch whose
            residual grows faster than ~190 Nm/s counts as a collision.
        isolation_threshold: per-joint level [Nm] (scalar or (n,)) of a significant residual
            for isolation. Default (None): automatic, the joint thresholds in ``"joint"``
            mode, ``0.5 * threshold`` per joint in ``"norm"`` mode; after ``tare`` it
            becomes per joint max(``isolation_sigma`` * the tared noise std,
            ``isolation_floor``), since distal joints are far less noisy than proximal ones.
        isolation_sigma: noise multiple of the automatic isolation level. Default 6.
        isolation_floor: lowest automatic isolation level [Nm]. Default 0.05 Nm.
        envelope: thresholds that follow the motion (``mode="joint"`` only, from a
            calibration): each tick's joint thresholds are the envelope's at the tick's
            joint velocities (given to ``step``), and the isolation levels half of them.
    """

    def __init__(self, n: int, threshold: float | np.ndarray = 1.0, mode: str = "norm",
                 release_ratio: float = 0.5, min_duration: float = 0.004,
                 highpass_cutoff: float = 15.0, collision_threshold: float = 2.0,
                 isolation_threshold: float | np.ndarray | None = None,
                 isolation_sigma: float = 6.0, isolation_floor: float = 0.05,
                 envelope: Envelope | None = None) -> None:
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise InputError(f"number of joints n must be a positive integer, got {n!r}")
        self.n = int(n)
        if mode not in MODES:
            raise InputError(f"detection mode must be one of {', '.join(MODES)}, got {mode!r}")
        self.mode = mode
        if mode == "norm":
            if np.ndim(threshold) != 0:
                raise InputError(f"mode 'norm' takes one threshold [Nm], got shape {np.shape(threshold)}")
            self.threshold = positive(threshold, 1, "threshold")
        else:
            self.threshold = positive(threshold, self.n, "threshold")
        if not (np.isfinite(release_ratio) and 0 < release_ratio <= 1):
            raise InputError(f"release_ratio must be in (0, 1], got {release_ratio!r}")
        if not (np.isfinite(min_duration) and min_duration >= 0):
            raise InputError(f"min_duration must be >= 0 s, got {min_duration!r}")
        self.release_ratio, self.min_duration = float(release_ratio), float(min_duration)
        self.highpass_cutoff = float(positive(highpass_cutoff, 1, "highpass_cutoff [Hz]")[0])
        self.collision_threshold = float(positive(collision_threshold, 1, "collision_threshold [Nm]")[0])
        self._auto_isolation = isolation_threshold is None
        if isolation_threshold is None:
            isolation_threshold = self.threshold if mode == "joint" else 0.5 * float(self.threshold[0])
        self.isolation_threshold = isolation_threshold
        self.isolation_sigma = float(positive(isolation_sigma, 1, "isolation_sigma")[0])
        self.isolation_floor = float(positive(isolation_floor, 1, "isolation_floor [Nm]")[0])
        if envelope is not None:
            if mode != "joint":
                raise InputError("an envelope of thresholds needs mode 'joint'")
            if not isinstance(envelope, Envelope) or np.shape(envelope.a) != (self.n,):
                raise InputError(f"envelope must be an Envelope of ({self.n},) arrays, got {envelope!r}")
        self.envelope = envelope
        self.bias = np.zeros(self.n)
        self.noise_std = np.zeros(self.n)
        self._threshold2 = float(self.threshold[0]) ** 2  # squared norms: no square root per tick
        self._collision2 = self.collision_threshold**2
        self.reset()

    def reset(self) -> None:
        """Forget the past (the tare bias is kept)."""
        self._t: float | None = None
        self._r_prev: Array | None = None
        self.highpass = np.zeros(self.n)
        self._dt, self._hp = np.nan, (0.0, 0.0)  # high-pass coefficients of the last dt
        self._pending: float | None = None  # first time above the threshold, not yet confirmed
        self._onset: float | None = None
        self._link: int | None = None
        self._collision = False
        self.detection = NO_CONTACT
        self._dq_prev: Array | None = None
        self._ddq = np.zeros(self.n)  # the envelope's low-passed acceleration [rad/s^2]
        self._now = self.threshold  # this tick's joint thresholds (the envelope's, with one)
        self._stale = False  # whether the envelope's thresholds wait for this tick's velocities
        self._env_dt, self._env_pole = np.nan, (0.0, 0.0)
        if self.envelope is not None:  # its parts: the noise's and the stiction's
            self._noise, self._stiction = self.envelope.a, self.envelope.stiction
            self._now = self._noise + self._stiction

    def hold(self) -> None:
        """Declare no contact now, whatever the residual (the observer is settling): a
        pending or current contact is dropped; the filters go on."""
        self._pending = self._onset = self._link = None
        self._collision = False
        self.detection = NO_CONTACT

    def tare(self, residuals: Any) -> None:
        """Record the bias from residual samples taken at rest with nothing touching.

        Args:
            residuals: (N, n) residual samples [Nm], N >= 2; their mean is subtracted from now on,
                their standard deviation sets the automatic isolation levels.
        """
        try:
            arr = np.asarray(residuals, dtype=float)
        except (TypeError, ValueError):
            raise InputError(f"tare needs (N, {self.n}) numeric residual samples, got {type(residuals).__name__}") \
                from None
        if arr.ndim == 1:
            arr = arr[None, :]
        if arr.ndim != 2 or arr.shape[1] != self.n or arr.shape[0] < 2:
            raise InputError(f"tare needs (N, {self.n}) residual samples, N >= 2 (a bias and a spread), got shape "
                             f"{np.shape(residuals)}")
        if not np.all(np.isfinite(arr)):
            raise InputError("tare residual samples contain NaN or infinite values")
        self.bias = arr.mean(axis=0)
        self.noise_std = arr.std(axis=0)
        if self._auto_isolation:
            self.isolation_threshold = np.maximum(self.isolation_sigma * self.noise_std, self.isolation_floor)

    @property
    def isolation_threshold(self) -> Array:
        """(n,) per-joint level [Nm] of a significant residual (see the class doc); set it to
        a scalar or (n,) values > 0."""
        return self._isolation

    @isolation_threshold.setter
    def isolation_threshold(self, value: Any) -> None:
        self._isolation = positive(value, self.n, "isolation_threshold").copy()  # (not the caller's array)
        self._isolation.flags.writeable = False  # changed by assignment only: ``_levels`` follows
        self._levels = self._isolation.tolist()  # for ``isolate``, in plain floats

    def _above(self, r: Array, scale: float) -> bool:
        if self.mode == "norm":
            return float(r @ r) > scale * scale * self._threshold2
        if self.envelope is None:
            return bool((np.abs(r) > scale * self._now).any())
        size = np.abs(r)
        if (size <= scale * self.envelope.a).all():  # below the least the envelope can be: no need of it
            return False
        self.thresholds_now()
        # the hysteresis scales the noise's part only: at rest, stiction holds any torque
        # within +-stiction, which a released push may leave behind
        return bool((size > scale * self._noise + self._stiction).any())

    def _follow(self, t: float, dq: Array) -> None:
        """Take this tick's joint velocities dq [rad/s] into the envelope's filtered
        acceleration (its thresholds are computed when a residual needs them)."""
        env = self.envelope
        assert env is not None
        if self._dq_prev is not None and self._t is not None and t > self._t:
            dt = t - self._t
            if not abs(dt - self._env_dt) <= 1e-9 * dt:  # the pole per rate, not per stamp
                a = math.exp(-env.rate * dt)
                self._env_dt, self._env_pole = dt, (a, (1.0 - a) / dt)
            a, b = self._env_pole
            self._ddq = a * self._ddq + b * (dq - self._dq_prev)
        self._dq_prev = dq
        self._stale = True

    def thresholds_now(self) -> Array:
        """(n,) this tick's joint thresholds [Nm]: the envelope's at the last ``step``'s
        velocities, else the fixed per-joint ones (mode "joint") or the norm threshold."""
        env = self.envelope
        if env is not None and self._stale and self._dq_prev is not None:
            self._noise, self._stiction = env.parts(self._dq_prev, self._ddq)
            self._now = self._noise + self._stiction
            self._stale = False
        return self._now

    @property
    def pending(self) -> bool:
        """Whether the residual is above the threshold but not yet for ``min_duration``
        (a contact may be about to be declared)."""
        return self._pending is not None and self._onset is None

    def isolate(self, r: Array) -> int | None:
        """The 1-based most distal link a tared (n,) residual r [Nm] points to (the most
        distal joint with a significant residual), or None when r is all zero."""
        values = np.asarray(r, dtype=float).tolist()  # a few floats: cheaper in Python
        levels = self._levels if self.envelope is None else (0.5 * self.thresholds_now()).tolist()
        if len(values) != len(levels):
            raise InputError(f"isolate needs the ({len(levels)},) residual, got shape {np.shape(r)}")
        for j in range(len(values) - 1, -1, -1):
            if abs(values[j]) > levels[j]:
                return j + 1
        # Above the detection threshold but no joint alone significant (norm mode, many
        # small torques): the relatively largest joint is the best evidence.
        ratio = np.abs(r) / (self._isolation if self.envelope is None else self._now)
        return int(np.argmax(ratio)) + 1 if np.any(ratio > 0) else None

    def update(self, t: float, r: Any, dq: Any = None) -> Detection:
        """Feed one residual sample and return the verdict.

        Args:
            t: time stamp [s], strictly increasing.
            r: (n,) residual [Nm] (untared: the tare bias is subtracted here).
            dq: (n,) joint velocities [rad/s]: needed with an ``envelope``.
        """
        if self.envelope is not None and dq is None:
            raise InputError("a detector with an envelope of thresholds needs the joint velocities dq")
        return self.step(time_stamp(t, self._t), vector(r, self.n, "residual"),
                         dq=None if dq is None else vector(dq, self.n, "dq"))

    def step(self, t: float, raw: Array, tared: Array | None = None, dq: Array | None = None) -> Detection:
        """``update`` for inputs already checked (t after the last sample, raw a finite (n,)
        array; ``tared``: raw - bias when the caller has it already; ``dq`` (n,) [rad/s]
        for an envelope)."""
        rc = raw - self.bias if tared is None else tared
        if self.envelope is not None and dq is not None:
            self._follow(t, dq)
        # First-order high-pass y' = -y/tau + x', exact for a ramp between samples.
        if self._r_prev is not None and self._t is not None:
            dt = t - self._t
            if not abs(dt - self._dt) <= 1e-9 * dt:  # a rate change, not a stamp's rounding
                tau = 1.0 / (2.0 * np.pi * self.highpass_cutoff)
                a = math.exp(-dt / tau)
                self._dt, self._hp = dt, (a, tau / dt * (1.0 - a))
            a, b = self._hp
            self.highpass = a * self.highpass + (raw - self._r_prev) * b
        self._t, self._r_prev = float(t), raw
        hp = self.highpass

        if self._onset is None:  # no contact: look for one
            if self._above(rc, 1.0):
                if self._pending is None:
                    self._pending = float(t)
                    self._collision = False
                self._collision |= float(hp @ hp) > self._collision2
                if t - self._pending >= self.min_duration - 1e-12:
                    self._onset, self._link = self._pending, self.isolate(rc)
            else:
                self._pending = None
                self._collision = False
        else:  # in contact: look for its end
            if self._above(rc, self.release_ratio):
                if not self._collision:  # (a collision stays one until the contact ends)
                    self._collision = float(hp @ hp) > self._collision2
                if self._link != self.n:  # (the isolated link only moves outward)
                    link = self.isolate(rc)
                    if link is not None and (self._link is None or link > self._link):
                        self._link = link
            else:
                self._onset, self._pending, self._link, self._collision = None, None, None, False
        if self._onset is None:
            self.detection = NO_CONTACT
        else:
            kind = "collision" if self._collision else "intentional"
            last = self.detection
            if last.link != self._link or last.kind != kind or last.onset != self._onset:  # else: the same verdict
                self.detection = Detection(True, self._link, kind, self._onset)
        return self.detection
