"""Human hands (and forearms) that touch the simulated robot: World agents.

A hand is a physical body: a sphere (the palm) that collides with the robot's links,
optionally with a forearm capsule behind it that the camera sees but that never touches
the robot. It moves on three world-axis slide joints, gravity compensated, and the palm
rolls freely on a ball joint (a link turning under it makes it roll rather than drag it by
friction, as a real hand gives way); it is driven by forces computed every physics step:

* approach (``start - approach`` .. ``start``): a spring-damper pulls it from its parked
  position, ``standoff`` away from the surface along the outward normal, to touching;
* press (``start`` .. ``end``): force control. Along the push direction ``d`` it applies
  the profile ``force(t)`` [N] (a spring with its rest point deep inside the robot,
  saturated at that force); across ``d`` a spring-damper keeps it on the line through the
  target contact point. The target point is fixed to the link (it follows the robot when
  the robot moves, e.g. under admittance control) and may ``slide`` along the surface.
  In static contact the contact force on the robot equals force(t) d;
* withdraw (``end`` .. ``end + approach``): back to the parked position.

Ground truth (``truth``), base frame, at every sample, columns prefixed by ``label``:
``{label}_x/_y/_z`` the total contact force [N] the hand exerts on the robot (from MuJoCo's
contacts, ``mj_contactForce``), ``{label}_px/_py/_pz`` the contact point [m] on the robot
surface (force-weighted over the contacts; NaN without contact), ``{label}_link`` the
touched link (0: none), ``{label}_contact`` 1 in contact else 0, and ``{label}_hx/_hy/_hz``
the hand (palm centre) position [m], what a hand tracker reports.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray
from scipy.spatial import ConvexHull

from vfsensor._checks import vector
from vfsensor.errors import InputError
from vfsensor.model import RobotModel
from vfsensor.perception.camera import DepthCamera
from vfsensor.perception.surface import RobotSurface, sample_surface
from vfsensor.progress import bar
from vfsensor.sim.world import PUSHER_CONAFFINITY, PUSHER_CONTYPE, SensorNoise, World

Array = NDArray[np.float64]
HAND_RGBA = (0.85, 0.65, 0.55, 1.0)


def forearm_axis(outward: Array) -> Array:
    """Unit direction from the palm to the elbow: the push's outward direction, drooping
    towards the floor as a human forearm does (the elbow hangs below the hand)."""
    a = np.asarray(outward, float) - np.array([0.0, 0.0, 0.6])
    n = np.linalg.norm(a)
    return a / n if n > 0.3 else np.asarray(outward, float)


def _constant(value: float) -> Callable[[float], float]:
    return lambda t: value


def _ramp(value: float, start: float, rise: float = 0.1) -> Callable[[float], float]:
    """A force profile rising smoothly from 0 at ``start`` to ``value`` [N] in ``rise`` [s]."""
    return lambda t: value * smoothstep((t - start) / rise)


def smoothstep(s: float) -> float:
    """0 below 0, 1 above 1, the smooth cubic 3 s^2 - 2 s^3 in between."""
    s = min(max(s, 0.0), 1.0)
    return s * s * (3 - 2 * s)


class Hand:
    """A hand that approaches a link, presses with a force profile, optionally slides, withdraws.

    Args:
        link: touched link, index (1-based) or URDF name.
        point: target contact point [m], base frame at reset; it is moved onto the link's
            surface (closest point) and then fixed to the link.
        direction: push direction (3,) in the base frame, into the robot (normalized);
            default: minus the outward surface normal at the point. Fixed in the base frame.
        force: press force [N] along ``direction``: a constant or a profile ``f(t)`` of time [s].
        start, end: the press phase [s]; the hand touches at ``start`` and lets go at ``end``.
        approach: duration [s] of the approach before ``start`` and of the withdrawal after ``end``.
        standoff: distance [m] of the parked hand from the surface.
        slide: (3,) displacement [m] of the target point over the press phase (base frame at
            reset, fixed to the link; tangential to the surface for a true slide). Default none.
        radius: palm sphere radius [m]; mass: hand mass [kg].
        forearm: add a forearm capsule (seen by the camera, no contact) behind the palm,
            along the outward normal drooping towards the floor (``forearm_axis``).
        stiffness: position spring [N/m] of approach and withdrawal; the lateral hold while
            pressing is 5 times stiffer (critically damped).
        label: prefix of the truth columns and of the MuJoCo names.
    """

    def __init__(self, link: int | str, point: Any, direction: Any = None,
                 force: float | Callable[[float], float] = 10.0, start: float = 0.5, end: float = 2.0,
                 approach: float = 0.3, standoff: float = 0.12, slide: Any = None, radius: float = 0.045,
                 mass: float = 0.5, forearm: bool = True, stiffness: float = 400.0, label: str = "h1") -> None:
        self._link, self.point = link, vector(point, 3, "hand point")
        self._direction = None if direction is None else vector(direction, 3, "hand direction")
        if self._direction is not None and not np.linalg.norm(self._direction) > 0:
            raise InputError("hand direction must be a nonzero vector")
        self.force_fn: Callable[[float], float] = force if callable(force) else _constant(float(force))
        if not end > start or approach <= 0 or standoff <= 0 or radius <= 0 or mass <= 0 or stiffness <= 0:
            raise InputError(f"hand {label}: need end > start, approach, standoff, radius, mass, stiffness > 0; "
                             f"got start={start}, end={end}, approach={approach}, standoff={standoff}, "
                             f"radius={radius}, mass={mass}, stiffness={stiffness}")
        self.start, self.end, self.approach, self.standoff = float(start), float(end), float(approach), float(standoff)
        self.slide = np.zeros(3) if slide is None else vector(slide, 3, "hand slide")
        self.radius, self.mass, self.forearm, self.stiffness = float(radius), float(mass), forearm, float(stiffness)
        self.damping = 2.0 * np.sqrt(self.stiffness * self.mass)
        self.label = label

    # -- Agent protocol --------------------------------------------------------------
    def build(self, spec: mujoco.MjSpec, world: World) -> None:
        self.link = world.robot.link_index(self._link)
        body = spec.worldbody.add_body(name=f"{self.label}_hand", pos=[0.0, 0.0, 0.0], gravcomp=1.0,
                                       mass=0.05, inertia=[1e-5, 1e-5, 1e-5], explicitinertial=True)
        for axis, name in zip(np.eye(3), "xyz"):
            body.add_joint(name=f"{self.label}_slide_{name}", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=list(axis))
        # the palm rolls on a ball joint, as a real hand gives way to a surface turning under it
        palm = body.add_body(name=f"{self.label}_palm_body", gravcomp=1.0)
        palm.add_joint(name=f"{self.label}_roll", type=mujoco.mjtJoint.mjJNT_BALL, damping=[0.002, 0.0, 0.0])
        palm.add_geom(name=f"{self.label}_palm", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[self.radius, 0, 0],
                      mass=self.mass, contype=PUSHER_CONTYPE, conaffinity=PUSHER_CONAFFINITY,
                      rgba=list(HAND_RGBA), condim=3, friction=[0.6, 0.005, 0.0001])
        if self.forearm:  # placed along the outward normal in bind()
            body.add_geom(name=f"{self.label}_forearm", type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                          size=[0.8 * self.radius, 0.12, 0], pos=[0, 0, 0.2], mass=0.0, density=0.0,
                          contype=0, conaffinity=0, rgba=list(HAND_RGBA))

    def bind(self, world: World) -> None:
        m = world.model
        self.body = m.body(f"{self.label}_hand").id
        self.palm = m.geom(f"{self.label}_palm").id
        self.geoms = {self.palm}
        adr = m.jnt_qposadr[m.body_jntadr[self.body]]
        self.qadr, self.vadr = int(adr), int(m.jnt_dofadr[m.body_jntadr[self.body]])
        self.robot_body_link = {int(b): i for i, b in enumerate(world.link_body) if i >= 0}
        surface = RobotSurface(world.robot, links=[self.link])
        R, p = world.link_pose(self.link)
        placements = world.robot.link_placements(world.q)
        hit = surface.query(None, self.point, placements)
        normal = hit.normal[0]
        point = hit.point[0]
        self.local = R.T @ (point - p)
        self.slide_local = R.T @ self.slide
        d = -normal if self._direction is None else self._direction / np.linalg.norm(self._direction)
        self.direction = d
        if self.forearm:
            fid = m.geom(f"{self.label}_forearm").id
            self.geoms.add(fid)
            half = float(m.geom_size[fid, 1])
            out = forearm_axis(-d)
            m.geom_pos[fid] = out * (self.radius + half + 0.02)
            z = np.array([0.0, 0.0, 1.0])
            axis = np.cross(z, out)
            s, c = np.linalg.norm(axis), float(z @ out)
            quat = np.zeros(4)
            if s < 1e-9:
                quat[:] = [1, 0, 0, 0] if c > 0 else [0, 1, 0, 0]
            else:
                mujoco.mju_axisAngle2Quat(quat, axis / s, np.arctan2(s, c))
            m.geom_quat[fid] = quat
        world.data.qpos[self.qadr: self.qadr + 3] = self.target(world, world.t)
        world.data.qvel[self.vadr: self.vadr + 3] = 0.0

    def contact_target(self, world: World, t: float) -> Array:
        """The target contact point [m] on the link at time t, base frame."""
        R, p = world.link_pose(self.link)
        frac = smoothstep((t - self.start) / (self.end - self.start))
        return R @ (self.local + frac * self.slide_local) + p

    def target(self, world: World, t: float) -> Array:
        """Where the position spring pulls the palm centre [m] outside the press phase."""
        touching = self.contact_target(world, t) - self.direction * self.radius
        if t < self.start:
            gap = self.standoff * (1.0 - smoothstep((t - self.start + self.approach) / self.approach))
        else:
            gap = self.standoff * smoothstep((t - self.end) / self.approach)
        return touching - self.direction * gap

    def pressing(self, t: float) -> bool:
        """True during the press phase."""
        return self.start <= t < self.end

    def apply(self, world: World) -> None:
        d = world.data
        t = world.t
        x = np.array(d.qpos[self.qadr: self.qadr + 3])
        v = np.array(d.qvel[self.vadr: self.vadr + 3])
        if self.pressing(t):
            line = self.contact_target(world, t) - self.direction * self.radius
            e = line - x
            lateral = e - (e @ self.direction) * self.direction
            v_lat = v - (v @ self.direction) * self.direction
            # stiff across d: the palm drags the skin along against friction when sliding
            k_lat = 5.0 * self.stiffness
            f = float(self.force_fn(t)) * self.direction + k_lat * lateral \
                - 2.0 * np.sqrt(k_lat * self.mass) * v_lat - 0.5 * self.damping * (v @ self.direction) * self.direction
        else:
            f = self.stiffness * (self.target(world, t) - x) - self.damping * v
        d.qfrc_applied[self.vadr: self.vadr + 3] += f

    def hand_position(self, world: World) -> Array:
        """The palm centre [m], base frame."""
        return np.array(world.data.qpos[self.qadr: self.qadr + 3])

    def contact(self, world: World) -> tuple[Array, Array, int]:
        """True contact: force on the robot (3,) [N], point (3,) [m] (NaN if none), link (0: none)."""
        m, d = world.model, world.data
        total, moment, weight = np.zeros(3), np.zeros(3), 0.0
        per_link: dict[int, float] = {}
        out = np.zeros(6)
        for k in range(d.ncon):
            con = d.contact[k]
            g1, g2 = int(con.geom1), int(con.geom2)
            if g1 in self.geoms:
                other, sign = g2, 1.0  # normal points from geom1 (hand) to geom2 (robot)
            elif g2 in self.geoms:
                other, sign = g1, -1.0
            else:
                continue
            link = self.robot_body_link.get(int(m.geom_bodyid[other]))
            if link is None:
                continue
            mujoco.mj_contactForce(m, d, k, out)
            frame = np.asarray(con.frame).reshape(3, 3)
            f_world = sign * (frame.T @ out[:3])  # force on the robot
            normal = sign * frame[0]  # hand -> robot
            point = np.asarray(con.pos) - normal * abs(min(float(con.dist), 0.0)) / 2  # on the robot surface
            fn = abs(float(out[0]))
            total += f_world
            moment += fn * point
            weight += fn
            per_link[link] = per_link.get(link, 0.0) + fn
        if weight <= 0:
            return total, np.full(3, np.nan), 0
        return total, moment / weight, max(per_link, key=lambda i: per_link[i])

    def truth(self, world: World) -> dict[str, float]:
        f, p, link = self.contact(world)
        h = self.hand_position(world)
        out = {f"{self.label}_{a}": float(v) for a, v in zip("xyz", f)}
        out |= {f"{self.label}_p{a}": float(v) for a, v in zip("xyz", p)}
        out |= {f"{self.label}_link": float(link), f"{self.label}_contact": float(link > 0)}
        return out | {f"{self.label}_h{a}": float(v) for a, v in zip("xyz", h)}


# -- random touch scenes -----------------------------------------------------------------
@dataclass
class TouchFrame:
    """One camera frame of a simulated touch scene, with its ground truth.

    Attributes:
        t: time [s]; q: (n,) measured joint positions [rad]; depth: (H, W) sensor depth [m];
        clean: noise-free depth [m]; link, hand: ground-truth segmentation (see SimFrame);
        hands: (k, 3) true palm centres [m]; truth_link: (k,) touched link (0: no contact);
        truth_point: (k, 3) true contact points [m] (NaN: none); truth_force: (k, 3) [N] on the robot;
        camera: the camera calibration.
    """

    t: float
    q: Array
    depth: NDArray[np.float32]
    clean: NDArray[np.float32]
    link: NDArray[np.int16]
    hand: NDArray[np.int16]
    hands: Array
    truth_link: NDArray[np.intp]
    truth_point: Array
    truth_force: Array
    camera: DepthCamera


def random_configuration(robot: RobotModel, rng: np.random.Generator, camera: DepthCamera) -> Array:
    """A random arm configuration standing clear of the floor, inside the camera's view.

    Joints without limits (continuous) range over +-pi; the link origins that move away
    from the base (farther than 0.2 m from it at zero) stay 0.3 m above the floor (less for
    an arm reaching less than 1 m).
    """
    lower, upper = np.maximum(robot.lower, -np.pi), np.minimum(robot.upper, np.pi)
    mid, half = (lower + upper) / 2, (upper - lower) / 2
    _, p0 = robot.link_placements(np.clip(np.zeros(robot.n), lower, upper))
    far = np.linalg.norm(p0 - p0[0], axis=1) > 0.2  # a shoulder's origin stays near the base
    floor = 0.3 * min(1.0, float(np.max(np.linalg.norm(p0 - p0[0], axis=1))) / 1.0)
    for _ in range(1000):
        q = rng.uniform(mid - 0.6 * half, mid + 0.6 * half)
        _, p = robot.link_placements(q)
        if np.min(p[2:, 2][far[2:]], initial=np.inf) < floor:
            continue
        uv, z = camera.project(p)
        if np.all(z > 0) and np.all((uv[:, 0] > 40) & (uv[:, 0] < camera.width - 40)
                                    & (uv[:, 1] > 40) & (uv[:, 1] < camera.height - 40)):
            return q
    raise InputError("no valid random configuration found")


def random_touch_points(robot: RobotModel, q: Array, rng: np.random.Generator, count: int, camera: DepthCamera,
                        links: Sequence[int] | None = None, radius: float = 0.045,
                        standoff: float = 0.12) -> list[tuple[int, Array, Array]]:
    """Random contact points (link, point (3,), outward normal (3,)) a hand can touch unambiguously.

    The palm touching there must clear every other link by 1.5 cm (so the touched link is
    well defined), stay above the floor, face the camera and not be hidden behind the arm.
    """
    meshes = _samples(robot)
    links = list(range(3, robot.n + 1)) if links is None else list(links)
    placements = robot.link_placements(q)
    R, p = placements
    whole = _link_surface(robot, tuple(range(robot.n + 1)))
    cam = camera.position
    chosen: list[tuple[int, Array, Array]] = []
    pool = list(links)
    for _ in range(count):
        for _attempt in range(200):
            link = int(rng.choice([i for i in pool if i not in [c[0] for c in chosen]] or pool))
            v = meshes[link][rng.integers(len(meshes[link]))]
            point_guess = R[link] @ v + p[link]
            hit = _link_surface(robot, (link,)).query(None, point_guess, placements)
            point, normal = hit.point[0], hit.normal[0]
            centre = point + normal * radius
            others = _link_surface(robot, tuple(i for i in range(robot.n + 1) if i != link))
            if others.distance(None, (centre + normal * np.array([[0.0], [standoff]])), placements).min() \
                    < radius + 0.015:
                continue
            if centre[2] < radius + 0.05:
                continue
            # MuJoCo collides a mesh as its convex hull: where the hull bridges a hollow of the
            # mesh the palm would rest on the hull, not on the surface the camera sees
            if any(np.max(A @ (R[link] @ Rs).T @ (centre - R[link] @ ts - p[link]) + b) < radius - 0.002
                   for Rs, ts, A, b in _hulls(robot)[link]):
                continue
            # the forearm (radius 0.8 palm radius) must not pass through or graze the arm
            if whole.distance(None, _hand_axis(point, normal, radius)[3:], placements).min() < radius + 0.02:
                continue
            view = (cam - point) / np.linalg.norm(cam - point)
            if normal @ view < 0.3:
                continue
            # nor may the hand's own forearm (the simulated capsule) hide most of its palm
            arm = centre + forearm_axis(normal) * np.linspace(radius + 0.02, radius + 0.26, 12)[:, None]
            sight = cam - centre
            s = np.clip((arm - centre) @ sight / (sight @ sight), 0.0, 1.0)
            if np.any(np.linalg.norm(arm - (centre + s[:, None] * sight), axis=1) < 1.3 * radius):
                continue
            ray = centre + np.linspace(0.0, 1.0, 60)[1:, None] * (cam - centre)
            if whole.distance(None, ray, placements).min() < 0.0:
                continue
            if any(np.linalg.norm(centre - (c[1] + c[2] * radius)) < 0.25 for c in chosen):
                continue
            # neither hand (palm and forearm) may hide the other's palm from the camera
            if any(_hides(cam, c[1] + c[2] * radius, _hand_axis(point, normal, radius), radius)
                   or _hides(cam, centre, _hand_axis(c[1], c[2], radius), radius) for c in chosen):
                continue
            chosen.append((link, point, normal))
            break
        else:
            raise InputError("could not place a hand on a visible, unambiguous point")
    return chosen


@functools.lru_cache(maxsize=8)
def _samples(robot: RobotModel) -> list[Array]:
    """Surface points 1 cm apart per link (link frames), computed once per robot."""
    return sample_surface(robot, 0.01)[0]


@functools.lru_cache(maxsize=64)
def _link_surface(robot: RobotModel, links: tuple[int, ...]) -> RobotSurface:
    """The surface of some links, built once per robot (meshes take a while to index)."""
    return RobotSurface(robot, links=list(links))


@functools.lru_cache(maxsize=8)
def _hulls(robot: RobotModel) -> list[list[tuple[Array, Array, Array, Array]]]:
    """Per link, each mesh shape's pose in the link frame (R, t) and convex hull faces
    (A (F, 3) outward normals, b (F,)): A x + b <= 0 inside."""
    out: list[list[tuple[Array, Array, Array, Array]]] = [[] for _ in range(robot.n + 1)]
    for shape in robot.shapes:
        if shape.kind == "mesh" and shape.vertices is not None:
            eq = ConvexHull(shape.vertices).equations
            out[shape.link].append((shape.placement[:3, :3], shape.placement[:3, 3], eq[:, :3], eq[:, 3]))
    return out


def _hand_axis(point: Array, normal: Array, radius: float) -> Array:
    """Points (k, 3) along a hand's palm centre and forearm axis, touching at ``point``."""
    centre = point + normal * radius
    return centre + forearm_axis(normal) * np.linspace(0.0, 0.35, 15)[:, None]


