"""Admittance control at the contact point, Sect. V-B of the paper, eqs. (12)-(16).

The robot is in position mode: the controller outputs joint velocities every cycle.

Single contact (eqs. (12)-(15)), with p_d, q_d latched when the contact starts:

    dq = J^# k_a (F_hat + k_p (p_d - p_c)) + (I - J^# J) k_0 (q_d - q)

Two or more contacts (eq. (16)): the contact farthest from the base (highest link index)
is the primary task as above; the others form the secondary task, projected in the
primary's null space together with the posture term:

    dq = J_1^# k_a (F_1 + k_p (p_1d - p_1)) + (I - J_1^# J_1) (J_2^# k_2 F_2 + k_0 (q_1d - q))

When the last contact ends, the same law with F_hat = 0 pulls the latched point back to
p_d and the posture back to q_d ("returning"); once both errors are small the controller
idles (zero command). Safety, applied to every command: uniform scaling into the joint
velocity limits (the direction is kept), then per joint a velocity bound that shrinks near
the position limits (never crossing them within a cycle); a detected collision commands
zero and latches "stopped" until ``reset()``; contacts whose force is not observable do
not drive the robot.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from vfsensor._checks import positive, scalar, vector

if TYPE_CHECKING:
    from vfsensor.sensor import Estimate
from vfsensor.errors import InputError
from vfsensor.model import ModelState, RobotModel

Array = NDArray[np.float64]
KINDS = ("intentional", "collision")
MODES = ("idle", "admittance", "returning", "stopped")


@dataclass(frozen=True)
class ContactInput:
    """One detected contact at the current control tick.

    Attributes:
        link: link index (1-based) or URDF link name touched.
        point: (3,) contact point in the base frame [m] at this tick.
        force: (3,) estimated contact force [N], base frame. May be NaN when it is not used
            (``observable=False`` or ``kind="collision"``).
        kind: "intentional" (drives the admittance) or "collision" (stops the robot).
        observable: False when the force cannot be estimated at this point (computed
            upstream); such a contact is ignored as an admittance input.
    """

    link: int | str
    point: np.ndarray
    force: np.ndarray
    kind: str = "intentional"
    observable: bool = True

    def __post_init__(self) -> None:
        point = vector(self.point, 3, f"contact point on link {self.link!r}")
        if self.kind not in KINDS:
            raise InputError(f"contact kind must be one of {KINDS}, got {self.kind!r}")
        if not isinstance(self.observable, (bool, np.bool_)):
            raise InputError(f"contact 'observable' must be a bool, got {self.observable!r}")
        used = self.kind == "intentional" and bool(self.observable)
        force = vector(self.force, 3, f"contact force on link {self.link!r}", finite=used)
        object.__setattr__(self, "point", point)
        object.__setattr__(self, "force", force)
        object.__setattr__(self, "observable", bool(self.observable))

    @property
    def drives(self) -> bool:
        """True if this contact is an admittance input (intentional and observable)."""
        return self.kind == "intentional" and self.observable


@dataclass
class _Latch:
    """What a contact fixes when it starts: the material point and the references."""

    local: Array  # contact point in the link frame [m]
    p_d: Array  # its base-frame position at the start [m]
    q_d: Array  # configuration at the start [rad]
    t_start: float


def damped_pinv(J: Array, damping: float) -> tuple[Array, Array]:
    """Damped least-squares pseudoinverse and its null-space projector.

    J^# = V diag(s / (s^2 + lambda^2)) U^T and I - J^# J: exact (to O(lambda^2 / s^2)) away
    from singularities, bounded at them; zero singular values (e.g. a point on link 3,
    whose three joint axes meet at the shoulder) contribute nothing, and singular values
    below 1e-10 of the largest are treated as zero (round-off).

    Args:
        J: (m, n) Jacobian [m/rad].
        damping: lambda [m].

    Returns:
        (n, m) J^# and (n, n) projector I - J^# J.
    """
    U, s, Vt = np.linalg.svd(J, full_matrices=False)
    gain = s / (s * s + damping * damping)
    gain[s <= 1e-10 * max(float(s.max(initial=0.0)), 1e-300)] = 0.0  # round-off, not motion
    pinv = (Vt.T * gain) @ U.T
    return pinv, np.eye(J.shape[1]) - (Vt.T * (gain * s)) @ Vt


class AdmittanceController:
    """Joint velocity command of admittance control at the contact point(s).

    Args:
        robot: the robot model (name, URDF path or RobotModel).
        k_a: admittance gain [m/(N s)], eq. (12).
        k_p: virtual stiffness [N/m], eq. (13).
        k_0: null-space posture gain [1/s], eq. (15).
        k_2: admittance gain of the secondary contact(s) [m/(N s)], eq. (16).
        damping: lambda [m] of the damped pseudoinverses.
        return_tolerance: (position [m], joint [rad]) errors below which a return is over
            and the controller idles.
        velocity_limit: joint speed limits [rad/s], scalar or (n,); default the robot's.
        limit_margin: soft margin [rad] kept inside each position limit.
        limit_gain: [1/s] near a limit the speed towards it is at most
            limit_gain * (distance to the soft limit); capped at 1/dt so a cycle never
            crosses it.

    Latching: each contact fixes, when it starts, its material point (in its link frame, so
    p_c follows the link), p_d and q_d. The primary's p_d and q_d enter the law; when the
    last contact ends the return uses those of the last primary. A contact starting while
    idle, or on another link while returning, begins a new interaction (earlier references
    are dropped); a touch of the link being returned for continues the interaction. More than
    two contacts: all but the primary are stacked into the secondary task of eq. (16).

    Attributes (for plots and scoring, updated by every ``update``):
        mode: "idle" | "admittance" | "returning" | "stopped".
        p_d: {link: (3,)} latched initial contact points [m] of the contacts being handled.
        points: {link: (3,)} current positions p_c [m] of those latched material points.
        q_d: (n,) posture reference [rad] of the primary contact, or None.
        primary: link of the primary contact (or the one being returned), or None.
        secondary: links of the secondary contacts.
        raw_command: (n,) command before the safety limits [rad/s].
        command: (n,) the command sent [rad/s].
        scale: the uniform factor (<= 1) applied for the velocity limits.
        stop_time: time [s] a collision stopped the robot, or None.
    """

    def __init__(self, robot: str | RobotModel, k_a: float = 0.01, k_p: float = 350.0,
                 k_0: float = 0.6, k_2: float = 0.03, damping: float = 0.01,
                 return_tolerance: tuple[float, float] = (1e-3, 5e-3), velocity_limit: Any = None,
                 limit_margin: float = 0.05, limit_gain: float = 10.0) -> None:
        self.robot = RobotModel.load(robot)
        n = self.robot.n
        self.k_a, self.k_p, self.k_0, self.k_2 = (
            float(positive(v, 1, name)[0]) for v, name in
            ((k_a, "k_a"), (k_p, "k_p"), (k_0, "k_0"), (k_2, "k_2")))
        self.damping = float(positive(damping, 1, "damping")[0])
        tol = np.asarray(return_tolerance, dtype=float)
        if tol.shape != (2,):
            raise InputError(f"return_tolerance must be (position [m], joint [rad]), got {return_tolerance!r}")
        self.return_tolerance = positive(tol, 2, "return_tolerance")
        limit = self.robot.velocity_limit if velocity_limit is None else velocity_limit
        self.velocity_limit = positive(limit, n, "velocity_limit")
        self.limit_margin = float(np.asarray(limit_margin, dtype=float))
        half_range = 0.5 * float(np.min(self.robot.upper - self.robot.lower))
        if not 0.0 <= self.limit_margin < half_range:
            raise InputError(f"limit_margin must be in [0, {half_range:.3f}) rad, got {limit_margin!r}")
        self.limit_gain = float(positive(limit_gain, 1, "limit_gain")[0])
        self.reset()

    def reset(self) -> None:
        """Forget every contact and re-arm after a stop: the next update starts idle."""
        n = self.robot.n
        self.mode = "idle"
        self._latches: dict[int, _Latch] = {}
        self._returning: int | None = None  # link whose latch the return uses
        self.p_d: dict[int, Array] = {}
        self.points: dict[int, Array] = {}
        self.q_d: Array | None = None
        self.primary: int | None = None
        self.secondary: list[int] = []
        self.raw_command = np.zeros(n)
        self.command = np.zeros(n)
        self.scale = 1.0
        self.stop_time: float | None = None

    # -- the control law --------------------------------------------------------------
    def react(self, estimate: Estimate, dt: float) -> Array:
        """One control cycle from the sensor's ``Estimate``: its contacts (link, point, force,
        class, observability) and model state; see ``update``. Returns (n,) [rad/s]."""
        if estimate.state is None:  # the sensor has not updated its model yet
            return np.zeros(self.robot.n)
        # a given point is estimated every tick: it drives nothing until the detector declares a contact
        contacts = [ContactInput(c.link, c.point, c.force, c.kind, c.observable)
                    for c in estimate.contacts] if estimate.contact else []
        return self.update(estimate.t, estimate.state, contacts, dt)

    def update(self, t: float, state: ModelState, contacts: Sequence[ContactInput], dt: float) -> Array:
        """One control cycle: the joint velocity command [rad/s], (n,).

        Args:
            t: time [s] of this tick.
            state: the model at the measured (q, dq) of this tick.
            contacts: the contacts detected now, at most one per link (matched across ticks
                by link).
            dt: control cycle [s] until the next update (for the position-limit look-ahead).
        """
        n = self.robot.n
        t = scalar(t, "time t [s]")
        dt = scalar(dt, "control cycle dt [s]", 0.0, strict=True)
        if not isinstance(state, ModelState) or np.shape(state.q) != (n,):
            raise InputError(f"state must be a ModelState of the {n}-joint robot {self.robot.name}, got {state!r}")
        by_link = self._check_contacts(contacts)
        q = state.q

        if self.mode == "stopped" or any(c.kind == "collision" for c in by_link.values()):
            if self.mode != "stopped":
                self.stop_time = float(t)
            self.mode = "stopped"
            self._latches.clear()
            self._returning = None
            self.p_d, self.points, self.q_d, self.primary, self.secondary = {}, {}, None, None, []
            self.raw_command = np.zeros(n)
            self.command = np.zeros(n)
            self.scale = 1.0
            return self.command.copy()

        active = {link: c for link, c in by_link.items() if c.drives}
        if active:
            # A new interaction drops earlier references, except a touch of the link the robot
            # is returning for: that continues the interaction (a hand that lets go and comes
            # back, or a blip of the detector) and keeps its p_d and q_d.
            if self.mode == "returning" and self._returning in active:
                self._latches = {self._returning: self._latches[self._returning]}
            elif self.mode != "admittance":
                self._latches.clear()
            for link in list(self._latches):
                if link not in active:
                    del self._latches[link]
            for link, c in active.items():
                if link not in self._latches:
                    self._latches[link] = _Latch(state.to_local(link, c.point), c.point.copy(), q.copy(), float(t))
            order = sorted(active, reverse=True)  # farther from the base first
            self.primary, self.secondary = order[0], order[1:]
            self._returning = self.primary
            self.mode = "admittance"
            raw = self._law(state, {link: active[link].force for link in order})
        elif self.mode in ("admittance", "returning") and self._returning is not None:
            link = self._returning
            self._latches = {link: self._latches[link]}
            self.primary, self.secondary = link, []
            latch = self._latches[link]
            p_c = state.to_world(link, latch.local)
            if (np.linalg.norm(latch.p_d - p_c) < self.return_tolerance[0]
                    and np.max(np.abs(latch.q_d - q)) < self.return_tolerance[1]):
                self.mode, self.primary, self._returning = "idle", None, None
                self._latches.clear()
                raw = np.zeros(n)
            else:
                self.mode = "returning"
                raw = self._law(state, {link: np.zeros(3)})
        else:
            self.mode, self.primary, self.secondary = "idle", None, []
            self._latches.clear()
            raw = np.zeros(n)

        self.p_d = {link: latch.p_d.copy() for link, latch in self._latches.items()}
        self.points = {link: state.to_world(link, latch.local) for link, latch in self._latches.items()}
        self.q_d = self._latches[self.primary].q_d.copy() if self.primary is not None else None
        self.raw_command = raw
        self.command = self._limit(q, raw, float(dt))
        return self.command.copy()

    def _law(self, state: ModelState, forces: dict[int, Array]) -> Array:
        """Eqs. (12)-(16); ``forces`` ordered primary first."""
        links = list(forces)
        first = self._latches[links[0]]
        p_1 = state.to_world(links[0], first.local)
        J_1 = state.contact_jacobian(links[0], p_1)
        pinv_1, null_1 = damped_pinv(J_1, self.damping)
        dp_1 = self.k_a * (forces[links[0]] + self.k_p * (first.p_d - p_1))  # eqs. (12), (13)
        dq_0 = self.k_0 * (first.q_d - state.q)  # eq. (15)
        if len(links) > 1:  # eq. (16); more than two contacts are stacked into the secondary task
            J_2 = np.vstack([state.contact_jacobian(k, state.to_world(k, self._latches[k].local))
                             for k in links[1:]])
            F_2 = np.concatenate([forces[k] for k in links[1:]])
            pinv_2, _ = damped_pinv(J_2, self.damping)
            dq_0 = dq_0 + pinv_2 @ (self.k_2 * F_2)
        return pinv_1 @ dp_1 + null_1 @ dq_0  # eq. (14)

    def _limit(self, q: Array, dq: Array, dt: float) -> Array:
        """Velocity limits (uniform scaling), then the position-limit speed bounds."""
        ratio = np.max(np.abs(dq) / self.velocity_limit)
        self.scale = 1.0 if ratio <= 1.0 else 1.0 / ratio
        dq = dq * self.scale
        gain = min(self.limit_gain, 1.0 / dt)
        room_up = self.robot.upper - self.limit_margin - q
        room_down = q - (self.robot.lower + self.limit_margin)
        # Never push deeper past a soft limit, never pull out actively either (idle must be still).
        upper = np.clip(gain * room_up, 0.0, self.velocity_limit)
        lower = -np.clip(gain * room_down, 0.0, self.velocity_limit)
        return np.clip(dq, lower, upper)

    def _check_contacts(self, contacts: Sequence[ContactInput]) -> dict[int, ContactInput]:
        if isinstance(contacts, ContactInput):
            contacts = [contacts]
        if not isinstance(contacts, (list, tuple)):
            raise InputError(f"contacts must be a list of ContactInput, got {type(contacts).__name__}")
        by_link: dict[int, ContactInput] = {}
        for c in contacts:
            if not isinstance(c, ContactInput):
                raise InputError(f"contacts must be ContactInput objects, got {type(c).__name__}")
            link = self.robot.link_index(c.link)
            if link in by_link:
                raise InputError(f"two contacts on link {link}: at most one contact per link is supported")
            by_link[link] = c
        return by_link
