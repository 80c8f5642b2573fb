"""The paper's validation (Sect. V-A) in the MuJoCo world, and further checks.

Every run goes through the full pipeline a real robot would: the world records only the
sensor signals (t, q, dq, tau); the MomentumObserver turns them into the residual; the
contact points are known in base-frame coordinates at the first sample (where the mass
was hung, where the push is), attached to their link from then on; ``estimate_forces``
gives the force. The simulator's ground truth (true forces) is used for scoring only.

``noise="realistic"``: the sensors add SensorNoise.realistic() and the estimator uses a
perturbed model (``RobotModel(...).perturbed(seed)``: 3 % mass, 5 mm centre-of-mass error).
The robot is at rest before the load is applied, so the model's gravity error is a
constant residual bias: it is tared over the unloaded samples, as one zeroes a force
sensor (``ContactDetector.tare``).

Tables (keys of ``run_validation``):
    table1: single masses on links 4 and 7; reduced (3 x n) and full (6 x n) Jacobian.
    table2: masses on links 7 and 4 (the second hung at t = 4.9 s), eq. (11).
    table3: push on link 6: estimate with the true point vs the mean of 10 surface points
        within 10 cm of it.
    planar3r: Fig. 3, the planar 3R arm at (0, 0, pi/4).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from vfsensor.detection import ContactDetector, Detection
from vfsensor.errors import InputError
from vfsensor.estimation import ContactPoint, ForceEstimate, estimate_forces
from vfsensor.model import LinkShape, ModelState, RobotModel
from vfsensor.observer import MomentumObserver
from vfsensor.sim.controllers import JointTracker, hold, sinusoids
from vfsensor.sim.world import HangingMass, PointForce, Recording, SensorNoise, World

Array = NDArray[np.float64]
NOISE = ("none", "realistic")
G = 9.81  # [m/s^2], MuJoCo's default gravity, as in the paper

PAPER_Q = np.array([0.0, np.pi / 2, -np.pi / 2, -np.pi / 4, np.pi / 2, 0.0, np.pi / 4])
POINT_LINK4 = np.array([-0.5414, -0.1414, 0.326])  # [m]
POINT_LINK7 = np.array([-0.7371, -0.3371, 0.326])
# The paper's own numbers (Tables I-III, Fig. 3), for the side-by-side comparison.
PAPER: dict[str, Any] = {
    "table1": [{"link": 4, "mass": 1.93, "fz_true": -18.93, "fz_reduced": -18.75, "fz_full": -4.46},
               {"link": 7, "mass": 1.93, "fz_true": -18.93, "fz_reduced": -18.91, "fz_full": -18.82}],
    "table2": [{"link": 4, "mass": 2.03, "fz_true": -19.91, "fz_est": -19.43},
               {"link": 7, "mass": 1.93, "fz_true": -18.93, "fz_est": -19.04}],
    "table3": {"f_true_point": [2.638, 82.621, 10.37], "f_mean_point": [2.613, 78.46, 10.16],
               "largest_component_error_pct": 5.03},
    "planar3r": {"f1_est": [0.0, -1.0], "f2_est": [0.0, 0.0]},
}
# Table III: the paper's configuration is not stated. Ours puts link 6 (the wrist sphere)
# next to the paper's contact point; the push is the paper's estimated force.
TABLE3_Q = np.array([0.306, 1.542, 0.355, -1.667, 0.4, 0.5, 0.0])
TABLE3_FORCE = np.array([2.638, 82.621, 10.37])  # [N]
TABLE3_LINK, TABLE3_DUMMIES, TABLE3_RADIUS, TABLE3_SEED = 6, 10, 0.10, 3
PLANAR_Q = np.array([0.0, 0.0, np.pi / 4])
PLANAR_F1 = (1, np.array([0.5, 0.0, 0.0]), np.array([-1.0, -1.0, 0.0]))  # link, point [m], force [N]
PLANAR_F2 = (2, np.array([1.5, 0.0, 0.0]), np.array([-1.0, 0.0, 0.0]))
TARE_WINDOW = (0.1, 0.45)  # [s] unloaded samples used for the tare (loads start at 0.5 s)
LOAD_START = 0.5


# -- the pipeline ---------------------------------------------------------------------------
@dataclass
class Pipeline:
    """Residuals and model states of a recording, as the estimator sees it.

    Attributes:
        t: (N,) [s]; r: (N, n) tared residual [Nm]; states: the per-tick ModelState.
    """

    t: Array
    r: Array
    states: list[ModelState]

    def attach(self, link: int, point: Any) -> Callable[[int], ContactPoint]:
        """A contact point known in base coordinates at sample 0, fixed to ``link``."""
        local = self.states[0].to_local(link, point)
        return lambda k: ContactPoint(link, self.states[k].to_world(link, local))

    def window(self, start: float, end: float) -> NDArray[np.intp]:
        """Sample indices with start <= t < end."""
        return np.flatnonzero((self.t >= start - 1e-9) & (self.t < end - 1e-9))


def observe(rec: Recording, model: RobotModel, gain: float = 50.0,
            tare: tuple[float, float] | None = None) -> Pipeline:
    """Run the momentum observer over the recorded sensor signals.

    Args:
        rec: the recording (only t, q, dq, tau are read).
        model: the estimator's robot model.
        gain: observer gain K_I [1/s].
        tare: optional (start, end) [s] window of unloaded samples whose mean residual is
            subtracted (the model-error bias at rest).
    """
    obs = MomentumObserver(model, gain=gain)
    t, q, dq, tau = rec.array("t"), rec.array("q"), rec.array("dq"), rec.array("tau")
    rows, states = [], []
    for k in range(len(t)):
        rows.append(obs.update(t[k], q[k], tau[k], dq[k]))
        states.append(obs.state if obs.state is not None else model.update(q[k], dq[k]))
    r = np.array(rows)
    if tare is not None:
        detector = ContactDetector(model.n)
        idx = np.flatnonzero((t >= tare[0]) & (t < tare[1]))
        detector.tare(r[idx])
        r = r - detector.bias
    return Pipeline(t, r, states)


def mean_estimate(pipe: Pipeline, contacts: Sequence[Callable[[int], ContactPoint]],
                  window: tuple[float, float], full_wrench: bool = False) -> tuple[Array, ForceEstimate]:
    """Per-contact force (k, 3) [N] averaged over a time window, and the last estimate."""
    forces, last = [], None
    for k in pipe.window(*window):
        last = estimate_forces(pipe.states[k], pipe.r[k], [c(k) for c in contacts], full_wrench=full_wrench)
        forces.append(last.forces)
    if last is None:
        raise InputError(f"no samples in the window {window} s")
    return np.mean(forces, axis=0), last


def _setup(noise: str, robot: str, seed: int) -> tuple[SensorNoise | None, RobotModel, tuple[float, float] | None]:
    if noise not in NOISE:
        raise InputError(f"noise must be one of {', '.join(NOISE)}, got {noise!r}")
    if noise == "none":
        return None, RobotModel(robot), None
    return SensorNoise.realistic(seed), RobotModel(robot).perturbed(seed), TARE_WINDOW


def _hold_run(robot: str, q: Array, agents: list[Any], duration: float, sensor: SensorNoise | None,
              progress: bool) -> Recording:
    world = World(robot, agents, noise=sensor)
    world.reset(q)
    return world.run(duration, JointTracker(hold(q)), progress=progress)


# -- Tables I and II ------------------------------------------------------------------------
def table1(noise: str = "none", seed: int = 0, duration: float = 4.0, progress: bool = False) -> list[dict]:
    """Single masses (1.93 kg) on links 4 and 7: F_z with the reduced and the full Jacobian.

    The mass is hung at 0.5 s; the estimate is averaged over the last second.
    """
    sensor, model, tare = _setup(noise, "lwr4", seed)
    rows = []
    for link, point in ((4, POINT_LINK4), (7, POINT_LINK7)):
        mass = 1.93
        rec = _hold_run("lwr4", PAPER_Q, [HangingMass(link, point, mass, start=LOAD_START)], duration,
                        sensor, progress)
        pipe = observe(rec, model, tare=tare)
        contact = pipe.attach(link, point)
        window = (duration - 1.0, duration)
        reduced, _ = mean_estimate(pipe, [contact], window)
        full, _ = mean_estimate(pipe, [contact], window, full_wrench=True)
        rows.append({"link": link, "mass": mass, "fz_true": float(rec.array("f1_z")[-1]),
                     "fz_reduced": float(reduced[0, 2]), "fz_full": float(full[0, 2])})
    return rows


def table2(noise: str = "none", seed: int = 0, duration: float = 8.0, progress: bool = False) -> list[dict]:
    """1.93 kg on link 7 from 0.5 s, 2.03 kg on link 4 from 4.9 s: both forces by eq. (11)."""
    sensor, model, tare = _setup(noise, "lwr4", seed)
    agents = [HangingMass(7, POINT_LINK7, 1.93, start=LOAD_START, label="f1"),
              HangingMass(4, POINT_LINK4, 2.03, start=4.9, label="f2")]
    rec = _hold_run("lwr4", PAPER_Q, agents, duration, sensor, progress)
    pipe = observe(rec, model, tare=tare)
    forces, _ = mean_estimate(pipe, [pipe.attach(7, POINT_LINK7), pipe.attach(4, POINT_LINK4)],
                              (duration - 1.0, duration))
    return [{"link": 4, "mass": 2.03, "fz_true": float(rec.array("f2_z")[-1]), "fz_est": float(forces[1, 2])},
            {"link": 7, "mass": 1.93, "fz_true": float(rec.array("f1_z")[-1]), "fz_est": float(forces[0, 2])}]


# -- robot surface ---------------------------------------------------------------------------
def _sample_shape(shape: LinkShape, rng: np.random.Generator) -> tuple[Array, Array]:
    """A uniformly random point on a primitive's surface and its outward normal, shape frame."""
    if shape.kind == "sphere":
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        return shape.size[0] * u, u
    if shape.kind in ("cylinder", "capsule"):
        r, h = shape.size[0], shape.size[1]
        side = 2 * np.pi * r * 2 * h
        ends = np.pi * r * r * 2 if shape.kind == "cylinder" else 4 * np.pi * r * r
        if rng.uniform() < side / (side + ends):
            a = rng.uniform(0, 2 * np.pi)
            n = np.array([np.cos(a), np.sin(a), 0.0])
            return r * n + np.array([0.0, 0.0, rng.uniform(-h, h)]), n
        sign = 1.0 if rng.uniform() < 0.5 else -1.0
        if shape.kind == "capsule":
            u = rng.normal(size=3)
            u /= np.linalg.norm(u)
            u[2] = sign * abs(u[2])
            return r * u + np.array([0.0, 0.0, sign * h]), u
        a, rho = rng.uniform(0, 2 * np.pi), r * np.sqrt(rng.uniform())
        return np.array([rho * np.cos(a), rho * np.sin(a), sign * h]), np.array([0.0, 0.0, sign])
    half = np.asarray(shape.size, float)
    areas = np.array([half[1] * half[2], half[0] * half[2], half[0] * half[1]])
    axis = int(rng.choice(3, p=areas / areas.sum()))
    sign = 1.0 if rng.uniform() < 0.5 else -1.0
    p = rng.uniform(-half, half)
    p[axis] = sign * half[axis]
    n = np.zeros(3)
    n[axis] = sign
    return p, n


