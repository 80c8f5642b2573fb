"""Admittance control at the contact point (Sect. V-B, eqs. (12)-(16)).

Closed loops run in MuJoCo: a position-mode robot (VelocityServo, 5 ms command cycle) and
the pipeline's own force estimate (momentum observer fed every 1 ms sample, F_hat by least
squares on the contact Jacobian at the known application point), never the true force.
Unit checks compare the control law with an independent finite-difference Jacobian and
numpy's exact pseudoinverse.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pytest

from vfsensor.control import AdmittanceController, ContactInput, damped_pinv
from vfsensor.errors import InputError, UnknownLinkError, VfsensorError
from vfsensor.model import RobotModel
from vfsensor.observer import MomentumObserver
from vfsensor.sim.agents import PointForce
from vfsensor.sim.controllers import VelocityServo
from vfsensor.sim.world import World

PAPER_Q = np.array([0, np.pi / 2, -np.pi / 2, -np.pi / 4, np.pi / 2, 0, np.pi / 4])
CYCLE = 5e-3
K_P = 350.0
# Surface points in link frames: top of the upper arm (link 3), top of the wrist (link 6).
LINK3_LOCAL, LINK6_LOCAL = (0.0, 0.065, 0.32), (0.06, 0.0, 0.0)


@pytest.fixture(scope="module")
def robot() -> RobotModel:
    return RobotModel("lwr4")


def surface_point(robot: RobotModel, q: np.ndarray, link: int, local: Sequence[float]) -> np.ndarray:
    return robot.update(q, np.zeros(robot.n)).to_world(link, local)


@dataclass
class Run:
    """One closed loop: the recording and what the controller did at each 5 ms tick."""

    rec: Any
    ctrl: AdmittanceController
    t: list[float] = field(default_factory=list)
    mode: list[str] = field(default_factory=list)
    q: list[np.ndarray] = field(default_factory=list)
    cmd: list[np.ndarray] = field(default_factory=list)
    raw: list[np.ndarray] = field(default_factory=list)
    fhat: list[dict[int, np.ndarray]] = field(default_factory=list)
    pc: list[dict[int, np.ndarray]] = field(default_factory=list)
    pd: list[dict[int, np.ndarray]] = field(default_factory=list)
    qd: list[np.ndarray | None] = field(default_factory=list)

    def ticks(self, t0: float, t1: float) -> list[int]:
        return [k for k, t in enumerate(self.t) if t0 - 1e-9 <= t < t1 - 1e-9]

    def samples(self, t0: float, t1: float) -> np.ndarray:
        t = self.rec.array("t")
        return np.flatnonzero((t >= t0 - 1e-9) & (t < t1 - 1e-9))


def closed_loop(robot: RobotModel, q0: np.ndarray, pushes: Sequence[PointForce], duration: float,
                extra_agents: Sequence[Any] = (), observable: bool = True,
                events: Sequence[tuple[float, float, Callable[[World], ContactInput]]] = (),
                hook: Callable[[World, AdmittanceController], None] | None = None, **gains: Any) -> Run:
    """Admittance control of the simulated LWR pushed by ``pushes`` (the detected contacts).

    ``extra_agents`` act physically but are not reported as intentional contacts;
    ``events`` are extra reported contacts (t0, t1, factory); ``hook`` runs before each
    control update.
    """
    world = World(robot, agents=[*pushes, *extra_agents], dt=1e-3)
    world.reset(q0)
    observer = MomentumObserver(robot, gain=100.0)
    ctrl = AdmittanceController(robot, **gains)
    run = Run(rec=None, ctrl=ctrl)

    def command(w: World) -> np.ndarray:
        q, dq, _ = w.measure()
        state = robot.update(q, dq)
        active = [a for a in pushes if a.start <= w.t < a.end]
        contacts, fhat = [], {}
        if active:  # eq. (11) with the known application points: placeholder for the estimator
            points = [a.world_point(w) for a in active]
            J = np.vstack([state.contact_jacobian(a.link, p) for a, p in zip(active, points)])
            F = np.linalg.lstsq(J.T, observer.residual, rcond=None)[0]
            for i, (a, p) in enumerate(zip(active, points)):
                fhat[a.link] = F[3 * i: 3 * i + 3]
                contacts.append(ContactInput(a.link, p, fhat[a.link], observable=observable))
        contacts += [make(w) for t0, t1, make in events if t0 - 1e-9 <= w.t < t1 - 1e-9]
        if hook is not None:
            hook(w, ctrl)
        out = ctrl.update(w.t, state, contacts, CYCLE)
        run.t.append(w.t)
        run.mode.append(ctrl.mode)
        run.q.append(q)
        run.cmd.append(out)
        run.raw.append(ctrl.raw_command.copy())
        run.fhat.append(fhat)
        run.pc.append(dict(ctrl.points))
        run.pd.append(dict(ctrl.p_d))
        run.qd.append(None if ctrl.q_d is None else ctrl.q_d.copy())
        return out

    def on_sample(w: World) -> None:
        q, dq, tau = w.measure()
        observer.update(w.t, q, tau, dq)

    run.rec = world.run(duration, VelocityServo(q0, command, period=CYCLE), on_sample=on_sample)
    return run


# -- closed loops, run once per module -------------------------------------------------------
SINGLE_F = np.array([0.0, 15.0, -20.0])  # 25 N, fixed in the base frame
SINGLE_ON, SINGLE_OFF, SINGLE_END = 0.1, 2.46, 4.5


@pytest.fixture(scope="module")
def single(robot: RobotModel) -> Run:
    push = PointForce(3, surface_point(robot, PAPER_Q, 3, LINK3_LOCAL), SINGLE_F, SINGLE_ON, SINGLE_OFF)
    return closed_loop(robot, PAPER_Q, [push], SINGLE_END)


DOUBLE_F1, DOUBLE_F2 = np.array([0.0, 12.0, -16.0]), np.array([0.0, 3.0, -4.0])


@pytest.fixture(scope="module")
def double(robot: RobotModel) -> Run:
    pushes = [PointForce(6, surface_point(robot, PAPER_Q, 6, LINK6_LOCAL), DOUBLE_F1, 0.2, 4.0, "f1"),
              PointForce(3, surface_point(robot, PAPER_Q, 3, LINK3_LOCAL), DOUBLE_F2, 2.0, 3.0, "f2")]
    return closed_loop(robot, PAPER_Q, pushes, 4.5)


LIMIT_Q0 = PAPER_Q + np.array([0, 0.28, 0, 0, 0, 0, 0])  # joint 2 at 1.85 rad, limit 2.094


@pytest.fixture(scope="module")
def towards_limit(robot: RobotModel) -> Run:
    """60 N down on the upper arm: the spring equilibrium lies ~0.5 rad past joint 2's limit."""
    push = PointForce(3, surface_point(robot, LIMIT_Q0, 3, LINK3_LOCAL), [0, 0, -60.0], 0.1, 1.5)
    return closed_loop(robot, LIMIT_Q0, [push], 2.0)


