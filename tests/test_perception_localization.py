"""Exact closest points on the collision primitives, against brute force on dense sampled
surfaces (independent), and the paper's Algorithm 1 reference."""

from __future__ import annotations

import coal
import numpy as np
import pinocchio as pin
import pytest
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from vfsensor.errors import InputError
from vfsensor.model import LinkShape, RobotModel
from vfsensor.perception.localization import Algorithm1Localizer, ContactLocalizer
from vfsensor.perception.surface import RobotSurface, _sample_shape, sample_surface
from vfsensor.robots import example_robot_data


@pytest.fixture(scope="module")
def dense(lwr4: RobotModel) -> tuple[list[np.ndarray], RobotSurface]:
    meshes, _ = sample_surface(lwr4, 0.002)
    return meshes, RobotSurface(lwr4)


def scene(robot: RobotModel, meshes: list[np.ndarray], rng: np.random.Generator, count: int, spread: float):
    """A random configuration (q, link frames R, p), the dense surface samples there, and
    ``count`` query points scattered by ``spread`` [m] about random link origins."""
    q = rng.uniform(robot.lower, robot.upper) * 0.8
    R, p = robot.link_placements(q)
    verts = np.vstack([m @ R[i].T + p[i] for i, m in enumerate(meshes)])
    return q, R, p, verts, p[rng.integers(1, 8, count)] + rng.normal(0, spread, (count, 3))


def test_closest_points_match_dense_brute_force(lwr4: RobotModel, dense) -> None:
    meshes, surface = dense
    rng = np.random.default_rng(1)
    for _ in range(3):
        q, _, _, verts, pts = scene(lwr4, meshes, rng, 500, 0.12)
        res = surface.query(q, pts)
        out = res.distance > 0.002
        dv, _ = cKDTree(verts).query(pts[out])
        # exact distance never above the nearest sampled vertex, and within the sampling gap
        assert np.all(res.distance[out] <= dv + 1e-9)
        assert np.max(dv - res.distance[out]) < 1.5e-3
        # the closest point lies on the surface, and along the normal
        assert np.max(np.abs(surface.distance(q, res.point[out]))) < 1e-9
        np.testing.assert_allclose(pts[out], res.point[out] + res.normal[out] * res.distance[out, None], atol=1e-9)


def test_hand_queries_match_dense_brute_force(lwr4: RobotModel, dense) -> None:
    """A few points at a time (the nearest-first path of hand queries), inside the links too."""
    meshes, surface = dense
    rng = np.random.default_rng(4)
    for _ in range(3):
        q, R, p, verts, pts = scene(lwr4, meshes, rng, 200, 0.1)
        few = [surface.query(q, pts[k:k + 2], (R, p)) for k in range(0, len(pts), 2)]
        d = np.concatenate([r.distance for r in few])
        point = np.vstack([r.point for r in few])
        normal = np.vstack([r.normal for r in few])
        assert (d < 0).sum() > 10 and (d > 0.002).sum() > 100
        out = d > 0.002
        dv, _ = cKDTree(verts).query(pts[out])
        assert np.all(d[out] <= dv + 1e-9) and np.max(dv - d[out]) < 1.5e-3
        # on the surface (the many-point path, vectorized), the query point along the normal
        assert np.max(np.abs(surface.query(q, point[out], (R, p)).distance)) < 1e-9
        np.testing.assert_allclose(pts, point + normal * d[:, None], atol=1e-9)
        # the same closest points as the many-point path (ties between links aside)
        many = surface.query(q, pts, (R, p))
        np.testing.assert_allclose(d, many.distance, atol=1e-12)
        same = np.concatenate([r.link for r in few]) == many.link
        assert same.mean() > 0.97
        np.testing.assert_allclose(point[same], many.point[same], atol=1e-9)


@pytest.mark.parametrize("kind, size", [("sphere", (0.05, 0.0)), ("capsule", (0.04, 0.08)),
                                        ("cylinder", (0.05, 0.06)), ("box", (0.03, 0.05, 0.07))])
