"""Random points on the outer surface of the robot's collision primitives (test scenes)."""

from __future__ import annotations

import weakref
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vfsensor.errors import InputError
from vfsensor.model import LinkShape, RobotModel

Array = NDArray[np.float64]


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
    if any(s.kind == "mesh" for s in robot.shapes if s.link == link):
        return _mesh_points(robot, q, link, count, rng, near, radius)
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


_MESH_CACHE: weakref.WeakKeyDictionary[RobotModel, dict[Any, Any]] = weakref.WeakKeyDictionary()
MESH_BATCH = 16  # candidates tested for lying inside other links at a time


def _mesh_points(robot: RobotModel, q: Any, link: int, count: int, rng: np.random.Generator,
                 near: Any, radius: float) -> tuple[Array, Array]:
    """``surface_points`` on a link with meshes: drawn from its area-uniform surface samples
    (2 mm apart), those inside another link's shapes at q left out. The samples and the
    other links' surface are built once per robot; only the candidates drawn are tested."""
    from vfsensor.perception.surface import RobotSurface, surface_samples

    cache = _MESH_CACHE.setdefault(robot, {})
    if "samples" not in cache:
        cache["samples"] = surface_samples(robot, 0.002)
    local, local_normals = cache["samples"][link]
    R, p = robot.link_placements(q)
    points, normals = local @ R[link].T + p[link], local_normals @ R[link].T
    candidates = np.arange(len(points))
    if near is not None:
        candidates = candidates[np.linalg.norm(points - np.asarray(near, float), axis=1) <= radius]
    others = [i for i in range(robot.n + 1) if i != link and any(s.link == i for s in robot.shapes)]
    if others and link not in cache:
        cache[link] = RobotSurface(robot, links=others)
    order = rng.permutation(candidates)
    chosen: list[int] = []
    for k in range(0, len(order), MESH_BATCH):
        batch = order[k: k + MESH_BATCH]
        if others:  # within 1 mm of (or inside) another link: not on the outer surface
            batch = batch[cache[link].query(q, points[batch], (R, p), reach=0.01).distance >= 1e-3]
        chosen += batch[: count - len(chosen)].tolist()
        if len(chosen) == count:
            return points[chosen], normals[chosen]
    raise InputError(f"could not find {count} surface points of link {link} within {radius} m of {near}")


def _area(s: LinkShape) -> float:
    if s.kind == "sphere":
        return 4 * np.pi * s.size[0] ** 2
    if s.kind in ("cylinder", "capsule"):
        r, h = s.size[0], s.size[1]
        return 4 * np.pi * r * h + (2 * np.pi * r * r if s.kind == "cylinder" else 4 * np.pi * r * r)
    a, b, c = s.size
    return 8 * (a * b + b * c + a * c)