@pytest.fixture(scope="module")
def fast(robot: RobotModel) -> Run:
    """A hard push with a 0.5 rad/s speed cap: the raw command exceeds it."""
    push = PointForce(6, surface_point(robot, PAPER_Q, 6, LINK6_LOCAL), [0, 36.0, -48.0], 0.1, 0.6)
    return closed_loop(robot, PAPER_Q, [push], 0.8, velocity_limit=0.5)


COLLISION_AT, COLLISION_END, REARM_AT = 0.35, 0.6, 0.9


def collision_run(robot: RobotModel, physical: bool) -> Run:
    """Admittance on link 6 from 0.1 s; a collision on link 4 is detected at 0.35-0.6 s;
    reset (re-arm) at 0.9 s. ``physical``: the collision force also acts on the arm."""
    q = PAPER_Q
    push = PointForce(6, surface_point(robot, q, 6, LINK6_LOCAL), [0, 12.0, -16.0], 0.1, 1.2)
    hit = PointForce(4, surface_point(robot, q, 4, (0.0, 0.065, 0.12)), [0, -30.0, 0],
                     COLLISION_AT, COLLISION_END, "hit")
    events = [(COLLISION_AT, COLLISION_END,
               lambda w: ContactInput(4, w.link_pose(4)[1], np.full(3, np.nan), kind="collision"))]
    rearmed: list[float] = []

    def hook(w: World, ctrl: AdmittanceController) -> None:
        if w.t >= REARM_AT - 1e-9 and not rearmed:
            ctrl.reset()
            rearmed.append(w.t)

    return closed_loop(robot, q, [push], 1.2, extra_agents=[hit] if physical else [],
                       events=events, hook=hook)


@pytest.fixture(scope="module")
def collision(robot: RobotModel) -> Run:
    return collision_run(robot, physical=False)


@pytest.fixture(scope="module")
def collision_hit(robot: RobotModel) -> Run:
    return collision_run(robot, physical=True)


@pytest.fixture(scope="module")
def unobservable(robot: RobotModel) -> Run:
    push = PointForce(3, surface_point(robot, PAPER_Q, 3, LINK3_LOCAL), SINGLE_F, 0.1, 0.6)
    return closed_loop(robot, PAPER_Q, [push], 0.8, observable=False)


