"""The robot's surface: exact closest points on its collision shapes, and surface samples.

Each link's surface is the union of its shapes (``RobotModel.shapes``: spheres, cylinders,
capsules, boxes, triangle meshes). ``RobotSurface`` keeps every primitive's pose in its
link frame, grouped by kind as stacked arrays, so one query transforms the query points
into all primitive frames at once and evaluates closed-form closest points (nothing is
rebuilt per frame). A link's meshes are one triangle set in the link frame, inside or out
by the pseudo-normal of the face, edge or vertex nearest (exact on closed meshes).

Three paths: a few points (hands) take the primitives and meshes nearest first by bounding
sphere, in plain-float closed forms, until no other can be nearer; many points without
``reach`` are solved for every primitive at once; on meshes both ask coal, Pinocchio's
collision library, for the exact distance to the link's BVH point by point. The many points
of a depth image (a ``reach`` given) are answered vectorized from one k-d tree of points on
all meshes' triangles (at most one per 5 mm cell), whose nearest points' triangles are the
candidates, each solved exactly (the closest triangle can be missed among much smaller ones:
then the distance is over by a few mm). ``surface_samples`` spreads points over the outer
surface, the vertices of the paper's Algorithm 1 (Fig. 5).
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import coal
import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from vfsensor._checks import all_finite
from vfsensor.errors import InputError
from vfsensor.model import LinkShape, RobotModel

Array = NDArray[np.float64]


@dataclass(frozen=True)
class SurfaceQuery:
    """Closest robot-surface points of a set of query points.

    Attributes:
        point: (N, 3) closest surface points [m], base frame.
        distance: (N,) signed distance [m] of each query point to the robot (< 0 inside).
        link: (N,) link index (0 = base) of the closest primitive.
        normal: (N, 3) outward unit surface normal at the closest point.
    """

    point: Array
    distance: Array
    link: NDArray[np.intp]
    normal: Array


def _closest_capsule(p: Array, size: Array) -> tuple[Array, Array, Array]:
    """Closest points on capsules (spheres: half_length 0) along local z.

    p: (3, P, N) coordinates of N points in the frames of P capsules of ``size`` (P, 2+)
    (radius, half length) [m]. Returns the closest points (3, P, N), signed distances (P, N)
    and outward normals (3, P, N) in those frames. (Coordinates first, here and in the other
    closed forms: every array operation then runs over long rows.)
    """
    r, h = size[:, 0, None], size[:, 1, None]
    x, y, z = p
    t = np.clip(z, -h, h)
    vz = z - t
    norm = np.sqrt(x * x + y * y + vz * vz)
    off = norm > 1e-12
    safe = np.where(off, norm, 1.0)
    n = np.stack([np.where(off, x / safe, 1.0), np.where(off, y / safe, 0.0), np.where(off, vz / safe, 0.0)])
    c = n * r
    c[2] += t
    return c, norm - r, n


def _closest_cylinder(p: Array, size: Array) -> tuple[Array, Array, Array]:
    """Closest points on finite flat-capped cylinders (radius, half length) along local z;
    p (3, P, N), as ``_closest_capsule``."""
    r, h = size[:, 0, None], size[:, 1, None]
    x, y, z = p
    rho = np.hypot(x, y)
    off_axis = rho > 1e-12
    safe = np.where(off_axis, rho, 1.0)
    ux, uy = np.where(off_axis, x / safe, 1.0), np.where(off_axis, y / safe, 0.0)
    dr, dz = rho - r, np.abs(z) - h
    sz = np.where(z >= 0, 1.0, -1.0)
    inside = (dr <= 0) & (dz <= 0)
    side = inside & (dr >= dz)  # inside, nearer the side than a cap
    cap = inside & ~side
    # outside: clamped radially and axially; inside: onto the nearer of the side and the cap
    rc = np.where(side, r, np.minimum(rho, r))
    zc = np.where(cap, sz * h, np.clip(z, -h, h))
    out_r, out_z = np.maximum(dr, 0.0), np.maximum(dz, 0.0)
    d = np.where(inside, np.maximum(dr, dz), np.hypot(out_r, out_z))
    # normal: radial and axial parts (both on the rim)
    safe_d = np.where(inside, 1.0, d)
    wr, wz = np.where(inside, side, out_r / safe_d), np.where(inside, cap, out_z / safe_d)
    return np.stack([rc * ux, rc * uy, zc]), d, np.stack([wr * ux, wr * uy, wz * sz])


def _closest_box(p: Array, size: Array) -> tuple[Array, Array, Array]:
    """Closest points on boxes of half sides ``size`` (P, 3) [m]; p (3, P, N), as ``_closest_capsule``."""
    e = size.T[:, :, None]
    q = np.abs(p) - e
    depth = q.max(axis=0)  # <= 0 inside
    c = np.clip(p, -e, e)
    diff = p - c
    d = np.sqrt(np.square(diff).sum(axis=0))
    # the nearest face's normal: on the surface (d = 0) and inside
    face = (np.argmax(q, axis=0) == np.arange(3)[:, None, None]) * np.where(p >= 0, 1.0, -1.0)
    n = np.where(d > 1e-12, diff / np.where(d > 1e-12, d, 1.0), face)
    inside = depth <= 0
    if np.any(inside):
        c = np.where(inside & (face != 0), face * e, c)
        d = np.where(inside, depth, d)
        n = np.where(inside, face, n)
    return c, d, n


_CLOSEST = {"capsule": _closest_capsule, "cylinder": _closest_cylinder, "box": _closest_box}

Vec = tuple[float, float, float]


def _capsule1(p: Sequence[float], size: Vec) -> tuple[Vec, float, Vec]:
    """``_closest_capsule`` of one point p = (x, y, z) [m]: closest point, signed distance, normal."""
    (x, y, z), r, h = p, size[0], size[1]
    t = min(max(z, -h), h)
    vz = z - t
    norm = math.sqrt(x * x + y * y + vz * vz)
    n = (x / norm, y / norm, vz / norm) if norm > 1e-12 else (1.0, 0.0, 0.0)
    return (n[0] * r, n[1] * r, n[2] * r + t), norm - r, n


def _cylinder1(p: Sequence[float], size: Vec) -> tuple[Vec, float, Vec]:
    """``_closest_cylinder`` of one point p = (x, y, z) [m]."""
    (x, y, z), r, h = p, size[0], size[1]
    rho = math.hypot(x, y)
    ux, uy = (x / rho, y / rho) if rho > 1e-12 else (1.0, 0.0)
    dr, dz, sz = rho - r, abs(z) - h, 1.0 if z >= 0 else -1.0
    if dr <= 0 and dz <= 0:  # inside: the nearer of the side and the cap
        if dr >= dz:
            return (r * ux, r * uy, z), dr, (ux, uy, 0.0)
        return (x, y, sz * h), dz, (0.0, 0.0, sz)
    rc, zc = min(rho, r), min(max(z, -h), h)
    c = (rc * ux, rc * uy, zc)
    ex, ey, ez = x - c[0], y - c[1], z - zc
    d = math.sqrt(ex * ex + ey * ey + ez * ez)
    if dr > 0 and dz > 0:  # the rim
        return c, d, (ex / d, ey / d, ez / d)
    return c, d, (ux, uy, 0.0) if dr > 0 else (0.0, 0.0, sz)


def _box1(p: Sequence[float], size: Vec) -> tuple[Vec, float, Vec]:
    """``_closest_box`` of one point p = (x, y, z) [m]."""
    q = [abs(v) - e for v, e in zip(p, size)]
    axis = q.index(max(q))
    face = [0.0, 0.0, 0.0]
    face[axis] = 1.0 if p[axis] >= 0 else -1.0
    if max(q) <= 0:  # inside: the nearest face
        c = list(p)
        c[axis] = face[axis] * size[axis]
        return (c[0], c[1], c[2]), max(q), (face[0], face[1], face[2])
    c = [min(max(v, -e), e) for v, e in zip(p, size)]
    diff = [v - w for v, w in zip(p, c)]
    d = math.sqrt(diff[0] ** 2 + diff[1] ** 2 + diff[2] ** 2)
    n = [v / d for v in diff] if d > 1e-12 else face
    return (c[0], c[1], c[2]), d, (n[0], n[1], n[2])


_CLOSEST1 = {"capsule": _capsule1, "cylinder": _cylinder1, "box": _box1}


def _rotate(R: list[list[float]], v: Any) -> Vec:
    """R v for a 3x3 R and a 3-vector v as lists (plain floats)."""
    (a, b, c), (d, e, f), (g, h, i) = R
    x, y, z = v
    return a * x + b * y + c * z, d * x + e * y + f * z, g * x + h * y + i * z


def _rotate_t(R: list[list[float]], v: Any) -> Vec:
    """R^T v for a 3x3 R and a 3-vector v as lists (plain floats)."""
    (a, b, c), (d, e, f), (g, h, i) = R
    x, y, z = v
    return a * x + d * y + g * z, b * x + e * y + h * z, c * x + f * y + i * z


def _add(u: Any, v: Any) -> Vec:
    return u[0] + v[0], u[1] + v[1], u[2] + v[2]


def _sub(u: Any, v: Any) -> Vec:
    return u[0] - v[0], u[1] - v[1], u[2] - v[2]


def _box_bound(p: Sequence[float], half: list[float]) -> float:
    """Signed distance [m] of a point p to the box of half sides ``half`` about the origin
    (plain floats): a lower bound of the distance to anything inside the box."""
    x, y, z = abs(p[0]) - half[0], abs(p[1]) - half[1], abs(p[2]) - half[2]
    if x <= 0 and y <= 0 and z <= 0:
        return max(x, y, z)
    x, y, z = max(x, 0.0), max(y, 0.0), max(z, 0.0)
    return math.sqrt(x * x + y * y + z * z)


def closest_on_triangles(p: Array, a: Array, b: Array, c: Array) -> Array:
    """Closest points on triangles (a, b, c) to points p, all (3, ...) coordinates first
    (Ericson, Real-Time Collision Detection, 5.1.5), vectorized."""
    ab, ac, ap = b - a, c - a, p - a

    def dot(u: Array, v: Array) -> Array:
        return u[0] * v[0] + u[1] * v[1] + u[2] * v[2]

    d1, d2 = dot(ab, ap), dot(ac, ap)
    bp, cp = p - b, p - c
    d3, d4, d5, d6 = dot(ab, bp), dot(ac, bp), dot(ab, cp), dot(ac, cp)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        denom = va + vb + vc
        v, w = vb / denom, vc / denom  # interior
        out = a + ab * v + ac * w
        # edges and vertices, from the least to the most specific region
        t_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        e_bc = (va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0)
        t_ac = d2 / (d2 - d6)
        e_ac = (vb <= 0) & (d2 >= 0) & (d6 <= 0)
        t_ab = d1 / (d1 - d3)
        e_ab = (vc <= 0) & (d1 >= 0) & (d3 <= 0)
        out = np.where(e_bc, b + (c - b) * t_bc, out)
        out = np.where(e_ac, a + ac * t_ac, out)
        out = np.where(e_ab, a + ab * t_ab, out)
    out = np.where((d6 >= 0) & (d5 <= d6), c, out)
    out = np.where((d3 >= 0) & (d4 <= d3), b, out)
    out = np.where((d1 <= 0) & (d2 <= 0), a, out)
    return np.where(np.isfinite(out), out, a)  # degenerate triangles: a vertex


def _mesh_triangles(shapes: list[LinkShape]) -> Array:
    """All triangles (F, 3, 3) [m] of mesh shapes, in their link frame."""
    tris = []
    for s in shapes:
        assert s.vertices is not None and s.faces is not None
        v = s.vertices @ s.placement[:3, :3].T + s.placement[:3, 3]
        tris.append(v[s.faces])
    return np.concatenate(tris) if tris else np.zeros((0, 3, 3))


def _pseudo_normals(tris: Array, normals: Array) -> Array:
    """Per triangle (F, 3, 3) with unit normals (F, 3): (F, 7, 3) the pseudo-normals whose side
    of a closed mesh a point is on when its closest point lies on the face (0), on the edge
    opposite vertex 0, 1, 2 (1-3: the sum of the two faces' normals) or on vertex 0, 1, 2 (4-6:
    the angle-weighted sum of its faces' normals; Baerentzen & Aanaes 2005). Vertices are
    shared by position (to 1e-9 m)."""
    F = len(tris)
    _, vid = np.unique(np.round(tris.reshape(-1, 3) / 1e-9), axis=0, return_inverse=True)
    vid = vid.reshape(F, 3)
    out = np.zeros((F, 7, 3))
    out[:, 0] = normals
    # corner angles, the vertex sums
    e1, e2 = np.roll(tris, -1, axis=1) - tris, np.roll(tris, 1, axis=1) - tris
    cos = np.einsum("fki,fki->fk", e1, e2) / np.maximum(np.linalg.norm(e1, axis=2) * np.linalg.norm(e2, axis=2),
                                                         1e-30)
    angle = np.arccos(np.clip(cos, -1.0, 1.0))
    vertex = np.zeros((vid.max() + 1, 3))
    np.add.at(vertex, vid.ravel(), (angle[:, :, None] * normals[:, None, :]).reshape(-1, 3))
    out[:, 4:] = vertex[vid]
    # the edge opposite vertex k joins vertices k+1 and k+2
    ends = np.sort(np.stack([np.roll(vid, -1, axis=1), np.roll(vid, -2, axis=1)], axis=2), axis=2).reshape(-1, 2)
    _, eid = np.unique(ends, axis=0, return_inverse=True)
    edge = np.zeros((eid.max() + 1, 3))
    np.add.at(edge, eid.ravel(), np.repeat(normals, 3, axis=0))
    out[:, 1:4] = edge[eid.reshape(F, 3)]
    return out / np.maximum(np.linalg.norm(out, axis=2, keepdims=True), 1e-30)


def _triangle_samples(tris: Array, spacing: float, rng: np.random.Generator) -> tuple[Array, NDArray[np.intp]]:
    """About one point per ``spacing``^2 of area [m] on triangles (F, 3, 3), area-uniform,
    and the triangle of each."""
    area = 0.5 * np.linalg.norm(np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0]), axis=1)
    count = np.floor(area / spacing**2 + rng.uniform(size=len(tris))).astype(np.intp)
    tri = np.repeat(np.arange(len(tris)), count)
    u, v = rng.uniform(size=(2, len(tri)))
    flip = u + v > 1
    u, v = np.where(flip, 1 - u, u), np.where(flip, 1 - v, v)
    t = tris[tri]
    return t[:, 0] + (t[:, 1] - t[:, 0]) * u[:, None] + (t[:, 2] - t[:, 0]) * v[:, None], tri


def _triangle_grid(tris: Array, spacing: float) -> tuple[Array, NDArray[np.intp]]:
    """Points on a barycentric grid of each triangle (F, 3, 3), at most about ``spacing`` [m]
    apart along its longest edge (so long slivers are covered end to end), and their triangles."""
    edges = np.linalg.norm(tris - np.roll(tris, 1, axis=1), axis=2).max(axis=1)
    steps = np.clip(np.ceil(edges / spacing), 1, 64).astype(np.intp)
    points, owner = [], []
    for n in np.unique(steps):
        i, j = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
        keep = i + j <= n
        a, b = i[keep] / n, j[keep] / n  # (g,)
        sel = np.flatnonzero(steps == n)
        t = tris[sel]  # (f, 3, 3)
        pts = t[:, None, 0] + a[None, :, None] * (t[:, None, 1] - t[:, None, 0]) \
            + b[None, :, None] * (t[:, None, 2] - t[:, None, 0])
        points.append(pts.reshape(-1, 3))
        owner.append(np.repeat(sel, len(a)))
    return np.vstack(points), np.concatenate(owner)


class _LinkMesh:
    """One link's mesh shapes as a triangle set in the link frame, with coal's BVH of it for
    exact queries, and points on the triangles (at most one per ``CELL``) with their triangle
    for the k-d tree of ``_MeshSet``."""

    CELL = 0.005  # [m] at most one tree point per cell of this size

    def __init__(self, link: int, shapes: list[LinkShape], spacing: float = 0.01) -> None:
        self.link = link
        self.tris = _mesh_triangles(shapes)
        cross = np.cross(self.tris[:, 1] - self.tris[:, 0], self.tris[:, 2] - self.tris[:, 0])
        self.normals = cross / np.maximum(np.linalg.norm(cross, axis=1, keepdims=True), 1e-30)
        self._pseudo = _pseudo_normals(self.tris, self.normals)
        points, tri_of = _triangle_grid(self.tris, spacing)
        points = np.vstack([points, self.tris.mean(axis=1)])
        tri_of = np.concatenate([tri_of, np.arange(len(self.tris))])
        # one point per cell: a dense mesh costs no more to search than a coarse one
        _, first = np.unique(np.floor(points / self.CELL).astype(np.int64), axis=0, return_index=True)
        self.points, self.tri_of = points[first], tri_of[first]
        # tree points are within a cell and the grid spacing of any surface point
        self.slack = spacing + self.CELL
        self.bvh = coal.BVHModelOBBRSS()
        vertices = self.tris.reshape(-1, 3)
        self.bvh.beginModel(len(self.tris), len(vertices))
        self.bvh.addVertices(vertices)
        self.bvh.addTriangles(np.arange(len(vertices), dtype=np.int64).reshape(-1, 3))
        self.bvh.endModel()
        self._probe, self._request, self._result = coal.Sphere(1e-12), coal.DistanceRequest(), coal.DistanceResult()
        self._origin, self._at = coal.Transform3s(), coal.Transform3s()
        self.lo, self.hi = vertices.min(axis=0), vertices.max(axis=0)  # its box in the link frame
        self.centre = (self.lo + self.hi) / 2
        self.half = ((self.hi - self.lo) / 2).tolist()
        self.radius = float(np.max(np.linalg.norm(vertices - self.centre, axis=1)))

    def exact(self, local: Array) -> tuple[Array, Array, Array]:
        """Closest points (N, 3), signed distances (N,) (< 0 inside) and outward normals (N, 3)
        of link-frame points (N, 3) [m], exact: coal's distance to the triangles' BVH."""
        c, d, n = np.zeros_like(local), np.zeros(len(local)), np.zeros_like(local)
        for k, x in enumerate(local):
            c[k], d[k], n[k] = self.exact1(x)
        return c, d, n

    def exact1(self, x: Array) -> tuple[Vec, float, Vec]:
        """``exact`` of one link-frame point x (3,) [m], in plain floats."""
        res = self._result
        res.clear()
        self._at.setTranslation(x)
        d = coal.distance(self.bvh, self._origin, self._probe, self._at, self._request, res) + 1e-12
        c = res.getNearestPoint1()
        # inside or out: the pseudo-normal of the face, edge or vertex the closest point lies on
        # (barycentric coordinates in plain floats: a few microseconds less than in NumPy)
        (ax, ay, az), (bx, by, bz), (ex, ey, ez) = self.tris[res.b1].tolist()
        cx, cy, cz = c.tolist()
        u0, u1, u2, w0, w1, w2 = bx - ax, by - ay, bz - az, ex - ax, ey - ay, ez - az
        p0, p1, p2 = cx - ax, cy - ay, cz - az
        d00, d01, d11 = u0 * u0 + u1 * u1 + u2 * u2, u0 * w0 + u1 * w1 + u2 * w2, w0 * w0 + w1 * w1 + w2 * w2
        d20, d21 = p0 * u0 + p1 * u1 + p2 * u2, p0 * w0 + p1 * w1 + p2 * w2
        den = d00 * d11 - d01 * d01
        v, w = ((d11 * d20 - d01 * d21) / den, (d00 * d21 - d01 * d20) / den) if den > 0 else (0.0, 0.0)
        on_edge = (1.0 - v - w < 1e-6, v < 1e-6, w < 1e-6)  # next to vertex 0, 1, 2's opposite edge
        region = 0 if not any(on_edge) else (1 + on_edge.index(True) if sum(on_edge) == 1
                                             else 4 + on_edge.index(False))
        px, py, pz = self._pseudo[res.b1, region].tolist()
        x0, x1, x2 = x.tolist()
        e0, e1, e2 = x0 - cx, x1 - cy, x2 - cz
        if e0 * px + e1 * py + e2 * pz < 0:
            d = -d
        n = (e0 / d, e1 / d, e2 / d) if abs(d) > 1e-9 else (px, py, pz)
        return (cx, cy, cz), d, n


class _MeshSet:
    """All link meshes for many points at once: one k-d tree of every mesh's tree points, each
    mesh's moved ``GAP`` apart along x (a query point in mesh k's link frame, moved alike, finds
    only its own mesh's points), whose nearest points' triangles are the candidates, all solved
    in one vectorized pass."""

    K = 6  # candidate tree points per query
    GAP = 1000.0  # [m]

    def __init__(self, meshes: list[_LinkMesh]) -> None:
        start = np.cumsum([0] + [len(m.tris) for m in meshes])
        self.tree = cKDTree(np.vstack([m.points + np.array([k * self.GAP, 0.0, 0.0]) for k, m in enumerate(meshes)]))
        self.tri_of = np.concatenate([m.tri_of + start[k] for k, m in enumerate(meshes)])
        tris = np.concatenate([m.tris for m in meshes])
        # coordinates first for the vectorized closed forms: (vertex, coordinate, triangle), (coordinate, triangle)
        self.vertices = np.ascontiguousarray(tris.transpose(1, 2, 0))
        self.normals = np.ascontiguousarray(np.concatenate([m.normals for m in meshes]).T)
        self.slack = max(m.slack for m in meshes)

    def closest(self, local: Array, mesh: NDArray[np.intp], reach: float) -> tuple[Array, Array, Array]:
        """Closest points (3, M), signed distances (M,) (< 0 inside) and outward normals (3, M)
        of link-frame points local (3, M) [m] on meshes ``mesh`` (M,); points with no tree
        point within ``reach`` + the tree's slack [m] get distance inf (point, normal NaN)."""
        M = local.shape[1]
        point, distance, normal = np.full((3, M), np.nan), np.full(M, np.inf), np.full((3, M), np.nan)
        moved = local.T + np.column_stack([mesh * self.GAP, np.zeros((M, 2))])
        k = min(self.K, self.tree.n)
        _, idx = self.tree.query(moved, k=k, distance_upper_bound=reach + self.slack)
        idx = np.asarray(idx).reshape(M, k)
        near = np.flatnonzero(idx[:, 0] < self.tree.n)
        idx = idx[near]
        idx = np.where(idx == self.tree.n, idx[:, :1], idx)  # fewer than k within reach: repeat the nearest
        tri = self.tri_of[idx]  # (m, k)
        # neighbouring tree points often share a triangle: each (point, triangle) pair is solved once
        rows = np.arange(len(near))
        count = self.vertices.shape[2]
        pair, inverse = np.unique(rows[:, None] * count + tri, return_inverse=True)
        inverse = inverse.reshape(tri.shape)
        row, tri = np.divmod(pair, count)
        v = self.vertices[:, :, tri]  # (3 vertices, 3, pairs)
        x = local[:, near[row]]  # (3, pairs)
        c = closest_on_triangles(x, v[0], v[1], v[2])  # (3, pairs)
        diff = x - c
        d = np.sqrt(np.square(diff).sum(axis=0))
        n_tri = self.normals[:, tri]
        # among equally close candidates (a shared edge or vertex) the most face-on one decides the side
        facing = np.abs((diff * n_tri).sum(axis=0)) / np.maximum(d, 1e-12)
        d_k = d[inverse]  # (m, k)
        score = np.where(d_k <= d_k.min(axis=1, keepdims=True) + 1e-9, facing[inverse], -1.0)
        best = inverse[rows, np.argmax(score, axis=1)]
        best_d, best_diff, best_n = d[best], diff[:, best], n_tri[:, best]
        inside = (best_diff * best_n).sum(axis=0) < 0
        point[:, near] = c[:, best]
        normal[:, near] = np.where(best_d > 1e-9, np.where(inside, -best_diff, best_diff) / np.maximum(best_d, 1e-12),
                                   best_n)
        distance[near] = np.where(inside, -best_d, best_d)
        return point, distance, normal


class RobotSurface:
    """Closest points on a robot's collision shapes, at any joint configuration.

    Args:
        robot: the robot model (its ``shapes`` are the surface).
        links: the links whose shapes count (default: all, base included).
        shapes: the shapes that count, instead of ``links``.
    """

    def __init__(self, robot: RobotModel, links: Any = None, shapes: list[LinkShape] | None = None) -> None:
        self.robot = robot
        keep = set(range(robot.n + 1)) if links is None else {int(i) for i in links}
        self.shapes: list[LinkShape] = shapes if shapes is not None else [s for s in robot.shapes if s.link in keep]
        mesh_links = sorted({s.link for s in self.shapes if s.kind == "mesh"})
        self.meshes = [_LinkMesh(i, [s for s in self.shapes if s.kind == "mesh" and s.link == i])
                       for i in mesh_links]
        self._mesh_set = _MeshSet(self.meshes) if self.meshes else None
        self._mesh_links = np.array([m.link for m in self.meshes], dtype=np.intp)
        self._mesh_centres = np.array([m.centre for m in self.meshes]).reshape(-1, 3)
        self._mesh_radii = np.array([m.radius for m in self.meshes])
        self._mesh_lo = np.array([m.lo for m in self.meshes]).reshape(-1, 3, 1)
        self._mesh_hi = np.array([m.hi for m in self.meshes]).reshape(-1, 3, 1)
        self.groups: list[tuple[str, NDArray[np.intp], Array, Array, Array]] = []
        self._bounds: list[Array] = []
        for kind in ("capsule", "cylinder", "box"):
            chosen = [s for s in self.shapes if s.kind == kind or (kind == "capsule" and s.kind == "sphere")]
            if not chosen:
                continue
            link = np.array([s.link for s in chosen], dtype=np.intp)
            R = np.array([s.placement[:3, :3] for s in chosen])
            t = np.array([s.placement[:3, 3] for s in chosen])
            size = np.array([(s.size[0], s.size[1] if s.kind != "sphere" else 0.0, 0.0)[:3]
                             if s.kind != "box" else s.size for s in chosen], dtype=float)
            self.groups.append((kind, link, R, t, size))
            # bounding-sphere radii about the primitive's origin, for culling
            if kind == "box":
                self._bounds.append(np.linalg.norm(size, axis=1))
            else:
                self._bounds.append(np.hypot(size[:, 0], size[:, 1]) if kind == "cylinder" else size[:, 0] + size[:, 1])

        # every primitive and link mesh in one list, for queries of a few points (hands):
        # bounding spheres about their origins (a mesh's: about its centre, unrotated) order
        # them, and the exact distance is taken nearest first until no other can be nearer
        self._one: list[tuple[str, Vec | _LinkMesh]] = []
        links, rots, origins = [], [], []
        for kind, link, R, t, size in self.groups:
            self._one += [(kind, (float(a), float(b), float(c))) for a, b, c in size]
            links.append(link)
            rots.append(R)
            origins.append(t)
        self._one += [("mesh", m) for m in self.meshes]
        links.append(np.array([m.link for m in self.meshes], dtype=np.intp))
        rots.append(np.tile(np.eye(3), (len(self.meshes), 1, 1)))
        origins.append(self._mesh_centres)
        self._one_link = np.concatenate(links)
        self._one_R, self._one_t = np.concatenate(rots).reshape(-1, 3, 3), np.concatenate(origins).reshape(-1, 3)
        self._one_bound = np.concatenate([*self._bounds, self._mesh_radii])
        # per entry, in plain Python for the per-point loop: closest-point function (None for
        # a mesh), size or mesh, link, rotation and origin in the link frame
        self._few: list[tuple[Any, Any, int, Any, Any]] = [
            (_CLOSEST1.get(kind), shape, link, R, t) for (kind, shape), link, R, t
            in zip(self._one, self._one_link.tolist(), self._one_R.tolist(), self._one_t.tolist())]

    FEW = 8  # exact queries of at most this many points take the nearest-first path

    def primitive_poses(self, rotations: Array, positions: Array) -> list[tuple[Array, Array]]:
        """Base-frame poses (R (P,3,3), t (P,3)) of each group's primitives from link frames."""
        out = []
        for _, link, R, t, _ in self.groups:
            RL = rotations[link]
            out.append((RL @ R, np.einsum("pij,pj->pi", RL, t) + positions[link]))
        return out

    def query(self, q: Any, points: Any, placements: tuple[Array, Array] | None = None,
              reach: float | None = None) -> SurfaceQuery:
        """The closest surface point of each of ``points`` (N, 3) [m] at joint positions q.

        Args:
            q: (n,) joint positions [rad] (ignored when ``placements`` is given).
            points: (N, 3) base-frame query points [m].
            placements: link frames (R (n+1,3,3), p (n+1,3)) if already computed.
            reach: if given [m], only distances below it are needed: primitives and points
                farther (by bounding spheres and boxes) are skipped; skipped points get distance inf,
                link -1, point NaN; results below ``reach`` are exact.
        """
        pts = check_points(points, "query points")
        rotations, positions = placements if placements is not None else self.robot.link_placements(q)
        N = len(pts)
        if reach is None and 0 < N <= self.FEW and len(self._one):
            return self._query_few(pts, rotations, positions)
        best_d = np.full(N, np.inf)
        best_c = np.full((N, 3), np.nan)
        best_n = np.zeros((N, 3))
        best_l = np.full(N, -1, dtype=np.intp)
        pts_T = np.ascontiguousarray(pts.T)  # (3, N)
        for (kind, link, _, _, size), (R, t), bound in zip(self.groups, self.primitive_poses(rotations, positions),
                                                          self._bounds):
            RT = R.transpose(0, 2, 1)
            local = RT @ pts_T - RT @ t[:, :, None]  # (P, 3, N): R^T (x - t)
            if reach is not None:  # only the (primitive, point) pairs the bounding spheres leave within reach
                prims, idx = np.nonzero(np.sqrt(np.square(local).sum(axis=1)) < reach + bound[:, None])
                if len(prims) == 0:
                    continue
                c, d, n = _CLOSEST[kind](local[prims, :, idx].T[:, :, None], size[prims])  # (3, pairs, 1)
                d = d[:, 0]
                # each point's nearest pair; among equals the first primitive, as argmin (a stable sort)
                order = np.lexsort((d, idx))
                first = order[np.flatnonzero(np.diff(idx[order], prepend=-1))]
                first = first[d[first] < best_d[idx[first]]]
                kb, rows = prims[first], idx[first]
                best_d[rows] = d[first]
                best_c[rows] = (R[kb] @ c[:, first, 0].T[:, :, None])[:, :, 0] + t[kb]
                best_n[rows] = (R[kb] @ n[:, first, 0].T[:, :, None])[:, :, 0]
                best_l[rows] = link[kb]
                continue
            idx = np.arange(N)
            c, d, n = _CLOSEST[kind](local.transpose(1, 0, 2), size)
            k = np.argmin(d, axis=0)
            cols = np.arange(len(idx))
            dk = d[k, cols]
            better = dk < best_d[idx]
            kb, rows, sel = k[better], idx[better], cols[better]
            best_d[rows] = dk[better]
            best_c[rows] = (R[kb] @ c[:, kb, sel].T[:, :, None])[:, :, 0] + t[kb]
            best_n[rows] = (R[kb] @ n[:, kb, sel].T[:, :, None])[:, :, 0]
            best_l[rows] = link[kb]
        if not self.meshes or N == 0:
            return SurfaceQuery(best_c, best_d, best_l, best_n)
        links = self._mesh_links
        RT = rotations[links].transpose(0, 2, 1)
        local = RT @ pts_T - RT @ positions[links][:, :, None]  # (M, 3, N) in each mesh's link frame
        # signed distances to the meshes' boxes in their link frames: lower bounds (inside too)
        out = np.maximum(self._mesh_lo - local, local - self._mesh_hi)
        lowers = np.sqrt(np.square(np.maximum(out, 0.0)).sum(axis=1)) + np.minimum(out.max(axis=1), 0.0)
        if reach is not None:
            assert self._mesh_set is not None
            # every (mesh, point) pair that can do better than the primitives, at once
            ks, rows = np.nonzero(lowers < np.minimum(best_d, reach))
            x = np.ascontiguousarray(local[ks, :, rows].T)  # (3, pairs)
            c, d, n = self._mesh_set.closest(x, ks, reach)
            # the best pair of each point: nearest first, then the first of each point
            order = np.lexsort((d, rows))
            first = order[np.flatnonzero(np.diff(rows[order], prepend=-1))]
            first = first[d[first] < best_d[rows[first]]]
            k, r = ks[first], rows[first]
            R = rotations[links][k]
            best_d[r] = d[first]
            best_c[r] = (R @ c[:, first].T[:, :, None])[:, :, 0] + positions[links][k]
            best_n[r] = (R @ n[:, first].T[:, :, None])[:, :, 0]
            best_l[r] = links[k]
            return SurfaceQuery(best_c, best_d, best_l, best_n)
        for k in np.argsort(lowers.min(axis=1)):  # nearest first: the farther ones are culled more
            mesh, lower = self.meshes[k], lowers[k]
            RL, pL = rotations[mesh.link], positions[mesh.link]
            # a point can only do better if its distance to the box is below its best
            sel = np.flatnonzero(lower < best_d)
            if len(sel) == 0:
                continue
            c, d, n = mesh.exact(local[k, :, sel])
            better = d < best_d[sel]
            rows = sel[better]
            best_d[rows] = d[better]
            best_c[rows] = c[better] @ RL.T + pL
            best_n[rows] = n[better] @ RL.T
            best_l[rows] = mesh.link
        return SurfaceQuery(best_c, best_d, best_l, best_n)

    def _query_few(self, pts: Array, rotations: Array, positions: Array) -> SurfaceQuery:
        """``query`` of a few points (N, 3) [m], exact: per point, the primitives and meshes
        nearest first by bounding sphere (and a mesh's box), until the next one's bound exceeds
        the best distance."""
        # every point in every link's frame, R^T (x - o), once: the bounding spheres' centres
        # are in their links' frames, and so are the primitives examined
        local = np.matmul(pts[:, None, None, :] - positions[:, None, :], rotations)[:, :, 0]  # (N, n + 1, 3)
        diff = local.take(self._one_link, axis=1) - self._one_t  # (N, P, 3)
        lower = np.sqrt(np.add.reduce(diff * diff, axis=2)) - self._one_bound
        few, count = self._few, len(self._few)
        found: list[tuple[int, Any, float, Any]] = []  # per point: entry, point, distance, normal
        for in_links, low in zip(local.tolist(), lower.tolist()):
            best: tuple[int, Any, float, Any] = (0, None, math.inf, None)
            heap = list(zip(low, range(count)))  # (lower bound, entry); entry + count: its bound refined
            heapq.heapify(heap)
            while heap:
                bound, j = heapq.heappop(heap)
                if bound >= best[2]:
                    break
                refined = j >= count
                if refined:
                    j -= count
                closest, shape, link, R, t = few[j]
                in_link = in_links[link]
                hit: tuple[Any, float, Any]
                if closest is None:  # a mesh: a link-frame point; the result about its centre
                    if not refined:  # its box about its centre, tighter on long links: solved in its turn
                        box = _box_bound(_sub(in_link, t), shape.half)
                        if box > bound:
                            heapq.heappush(heap, (box, j + count))
                            continue
                    c, d, n = shape.exact1(np.array(in_link))
                    hit = (_sub(c, t), d, n)
                else:
                    hit = closest(_rotate_t(R, _sub(in_link, t)), shape)
                if hit[1] < best[2]:
                    best = (j, hit[0], hit[1], hit[2])
            found.append(best)
        # the winners back to the base frame in plain floats (cheaper than NumPy for a few points)
        point, normal = [], []
        for j, c, _, n in found:
            _, _, link, Rp, t = few[j]
            R = rotations[link].tolist()
            point.append(_add(_rotate(R, _add(_rotate(Rp, c), t)), positions[link].tolist()))
            normal.append(_rotate(R, _rotate(Rp, n)))
        return SurfaceQuery(np.array(point), np.array([f[2] for f in found]),
                            self._one_link.take([f[0] for f in found]), np.array(normal))

    def distance(self, q: Any, points: Any, placements: tuple[Array, Array] | None = None) -> Array:
        """Signed distance [m] (N,) of base-frame points to the robot surface."""
        return self.query(q, points, placements).distance


def _fibonacci_sphere(count: int) -> Array:
    k = np.arange(count) + 0.5
    z = 1 - 2 * k / count
    phi = np.pi * (1 + 5**0.5) * k
    s = np.sqrt(1 - z * z)
    return np.column_stack([s * np.cos(phi), s * np.sin(phi), z])


def _disc(radius: float, spacing: float) -> Array:
    pts = [np.zeros((1, 2))]
    for rho in np.arange(spacing, radius + 1e-9, spacing):
        m = max(6, int(np.ceil(2 * np.pi * rho / spacing)))
        a = np.arange(m) * 2 * np.pi / m
        pts.append(np.column_stack([rho * np.cos(a), rho * np.sin(a)]))
    if radius % spacing > 1e-6:
        m = max(6, int(np.ceil(2 * np.pi * radius / spacing)))
        a = np.arange(m) * 2 * np.pi / m
        pts.append(np.column_stack([radius * np.cos(a), radius * np.sin(a)]))
    return np.vstack(pts)


def _sample_shape(shape: LinkShape, spacing: float) -> Array:
    """Vertices on one primitive's surface, in its own frame."""
    if shape.kind in ("sphere", "capsule"):
        r, h = shape.size[0], (shape.size[1] if shape.kind == "capsule" else 0.0)
        sph = _fibonacci_sphere(max(12, int(np.ceil(4 * np.pi * r * r / spacing**2)))) * r
        top, bottom = sph[sph[:, 2] >= 0] + [0, 0, h], sph[sph[:, 2] < 0] - [0, 0, h]
        parts = [top, bottom]
        if h > 0:
            m = max(6, int(np.ceil(2 * np.pi * r / spacing)))
            a = np.arange(m) * 2 * np.pi / m
            zs = np.linspace(-h, h, max(2, int(np.ceil(2 * h / spacing)) + 1))
            A, Z = np.meshgrid(a, zs)
            parts.append(np.column_stack([r * np.cos(A.ravel()), r * np.sin(A.ravel()), Z.ravel()]))
        return np.vstack(parts)
    if shape.kind == "cylinder":
        r, h = shape.size[0], shape.size[1]
        m = max(6, int(np.ceil(2 * np.pi * r / spacing)))
        a = np.arange(m) * 2 * np.pi / m
        zs = np.linspace(-h, h, max(2, int(np.ceil(2 * h / spacing)) + 1))
        A, Z = np.meshgrid(a, zs)
        side = np.column_stack([r * np.cos(A.ravel()), r * np.sin(A.ravel()), Z.ravel()])
        disc = _disc(r, spacing)
        caps = [np.column_stack([disc, np.full(len(disc), z)]) for z in (-h, h)]
        return np.vstack([side, *caps])
    # box: a grid on each face
    e = np.asarray(shape.size, dtype=float)
    faces = []
    for axis in range(3):
        u, w = [a for a in range(3) if a != axis]
        gu = np.linspace(-e[u], e[u], max(2, int(np.ceil(2 * e[u] / spacing)) + 1))
        gw = np.linspace(-e[w], e[w], max(2, int(np.ceil(2 * e[w] / spacing)) + 1))
        U, V = np.meshgrid(gu, gw)
        for sign in (-1.0, 1.0):
            f = np.zeros((U.size, 3))
            f[:, u], f[:, w], f[:, axis] = U.ravel(), V.ravel(), sign * e[axis]
            faces.append(f)
    return np.vstack(faces)


def surface_samples(robot: RobotModel, spacing: float = 0.005) -> list[tuple[Array, Array]]:
    """Per link i = 0..n: (m_i, 3) points and (m_i, 3) outward unit normals [m], in link i's frame, on the
    robot's OUTER surface (points inside another collision shape removed), primitives and meshes alike.

    Primitives are sampled on a regular pattern ``spacing`` [m] apart, meshes area-uniformly
    (seeded) at one point per ``spacing``^2. A point counts as inside another shape of its
    own link when it is more than 0.1 mm deep in it (other links move).
    """
    if not spacing > 0:
        raise ValueError(f"spacing must be > 0 m, got {spacing}")
    rng = np.random.default_rng(0)
    out: list[tuple[Array, Array]] = []
    identity = (np.tile(np.eye(3), (robot.n + 1, 1, 1)), np.zeros((robot.n + 1, 3)))  # link frames
    for i in range(robot.n + 1):
        shapes = [s for s in robot.shapes if s.link == i]
        points, normals = [], []
        for shape in shapes:
            if shape.kind == "mesh":
                tris = _mesh_triangles([shape])
                pts, tri = _triangle_samples(tris, spacing, rng)
                cross = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
                nrm = (cross / np.maximum(np.linalg.norm(cross, axis=1, keepdims=True), 1e-30))[tri]
            else:
                pts = (_sample_shape(shape, spacing) @ shape.placement[:3, :3].T) + shape.placement[:3, 3]
                nrm = RobotSurface(robot, shapes=[shape]).query(None, pts, identity).normal
            defined = np.linalg.norm(nrm, axis=1) > 0.5  # a closest-point normal is undefined on edges
            pts, nrm = pts[defined], nrm[defined]
            others = [o for o in shapes if o is not shape]
            if others and len(pts):
                keep = RobotSurface(robot, shapes=others).query(None, pts, identity, reach=0.01).distance > -1e-4
                pts, nrm = pts[keep], nrm[keep]
            points.append(pts)
            normals.append(nrm)
        out.append((np.vstack(points), np.vstack(normals)) if points else (np.zeros((0, 3)), np.zeros((0, 3))))
    return out


def sample_surface(robot: RobotModel, spacing: float = 0.005) -> tuple[list[Array], list[int]]:
    """The points of ``surface_samples`` alone: per link (0 = base .. n) (V_i, 3) [m] in the
    link frame, and the link list."""
    return [points for points, _ in surface_samples(robot, spacing)], list(range(robot.n + 1))


def check_points(points: Any, name: str = "points", hint: str = "") -> Array:
    """``points`` as a finite (k, 3) float array [m]; a single (3,) point is accepted as
    (1, 3), none (``[]``) as (0, 3). ``hint``: what to do about non-finite ones."""
    try:
        arr = np.asarray(points, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be numeric (k, 3) positions [m], got {points!r}") from exc
    if arr.shape == (3,):
        arr = arr[None, :]
    elif arr.ndim == 1 and arr.size == 0:
        arr = arr.reshape(0, 3)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise InputError(f"{name} must have shape (k, 3) (positions, base frame [m]), got {arr.shape}")
    if not (all_finite(arr) if len(arr) <= RobotSurface.FEW else np.isfinite(arr).all()):
        raise InputError(f"{name} contain NaN or infinite values (rows "
                         f"{np.flatnonzero(~np.isfinite(arr).all(axis=1)).tolist()}){hint}")
    return arr
