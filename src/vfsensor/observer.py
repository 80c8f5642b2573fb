"""The momentum-based residual observer, eq. (6) of the paper.

r(t) = K_I (p(t) - p(0) - int_0^t (tau + C^T(q, dq) dq - g(q) + r) ds),   p = M(q) dq,

whose dynamics are the first-order filter dr/dt = K_I (tau_ext - r). A naive Euler step
of this filter diverges once K_I dt > 2; here the filter is discretized exactly for an
input held over each sample (r_k = a r_{k-1} + (1 - a) u_k, a = exp(-K_I dt)), with u_k the
momentum balance over the step, so the observer is stable and accurate for any gain.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vfsensor._checks import positive, time_stamp, vector
from vfsensor.errors import InputError
from vfsensor.model import ModelState, RobotModel

Array = NDArray[np.float64]


@dataclass(frozen=True)
class JointFriction:
    """Joint friction tau_f = viscous * dq + coulomb * tanh(dq / smoothing) + offset.

    Attributes:
        viscous: (n,) or scalar [Nm s/rad].
        coulomb: (n,) or scalar [Nm].
        smoothing: velocity [rad/s] below which the Coulomb term fades to zero, scalar or (n,).
        offset: (n,) or scalar [Nm], any sign: a constant torque the drives measure but do
            not apply (a torque sensor's bias).
    """

    viscous: Any = 0.0
    coulomb: Any = 0.0
    smoothing: Any = 0.01
    offset: Any = 0.0

    def __post_init__(self) -> None:
        # each a finite scalar or (n,) vector; friction never pushes, a smoothing is a width
        for name, least, strict in (("viscous", 0.0, False), ("coulomb", 0.0, False), ("offset", -np.inf, False),
                                    ("smoothing", 0.0, True)):
            given = getattr(self, name)
            try:
                value = np.asarray(given, dtype=float) if not isinstance(given, (bool, np.bool_)) else None
            except (TypeError, ValueError):
                value = None
            if value is None or value.ndim > 1 or not np.all(np.isfinite(value)) \
                    or np.any(value <= least if strict else value < least):
                bound = "" if least == -np.inf else f" {'>' if strict else '>='} {least:g}"
                raise InputError(f"friction {name} must be a finite scalar or (n,) vector{bound}, got {given!r}")
            object.__setattr__(self, name, float(value) if name == "smoothing" and value.ndim == 0 else value)

    def torque(self, dq: Array) -> Array:
        """Friction torque [Nm] opposing the motion at joint velocities dq [rad/s]."""
        return self.viscous * dq + self.coulomb * np.tanh(dq / self.smoothing) + self.offset


class MomentumObserver:
    """External joint torque estimate r [Nm] from q, dq (or q alone) and the applied tau.

    Args:
        robot: the robot model (name, URDF path or RobotModel).
        gain: K_I [1/s], scalar or (n,) per joint; the residual's bandwidth.
        friction: optional joint friction model, subtracted from the applied torque.
        torque_scale: the applied torque is this (scalar or (n,)) times the measured one (a
            motor-current robot's torque constant error, from a calibration).

    After each ``update`` the tick's ModelState is available as ``state``, so the rest of
    the pipeline reads the same model update.
    """

    def __init__(self, robot: str | RobotModel, gain: Any = 50.0,
                 friction: JointFriction | None = None, torque_scale: Any = 1.0) -> None:
        self.robot = RobotModel.load(robot)
        self.gain = gain
        if friction is not None and not isinstance(friction, JointFriction):
            raise InputError(f"friction must be a JointFriction (viscous, coulomb) or None, got {friction!r}")
        if friction is not None:
            for name in ("viscous", "coulomb", "offset", "smoothing"):
                if np.ndim(getattr(friction, name)) == 1 and np.size(getattr(friction, name)) != self.robot.n:
                    raise InputError(f"friction {name} needs 1 or {self.robot.n} values, got "
                                     f"{np.size(getattr(friction, name))}")
        self.friction = friction
        scale = positive(torque_scale, self.robot.n, "torque_scale")
        self.torque_scale: Array | None = None if (scale == 1.0).all() else scale
        self.reset()

    def reset(self) -> None:
        """Forget the past: the next sample starts the observer again (r = 0)."""
        self.state: ModelState | None = None
        self.residual = np.zeros(self.robot.n)
        self._t: float | None = None
        self._q: Array | None = None
        self._p: Array = np.zeros(self.robot.n)
        self._held: Array = np.zeros(self.robot.n)  # tau + (C^T dq - g) / 2 of the last sample
        # the filter pole a = exp(-K_I dt) of the last dt, and (1 - a) / dt
        self._dt, self._a, self._b = np.nan, np.zeros(self.robot.n), np.zeros(self.robot.n)

    @property
    def gain(self) -> Array:
        """K_I [1/s] (n,); set it to a scalar or (n,) values > 0 (the filter's pole follows)."""
        return self._gain

    @gain.setter
    def gain(self, value: Any) -> None:
        self._gain = positive(value, self.robot.n, "observer gain K_I").copy()
        self._gain.flags.writeable = False  # changed by assignment only: the pole is kept per rate
        self._dt = np.nan  # the next step computes its pole anew

    @property
    def period(self) -> float:
        """The last sample period [s] (NaN before the second sample)."""
        return float(self._dt)

    def update(self, t: float, q: Any, tau: Any, dq: Any = None) -> Array:
        """Feed one sample and return the residual r (n,) [Nm].

        Args:
            t: time stamp [s], strictly increasing.
            q: (n,) joint positions [rad].
            tau: (n,) joint torques applied by the drives [Nm], held until the next sample.
            dq: (n,) measured joint velocities [rad/s]; None derives them from q
                by a backward difference (the observer then starts at the second sample).
        """
        robot = self.robot
        t = time_stamp(t, self._t)
        q = robot.check_q(q)
        tau = vector(tau, robot.n, "tau")
        return self.step(t, q, tau, None if dq is None else robot.check_q(dq, "dq")).copy()

    def step(self, t: float, q: Array, tau: Array, dq: Array | None) -> Array:
        """``update`` for inputs already checked (finite float arrays of shape (n,), t after
        the last sample): the per-tick path of ``VirtualForceSensor``. Returns the observer's
        own residual array (replaced, never modified, by the next step)."""
        if dq is None:
            if self._q is None or self._t is None:
                self._t, self._q = float(t), q
                return self.residual
            dq = (q - self._q) / (t - self._t)
        state = ModelState(self.robot, q, dq)
        applied = self._applied(tau, dq)
        half_beta = 0.5 * (state.coriolis_t_dq - state.gravity)
        p = state.momentum
        if self.state is not None and self._t is not None:
            dt = t - self._t
            a, b = self._pole(dt)
            # Momentum balance over the step, whose mean rate is the held filter input: the
            # drive torque was held since the last sample, the model terms vary smoothly:
            # u = (p - p_prev) / dt - tau_prev - (beta + beta_prev) / 2, r = a r + (1 - a) u.
            u_dt = p - self._p - dt * (half_beta + self._held)
            self.residual = a * self.residual + b * u_dt
        self._t, self._q, self._p, self.state = float(t), q, p, state
        self._held = applied + half_beta  # the previous sample's terms of the next balance
        return self.residual

    def _applied(self, tau: Array, dq: Array) -> Array:
        """The torque the drives apply [Nm] ((n,) or (N, n)): the measured one scaled, less
        friction and offset."""
        if self.torque_scale is not None:
            tau = self.torque_scale * tau
        return tau if self.friction is None else tau - self.friction.torque(dq)

    def _pole(self, dt: float) -> tuple[Array, Array]:
        """The filter's pole a = exp(-K_I dt) (n,) and (1 - a) / dt [1/s] for a step of dt [s],
        kept while the rate holds (one exp per rate change, not per time stamp's rounding)."""
        if not abs(dt - self._dt) <= 1e-9 * dt:
            a = np.exp(-self.gain * dt)
            self._dt, self._a, self._b = dt, a, (1.0 - a) / dt
        return self._a, self._b

    def step_many(self, t: Array, q: Array, tau: Array, dq: Array) -> tuple[Array, list[ModelState]]:
        """``step`` for N >= 1 samples in turn, inputs already checked: t (N,) [s] increasing
        after the last sample, q, tau, dq (N, n) finite (the offline fast path: the balance
        of every step at once, only the filter's recursion row by row; equal to N calls of
        ``step`` to rounding).

        Returns:
            (N, n) residuals [Nm] and the N samples' ModelStates (the last one is ``state``).
        """
        states = [ModelState(self.robot, qk, dqk) for qk, dqk in zip(q, dq)]
        p = np.array([s.momentum for s in states])
        half_beta = 0.5 * (np.array([s.coriolis_t_dq for s in states]) - np.array([s.gravity for s in states]))
        held = self._applied(tau, dq) + half_beta
        out = np.empty_like(p)
        if self.state is None or self._t is None:  # the observer starts here: r holds at its start value
            out[0], first = self.residual, 1
            t_prev, p_prev, held_prev = t[:-1], p[:-1], held[:-1]
        else:
            first = 0
            t_prev = np.concatenate([[self._t], t[:-1]])
            p_prev, held_prev = np.vstack([self._p, p[:-1]]), np.vstack([self._held, held[:-1]])
        if first < len(t):
            dt = t[first:] - t_prev
            u_dt = p[first:] - p_prev - dt[:, None] * (half_beta[first:] + held_prev)
            r = self.residual
            for k, dt_k in enumerate(dt.tolist()):
                a, b = self._pole(dt_k)
                r = out[first + k] = a * r + b * u_dt[k]
        self.residual = out[-1].copy()
        self._t, self._q, self._p, self.state, self._held = float(t[-1]), q[-1], p[-1], states[-1], held[-1]
        return out, states

    def run(self, t: Any, q: Any, tau: Any, dq: Any = None, progress: bool = False) -> Array:
        """The residual over a whole log: (N,) times, (N, n) arrays; returns (N, n) [Nm]."""
        from vfsensor.progress import bar

        self.reset()
        dq_rows = [None] * len(t) if dq is None else dq
        if not len(t) == len(q) == len(tau) == len(dq_rows):
            raise InputError(f"t, q, tau (and dq) must have one row per sample, got {len(t)}, {len(q)}, {len(tau)}"
                             + ("" if dq is None else f", {len(dq_rows)}"))
        rows = [self.update(t[k], q[k], tau[k], dq_rows[k]) for k in bar(range(len(t)), "residual", progress)]
        return np.array(rows).reshape(len(rows), self.robot.n)