def _inside(shape: LinkShape, p: Array, margin: float = 1e-6) -> bool:
    """Whether a shape-frame point is strictly inside a primitive."""
    if shape.kind == "sphere":
        return bool(np.linalg.norm(p) < shape.size[0] - margin)
    if shape.kind == "cylinder":
        r, h = shape.size[0], shape.size[1]
        return bool(np.hypot(p[0], p[1]) < r - margin and abs(p[2]) < h - margin)
    if shape.kind == "capsule":
        r, h = shape.size[0], shape.size[1]
        return bool(np.linalg.norm(p - np.array([0.0, 0.0, np.clip(p[2], -h, h)])) < r - margin)
    return bool(np.all(np.abs(p) < np.asarray(shape.size) - margin))


def surface_points(robot: RobotModel, q: Any, link: int, count: int, rng: np.random.Generator,
                   near: Any = None, radius: float = np.inf) -> tuple[Array, Array]:
    """Random points on the outer surface of a link at q (not inside any other shape).

    Args:
        robot: the model; q: (n,) [rad]; link: 1-based; count: how many points.
        rng: random generator; near, radius: keep only points within ``radius`` [m] of
            the base-frame point ``near``.

    Returns:
        (count, 3) points [m] and (count, 3) outward unit normals, base frame.
    """
    link = robot.link_index(link)
    R, p = robot.link_placements(q)
    poses = [(s, R[s.link] @ s.placement[:3, :3], R[s.link] @ s.placement[:3, 3] + p[s.link])
             for s in robot.shapes]
    mine = [(s, Rs, ps) for s, Rs, ps in poses if s.link == link]
    if not mine:
        raise InputError(f"link {link} has no collision shapes to sample")
    areas = np.array([_area(s) for s, _, _ in mine])
    points: list[Array] = []
    normals: list[Array] = []
    for _ in range(20000 * count):
        s, Rs, ps = mine[int(rng.choice(len(mine), p=areas / areas.sum()))]
        local, normal = _sample_shape(s, rng)
        x = Rs @ local + ps
        if near is not None and np.linalg.norm(x - np.asarray(near, float)) > radius:
            continue
        if any(_inside(o, Ro.T @ (x - po)) for o, Ro, po in poses if o is not s):
            continue
        points.append(x)
        normals.append(Rs @ normal)
        if len(points) == count:
            return np.array(points), np.array(normals)
    raise InputError(f"could not find {count} surface points of link {link} within {radius} m of {near}")