# -- single contact (eqs. (12)-(15)) -----------------------------------------------------------
def test_single_contact_moves_along_the_estimated_force(single: Run) -> None:
    for k in single.ticks(SINGLE_ON + 0.05, SINGLE_OFF):
        assert single.mode[k] == "admittance"
        d, F = single.pc[k][3] - single.pd[k][3], single.fhat[k][3]
        assert d @ F / (np.linalg.norm(d) * np.linalg.norm(F)) > 0.95


def test_single_contact_force_balances_virtual_spring(single: Run, robot: RobotModel) -> None:
    k = single.ticks(SINGLE_OFF - 0.01, SINGLE_OFF)[-1]
    displacement = np.linalg.norm(single.pc[k][3] - single.pd[k][3])
    expected = np.linalg.norm(SINGLE_F) / K_P  # the true human force, not the estimate
    assert abs(displacement - expected) < 0.1 * expected
    # eq. (13) at equilibrium: estimated force and spring cancel in every direction the point
    # can move (a point on link 3 moves on a sphere about the shoulder: J has rank 2)
    F_a = single.fhat[k][3] + K_P * (single.pd[k][3] - single.pc[k][3])
    J = robot.update(single.q[k], np.zeros(7)).contact_jacobian(3, single.pc[k][3])
    assert np.linalg.norm(J @ np.linalg.pinv(J, rcond=1e-6) @ F_a) < 0.02 * np.linalg.norm(SINGLE_F)


def test_single_contact_returns_to_latched_point_and_posture(single: Run) -> None:
    k_on = single.ticks(SINGLE_ON, SINGLE_ON + CYCLE)[0]
    p_d, q_d = single.pd[k_on][3], single.qd[k_on]
    assert q_d is not None
    true_point = np.column_stack([single.rec.array(f"f1_p{a}") for a in "xyz"])
    np.testing.assert_allclose(p_d, true_point[single.samples(SINGLE_ON, SINGLE_ON + 1e-3)[0]], atol=1e-6)
    idle = [k for k in single.ticks(SINGLE_OFF, SINGLE_END) if single.mode[k] == "idle"]
    assert idle, "the controller never finished returning"
    rows = single.samples(single.t[idle[0]], SINGLE_END + 1e-3)
    p_c = true_point[rows]
    q = single.rec.array("q")[rows]
    assert np.max(np.linalg.norm(p_c - p_d, axis=1)) < 2e-3
    assert np.max(np.abs(q - q_d)) < 0.01
    assert all(not np.any(single.cmd[k]) for k in idle)


def test_single_contact_return_is_smooth(single: Run) -> None:
    """After release the point error decays without overshoot (no sign flip along p_d - p_c)."""
    k0 = single.ticks(SINGLE_OFF, SINGLE_OFF + CYCLE)[0]
    start = single.pc[k0][3] - single.pd[k0][3]
    along = [(single.pc[k][3] - single.pd[k][3]) @ start / np.linalg.norm(start)
             for k in single.ticks(SINGLE_OFF, SINGLE_END) if 3 in single.pc[k]]
    # (3e-4 m: the servo's own compliance springs back by ~0.1 mm when the push vanishes)
    assert min(along) > -1e-3 and np.all(np.diff(along) < 3e-4)


# -- double contact (eq. (16)) ----------------------------------------------------------------
def test_double_contact_link3_is_secondary(double: Run) -> None:
    k = double.ticks(2.5, 2.505)[0]
    assert double.ctrl is not None and set(double.pd[k]) == {3, 6}
    assert double.mode[k] == "admittance"


def test_second_contact_barely_moves_first_contact_point(double: Run) -> None:
    def p1(t: float) -> np.ndarray:
        k = double.ticks(t, t + CYCLE)[0]
        return double.pc[k][6]

    before, during, after = p1(1.995), [p1(t) for t in np.arange(2.0, 3.0, 0.05)], p1(3.5)
    moves = [np.linalg.norm(p - before) for p in [*during, after]]
    assert max(moves) < 0.01
    # the secondary task did move the arm: link 3 was displaced by more than a centimetre
    k2 = double.ticks(2.995, 3.0)[0]
    assert np.linalg.norm(double.pc[k2][3] - double.pd[k2][3]) > 0.01


# -- safety ----------------------------------------------------------------------------------
def all_runs(request: pytest.FixtureRequest) -> list[Run]:
    names = ["single", "double", "towards_limit", "fast", "collision", "collision_hit", "unobservable"]
    return [request.getfixturevalue(name) for name in names]