def test_hand_queries_on_each_primitive(lwr4: RobotModel, kind: str, size: tuple[float, ...]) -> None:
    """One primitive, points inside and out, one at a time: |distance| is the nearest of dense
    surface samples, negative exactly inside the solid; the same as the many-point path."""
    rng = np.random.default_rng(6)
    placement = np.eye(4)
    placement[:3, :3] = Rotation.random(random_state=7).as_matrix()
    placement[:3, 3] = [0.1, -0.05, 0.2]
    shape = LinkShape(1, kind, size, placement)
    surface = RobotSurface(lwr4, shapes=[shape])
    frames = (np.tile(np.eye(3), (lwr4.n + 1, 1, 1)), np.zeros((lwr4.n + 1, 3)))
    local = rng.uniform(-0.1, 0.1, (300, 3))
    points = local @ placement[:3, :3].T + placement[:3, 3]
    few = [surface.query(None, x[None], frames) for x in points]
    d = np.array([r.distance[0] for r in few])
    samples = _sample_shape(shape, 0.001) @ placement[:3, :3].T + placement[:3, 3]
    dv, _ = cKDTree(samples).query(points)
    r, h = size[0], size[1]
    if kind == "box":
        inside = np.all(np.abs(local) <= size, axis=1)
    elif kind == "cylinder":
        inside = (np.hypot(local[:, 0], local[:, 1]) <= r) & (np.abs(local[:, 2]) <= h)
    else:
        inside = np.linalg.norm(local - [[0, 0, 1]] * np.clip(local[:, 2:], -h, h), axis=1) <= r
    assert 10 < inside.sum() < 200
    np.testing.assert_array_equal(d < 0, inside)
    assert np.all(np.abs(d) <= dv + 1e-9) and np.max(dv - np.abs(d)) < 1e-3
    point = np.vstack([f.point for f in few])
    np.testing.assert_allclose(points, point + np.vstack([f.normal for f in few]) * d[:, None], atol=1e-9)
    many = surface.query(None, points, frames)
    np.testing.assert_allclose(d, many.distance, atol=1e-12)
    np.testing.assert_allclose(point, many.point, atol=1e-9)


def test_hand_queries_on_meshes_and_boxes_match_coal() -> None:
    """The Panda (link meshes, boxes on the hand): a few points at a time against coal's
    distances to Pinocchio's own collision geometry, and against the many-point path."""
    if example_robot_data() is None:
        pytest.skip("needs the robots extra: pip install example-robot-data")
    robot = RobotModel("panda")
    surface = RobotSurface(robot)
    rng = np.random.default_rng(5)
    q = rng.uniform(-1.0, 1.0, robot.n).clip(robot.lower, robot.upper)
    R, p = robot.link_placements(q)
    points = p[rng.integers(1, robot.n + 1, 120)] + rng.normal(0.0, 0.06, (120, 3))
    few = [surface.query(q, x[None], (R, p)) for x in points]
    d = np.array([r.distance[0] for r in few])
    gdata = pin.GeometryData(robot.geometry_model)
    pin.updateGeometryPlacements(robot.pin, robot.data, robot.geometry_model, gdata, q)
    probe, ref = coal.Sphere(1e-9), np.full(len(points), np.inf)
    for obj, M in zip(robot.geometry_model.geometryObjects, gdata.oMg):
        pose = coal.Transform3s(M.rotation, M.translation)
        for k, x in enumerate(points):
            ref[k] = min(ref[k], coal.distance(probe, coal.Transform3s(np.eye(3), x), obj.geometry, pose,
                                               coal.DistanceRequest(), coal.DistanceResult()))
    outside = d > 1e-3
    assert outside.sum() > 40 and (d < 0).sum() > 10
    np.testing.assert_allclose(d[outside], ref[outside], atol=6e-4)
    many = surface.query(q, points, (R, p))
    np.testing.assert_allclose(d, many.distance, atol=1e-12)
    link = np.array([r.link[0] for r in few])
    assert np.mean(link == many.link) > 0.97 and 7 in link  # the hand's boxes are on link 7
    same = link == many.link
    np.testing.assert_allclose(np.vstack([r.point for r in few])[same], many.point[same], atol=1e-9)
    np.testing.assert_allclose(np.vstack([r.normal for r in few])[same], many.normal[same], atol=1e-9)


def _winding(points: np.ndarray, tris: np.ndarray) -> np.ndarray:
    """Generalized winding numbers (N,) of points (N, 3) for triangles (F, 3, 3): the solid
    angles they subtend over 4 pi (Van Oosterom & Strackee), 1 inside a closed mesh, 0 outside."""
    a, b, c = (tris[None, :, k] - points[:, None] for k in range(3))
    la, lb, lc = (np.linalg.norm(v, axis=2) for v in (a, b, c))
    det = np.einsum("nfi,nfi->nf", a, np.cross(b, c))
    dot = lambda u, v: np.einsum("nfi,nfi->nf", u, v)  # noqa: E731
    return np.arctan2(det, la * lb * lc + dot(a, b) * lc + dot(b, c) * la + dot(c, a) * lb).sum(axis=1) / (2 * np.pi)