def _area(s: LinkShape) -> float:
    if s.kind == "sphere":
        return 4 * np.pi * s.size[0] ** 2
    if s.kind in ("cylinder", "capsule"):
        r, h = s.size[0], s.size[1]
        return 4 * np.pi * r * h + (2 * np.pi * r * r if s.kind == "cylinder" else 4 * np.pi * r * r)
    a, b, c = s.size
    return 8 * (a * b + b * c + a * c)


def table3_contact(robot: RobotModel | None = None) -> tuple[Array, Array]:
    """Table III's contact point [m] (on link 6's wrist sphere, facing the push) and the
    mean of the 10 dummy surface points within 10 cm of it, base frame, at TABLE3_Q."""
    robot = robot or RobotModel("lwr4")
    R, p = robot.link_placements(TABLE3_Q)
    sphere = next(s for s in robot.shapes if s.link == TABLE3_LINK and s.kind == "sphere")
    centre = R[TABLE3_LINK] @ sphere.placement[:3, 3] + p[TABLE3_LINK]
    point = centre - sphere.size[0] * TABLE3_FORCE / np.linalg.norm(TABLE3_FORCE)
    dummies, _ = surface_points(robot, TABLE3_Q, TABLE3_LINK, TABLE3_DUMMIES,
                                np.random.default_rng(TABLE3_SEED), near=point, radius=TABLE3_RADIUS)
    return point, dummies.mean(axis=0)