@pytest.mark.slow
def test_commands_never_exceed_velocity_limits(request: pytest.FixtureRequest, robot: RobotModel) -> None:
    for run in all_runs(request):
        cmd = np.array(run.cmd)
        assert np.all(np.abs(cmd) <= run.ctrl.velocity_limit + 1e-12)
        assert np.all(run.ctrl.velocity_limit <= robot.velocity_limit)


def test_velocity_scaling_keeps_the_direction(fast: Run) -> None:
    raw, cmd = np.array(fast.raw), np.array(fast.cmd)
    ratio = np.max(np.abs(raw) / 0.5, axis=1)
    saturated = ratio > 1.0
    assert saturated.sum() >= 5, "the push did not exceed the speed cap: the test is void"
    for r, c in zip(raw[saturated], cmd[saturated]):
        np.testing.assert_allclose(c, r / np.max(np.abs(r) / 0.5), atol=1e-12)
    assert np.max(np.abs(cmd)) == pytest.approx(0.5)


def test_never_past_position_limits(request: pytest.FixtureRequest, robot: RobotModel) -> None:
    for run in all_runs(request):
        q = run.rec.array("q")
        assert np.all(q <= robot.upper) and np.all(q >= robot.lower)
        soft_up, soft_down = robot.upper - run.ctrl.limit_margin, robot.lower + run.ctrl.limit_margin
        for qk, ck in zip(run.q, run.cmd):  # no command crosses a soft limit within a cycle
            nxt = qk + ck * CYCLE
            assert np.all((nxt <= soft_up + 1e-12) | (ck <= 0)) and np.all((nxt >= soft_down - 1e-12) | (ck >= 0))


def test_push_towards_limit_stops_at_soft_limit(towards_limit: Run, robot: RobotModel) -> None:
    q2 = towards_limit.rec.array("q")[:, 1]
    soft = robot.upper[1] - towards_limit.ctrl.limit_margin
    assert q2.max() > soft - 5e-3, "the push did not reach the limit: the test is void"
    assert q2.max() < robot.upper[1]
    # slowing down: the commanded speed towards the limit is bounded by the distance left
    for qk, ck in zip(towards_limit.q, towards_limit.cmd):
        assert ck[1] <= towards_limit.ctrl.limit_gain * max(soft - qk[1], 0.0) + 1e-12
    # once released the robot returns away from the limit
    assert q2[-1] < soft - 0.1


def test_collision_stops_robot_within_20ms(collision: Run) -> None:
    rows = collision.samples(COLLISION_AT - 0.01, COLLISION_AT)
    speed = np.abs(collision.rec.array("dq")).max(axis=1)
    assert speed[rows].min() > 0.05, "the robot was not moving: the test is void"
    for k in collision.ticks(COLLISION_AT, REARM_AT):
        assert collision.mode[k] == "stopped" and not np.any(collision.cmd[k])
    after = collision.samples(COLLISION_AT + 0.02, REARM_AT)
    assert speed[after].max() < 0.02  # rad/s, ~1 % of the LWR's joint speed limits
    assert speed[collision.samples(COLLISION_AT + 0.15, REARM_AT)].max() < 1e-3
    assert collision.ctrl.stop_time is None  # cleared by the re-arm
    assert collision.mode[collision.ticks(REARM_AT, REARM_AT + CYCLE)[0]] == "admittance"


def test_physical_collision_holds_until_rearm(collision_hit: Run) -> None:
    run = collision_hit
    k_det = run.ticks(COLLISION_AT, COLLISION_AT + CYCLE)[0]
    assert run.mode[k_det] == "stopped" and not np.any(run.cmd[k_det])
    # held after the collision ended while the intentional push continues, until reset
    for k in run.ticks(COLLISION_END, REARM_AT):
        assert run.mode[k] == "stopped" and not np.any(run.cmd[k])
    k = run.ticks(REARM_AT, REARM_AT + CYCLE)[0]
    assert run.mode[k] == "admittance"
    speed = np.abs(run.rec.array("dq")).max(axis=1)
    assert speed[run.samples(REARM_AT - 0.05, REARM_AT)].max() < 1e-3


def test_unobservable_contact_does_not_drive(unobservable: Run) -> None:
    assert all(m == "idle" for m in unobservable.mode)
    assert not np.any(np.array(unobservable.cmd))
    assert any(np.linalg.norm(f[3]) > 10 for f in unobservable.fhat if 3 in f)  # a force was there


