"""The robot's own low-level controllers, as a real arm's controller runs them.

They use the simulated robot's exact model (a real controller knows its own arm); the
estimator never sees them, only the torques they apply.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vfsensor._checks import positive, vector
from vfsensor.sim.world import World

Array = NDArray[np.float64]
Trajectory = Callable[[float], tuple[Array, Array, Array]]


class JointTracker:
    """Computed-torque joint tracking with integral action, as a stiff industrial servo:
    tau = M (ddq_d + Kd de + Kp e + Ki int e) + C dq + g, all three poles at -w, so a
    constant external load leaves no steady-state deflection.

    Args:
        trajectory: t [s] -> (q_d [rad], dq_d [rad/s], ddq_d [rad/s^2]), each (n,).
        natural_frequency: w [rad/s], the closed-loop bandwidth of every joint.
        integral: False for a critically damped PD (double pole at -w), which gives a little
            under a steady load but does not wind up when the load goes.
    """

    def __init__(self, trajectory: Trajectory, natural_frequency: float = 60.0, integral: bool = True) -> None:
        self.trajectory = trajectory
        w = natural_frequency
        self.kd, self.kp, self.ki = (3 * w, 3 * w * w, w**3) if integral else (2 * w, w * w, 0.0)
        self._integral: Array | None = None
        self._last: float | None = None

    def __call__(self, world: World) -> Array:
        q_d, dq_d, ddq_d = self.trajectory(world.t)
        error = q_d - world.q
        if self._integral is None or self._last is None:
            self._integral = np.zeros_like(error)
        else:
            self._integral = self._integral + error * (world.t - self._last)
        self._last = world.t
        acc = ddq_d + self.kd * (dq_d - world.dq) + self.kp * error + self.ki * self._integral
        return world.mass_matrix() @ acc + world.bias()


def hold(q: Any) -> Trajectory:
    """A trajectory that stays at q [rad]."""
    q = np.asarray(q, dtype=float)
    zero = np.zeros_like(q)
    return lambda t: (q, zero, zero)


def sinusoids(q0: Any, amplitude: Any, frequency: Any, phase: Any = 0.0) -> Trajectory:
    """q_d(t) = q0 + A sin(w t + phi) per joint; peak speed A w [rad/s]."""
    q0, A, w, phi = (np.broadcast_to(np.asarray(v, float), np.shape(q0)) for v in (q0, amplitude, frequency, phase))

    def trajectory(t: float) -> tuple[Array, Array, Array]:
        s, c = np.sin(w * t + phi), np.cos(w * t + phi)
        return q0 + A * s, A * w * c, -A * w * w * s

    return trajectory


class VelocityServo:
    """A position-mode robot: joint velocities are commanded, the servo tracks them.

    Every ``period`` the command dq_cmd is read from ``command(world)`` (an outer loop,
    e.g. admittance control at 5 ms); the reference q_ref integrates it, and a stiff
    computed-torque PD servo (``JointTracker`` without integral action, so that a released
    push does not make it overshoot) tracks (q_ref, dq_cmd) at the world's sample rate.

    Args:
        q0: initial reference [rad], (n,).
        command: world -> commanded joint velocity [rad/s], (n,); called every period.
        period: outer-loop cycle [s].
        natural_frequency: servo bandwidth w [rad/s].
    """

    def __init__(self, q0: Any, command: Callable[[World], Array], period: float = 5e-3,
                 natural_frequency: float = 100.0) -> None:
        self.q_ref = vector(q0, len(np.atleast_1d(q0)), "q0").copy()
        self.command, self.period = command, float(positive(period, 1, "period")[0])
        self.dq_cmd = np.zeros_like(self.q_ref)
        self.servo = JointTracker(lambda t: (self.q_ref, self.dq_cmd, np.zeros_like(self.q_ref)),
                                  natural_frequency, integral=False)
        self._next = 0.0
        self._last: float | None = None

    def __call__(self, world: World) -> Array:
        t = world.t
        if self._last is not None:
            self.q_ref = self.q_ref + self.dq_cmd * (t - self._last)
        self._last = t
        if t >= self._next - 1e-12:
            self.dq_cmd = vector(self.command(world), world.n, "commanded joint velocity")
            self._next += self.period
        return self.servo(world)