def table3(noise: str = "none", seed: int = 0, duration: float = 1.5, progress: bool = False) -> dict:
    """A push on link 6: the estimate with the true point vs with the dummy points' mean."""
    sensor, model, tare = _setup(noise, "lwr4", seed)
    point, mean_point = table3_contact(model)
    rec = _hold_run("lwr4", TABLE3_Q, [PointForce(TABLE3_LINK, point, TABLE3_FORCE, start=LOAD_START)],
                    duration, sensor, progress)
    pipe = observe(rec, model, tare=tare)
    window = (duration - 0.5, duration)
    f_true, _ = mean_estimate(pipe, [pipe.attach(TABLE3_LINK, point)], window)
    f_mean, _ = mean_estimate(pipe, [pipe.attach(TABLE3_LINK, mean_point)], window)
    j = int(np.argmax(np.abs(f_true[0])))
    error = abs(f_mean[0, j] - f_true[0, j]) / abs(f_true[0, j]) * 100.0
    return {"f_true_point": f_true[0].tolist(), "f_mean_point": f_mean[0].tolist(),
            "largest_component_error_pct": float(error)}


# -- Fig. 3 ---------------------------------------------------------------------------------
def planar3r(noise: str = "none", seed: int = 0, duration: float = 1.0, progress: bool = False) -> dict:
    """Fig. 3: F1 = (-1, -1) on link 1 and F2 = (-1, 0) on link 2 of the planar 3R arm at
    (0, 0, pi/4), each in its own run; the in-plane (x, y) estimates."""
    sensor, model, tare = _setup(noise, "planar3r", seed)
    out = {}
    for key, (link, point, force) in (("f1_est", PLANAR_F1), ("f2_est", PLANAR_F2)):
        rec = _hold_run("planar3r", PLANAR_Q, [PointForce(link, point, force, start=LOAD_START)], duration,
                        sensor, progress)
        pipe = observe(rec, model, tare=tare)
        f, _ = mean_estimate(pipe, [pipe.attach(link, point)], (duration - 0.3, duration))
        out[key] = f[0, :2].tolist()
    return out