# -- the law against an independent computation -----------------------------------------------
def fd_jacobian(robot: RobotModel, q: np.ndarray, link: int, local: np.ndarray, h: float = 1e-6) -> np.ndarray:
    def point(qq: np.ndarray) -> np.ndarray:
        R, p = robot.link_placements(qq)
        return R[link] @ local + p[link]

    return np.column_stack([(point(q + h * e) - point(q - h * e)) / (2 * h) for e in np.eye(robot.n)])


def test_damped_pinv_matches_exact_pinv_when_well_conditioned() -> None:
    rng = np.random.default_rng(3)
    J = rng.normal(size=(3, 7))
    pinv, null = damped_pinv(J, 1e-6)
    np.testing.assert_allclose(pinv, np.linalg.pinv(J), atol=1e-9)
    np.testing.assert_allclose(J @ null, 0, atol=1e-9)
    rank_deficient = np.vstack([J[:2], J[0] + J[1]])
    pinv, _ = damped_pinv(rank_deficient, 1e-4)
    np.testing.assert_allclose(pinv, np.linalg.pinv(rank_deficient, rcond=1e-9), atol=1e-7)


def test_single_law_equals_eqs_12_to_15(robot: RobotModel) -> None:
    rng = np.random.default_rng(7)
    ctrl = AdmittanceController(robot, damping=1e-6, velocity_limit=1e3)
    local = np.array(LINK6_LOCAL)
    state = robot.update(PAPER_Q, np.zeros(7))
    p_d = state.to_world(6, local)
    ctrl.update(0.0, state, [ContactInput(6, p_d, np.zeros(3))], CYCLE)
    q = PAPER_Q + rng.normal(0, 0.05, 7)
    state = robot.update(q, np.zeros(7))
    F = np.array([3.0, -5.0, 8.0])
    cmd = ctrl.update(CYCLE, state, [ContactInput(6, state.to_world(6, local), F)], CYCLE)
    J = fd_jacobian(robot, q, 6, local)
    Jp = np.linalg.pinv(J)
    expected = (Jp @ (0.01 * (F + 350.0 * (p_d - state.to_world(6, local))))
                + (np.eye(7) - Jp @ J) @ (0.6 * (PAPER_Q - q)))
    np.testing.assert_allclose(cmd, expected, atol=1e-6)


def test_double_law_equals_eq_16_and_keeps_primary_task(robot: RobotModel) -> None:
    ctrl = AdmittanceController(robot, damping=1e-6, velocity_limit=1e3)
    state = robot.update(PAPER_Q, np.zeros(7))
    p6, p3 = state.to_world(6, LINK6_LOCAL), state.to_world(3, LINK3_LOCAL)
    F1, F2 = np.array([1.0, 2.0, -3.0]), np.array([0.0, 4.0, -2.0])
    # listed in the "wrong" order: the link-6 contact must still be the primary
    cmd = ctrl.update(0.0, state, [ContactInput(3, p3, F2), ContactInput(6, p6, F1)], CYCLE)
    assert ctrl.primary == 6 and ctrl.secondary == [3]
    J1 = fd_jacobian(robot, PAPER_Q, 6, np.array(LINK6_LOCAL))
    J2 = fd_jacobian(robot, PAPER_Q, 3, np.array(LINK3_LOCAL))
    J1p = np.linalg.pinv(J1)
    J2p = np.linalg.pinv(J2, rcond=1e-6)  # link 3: rank 2 (its three axes meet at the shoulder)
    expected = J1p @ (0.01 * F1) + (np.eye(7) - J1p @ J1) @ (J2p @ (0.03 * F2))
    np.testing.assert_allclose(cmd, expected, atol=1e-6)
    np.testing.assert_allclose(J1 @ cmd, 0.01 * F1, atol=1e-6)  # the secondary task is invisible to it


def test_return_then_idle_and_new_contact_relatches(robot: RobotModel) -> None:
    ctrl = AdmittanceController(robot)
    s0 = robot.update(PAPER_Q, np.zeros(7))
    ctrl.update(0.0, s0, [ContactInput(6, s0.to_world(6, LINK6_LOCAL), np.zeros(3))], CYCLE)
    q1 = PAPER_Q + 0.02
    s1 = robot.update(q1, np.zeros(7))
    cmd = ctrl.update(CYCLE, s1, [], CYCLE)
    assert ctrl.mode == "returning" and np.any(cmd)
    assert ctrl.q_d is not None and np.allclose(ctrl.q_d, PAPER_Q)
    assert np.dot(cmd, PAPER_Q - q1) > 0  # back towards q_d
    cmd = ctrl.update(2 * CYCLE, robot.update(PAPER_Q + 1e-4, np.zeros(7)), [], CYCLE)
    assert ctrl.mode == "idle" and not np.any(cmd) and ctrl.q_d is None
    ctrl.update(3 * CYCLE, s1, [ContactInput(6, s1.to_world(6, LINK6_LOCAL), np.zeros(3))], CYCLE)
    assert ctrl.q_d is not None and np.allclose(ctrl.q_d, q1)


