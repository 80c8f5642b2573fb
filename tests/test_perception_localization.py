"""Exact closest points on the collision primitives, against brute force on dense sampled
surfaces (independent), and the paper's Algorithm 1 reference."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from vfsensor.errors import InputError
from vfsensor.model import RobotModel
from vfsensor.perception.localization import Algorithm1Localizer, ContactLocalizer
from vfsensor.perception.surface import RobotSurface, sample_surface


@pytest.fixture(scope="module")
def dense(lwr4: RobotModel) -> tuple[list[np.ndarray], RobotSurface]:
    meshes, _ = sample_surface(lwr4, 0.002)
    return meshes, RobotSurface(lwr4)


def test_closest_points_match_dense_brute_force(lwr4: RobotModel, dense) -> None:
    meshes, surface = dense
    rng = np.random.default_rng(1)
    for _ in range(3):
        q = rng.uniform(lwr4.lower, lwr4.upper) * 0.8
        R, p = lwr4.link_placements(q)
        verts = np.vstack([m @ R[i].T + p[i] for i, m in enumerate(meshes)])
        pts = p[rng.integers(1, 8, 500)] + rng.normal(0, 0.12, (500, 3))
        res = surface.query(q, pts)
        out = res.distance > 0.002
        dv, _ = cKDTree(verts).query(pts[out])
        # exact distance never above the nearest sampled vertex, and within the sampling gap
        assert np.all(res.distance[out] <= dv + 1e-9)
        assert np.max(dv - res.distance[out]) < 1.5e-3
        # the closest point lies on the surface, and along the normal
        assert np.max(np.abs(surface.distance(q, res.point[out]))) < 1e-9
        np.testing.assert_allclose(pts[out], res.point[out] + res.normal[out] * res.distance[out, None], atol=1e-9)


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