def run_validation(noise: str = "none", seed: int = 0, progress: bool = False) -> dict:
    """All tables: {"table1": [...], "table2": [...], "table3": {...}, "planar3r": {...}}."""
    return {"table1": table1(noise, seed, progress=progress), "table2": table2(noise, seed, progress=progress),
            "table3": table3(noise, seed, progress=progress), "planar3r": planar3r(noise, seed, progress=progress)}


def _dev(est: float, true: float) -> str:
    return f"{abs(est - true) / abs(true) * 100:6.2f}%" if true else "   -   "


def format_tables(results: dict) -> str:
    """Each table beside the paper's numbers, as plain text."""
    lines = ["Table I: single contacts, F_z [N] (ours | paper)",
             "link  mass   true     reduced J_L,c (dev)        full J_c (dev)"]
    for ours, paper in zip(results["table1"], PAPER["table1"]):
        lines.append(f"{ours['link']:>4}  {ours['mass']:.2f}  {ours['fz_true']:7.2f}  "
                     f"{ours['fz_reduced']:7.2f} {_dev(ours['fz_reduced'], ours['fz_true'])} | "
                     f"{paper['fz_reduced']:7.2f} {_dev(paper['fz_reduced'], paper['fz_true'])}  "
                     f"{ours['fz_full']:7.2f} {_dev(ours['fz_full'], ours['fz_true'])} | "
                     f"{paper['fz_full']:7.2f} {_dev(paper['fz_full'], paper['fz_true'])}")
    lines += ["", "Table II: double contact, F_z [N] (ours | paper)", "link  mass   true     estimate (dev)"]
    for ours, paper in zip(results["table2"], PAPER["table2"]):
        lines.append(f"{ours['link']:>4}  {ours['mass']:.2f}  {ours['fz_true']:7.2f}  "
                     f"{ours['fz_est']:7.2f} {_dev(ours['fz_est'], ours['fz_true'])} | "
                     f"{paper['fz_est']:7.2f} {_dev(paper['fz_est'], paper['fz_true'])}")
    t3, p3 = results["table3"], PAPER["table3"]
    point, mean_point = table3_contact()
    lines += ["", "Table III: push on link 6, true point vs mean of 10 surface points within 10 cm [N]",
              f"(q = {np.round(TABLE3_Q, 3).tolist()}, push {TABLE3_FORCE.tolist()} N at "
              f"{np.round(point, 3).tolist()} m; mean point {np.round(mean_point, 3).tolist()} m, "
              f"{np.linalg.norm(mean_point - point) * 100:.1f} cm away; paper: 4.6 cm)",
              "comp  true point  mean point  error   | paper: true point  mean point  error"]
    for j, axis in enumerate("xyz"):
        a, b = t3["f_true_point"][j], t3["f_mean_point"][j]
        pa, pb = p3["f_true_point"][j], p3["f_mean_point"][j]
        lines.append(f"  {axis}   {a:9.3f}  {b:9.3f}  {_dev(b, a)} | {pa:9.3f}  {pb:9.3f}  {_dev(pb, pa)}")
    lines.append(f"largest component error: {t3['largest_component_error_pct']:.2f}% "
                 f"(paper {p3['largest_component_error_pct']:.2f}%)")
    pr, pp = results["planar3r"], PAPER["planar3r"]
    lines += ["", "Fig. 3: planar 3R at (0, 0, pi/4), in-plane estimates [N] (ours | paper)",
              f"F1 = (-1, -1) on link 1 -> ({pr['f1_est'][0]:.4f}, {pr['f1_est'][1]:.4f}) | "
              f"({pp['f1_est'][0]:.0f}, {pp['f1_est'][1]:.0f})",
              f"F2 = (-1,  0) on link 2 -> ({pr['f2_est'][0]:.4f}, {pr['f2_est'][1]:.4f}) | "
              f"({pp['f2_est'][0]:.0f}, {pp['f2_est'][1]:.0f})"]
    return "\n".join(lines)