def test_retouch_while_returning_keeps_the_references(robot: RobotModel) -> None:
    ctrl = AdmittanceController(robot)
    s0 = robot.update(PAPER_Q, np.zeros(7))
    ctrl.update(0.0, s0, [ContactInput(6, s0.to_world(6, LINK6_LOCAL), np.zeros(3))], CYCLE)
    s1 = robot.update(PAPER_Q + 0.02, np.zeros(7))
    ctrl.update(CYCLE, s1, [], CYCLE)
    assert ctrl.mode == "returning"
    # the same link touched again (a detector blip, a hand coming back): same p_d and q_d
    ctrl.update(2 * CYCLE, s1, [ContactInput(6, s1.to_world(6, LINK6_LOCAL), np.zeros(3))], CYCLE)
    assert ctrl.mode == "admittance" and ctrl.q_d is not None
    np.testing.assert_allclose(ctrl.q_d, PAPER_Q)
    np.testing.assert_allclose(ctrl.p_d[6], s0.to_world(6, LINK6_LOCAL))
    # another link touched while returning: a new interaction
    ctrl.update(3 * CYCLE, s1, [], CYCLE)
    ctrl.update(4 * CYCLE, s1, [ContactInput(4, s1.to_world(4, [0.0, 0.065, 0.1]), np.zeros(3))], CYCLE)
    np.testing.assert_allclose(ctrl.q_d, PAPER_Q + 0.02)


def test_position_limit_bound_in_one_update(robot: RobotModel) -> None:
    ctrl = AdmittanceController(robot)
    q = PAPER_Q.copy()
    q[1] = robot.upper[1] - ctrl.limit_margin  # exactly at the soft limit
    state = robot.update(q, np.zeros(7))
    p = state.to_world(3, LINK3_LOCAL)
    cmd = ctrl.update(0.0, state, [ContactInput(3, p, np.array([0, 0, -50.0]))], CYCLE)
    assert abs(ctrl.raw_command[1]) > 0.1 and ctrl.raw_command[1] > 0  # it wanted to go further
    assert cmd[1] == 0.0


def test_huge_force_is_scaled_into_velocity_limits(robot: RobotModel) -> None:
    ctrl = AdmittanceController(robot)
    state = robot.update(PAPER_Q, np.zeros(7))
    cmd = ctrl.update(0.0, state, [ContactInput(6, state.to_world(6, LINK6_LOCAL), np.array([0, 1e4, 0]))], CYCLE)
    assert np.max(np.abs(cmd) / robot.velocity_limit) == pytest.approx(1.0)
    np.testing.assert_allclose(cmd * np.linalg.norm(ctrl.raw_command) / np.linalg.norm(cmd), ctrl.raw_command)


def test_unobservable_contact_is_ignored_beside_an_observable_one(robot: RobotModel) -> None:
    state = robot.update(PAPER_Q, np.zeros(7))
    c6 = ContactInput(6, state.to_world(6, LINK6_LOCAL), np.array([1.0, 2.0, 3.0]))
    c3 = ContactInput(3, state.to_world(3, LINK3_LOCAL), np.full(3, np.nan), observable=False)
    both = AdmittanceController(robot).update(0.0, state, [c6, c3], CYCLE)
    alone = AdmittanceController(robot).update(0.0, state, [c6], CYCLE)
    np.testing.assert_array_equal(both, alone)


# -- bad input --------------------------------------------------------------------------------
@pytest.mark.parametrize("kwargs", [
    {"point": np.zeros(2)}, {"point": [0, np.nan, 0]}, {"force": np.zeros((3, 1))},
    {"force": [np.nan, 0, 0]}, {"kind": "bump"}, {"observable": "yes"}, {"point": "abc"},
])
def test_bad_contact_input(kwargs: dict[str, Any]) -> None:
    args: dict[str, Any] = {"link": 3, "point": np.zeros(3), "force": np.zeros(3)} | kwargs
    with pytest.raises(InputError):
        ContactInput(**args)


def test_nan_force_allowed_where_it_is_not_used() -> None:
    ContactInput(3, np.zeros(3), np.full(3, np.nan), observable=False)
    ContactInput(3, np.zeros(3), np.full(3, np.nan), kind="collision")


