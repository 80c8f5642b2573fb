"""Human points near the robot: (a) hand positions from an external tracker, (b) found in
the depth image as the non-robot points close to the robot surface, grouped into up to
two clusters (two hands, or any body parts).

For a cluster found in the depth image, a representative "hand point" is chosen for
contact localization, whose closest robot-surface point is the contact. The points of a
hand nearest the contact are hidden (by the hand itself, or removed with the robot where
the hand is in front of it), so the nearest visible points lie 2-4 cm off and to one side.
A palm is locally spherical: a sphere is fitted to the cluster (algebraic least squares,
one robust refit, then Gauss-Newton on the geometric distances) and its centre is the
representative, as a hand tracker's palm centre would be. Seen from one side through
noisy depth, a free radius and the centre's position along the view ray are nearly
interchangeable (the fit comes out small and too close to the camera); a nominal palm
radius (``palm_radius``, default 4.5 cm) removes that ambiguity and is the default.
When the fit is implausible (free radius outside ``radius_range``), the mean of the
points within ``band`` of the nearest one is used instead. A forearm lying along the robot
joins its palm in one cluster, and its points may be the nearest: in a cluster larger than
one palm neighbourhood, fits are also tried around seeds spread over the cluster (farthest
point sampling) and the most sphere-like one (least RMS residual) is the palm.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from vfsensor._checks import all_finite
from vfsensor.errors import InputError
from vfsensor.perception.localization import check_hands
from vfsensor.perception.surface import RobotSurface

Array = NDArray[np.float64]


def tracked_hands(hands: Any) -> Array:
    """Hand positions (k, 3) [m] from a tracker, with untracked hands (all-NaN rows) dropped.

    A row with some but not all coordinates missing is an error (InputError).
    """
    try:
        arr = np.asarray(hands, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"hand positions must be numeric (k, 3) [m], got {hands!r}") from None
    if arr.ndim == 1 and arr.size % 3 == 0:
        arr = arr.reshape(-1, 3)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise InputError(f"hand positions must have shape (k, 3) [m], got {arr.shape}")
    if all_finite(arr):  # every hand tracked: the common case, checked in one pass
        return arr
    if np.isinf(arr).any():
        raise InputError(f"hand positions rows {np.flatnonzero(np.isinf(arr).any(axis=1)).tolist()} "
                         "are infinite")
    missing = np.isnan(arr)
    partial = missing.any(axis=1) & ~missing.all(axis=1)
    if partial.any():
        raise InputError(f"hand positions rows {np.flatnonzero(partial).tolist()} are partly NaN: "
                         "give all three coordinates, or none for an untracked hand")
    return check_hands(arr[~missing.all(axis=1)])


@dataclass(frozen=True)
class HumanCluster:
    """One group of human points near the robot.

    Attributes:
        points: (N, 3) the cluster's points [m], base frame.
        distance: (N,) their distances to the robot surface [m].
        link: (N,) the link nearest each point.
        representative: (3,) the point used for contact localization [m].
        gap: estimated gap [m] between the human surface and the robot (the fitted palm's
            distance to the surface; without a fit, the nearest points' distance).
    """

    points: Array
    distance: Array
    link: NDArray[np.intp]
    representative: Array
    gap: float


class HumanExtractor:
    """Finds human points near the robot among the non-robot points of a depth image.

    Args:
        surface: the robot's surface.
        max_distance: points farther than this from the robot surface [m] are ignored.
        link_gap: points of one cluster are within this distance of each other [m].
        min_points: smaller clusters are noise.
        max_clusters: at most this many clusters (those nearest the robot) are returned.
        band: the fallback representative averages the points within ``band`` [m] of the nearest.
        radius_range: plausible radii [m] of the freely fitted sphere.
        palm_radius: nominal palm radius [m] for the fit, or None to fit the radius too.
        multi_seed: in clusters larger than a palm, pick the most sphere-like of fits spread
            over the cluster (else only the fit around the point nearest the robot).
    """

    def __init__(self, surface: RobotSurface, max_distance: float = 0.08, link_gap: float = 0.03,
                 min_points: int = 15, max_clusters: int = 2, band: float = 0.01,
                 radius_range: tuple[float, float] = (0.02, 0.15), palm_radius: float | None = 0.045,
                 multi_seed: bool = True) -> None:
        if not (max_distance > 0 and link_gap > 0 and min_points >= 1 and max_clusters >= 1 and band >= 0):
            raise InputError("human extraction needs max_distance, link_gap > 0, min_points, max_clusters >= 1, "
                             "band >= 0")
        self.surface, self.max_distance, self.link_gap = surface, max_distance, link_gap
        self.min_points, self.max_clusters, self.band = min_points, max_clusters, band
        self.radius_range, self.palm_radius = radius_range, palm_radius
        self.multi_seed = multi_seed

    def extract(self, points: Array, placements: tuple[Array, Array], count: int | None = None) -> list[HumanCluster]:
        """Clusters of the candidate (non-robot) points (N, 3) [m] near the robot at the placements.

        Returns the ``count`` (default ``max_clusters``) clusters nearest the robot, nearest first.
        """
        count = self.max_clusters if count is None else count
        if len(points) == 0:
            return []
        res = self.surface.query(None, points, placements, reach=self.max_distance)
        # contacts with the fixed base (and the floor around it) do not matter: drop them
        near = (res.distance < self.max_distance) & (res.link >= 1)
        if near.sum() < self.min_points:
            return []
        pts, dist, link = points[near], res.distance[near], res.link[near]
        pairs = cKDTree(pts).query_pairs(self.link_gap, output_type="ndarray")
        # the pairs as CSR rows directly (a COO matrix's conversion costs five times the components)
        rows = np.argsort(pairs[:, 0])
        indptr = np.zeros(len(pts) + 1, dtype=np.intp)
        np.cumsum(np.bincount(pairs[:, 0], minlength=len(pts)), out=indptr[1:])
        graph = csr_matrix((np.ones(len(pairs)), pairs[rows, 1], indptr), shape=(len(pts), len(pts)))
        count, labels = connected_components(graph, directed=False)
        sizes = np.bincount(labels, minlength=count)
        big = [c for c in range(count) if sizes[c] >= self.min_points]
        # robust nearest distance of each cluster: noisy depths scatter both ways
        closest = {c: float(np.percentile(dist[labels == c], 2.0)) for c in big}
        # the clusters nearest the robot are the touching ones (not, e.g., an arm passing by)
        order = sorted(big, key=lambda c: closest[c])[:count]
        out = []
        for c in order:
            sel = labels == c
            d = dist[sel]
            lo = closest[c]
            # fit the palm where the cluster is nearest the robot, not the arm behind it
            P = pts[sel]
            nearest = int(np.argmin(np.abs(d - lo)))
            scale = self.palm_radius if self.palm_radius is not None else self.radius_range[1] / 2
            fit = self.fit_centre(P[np.linalg.norm(P - P[nearest], axis=1) <= 2.5 * scale])
            if self.multi_seed:
                fit = self._best_palm(P, nearest, 2.5 * scale, fit)
            if fit is None:
                rep, gap = pts[sel][d <= lo + self.band].mean(axis=0), float(lo)
            else:
                rep = fit[0]
                gap = float(self.surface.query(None, rep, placements).distance[0]) - fit[1]
            out.append(HumanCluster(pts[sel], d, link[sel], rep, gap))
        return out

    def _best_palm(self, P: Array, nearest: int, reach: float,
                   fit: tuple[Array, float] | None) -> tuple[Array, float] | None:
        """In a cluster larger than one palm (a palm and its forearm lying along the robot),
        the most sphere-like of the fits around seeds spread over the cluster."""
        d_seed = np.linalg.norm(P - P[nearest], axis=1)
        if (d_seed > reach).sum() < self.min_points:
            return fit
        best, best_rms = fit, self._rms(P, d_seed <= reach, fit)
        for _ in range(12):
            if d_seed.max() < reach / 2:
                break
            s = int(np.argmax(d_seed))
            d_s = np.linalg.norm(P - P[s], axis=1)
            local = d_s <= reach
            f = self.fit_centre(P[local])
            r = self._rms(P, local, f)
            if r < best_rms:
                best, best_rms = f, r
            d_seed = np.minimum(d_seed, d_s)
        return best

    @staticmethod
    def _rms(P: Array, local: NDArray[np.bool_], fit: tuple[Array, float] | None) -> float:
        """RMS distance [m] of the local points to the fitted sphere (inf without a fit)."""
        if fit is None:
            return np.inf
        return float(np.sqrt(np.mean((np.linalg.norm(P[local] - fit[0], axis=1) - fit[1]) ** 2)))

    def fit_centre(self, points: Array) -> tuple[Array, float] | None:
        """Centre (3,) and radius [m] of a sphere fitted to ``points`` (N, 3), or None if implausible."""
        if len(points) < 10:
            return None
        centre, radius = _sphere_fit(points)
        residual = np.abs(np.linalg.norm(points - centre, axis=1) - radius)
        scale = np.median(residual) / 0.6745 + 1e-6
        keep = residual < 2.5 * scale  # one robust refit without outliers
        if keep.sum() >= 10:
            points = points[keep]
            centre, radius = _sphere_fit(points)
        lo, hi = self.radius_range
        if not lo <= radius <= hi:
            return None
        return _geometric_fit(points, centre, radius, self.palm_radius)


def _geometric_fit(points: Array, centre: Array, radius: float, fixed: float | None,
                   steps: int = 10) -> tuple[Array, float]:
    """Gauss-Newton on the distances |p - c| - r, r fixed to ``fixed`` when given; returns (c, r)."""
    r = radius if fixed is None else fixed
    for _ in range(steps):
        v = points - centre
        dist = np.sqrt(np.einsum("ij,ij->i", v, v))
        u = v / np.maximum(dist, 1e-9)[:, None]
        J = -u if fixed is not None else np.column_stack([-u, -np.ones(len(points))])
        try:  # the normal equations: J has unit rows, well conditioned unless the points are collinear
            step = np.linalg.solve(J.T @ J, J.T @ (r - dist))
        except np.linalg.LinAlgError:
            step, *_ = np.linalg.lstsq(J, r - dist, rcond=None)
        centre = centre + step[:3]
        if fixed is None:
            r += float(step[3])
        if np.linalg.norm(step[:3]) < 1e-6:
            break
    return centre, r


def _sphere_fit(points: Array) -> tuple[Array, float]:
    """Algebraic least-squares sphere: |p|^2 = 2 c.p + k, radius^2 = k + |c|^2."""
    A = np.column_stack([2.0 * points, np.ones(len(points))])
    b = np.einsum("ij,ij->i", points, points)
    x, *_ = np.linalg.lstsq(A, b, rcond=None)
    centre = x[:3]
    return centre, float(np.sqrt(max(x[3] + centre @ centre, 0.0)))