# -- dynamic tracking -----------------------------------------------------------------------
def _push_profile(start: float, length: float, peak: float) -> Callable[[float], Array]:
    """A push varying in size and direction over [start, start + length] [s], peak ~ ``peak`` [N]."""
    def force(t: float) -> Array:
        s = t - start
        if not 0.0 <= s <= length:
            return np.zeros(3)
        envelope = np.sin(np.pi * s / length) ** 2
        return peak * envelope * np.array([0.6 * np.cos(2.0 * s), 0.4 * np.sin(1.5 * s), -0.7])
    return force


def dynamic_tracking(noise: str = "none", seed: int = 0, duration: float = 4.0, gain: float = 50.0,
                     link: int = 4, peak: float = 25.0, progress: bool = False) -> dict:
    """The LWR moving (sinusoidal joint motion, up to 1 rad/s) while a push of varying size
    and direction acts on a link; the estimate follows it through the full pipeline.

    Returns:
        {"rms_error_pct": RMS of |F^ - F| over the push, in % of the peak |F|,
         "max_error_pct": its maximum, "peak_force": [N], "lag_error_pct": RMS |dF/dt| / K_I
         in % of the peak, the error a first-order observer of gain K_I has by its lag alone}.
    """
    from vfsensor.sim.scenarios import MOTION_AMPLITUDE, MOTION_FREQUENCY, MOTION_PHASE, MOTION_Q0

    sensor, model, _ = _setup(noise, "lwr4", seed)
    start, length = 0.8, duration - 1.2
    profile = _push_profile(start, length, peak)
    trajectory = sinusoids(MOTION_Q0, MOTION_AMPLITUDE, MOTION_FREQUENCY, MOTION_PHASE)
    q0, dq0, _ = trajectory(0.0)
    rng = np.random.default_rng(seed)
    point, _ = surface_points(model, q0, link, 1, rng)
    push = PointForce(link, point[0], profile, label="f1")
    world = World("lwr4", [push], noise=sensor)
    world.reset(q0, dq0)
    rec = world.run(duration, JointTracker(trajectory), progress=progress)
    pipe = observe(rec, model, gain=gain)
    contact = pipe.attach(link, point[0])
    idx = pipe.window(start, start + length)
    true = np.column_stack([rec.array(f"f1_{a}") for a in "xyz"])[idx]
    est = np.array([estimate_forces(pipe.states[k], pipe.r[k], [contact(k)]).forces[0] for k in idx])
    err = np.linalg.norm(est - true, axis=1)
    top = float(np.linalg.norm(true, axis=1).max())
    rate = np.linalg.norm(np.gradient(true, pipe.t[idx], axis=0), axis=1)
    return {"rms_error_pct": float(np.sqrt(np.mean(err**2)) / top * 100),
            "max_error_pct": float(err.max() / top * 100), "peak_force": top,
            "lag_error_pct": float(np.sqrt(np.mean(rate**2)) / gain / top * 100)}


# -- detection ------------------------------------------------------------------------------
@dataclass(frozen=True)
class PushEvent:
    """One scheduled push: sin^2 force profile of ``duration`` [s] and peak ``force`` [N]."""

    link: int
    point: Array  # [m], base frame at reset
    force: Array  # (3,) peak [N], base frame
    start: float
    duration: float
    kind: str  # "intentional" or "collision"

    def at(self, t: float) -> Array:
        s = (t - self.start) / self.duration
        return self.force * np.sin(np.pi * s) ** 2 if 0.0 <= s <= 1.0 else np.zeros(3)