@pytest.mark.parametrize("link", [0, 8, -1, "nope", 2.5])
def test_unknown_link(robot: RobotModel, link: Any) -> None:
    ctrl = AdmittanceController(robot)
    state = robot.update(PAPER_Q, np.zeros(7))
    with pytest.raises(UnknownLinkError, match="valid links"):
        ctrl.update(0.0, state, [ContactInput(link, np.zeros(3), np.zeros(3))], CYCLE)


def test_bad_update_arguments(robot: RobotModel) -> None:
    ctrl = AdmittanceController(robot)
    state = robot.update(PAPER_Q, np.zeros(7))
    c = ContactInput(3, np.zeros(3), np.zeros(3))
    for call in (lambda: ctrl.update(0.0, state, [c, c], CYCLE),  # two on one link
                 lambda: ctrl.update(0.0, state, [c], 0.0),
                 lambda: ctrl.update(np.nan, state, [c], CYCLE),
                 lambda: ctrl.update(0.0, PAPER_Q, [c], CYCLE),  # type: ignore[arg-type]
                 lambda: ctrl.update(0.0, RobotModel("planar3r").update(np.zeros(3), np.zeros(3)), [c], CYCLE),
                 lambda: ctrl.update(0.0, state, ["contact"], CYCLE)):  # type: ignore[list-item]
        with pytest.raises(VfsensorError):
            call()


@pytest.mark.parametrize("kwargs", [{"k_a": 0}, {"k_p": -1}, {"k_0": np.nan}, {"damping": 0},
                                    {"velocity_limit": [1.0, 2.0]}, {"limit_margin": 3.0},
                                    {"return_tolerance": (1e-3,)}])
def test_bad_gains(robot: RobotModel, kwargs: dict[str, Any]) -> None:
    with pytest.raises(InputError):
        AdmittanceController(robot, **kwargs)