def test_mesh_distances_are_negative_exactly_inside() -> None:
    """The Panda's closed link meshes: inside by winding number, whether the closest point is
    on a face, an edge or a vertex, a few points at a time and many."""
    if example_robot_data() is None:
        pytest.skip("needs the robots extra: pip install example-robot-data")
    robot = RobotModel("panda")
    rng = np.random.default_rng(8)
    frames = (np.tile(np.eye(3), (robot.n + 1, 1, 1)), np.zeros((robot.n + 1, 3)))
    for link in range(robot.n):
        surface = RobotSurface(robot, links=[link])
        mesh = surface.meshes[0]
        points = mesh.centre + rng.normal(0.0, 0.5 * mesh.radius, (200, 3))
        inside = _winding(points, mesh.tris) > 0.5
        assert 10 < inside.sum() < 190
        np.testing.assert_array_equal(surface.query(None, points, frames).distance < 0, inside)
        few = np.array([surface.query(None, x[None], frames).distance[0] for x in points[:40]])
        np.testing.assert_array_equal(few < 0, inside[:40])


def test_sphere_and_cylinder_closed_forms(lwr4: RobotModel) -> None:
    q = np.zeros(7)
    surface = RobotSurface(lwr4)
    # straight up arm: link 1 cylinder (r 0.07) around z in 0.11..0.31; point beside it
    res = surface.query(q, [[0.3, 0.0, 0.2]])
    assert res.link[0] == 1
    np.testing.assert_allclose(res.point[0], [0.07, 0.0, 0.2], atol=1e-12)
    assert res.distance[0] == pytest.approx(0.23)
    # above the flange: link 7's cylinder cap at z = 1.178 (r 0.045)
    res = surface.query(q, [[0.01, 0.0, 1.3]])
    assert res.link[0] == 7 and res.distance[0] == pytest.approx(1.3 - 1.178)
    # inside: negative distance
    assert surface.distance(q, [[0.0, 0.0, 0.2]])[0] < 0


def test_localizer_vs_algorithm1(lwr4: RobotModel, dense) -> None:
    _, surface = dense
    fast, alg1 = ContactLocalizer(lwr4), Algorithm1Localizer(lwr4, spacing=0.005)
    rng = np.random.default_rng(2)
    q = rng.uniform(lwr4.lower, lwr4.upper) * 0.5
    _, p = lwr4.link_placements(q)
    # hands 1..4 cm off the surface of links 3..7 along the normal
    seeds = p[rng.integers(3, 8, 60)] + rng.normal(0, 0.05, (60, 3))
    hit = surface.query(q, seeds)
    hands = hit.point + hit.normal * rng.uniform(0.01, 0.04, (60, 1))
    hands = hands[(hit.link >= 3) & (surface.distance(q, hands) > 0.005)]  # outside every link
    assert len(hands) > 20
    gaps = []
    for h in hands:
        a, b = fast.locate(q, h[None]), alg1.locate(q, h[None])
        assert len(a) == 1 and len(b) == 1
        assert a[0].distance <= b[0].distance + 1e-12
        assert b[0].distance - a[0].distance < 0.002  # the mesh is at most its spacing off
        gaps.append(np.linalg.norm(a[0].point - b[0].point))
    # same point within the mesh spacing, except where two surfaces are nearly as close
    # (concave junctions between links: the closest point jumps there)
    assert np.mean(np.array(gaps) < 0.006) >= 0.9


def test_far_hands_and_base_are_no_contact(lwr4: RobotModel) -> None:
    loc = ContactLocalizer(lwr4, max_distance=0.05)
    q = np.zeros(7)
    assert loc.locate(q, [[1.0, 1.0, 1.0]]) == []
    assert loc.locate(q, [[0.1, 0.0, 0.03]]) == []  # next to the fixed base
    assert loc.locate(q, np.zeros((0, 3))) == []


@pytest.mark.parametrize("hands", [[[np.nan, 0, 0]], [[0, 0]], [[[0, 0, 0]]], "abc"])
def test_bad_hands(lwr4: RobotModel, hands) -> None:
    with pytest.raises(InputError):
        ContactLocalizer(lwr4).locate(np.zeros(7), hands)


def test_bad_q(lwr4: RobotModel) -> None:
    with pytest.raises(InputError):
        ContactLocalizer(lwr4).locate(np.zeros(6), [[0, 0, 1]])


@pytest.mark.parametrize("points", [[[np.nan, 0, 0]], [[0, 0, np.inf]] * 20, [[0, 0]], np.zeros((2, 2, 3)), "abc"])
def test_surface_query_rejects_bad_points(lwr4: RobotModel, points) -> None:
    with pytest.raises(InputError, match="query points"):
        RobotSurface(lwr4).query(np.zeros(7), points)


def test_surface_query_rejects_bad_q(lwr4: RobotModel) -> None:
    with pytest.raises(InputError):
        RobotSurface(lwr4).query(np.full(7, np.nan), [[0.0, 0.0, 1.0]])