class ScheduledPushes:
    """A world agent applying a list of PushEvents (any link, any time) at points fixed to links.

    Truth columns: ``push_x/_y/_z`` (total force [N]) and ``push_event`` (index of the active
    event, -1 when none).
    """

    def __init__(self, events: Sequence[PushEvent]) -> None:
        self.events = list(events)

    def build(self, spec: mujoco.MjSpec, world: World) -> None:
        self.links = [world.robot.link_index(e.link) for e in self.events]

    def bind(self, world: World) -> None:
        self.local = []
        for e, link in zip(self.events, self.links):
            R, p = world.link_pose(link)
            self.local.append(R.T @ (e.point - p))

    def _active(self, t: float) -> list[int]:
        return [i for i, e in enumerate(self.events) if e.start <= t <= e.start + e.duration]

    def apply(self, world: World) -> None:
        for i in self._active(world.t):
            R, p = world.link_pose(self.links[i])
            mujoco.mj_applyFT(world.model, world.data, self.events[i].at(world.t), np.zeros(3),
                              R @ self.local[i] + p, world.link_body[self.links[i]], world.data.qfrc_applied)

    def truth(self, world: World) -> dict[str, float]:
        active = self._active(world.t)
        f = sum((self.events[i].at(world.t) for i in active), np.zeros(3))
        return {"push_x": float(f[0]), "push_y": float(f[1]), "push_z": float(f[2]),
                "push_event": float(active[0] if active else -1)}


DETECTION_Q = np.array([0.2, 0.6, -0.3, -1.2, 0.4, 0.8, 0.1])  # a generic posture, held


def detection_schedule(seed: int = 0, touches: int = 20, collisions: int = 5,
                       robot: RobotModel | None = None, q: Any = DETECTION_Q) -> list[PushEvent]:
    """Random (seeded) touches (sin^2 ramps of 0.4-0.6 s, 10-30 N) and collisions (20 ms
    impulses of 60-120 N) on links 2..7, at surface points, pushing into the surface,
    separated by 0.7-1.3 s of rest, starting after 1 s (the tare window)."""
    robot = robot or RobotModel("lwr4")
    rng = np.random.default_rng(seed)
    kinds = ["intentional"] * touches + ["collision"] * collisions
    rng.shuffle(kinds)
    events, t = [], 1.0
    for kind in kinds:
        link = int(rng.integers(2, robot.n + 1))
        point, normal = surface_points(robot, q, link, 1, rng)
        tangent = rng.normal(size=3)
        direction = -normal[0] + 0.5 * (tangent - tangent @ normal[0] * normal[0])
        direction /= np.linalg.norm(direction)
        if kind == "intentional":
            duration, size = rng.uniform(0.4, 0.6), rng.uniform(10.0, 30.0)
        else:
            duration, size = 0.02, rng.uniform(60.0, 120.0)
        start = t + rng.uniform(0.7, 1.3)
        events.append(PushEvent(link, point[0], size * direction, float(start), float(duration), kind))
        t = start + duration
    return events


@dataclass
class Segment:
    """One detected contact: declared at ``declared`` [s], ``onset`` as reported, ``end`` [s]."""

    declared: float
    onset: float
    end: float
    kind: str
    link: int | None


def segments(t: Array, detections: Sequence[Detection]) -> list[Segment]:
    """Contiguous detected contacts of a run."""
    out: list[Segment] = []
    current: Segment | None = None
    for tk, d in zip(t, detections):
        if d.contact:
            if current is None:
                current = Segment(float(tk), float(d.onset if d.onset is not None else tk), float(tk), d.kind, d.link)
                out.append(current)
            current.end = float(tk)
            if d.kind == "collision":
                current.kind = "collision"
            if d.link is not None and (current.link is None or d.link > current.link):
                current.link = d.link
        else:
            current = None
    return out