# -- figures for the report: .venv/bin/python tests/test_control.py [plot_dir] -----------------
def figures(plot_dir: str | None = None) -> None:
    """Print the measured figures of the closed loops (and plot them like Figs. 11 and 13)."""
    robot = RobotModel("lwr4")
    push = PointForce(3, surface_point(robot, PAPER_Q, 3, LINK3_LOCAL), SINGLE_F, SINGLE_ON, SINGLE_OFF)
    s = closed_loop(robot, PAPER_Q, [push], SINGLE_END)
    k = s.ticks(SINGLE_OFF - 0.01, SINGLE_OFF)[-1]
    k_on = s.ticks(SINGLE_ON, SINGLE_ON + CYCLE)[0]
    p_d, q_d = s.pd[k_on][3], s.qd[k_on]
    disp = np.linalg.norm(s.pc[k][3] - s.pd[k][3])
    f_true = np.linalg.norm(SINGLE_F)
    print(f"single: steady |p_c - p_d| = {disp * 1e3:.2f} mm vs F/k_p = {f_true / K_P * 1e3:.2f} mm "
          f"({(disp * K_P / f_true - 1) * 100:+.1f} %), |F_hat| = {np.linalg.norm(s.fhat[k][3]):.2f} N")
    t = s.rec.array("t")
    pc = np.column_stack([s.rec.array(f"f1_p{a}") for a in "xyz"])
    ep, eq = np.linalg.norm(pc - p_d, axis=1), np.max(np.abs(s.rec.array("q") - q_d), axis=1)
    after = t >= SINGLE_OFF

    def settle(err: np.ndarray, tol: float) -> float:
        bad = np.flatnonzero(after & (err >= tol))
        return float(t[bad[-1] + 1] - SINGLE_OFF) if len(bad) else 0.0

    idle = next(s.t[j] for j in s.ticks(SINGLE_OFF, SINGLE_END) if s.mode[j] == "idle")
    print(f"single: return within 2 mm after {settle(ep, 2e-3):.3f} s, within 0.01 rad after "
          f"{settle(eq, 0.01):.3f} s, idle after {idle - SINGLE_OFF:.3f} s; final errors "
          f"{ep[-1] * 1e3:.3f} mm, {eq[-1]:.4f} rad")
    pushes = [PointForce(6, surface_point(robot, PAPER_Q, 6, LINK6_LOCAL), DOUBLE_F1, 0.2, 4.0, "f1"),
              PointForce(3, surface_point(robot, PAPER_Q, 3, LINK3_LOCAL), DOUBLE_F2, 2.0, 3.0, "f2")]
    d = closed_loop(robot, PAPER_Q, pushes, 4.5)
    ref = d.pc[d.ticks(1.995, 2.0)[0]][6]
    moves = [np.linalg.norm(d.pc[j][6] - ref) for j in d.ticks(2.0, 4.0)]
    print(f"double: first contact point moves at most {max(moves) * 1e3:.3f} mm while the second is "
          f"added (2 s) and removed (3 s); second point displaced "
          f"{np.linalg.norm(d.pc[d.ticks(2.995, 3.0)[0]][3] - d.pd[d.ticks(2.995, 3.0)[0]][3]) * 1e3:.1f} mm")
    for name, run in (("collision (report only)", collision_run(robot, False)),
                      ("collision (with 30 N impact)", collision_run(robot, True))):
        speed = np.abs(run.rec.array("dq")).max(axis=1)
        tt = run.rec.array("t")
        at = speed[run.samples(COLLISION_AT, COLLISION_AT + 1e-3)[0]]
        later = speed[run.samples(COLLISION_AT + 0.02, REARM_AT)]
        below = tt[(tt >= COLLISION_AT) & (tt < REARM_AT)][np.flatnonzero(
            speed[(tt >= COLLISION_AT) & (tt < REARM_AT)] >= 0.01)[-1] + 1] - COLLISION_AT
        print(f"{name}: max joint speed {at:.3f} rad/s at detection, {later[0]:.4f} at +20 ms, "
              f"max {later.max():.4f} after +20 ms; below 0.01 rad/s for good after {below * 1e3:.0f} ms")
    lim = closed_loop(robot, LIMIT_Q0, [PointForce(3, surface_point(robot, LIMIT_Q0, 3, LINK3_LOCAL),
                                                   [0, 0, -60.0], 0.1, 1.5)], 2.0)
    print(f"limit: q2 max {lim.rec.array('q')[:, 1].max():.4f} rad (soft {robot.upper[1] - 0.05:.4f}, "
          f"hard {robot.upper[1]:.4f})")
    if plot_dir:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        for tag, run, links in (("single", s, [3]), ("double", d, [6, 3])):
            fig, ax = plt.subplots(1 + 2 * len(links), 1, figsize=(7, 2.2 * (1 + 2 * len(links))), sharex=True)
            ax[0].plot(run.t, np.array(run.cmd))
            ax[0].set_ylabel("dq cmd [rad/s]")
            for i, link in enumerate(links):
                tk = [run.t[j] for j in range(len(run.t)) if link in run.fhat[j]]
                ax[1 + i].plot(tk, [run.fhat[j][link] for j in range(len(run.t)) if link in run.fhat[j]])
                ax[1 + i].set_ylabel(f"F_hat link {link} [N]")
                te = [run.t[j] for j in range(len(run.t)) if link in run.pc[j]]
                ax[1 + len(links) + i].plot(te, [(run.pc[j][link] - run.pd[j][link]) * 1e3
                                                 for j in range(len(run.t)) if link in run.pc[j]])
                ax[1 + len(links) + i].set_ylabel(f"p_c - p_d link {link} [mm]")
            ax[-1].set_xlabel("t [s]")
            fig.tight_layout()
            fig.savefig(f"{plot_dir}/control_{tag}.png", dpi=80)
            print(f"wrote {plot_dir}/control_{tag}.png")


if __name__ == "__main__":
    import sys

    figures(sys.argv[1] if len(sys.argv) > 1 else None)


def test_a_given_point_drives_nothing_until_a_contact_is_declared() -> None:
    """A point given with ``attach`` has its force estimated every tick, noise included: until
    the detector declares a contact it is of kind "none" and the controller stays idle; a
    push then drives it."""
    from vfsensor.perception.surface import surface_samples
    from vfsensor.sensor import VirtualForceSensor

    robot = RobotModel("lwr4")
    q = np.array([0.3, 0.7, -0.2, -1.3, 0.4, 0.9, 0.2])
    state = robot.update(q, np.zeros(7))
    local = surface_samples(robot, 0.02)[4][0]
    point = state.to_world(4, local[len(local) // 2])  # on the link's surface
    sensor = VirtualForceSensor(robot, gain=100.0)
    sensor.attach(4, point)
    controller = AdmittanceController(robot)
    noise = np.random.default_rng(2).normal(0.0, 0.05, (200, 7))
    push = state.contact_jacobian(4, point).T @ np.array([0.0, 15.0, 0.0])
    for k in range(200):
        est = sensor.update(1e-3 * k, q, state.gravity + noise[k] + (push if k >= 100 else 0.0), np.zeros(7))
        command = controller.react(est, 1e-3)
        if k < 100:
            assert not est.contact and est.contacts[0].kind == "none"
            assert not np.any(command), k
    assert est.contact and est.contacts[0].kind == "intentional" and np.any(command)