def _hides(camera: Array, target: Array, body: Array, radius: float) -> bool:
    """Whether a body (points of radius ~ ``radius``) lies on the sight line camera -> target."""
    ray = target - camera
    s = np.clip((body - camera) @ ray / (ray @ ray), 0.0, 1.0)
    closest = camera + s[:, None] * ray
    return bool(np.any((np.linalg.norm(body - closest, axis=1) < 2.2 * radius) & (s < 0.98)))


EPISODE_GAP = 0.25  # [s] between touch episodes: longer than the sensor's max_gap


def simulate_touches(seed: int = 0, duration: float = 3.0, hands: int = 1, noise: bool = True,
                     episode: float = 1.5, rate: float = 30.0, robot: str | RobotModel = "lwr4",
                     progress: bool = False) -> list[TouchFrame]:
    """Episodes of ``hands`` (1 or 2) hands touching random points of links 3..n, as camera frames.

    Each episode (``episode`` [s]) has a random configuration held by a joint tracker and
    new random contact points; the hands approach, press with a random 5-20 N (ramped),
    half of them slide up to 3 cm, and withdraw. Frames come at ``rate`` [Hz].
    """
    return simulate_touch_run(seed, duration, hands, noise, episode, rate, robot, progress)[0]


def simulate_touch_run(seed: int = 0, duration: float = 3.0, hands: int = 1, noise: bool = True,
                       episode: float = 1.5, rate: float = 30.0, robot: str | RobotModel = "lwr4",
                       progress: bool = False) -> tuple[list[TouchFrame], dict[str, Array]]:
    """``simulate_touches``' frames and the joint signals of the same run at the world's
    rate: columns t, q1.., dq1.., tau1.. (measured), tau_ext1.. (true) of every episode
    in turn (each from its own configuration, after a pause of ``EPISODE_GAP``, so that a
    sensor over the log restarts there rather than seeing the arm leap)."""
    from vfsensor.sim.camera import DepthNoise, SimDepthCamera
    from vfsensor.sim.controllers import JointTracker, hold

    if hands not in (1, 2):
        raise InputError(f"hands must be 1 or 2, got {hands}")
    if not duration > 0 or not episode > 0.8:
        raise InputError(f"need duration > 0 and episode > 0.8 s, got {duration}, {episode}")
    model = RobotModel.load(robot)
    rng = np.random.default_rng(seed)
    frames: list[TouchFrame] = []
    runs: list[dict[str, Array]] = []
    episodes = max(1, int(round(duration / episode)))
    for e in bar(range(episodes), "touch episodes", progress):
        probe = World(model)
        cam0 = SimDepthCamera(probe, noise=None)
        camera = cam0.camera
        cam0.close()
        for _try in range(50):  # some configurations have no visible, unambiguous points
            q0 = random_configuration(model, rng, camera)
            try:
                points = random_touch_points(model, q0, rng, hands, camera)
                break
            except InputError:
                continue
        else:
            raise InputError("no configuration with room for the hands found")
        agents = []
        for k, (link, point, normal) in enumerate(points):
            start, end = 0.3 + 0.1 * k, episode - 0.3
            magnitude = float(rng.uniform(5.0, 20.0))
            slide = None
            if rng.random() < 0.5:
                tangent = rng.normal(size=3)
                tangent -= (tangent @ normal) * normal
                slide = tangent / np.linalg.norm(tangent) * rng.uniform(0.01, 0.03)
            agents.append(Hand(link, point, force=_ramp(magnitude, start),
                               start=start, end=end, approach=0.2, slide=slide, label=f"h{k + 1}"))
        world = World(model, agents=agents, noise=SensorNoise.realistic(seed + e))
        world.reset(q0)
        sim_cam = SimDepthCamera(world, noise=DepthNoise(seed=seed * 1000 + e) if noise else None)
        offset = e * (episode + EPISODE_GAP)
        next_t = [0.0]

        def grab(w: World, offset: float = offset, sim_cam: SimDepthCamera = sim_cam,
                 next_t: list[float] = next_t, agents: list[Hand] = agents) -> None:
            if w.t + 1e-9 < next_t[0]:
                return
            next_t[0] += 1.0 / rate
            f = sim_cam.frame()
            truth = [a.contact(w) for a in agents]
            frames.append(TouchFrame(offset + w.t, w.measure()[0], f.depth, f.clean, f.link, f.hand,
                                     np.array([a.hand_position(w) for a in agents]),
                                     np.array([c[2] for c in truth], dtype=np.intp),
                                     np.array([c[1] for c in truth]), np.array([c[0] for c in truth]),
                                     sim_cam.camera))

        signals = world.run(episode - 1.0 / rate / 2, JointTracker(hold(q0)), on_sample=grab).columns()
        run = {"t": signals["t"] + offset}  # the joint signals (the agents' truth columns differ per episode)
        run |= {f"{name}{j + 1}": signals[f"{name}{j + 1}"] for name in ("q", "dq", "tau", "tau_ext")
                for j in range(model.n)}
        runs.append(run)
        sim_cam.close()
    return frames, {name: np.concatenate([r[name] for r in runs]) for name in runs[0]}