def detection_trial(seed: int = 0, touches: int = 20, collisions: int = 5, noise: str = "realistic",
                    detector: ContactDetector | None = None, progress: bool = False) -> dict:
    """Touches and collisions at random times on the held LWR; detection, isolation and
    classification scored against the schedule.

    Returns:
        {"events", "touches", "collisions", "detectable" (events whose true external torque
        norm exceeds the detection threshold), "missed", "missed_detectable",
        "false_alarms", "classification_accuracy" (of detected events), "isolation_exact"
        and "isolation_lower_bound" (fractions of detected events whose isolated link
        equals, resp. does not exceed, the true link), "delay_touch_ms" / "delay_collision_ms"
        (mean and max declaration delay after the true external torque first crosses the
        threshold), "delay_from_start_ms" (mean, max after the force starts)}.
    """
    sensor, model, _ = _setup(noise, "lwr4", seed)
    events = detection_schedule(seed, touches, collisions, model)
    duration = events[-1].start + events[-1].duration + 1.0
    world = World("lwr4", [ScheduledPushes(events)], noise=sensor)
    world.reset(DETECTION_Q)
    rec = world.run(duration, JointTracker(hold(DETECTION_Q)), progress=progress)
    pipe = observe(rec, model)  # raw residual: the detector tares itself
    det = detector or ContactDetector(model.n)
    det.reset()
    rest = pipe.window(0.1, 0.9)
    det.tare(pipe.r[rest])
    verdicts = [det.update(float(pipe.t[k]), pipe.r[k]) for k in range(len(pipe.t))]
    segs = segments(pipe.t, verdicts)
    tau_ext = rec.array("tau_ext")
    thr = float(np.linalg.norm(det.threshold)) if det.mode == "norm" else None

    def crossing(e: PushEvent) -> float | None:
        idx = pipe.window(e.start, e.start + e.duration + 0.05)
        ext = tau_ext[idx]
        above = np.linalg.norm(ext, axis=1) > thr if thr is not None else np.any(np.abs(ext) > det.threshold, axis=1)
        return float(pipe.t[idx[np.argmax(above)]]) if np.any(above) else None

    used: set[int] = set()
    matched: list[tuple[PushEvent, Segment, float | None]] = []
    missed = missed_detectable = detectable = 0
    for e in events:
        cross = crossing(e)
        detectable += cross is not None
        hit = next((j for j, s in enumerate(segs)
                    if j not in used and e.start <= s.declared <= e.start + e.duration + 0.1), None)
        if hit is None:
            missed += 1
            missed_detectable += cross is not None
            continue
        used.add(hit)
        # later pieces of the same contact (a split) are not false alarms but are counted
        for j, s in enumerate(segs):
            if j not in used and e.start <= s.declared <= e.start + e.duration + 0.3:
                used.add(j)
        matched.append((e, segs[hit], cross))
    false_alarms = len(segs) - len(used)

    def stats(values: list[float]) -> list[float]:
        return [float(np.mean(values) * 1e3), float(np.max(values) * 1e3)] if values else [float("nan")] * 2

    delays = {kind: [s.declared - c for e, s, c in matched if e.kind == kind and c is not None]
              for kind in ("intentional", "collision")}
    correct = sum(s.kind == e.kind for e, s, _ in matched)
    return {"events": len(events), "touches": touches, "collisions": collisions, "detectable": detectable,
            "missed": missed, "missed_detectable": missed_detectable, "false_alarms": false_alarms,
            "classification_accuracy": correct / len(matched) if matched else float("nan"),
            "touches_as_collision": sum(e.kind == "intentional" and s.kind == "collision" for e, s, _ in matched),
            "collisions_as_touch": sum(e.kind == "collision" and s.kind != "collision" for e, s, _ in matched),
            "isolation_exact": float(np.mean([s.link == e.link for e, s, _ in matched])) if matched else float("nan"),
            "isolation_lower_bound": float(np.mean([s.link is not None and s.link <= e.link for e, s, _ in matched]))
            if matched else float("nan"),
            "delay_touch_ms": stats(delays["intentional"]), "delay_collision_ms": stats(delays["collision"]),
            "delay_from_start_ms": stats([s.declared - e.start for e, s, _ in matched])}
