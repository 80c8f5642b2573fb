"""Camera-free contact localization: where on the robot a force must act to give r.

Without a camera the residual alone says where the contact is. A pure force F at a point c
of link i gives r = J_c^T F (eq. (9)); a candidate point is scored, as the contact particle
filter scores its particles (Manuelli & Tedrake 2016), by the best force that is physically
possible there, one inside the friction cone pushing *into* the surface:

    cost_k(c) = min_{F in K(c)} || W (r_k - J_c(q_k)^T F) ||^2,   W = diag(1 / sigma_j),

whitened by the residual noise so that costs are chi-square numbers. The cone removes the
exit point of a line of action (the force there would pull) and most points of other links.

Over a contact the point is fixed on its link while the arm moves and the force changes, so
the evidence of every tick adds up: the localizer keeps a sliding window of ticks (one every
``stride`` calls) and scores each candidate by its mean cost over the window, each tick with
its own force. One tick pins a point only where the residual has 5 or more informative
joints (3 force + 2 surface unknowns); over the motion, points that fit one configuration
but not the next drop out, which pins contacts on proximal links too. On a moving arm r is
tau_ext through the observer's first-order filter, so it trails J^T F by about dr/dt / K_I:
with ``lag`` = 1 / K_I each tick counts that as noise of its joints (``_tick``).

Why a sliding-window least squares rather than a particle filter: every candidate keeps
its exact score over the window (no resampling noise, no particle depletion), the set of
points that fit within the noise is read off directly (the reported ``spread``), and the
cost is bounded and deterministic: one new tick costs one vectorized pass over the coarse
candidates plus the fine points around the best few.

Each tick's algebra is per link, not per candidate: with the link's whitened 6 x n
Jacobian J_i, G_i = J_i W^2 J_i^T (6 x 6) and g_i = J_i W^2 r are formed once, and a
candidate at lever l from the link origin only needs B = [I; S(l)] (its force's wrench at
the origin): H = B^T G_i B, b = B^T g_i, F = H^-1 b, cost = r^T W^2 r - b^T F. H is
quadratic in l: its 6 entries are phi(l) @ P_i, phi the 10 quadratic features of the point,
so a link's candidates at all the window's ticks are one matrix product; H and b are then
turned into the point's own frame (inward normal, two tangents), where the cone is
|F_t| <= mu F_n. When F is outside the cone the optimum lies on the cone's boundary, a union
of rays s d(phi), s >= 0, each with the closed form s = d.b / d^T H d: the best of ``rays``
directions is taken.

Search: coarse candidates (``spacing``) over the links the isolation allows, then the fine
samples (``fine_spacing``) around the best coarse one of each link and the best distinct
others (a link with few informative joints fits along a set thinner than the coarse
spacing: none of its coarse candidates ranks high, its best must be searched), then a
continuous pattern search in the tangent plane (sub-millimetre steps) from the best of
them and from where the newest tick's line of action enters its link (``_lines``, the line
that fits the window best: on a link with 5 or more informative joints one tick pins the
point, and its basin is then narrower than the fine spacing, a millimetre of lever costing
tens of chi-square units, so the samples around it score badly and the best of them was
often elsewhere); all samples with their frames and features, and neighbour lists, are
precomputed in link frames at construction (meshes are sampled at the same spacings as
primitives). The points that fit are every evaluated point whose mean cost is within a
chi-square(2) 99 % margin of the best (scaled by the best's reduced misfit when that exceeds
1: a moving arm's model and lag errors). The reported point is the evaluated point nearest
the centre of those within ``CENTRE_RADIUS`` of the best, each weighted by the area it
stands for and its likelihood exp(-(cost - best) / 2 s), s the best's reduced chi-square (the
noise the fit shows, which the stated noise may overstate): where the point is pinned that is
the best itself; where a patch of the surface fits, the noise and the model's errors move the
best fit about within it, and its centre is nearer the truth on average (the estimate of
least expected error; a farther patch that fits too is another explanation, which the
spread reports). The ``spread`` is the distance from the reported point to the farthest
point that fits (a coarse point counting half the coarse spacing more, the patch it stands
for): honest about a line of action that one tick cannot pin, small once the point is pinned.

Two contacts, when the best point's misfit is far beyond the noise (``PAIR_MISFIT``): with one point's
force eliminated (r and J^T projected on the complement of its J^T, the Schur complement of
the two-point least squares), the other point is searched as a single one; the two are
alternated once, from the best single point, from the previous pair and from the best coarse
point of the detector's link (a pair on the wrong links can fit the window nearly as well:
started from the best single point alone, the search settled on one in 2 of 10 seeded cases).

Real time: the work of a new tick (its coarse scores, the search, the pair) is a generator
of steps of at most STEP work units (one candidate scored at one tick, plus a per-batch
overhead and the bookkeeping between batches, each counted at what it costs), and a call
runs steps while its ``budget`` lasts (about 0.2-0.4 ms of work on one core), so that
no call does more; a call that builds a tick runs no step after it, but a contact's first,
which runs one (TICK_UNITS + STEP in all) to answer at once with the best of the coarse
candidates scored so far (a provisional point, with a spread as wide as the best few of them
and the spacing of what was scored), and the search goes on over the next calls. A tick
that arrives while the previous one's search is still running waits for it (a newer one
replaces it). Other calls only re-evaluate the force at the located point. A call with
``answer=False`` (the sensor's, while the detector confirms a contact) gathers evidence and
searches without forcing a step, so the contact's first call finds an answer under way.
"""

from __future__ import annotations

import math
from collections.abc import Generator, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree
from scipy.spatial.distance import cdist

from vfsensor._checks import positive, scalar, vector
from vfsensor.errors import InputError
from vfsensor.estimation import _jacobian_t
from vfsensor.model import ModelState, RobotModel
from vfsensor.perception.surface import surface_samples

Array = NDArray[np.float64]
CONSISTENT = 9.21  # chi-square 99 % quantile with 2 degrees of freedom (a point on a surface)
EXPLAINED_SIGMAS = 4.0  # a misfit within dof + 4 sqrt(2 dof) (chi-square units) is noise
SEEDS = 3  # distinct coarse candidates refined at the fine spacing, besides the best of each link
ENTRY = 0.3  # cosine of the angle between the force and a point's inward normal, at least, for a line's entry
SEED_DISTANCE = 0.03  # [m] seeds of one link closer than this are one place
NEIGHBOURHOOD = 1.2  # fine samples within this many coarse spacings of a coarse one are its neighbours
CENTRE_RADIUS = 0.1  # [m] the points that fit within this of the best make the reported point's centre
PAIR_GAIN = 0.25  # two points must explain r this much better than one (they have 5 more unknowns)
# A second contact is searched only when one point's misfit exceeds this many times what noise
# explains: on a moving arm, model and observer-lag errors leave one true contact a misfit of
# 1-3 times that, which two points (10 unknowns a tick) always "explain"; two true contacts
# leave one point 100 times or more.
PAIR_MISFIT = 5.0
REFINE_TICKS = 6  # ticks of the window the continuous refinement is scored on
PAIR_TICKS = 8  # ticks of the window a pair is scored on
PAIR_PERIOD = 4  # a pair found is searched again every this many new ticks
PAIR_COARSE_TICKS = 1  # newest ticks the coarse search for a second contact scores
REGULARIZATION = 1e-9  # of H, relative to its trace: above the rounding of the features
# Real time. Work is counted in units of one candidate point scored at one tick in a batch
# (about 0.3 us on one core), plus OVERHEAD for each batch (what numpy's per-call costs
# amount to: a batch's fixed cost is worth hundreds of candidates),
# TICK_UNITS for building a tick and BOOKKEEPING for each of the search's other steps (seeds,
# the spread, a provisional answer: measured at 50-250 us); the search is cut into steps of
# at most STEP units, and a call of ``update`` runs steps while BUDGET allows, so that no
# call does more (a contact's first runs one step after its tick whatever: it answers).
STEP = 500
BUDGET = 600
OVERHEAD = 200
TICK_UNITS = 300  # (Pinocchio's Jacobians and frames of every link, and their features: 0.1-0.2 ms)
BOOKKEEPING = 400
PROVISIONAL_UNITS = 200
PROVISIONAL = 0.03  # share of the coarse candidates scored that a contact's first answer's spread covers
# H's entries (00, 11, 22, 01, 02, 12) = (a, d, f, p, q, e); the adjugate's, in the same order,
# are d f - e e, a f - q q, a d - p p, q e - p f, p e - q d, p q - a e: these products
_COFACTOR = (np.array([1, 5, 0, 4, 0, 3, 4, 3, 3, 4, 3, 0]), np.array([2, 5, 2, 4, 1, 3, 5, 2, 5, 1, 4, 5]))
_FULL = np.array([[0, 3, 4], [3, 1, 5], [4, 5, 2]])  # the 3 x 3 from the 6 entries
_DIAGONAL = np.array([1.0, 1, 1, 0, 0, 0])[:, None]
# the continuous refinement's grids in units of their step, (u, v) along the tangents t1, t2: 5 x 5, 3 x 3
_GRIDS = tuple(np.stack(np.meshgrid(np.arange(-h, h + 1.0), np.arange(-h, h + 1.0)), axis=-1).reshape(-1, 2)
               for h in (2, 1))
_DONE = object()  # what next() gives when a search has no step left
_SYM = ([0, 1, 2, 0, 0, 1], [0, 1, 2, 1, 2, 2])  # the 6 entries (00, 11, 22, 01, 02, 12) of a symmetric 3 x 3


@dataclass(frozen=True)
class ResidualContact:
    """One contact located from the residual alone.

    Attributes:
        link: touched link (1-based).
        point: (3,) contact point [m], base frame.
        spread: radius [m] of the set of surface points that explain the residual as well
            within the noise (the distance from ``point`` to the farthest of them): the
            truth lies within it. A few mm when pinned, centimetres along an ambiguity;
            while the search of a contact's first tick is under way, also the spacing of
            the candidates scored so far.
        force: (3,) the best force [N] inside the friction cone at ``point``, this tick.
        fit: RMS misfit |r - J^T F| [Nm] over the window (whitened misfit times the mean
            residual std), of all reported contacts together.
        explained: whether the reported contacts, or points within their spread, explain the
            residual within the noise.
    """

    link: int
    point: Array
    spread: float
    force: Array
    fit: float
    explained: bool


@dataclass
class _Tick:
    """One tick of evidence, per link i >= first in link i's own frame: H(c) = phi(c) @ P_i
    (the 3 x 3 normal matrix of a point c, its 6 entries ``_SYM``, from the point's quadratic
    features phi), and b(c) = B(c)^T g_i (g = [g_v; g_w]); the link frames; the whitened link
    Jacobians for pairs; the links' normal matrices G_i for the lines of action."""

    first: int
    P: Array  # (n + 1, 60): (10 features x 6 entries), flattened
    g: Array  # (n + 1, 6)
    rr: float  # r^T W^2 r
    R: Array  # (n + 1, 3, 3)
    o: Array  # (n + 1, 3)
    Jw: Array = field(repr=False)  # (n + 1, 6, n): whitened link Jacobians, base frame
    r: Array = field(repr=False)  # (n,) whitened residual
    G: Array = field(repr=False)  # (n + 1, 6, 6): J_i W^2 J_i^T, link frames (g = J_i W^2 r)
    isolated: int = 0  # the detector's isolated link


def _frames(inward: Array) -> Array:
    """(M, 3, 3) point frames, rows (inward normal, t1, t2), from (M, 3) inward unit normals."""
    helper = np.where(np.abs(inward[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    t1 = np.cross(inward, helper)
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    return np.stack([inward, t1, np.cross(inward, t1)], axis=1)


class _Points:
    """Candidate points in link frames (sorted by link), with their frames (inward normal and
    tangents: the friction cone's axes) and the features that turn a tick into the point's
    normal matrix and b in its own frame: phi (quadratic features of the point: the link-frame
    matrix is phi @ P), O (its rotation into the point frame) and Y (b = Y @ g), views of one
    (M, 64) array ``features`` (a subset is one gather)."""

    def __init__(self, link: Any, local: Any, frame: Any, features: Array | None = None) -> None:
        self.link, self.local, self.frame = np.asarray(link, dtype=np.intp), np.asarray(local, float), frame
        if features is None:
            order = np.argsort(self.link, kind="stable")
            self.link, self.local, self.frame = self.link[order], self.local[order], np.asarray(frame, float)[order]
            phi = _quadratic(self.local, np.empty((len(self.local), 10)))
            a, c = self.frame[:, _SYM[0]], self.frame[:, _SYM[1]]  # (M, 6, 3): the pairs of frame rows
            i, j = _SYM
            # r_a^T S r_c for a symmetric S given by its 6 entries: diagonal once, off-diagonal twice
            O = a[:, :, i] * c[:, :, j] + np.where(np.array(i) != np.array(j), a[:, :, j] * c[:, :, i], 0.0)
            # b = g_v + g_w x c, so r_a . b = [r_a, c x r_a] . g
            Y = np.concatenate([self.frame, np.cross(self.local[:, None, :], self.frame)], axis=2)
            features = _pack(phi, O, Y)
        self.features = features
        self.phi, self.O, self.Y = _unpack(features)
        self._spans: dict[int, slice] | None = None

    @property
    def spans(self) -> dict[int, slice]:
        """{link: its slice of the points} (made on first use: most subsets never need it)."""
        if self._spans is None:
            edges = np.flatnonzero(np.diff(self.link)) + 1
            starts, stops = np.r_[0, edges], np.r_[edges, len(self.link)]
            self._spans = {int(self.link[a]): slice(int(a), int(b)) for a, b in zip(starts, stops) if b > a}
        return self._spans

    @property
    def inward(self) -> Array:
        return self.frame[:, 0]

    def moved(self, offsets: Array) -> _Points:
        """Copies of the first point moved by (m, 3) link-frame offsets, keeping its frame."""
        m = len(offsets)
        local = self.local[0] + offsets
        features = np.empty((m, 64))  # as _pack lays them out, written in place
        _quadratic(local, features[:, :10])
        features[:, 10:46] = self.features[0, 10:46]  # O: the frame's
        Y = features[:, 46:].reshape(m, 3, 6)  # (a view)
        Y[:, :, :3] = self.frame[0]
        # the lever block, row a: (c x r_a)^T = (S(c) r_a)^T = -r_a^T S(c) = -sum_k c_k (frame @ E_k)[a]
        Y[:, :, 3:] = (local @ -(self.frame[0] @ _E).reshape(3, 9)).reshape(m, 3, 3)
        return _Points(np.repeat(self.link[:1], m), local, np.broadcast_to(self.frame[:1], (m, 3, 3)), features)

    @staticmethod
    def concat(parts: list[_Points]) -> _Points:
        """The points of ``parts`` one after the other (sorted by link if they are)."""
        return _Points(np.concatenate([p.link for p in parts]), np.concatenate([p.local for p in parts]),
                       np.concatenate([p.frame for p in parts]), np.concatenate([p.features for p in parts]))

    def take(self, idx: Any) -> _Points:
        """A subset (indices in increasing order keep it sorted by link)."""
        idx = np.asarray(idx, dtype=np.intp)
        return _Points(self.link[idx], self.local[idx], self.frame[idx], self.features[idx])


def _quadratic(local: Array, out: Array) -> Array:
    """phi (M, 10), written into ``out``: the quadratic features (1, x, y, z, x x, y y, z z,
    x y, x z, y z) of (M, 3) points."""
    out[:, 0], out[:, 1:4] = 1.0, local
    np.multiply(local[:, _SYM[0]], local[:, _SYM[1]], out=out[:, 4:])
    return out


def _pack(phi: Array, O: Array, Y: Array) -> Array:
    """(M, 64) features from phi (M, 10), O (M, 6, 6) and Y (M, 3, 6)."""
    out = np.empty((len(phi), 64))
    out[:, :10], out[:, 10:46], out[:, 46:] = phi, O.reshape(-1, 36), Y.reshape(-1, 18)
    return out


def _unpack(features: Array) -> tuple[Array, Array, Array]:
    """Views phi (M, 10), O (M, 6, 6), Y (M, 3, 6) of (M, 64) features."""
    return features[:, :10], features[:, 10:46].reshape(-1, 6, 6), features[:, 46:].reshape(-1, 3, 6)


_E = np.array([[[0.0, 0, 0], [0, 0, -1], [0, 1, 0]], [[0, 0, 1], [0, 0, 0], [-1, 0, 0]],
               [[0, -1, 0], [1, 0, 0], [0, 0, 0]]])  # S(e_a): S(c) = sum_a c_a E_a


def _normal_features(G: Array) -> Array:
    """P (L, 10, 9) with H(c) = B^T G B = phi(c) @ P, B = [I; S(c)], for G (L, 6, 6)."""
    A, Bm, C = G[:, :3, :3], G[:, :3, 3:], G[:, 3:, 3:]
    BE = np.einsum("lij,ajk->laik", Bm, _E)
    linear = BE + BE.transpose(0, 1, 3, 2)
    ECE = np.einsum("aji,ljk,bkm->labim", _E, C, _E, optimize=True)  # E_a^T C E_b
    quad = [ECE[:, 0, 0], ECE[:, 1, 1], ECE[:, 2, 2], ECE[:, 0, 1] + ECE[:, 1, 0],
            ECE[:, 0, 2] + ECE[:, 2, 0], ECE[:, 1, 2] + ECE[:, 2, 1]]
    return np.concatenate([A[:, None], linear, np.stack(quad, axis=1)], axis=1).reshape(len(G), 10, 9)


# the same map, linear in G, as one (36, 60) matrix: a tick's features cost one product
_FEATURES = _normal_features(np.eye(36).reshape(36, 6, 6))[:, :, [3 * i + j for i, j in zip(*_SYM)]].reshape(36, 60)


def _skew_b(lever: Array) -> Array:
    """B = [I; S(l)] (M, 6, 3): a force's wrench about the link origin, for levers (M, 3)."""
    M = len(lever)
    B = np.zeros((M, 6, 3))
    B[:, 0, 0] = B[:, 1, 1] = B[:, 2, 2] = 1.0
    x, y, z = lever[:, 0], lever[:, 1], lever[:, 2]
    B[:, 3, 1], B[:, 3, 2] = -z, y
    B[:, 4, 0], B[:, 4, 2] = z, -x
    B[:, 5, 0], B[:, 5, 1] = -y, x
    return B


def _cone_fit(H: Array, b: Array, rr: Any, friction: float, edges: Array, den: Array) -> Array:
    """min_F rr - 2 b.F + F^T H F over the friction cone, per candidate, in the point's frame
    (inward normal, t1, t2), where the cone is |F_t| <= mu F_n.

    Args:
        H: (6, N) entries (00, 11, 22, 01, 02, 12) of the symmetric normal matrices;
        b: (3, N); rr: r^T W^2 r, scalar or (N,); friction: mu;
        edges: (K, 3) the cone's boundary rays d_k = (1, mu cos phi_k, mu sin phi_k);
        den: (K, 6) d_k^T H d_k as a linear map of H's entries (``_ray_forms``).

    Returns:
        cost (N,) (chi-square units).
    """
    # a hair of regularization, so that points with fewer than 3 informative joints solve too
    Hr = H + (REGULARIZATION * H[:3].sum(axis=0) + 1e-300) * _DIAGONAL
    X = Hr[_COFACTOR[0]] * Hr[_COFACTOR[1]]
    cof = X[0::2] - X[1::2]  # the adjugate's 6 entries, in H's order
    det = (Hr[_FULL[0]] * cof[_FULL[0]]).sum(axis=0)
    det = np.where(np.abs(det) > 1e-300, det, np.inf)  # no information at all: F = 0
    F = (cof[_FULL] * b[None]).sum(axis=1) / det
    cost = rr - (b * F).sum(axis=0)
    out = np.hypot(F[1], F[2]) > friction * F[0] + 1e-9 * np.abs(F).sum(axis=0)
    if out.any():  # the best on the cone's boundary: the best ray s d_k, s = d.b / d^T H d
        gain = np.square(np.maximum(edges @ b, 0.0)) / (den @ Hr)  # (K, N)
        cost = np.where(out, rr - gain.max(axis=0), cost)
    return np.maximum(cost, 0.0)


def _ray_forms(edges: Array) -> Array:
    """(K, 6): d^T H d = row . (H00, H11, H22, H01, H02, H12) for the rays d = (1, c, s)."""
    c, s = edges[:, 1], edges[:, 2]
    return np.column_stack([np.ones_like(c), c * c, s * s, 2 * c, 2 * s, 2 * c * s])


def _make_tick(first: int, Jw: Array, rw: Array, R: Array, o: Array) -> _Tick:
    """A tick from whitened link Jacobians (n + 1, 6, n) and residual (n,), base frame."""
    L, n = len(R), Jw.shape[2]
    local = (R.transpose(0, 2, 1)[:, None] @ Jw.reshape(L, 2, 3, n)).reshape(L, 6, n)  # link frames
    G = local @ local.transpose(0, 2, 1)
    return _Tick(first, G.reshape(len(G), 36) @ _FEATURES, local @ rw, float(rw @ rw), R, o, Jw, rw, G)


def _deflated(tick: _Tick, link: int, local: Array, first: int = 1) -> _Tick:
    """The tick with a first contact's force eliminated: residual and Jacobians projected on
    the complement of its J^T's columns (the two-contact least squares, by its Schur
    complement), so that a second point is searched as a single one."""
    A = tick.Jw[link].T @ _skew_b((tick.R[link] @ local)[None])[0]  # (n, 3) whitened J_1^T
    Q, _ = np.linalg.qr(A)
    P = np.eye(len(A)) - Q @ Q.T
    return _make_tick(first, tick.Jw @ P, P @ tick.r, tick.R, tick.o)


def _lines(tick: _Tick, links: NDArray[np.intp], rank_tol: float = 1e-9) -> list[tuple[int, Array, Array]]:
    """The lines of action that explain a tick's residual on ``links`` (those moved by 5 or
    more joints; the ones >= the tick's first are used): the least-norm wrench w = (F, m)
    about the link origin fitting g = G w (G, g in the link frame), plus the multiple a of
    G's least-observed eigenvector v (null on a 5-joint link) that makes it a pure force,
    F.m = 0 (the roots of a quadratic in a; where it has none, the a of the least |F.m|).
    Noise-free, one of them is the true line; with noise, moving along v is the cheapest
    correction (the residual barely sees it).

    Returns:
        (link, p0 (3,) [m], unit direction d (3,) of F), link frame: the lines p0 + s d,
        p0 the foot of the perpendicular from the link origin (p0 . d = 0).
    """
    links = links[links >= tick.first]
    if not len(links):
        return []
    lam, V = np.linalg.eigh(tick.G[links])  # ascending
    informative = lam > rank_tol * lam[:, -1:]
    y = np.where(informative, (tick.g[links, None, :] @ V)[:, 0] / np.where(informative, lam, 1.0), 0.0)
    w0 = (V @ y[:, :, None])[:, :, 0]
    out = []
    # per link in floats: a handful of scalars each (NumPy's per-call cost would be most of it)
    for i, w, v, rank in zip(links.tolist(), w0.tolist(), V[:, :, 0].tolist(), informative.sum(axis=1).tolist()):
        if rank < 5:
            continue
        # F(a).m(a) = a2 a^2 + a1 a + a0 for w + a v
        a2 = v[0] * v[3] + v[1] * v[4] + v[2] * v[5]
        a1 = w[0] * v[3] + w[1] * v[4] + w[2] * v[5] + v[0] * w[3] + v[1] * w[4] + v[2] * w[5]
        a0 = w[0] * w[3] + w[1] * w[4] + w[2] * w[5]
        disc = a1 * a1 - 4 * a2 * a0
        if disc >= 0:  # without cancellation (a2 is ~0 when v is itself a pure force: a far root)
            q = -0.5 * (a1 + math.copysign(math.sqrt(disc), a1))
            roots = [a0 / q if q else 0.0] + ([q / a2] if a2 else [])
        else:  # (then a2 != 0)
            roots = [-a1 / (2 * a2)]
        for a in roots:
            fx, fy, fz = w[0] + a * v[0], w[1] + a * v[1], w[2] + a * v[2]
            mx, my, mz = w[3] + a * v[3], w[4] + a * v[4], w[5] + a * v[5]
            f2 = fx * fx + fy * fy + fz * fz
            if f2 > 0 and math.isfinite(f2):
                f = math.sqrt(f2)
                out.append((i, np.array([fy * mz - fz * my, fz * mx - fx * mz, fx * my - fy * mx]) / f2,
                            np.array([fx / f, fy / f, fz / f])))
    return out


def _unique(idx: NDArray[np.intp]) -> NDArray[np.intp]:
    """np.unique of an index array by a sort (a tenth of its time on a thousand indices)."""
    idx = np.sort(idx)
    return idx[np.concatenate(([True], idx[1:] != idx[:-1]))]


def _stack(ticks: list[_Tick]) -> tuple[Array, ...]:
    """(P (T, n + 1, 60), g (T, n + 1, 6), rr (T,), first (T,)) of ticks."""
    return (np.array([t.P for t in ticks]), np.array([t.g for t in ticks]), np.array([t.rr for t in ticks]),
            np.array([t.first for t in ticks]))


class ResidualLocalizer:
    """Contact points and forces from the residual alone, accumulated over the contact.

    Everything the search needs (coarse and fine surface samples with their frames,
    neighbour lists) is built here; no call of ``update`` does more than ``budget`` units of
    work, but a contact's first, which builds its tick and runs one step (at most
    TICK_UNITS + STEP) to answer at once.

    Args:
        robot: bundled name, URDF path or RobotModel.
        residual_std: standard deviation [Nm] of the residual noise, scalar or (n,) (the
            tare's): it whitens the costs and sets what "explains r within the noise" means.
        friction: friction coefficient mu of the contact (cone half-angle atan mu).
        spacing: coarse candidate spacing [m] (the global search).
        fine_spacing: fine sample spacing [m] (the local search).
        max_contacts: 1, or 2 to try two points when one does not explain r.
        window: ticks of evidence kept (sliding window).
        stride: one tick of evidence every ``stride`` calls of ``update`` (1 kHz control:
            every 20 ms by default, a window of 0.64 s; consecutive ticks carry nearly the same information).
        rays: cone boundary directions tried when the best force lies outside the cone.
        slack: links proximal to the isolated one searched too (model error on a moving arm
            can make a distal joint look loaded, so the isolation can be up to three links
            too far: of the benchmark's 120 pushes on moving arms with realistic noise, 15
            were isolated 2 links too far, 11 three and 5 four).
        force_scale: prior standard deviation [N] of each force component of the reported
            forces (as ``estimate_forces``' ``method="map"``), so that a point that fits
            badly does not report an unbounded force.
        lag: the residual's time constant 1/K_I [s] (the observer's), scalar or (n,), or
            None. On a moving arm r trails tau_ext by about dr/dt / K_I, which no point
            explains; with the time of each call (``update``'s ``t``) it is counted as noise
            of each tick: the change of r since the last tick times lag / dt, less what the
            noise alone gives.
        budget: work units (one candidate scored at one tick, plus OVERHEAD per batch) per
            call of ``update``, at least ``STEP``: the real-time bound (the default, about
            0.2-0.4 ms on one core). None: each tick's whole search within the call that adds it
            (offline, or to test the search itself).
    """

    def __init__(self, robot: str | RobotModel, residual_std: Any = 0.05, friction: float = 0.5,
                 spacing: float = 0.02, fine_spacing: float = 0.004, max_contacts: int = 2,
                 window: int = 32, stride: int = 20, rays: int = 12, slack: int = 3,
                 force_scale: float = 50.0, lag: Any = None, budget: int | None = BUDGET) -> None:
        self.robot = RobotModel.load(robot)
        n = self.robot.n
        self.set_noise(residual_std)
        self.friction = scalar(friction, "friction", 0.0)
        spacing = scalar(spacing, "spacing [m]", 0.0, strict=True)
        fine_spacing = scalar(fine_spacing, "fine_spacing [m]", 0.0, strict=True)
        if max_contacts not in (1, 2):
            raise InputError(f"max_contacts must be 1 or 2, got {max_contacts!r}")
        for name, value in (("window", window), ("stride", stride), ("rays", rays)):
            if not isinstance(value, (int, np.integer)) or value < 1:
                raise InputError(f"{name} must be an integer >= 1, got {value!r}")
        self.max_contacts, self.window, self.stride = max_contacts, int(window), int(stride)
        if not isinstance(slack, (int, np.integer)) or slack < 0:
            raise InputError(f"slack must be an integer >= 0, got {slack!r}")
        if budget is not None and (not isinstance(budget, (int, np.integer)) or budget < STEP):
            raise InputError(f"budget must be None or an integer >= {STEP}, got {budget!r}")
        self.slack, self.budget = int(slack), budget
        self.lag = None if lag is None else positive(lag, n, "lag [s]")
        self.force_scale = scalar(force_scale, "force_scale [N]", 0.0, strict=True)
        self.spacing, self.fine_spacing = spacing, fine_spacing
        phi = 2 * np.pi * np.arange(rays) / rays
        self._edges = np.column_stack([np.ones(rays), self.friction * np.cos(phi), self.friction * np.sin(phi)])
        self._den = _ray_forms(self._edges)
        # coarse candidates shuffled within each link (seeded): any share of a link's slice is
        # spread over the link, so the first steps of a contact's first tick see all of it
        self.coarse = self._points(spacing, np.random.default_rng(0))
        self.fine = self._points(fine_spacing)
        if not len(self.coarse.link):
            raise InputError(f"robot {self.robot.name} has no collision geometry to locate contacts on")
        # fine samples around each coarse one (same link), for the local search
        radius = NEIGHBOURHOOD * spacing
        # and the coarse ones whose patches they cover (the spread's "searched" places)
        self.neighbours: list[NDArray[np.intp]] = [np.zeros(0, np.intp)] * len(self.coarse.link)
        self._patches: list[NDArray[np.intp]] = [np.zeros(0, np.intp)] * len(self.coarse.link)
        self._square_norms = np.einsum("ij,ij->i", self.fine.local, self.fine.local)  # (for _line_points)
        # the links 5 or more joints move (the joints that support each, the universe left out)
        self._line_links = np.flatnonzero([len(s) - 1 >= 5 for s in self.robot.pin.supports])
        for i in range(n + 1):
            fine_idx = np.flatnonzero(self.fine.link == i)
            coarse_idx = np.flatnonzero(self.coarse.link == i)
            if not len(coarse_idx):
                continue
            here = self.coarse.local[coarse_idx]
            for c, near in zip(coarse_idx, cKDTree(here).query_ball_point(here, radius)):
                self._patches[c] = coarse_idx[np.sort(np.asarray(near, dtype=np.intp))]
            if not len(fine_idx):
                continue
            tree = cKDTree(self.fine.local[fine_idx])
            for c, near in zip(coarse_idx, tree.query_ball_point(here, radius)):
                self.neighbours[c] = fine_idx[np.sort(np.asarray(near, dtype=np.intp))]
        self._chunk_cache: dict[tuple[int, ...], list[NDArray[np.intp]]] = {}
        self.evaluations = 0  # candidates scored at a tick, in all (for tests)
        self._units = 0  # work done, in all (``STEP``)
        for isolated in range(1, n + 1):  # the scans' chunks, made now: none at a contact's first call
            first = max(1, isolated - self.slack)
            for size in (STEP, STEP - PROVISIONAL_UNITS):
                self._chunks(self.coarse, first, 1, isolated, size)
            for lo in (1, first):  # the second contact's
                self._chunks(self.coarse, lo, PAIR_COARSE_TICKS)
        self._warm()
        self.evaluations, self._units = 0, 0
        self.reset()

    def _warm(self) -> None:
        """Run the first calls of a made-up contact (the distal link, the arm at zero), so that
        a real contact's first call finds its code paths and memory warm (measured: a cold
        first call took 2-7 ms, a warm one 1.4 ms)."""
        n = self.robot.n
        state = self.robot.update(np.zeros(n), np.zeros(n))
        self.reset()
        for _ in range(3 * self.stride):
            self.update(state, np.ones(n), n)

    def _points(self, spacing: float, shuffle: np.random.Generator | None = None) -> _Points:
        links, local, inward = [], [], []
        for i, (pts, normals) in enumerate(surface_samples(self.robot, spacing)):
            if i == 0 or not len(pts):
                continue  # the base does not move: a force on it gives no residual
            order = shuffle.permutation(len(pts)) if shuffle is not None else np.arange(len(pts))
            links.append(np.full(len(pts), i, dtype=np.intp))
            local.append(pts[order])
            inward.append(-normals[order])
        if not links:
            return _Points(np.zeros(0, np.intp), np.zeros((0, 3)), np.zeros((0, 3, 3)))
        return _Points(np.concatenate(links), np.vstack(local), _frames(np.vstack(inward)))

    def set_noise(self, residual_std: Any) -> None:
        """The residual noise std [Nm], scalar or (n,), > 0 (after a tare, say)."""
        n = self.robot.n
        std = np.asarray(residual_std, dtype=float)
        std = vector(np.full(n, float(std)) if std.ndim == 0 else std, n, "residual_std")
        if np.any(std <= 0):
            raise InputError(f"residual_std must be > 0 [Nm] (the residual is never noise-free), got {std}")
        self._var = std**2
        self.w2 = 1.0 / self._var
        self._w = 1.0 / std
        self.std_mean = float(np.sqrt(np.mean(std**2)))

    def reset(self) -> None:
        """Forget the evidence: call when a contact ends (cheap: the buffers are kept)."""
        n, W = self.robot.n, self.window
        if not hasattr(self, "_P"):  # the ring buffers, allocated once
            # (np.full writes them: no page is first touched at a contact)
            self._P, self._g = np.full((W, n + 1, 60), 0.0), np.full((W, n + 1, 6), 0.0)
            self._rr, self._first = np.zeros(W), np.zeros(W, dtype=np.intp)
            self._coarse_cost = np.full((W, len(self.coarse.link)), np.inf)  # per-tick costs, by ring slot
            # per-tick costs when scored, a sample's window in one row (its gather is contiguous)
            self._fine_cost = np.full((len(self.fine.link), W), np.inf)
            self._upto = np.zeros(len(self.fine.link), dtype=np.intp)  # the tick count scored up to
        self._upto.fill(-1)
        self._ticks: list[_Tick] = []  # the window's ticks, oldest first
        self._count, self._slot = 0, 0  # ticks seen, ring slot of the newest
        self._calls = 0
        self._work: Iterator[None] = iter(())  # the steps left of the newest tick's work
        self._idle = True  # no work left
        self._pending: _Tick | None = None  # a tick waiting for the previous one's work to end
        self._pair_state: tuple[list[tuple[_Points, float]], float, float, bool] | None = None
        self._result: list[tuple[_Points, float]] = []  # (the point, its spread [m])
        self._fit, self._cost, self._explained = np.inf, np.inf, False
        self._last: tuple[float, Array] | None = None  # (t, r) of the last tick, for the lag

    # -- evidence --------------------------------------------------------------------------
    def _tick(self, state: ModelState, r: Array, first: int, t: float | None) -> _Tick:
        w = self._w
        if self.lag is not None and t is not None:
            if self._last is not None and t > self._last[0]:
                scale = (self.lag / (t - self._last[0])) ** 2
                # the lag's variance, less the part of the change that is noise (two samples')
                lag = np.maximum(np.square(r - self._last[1]) - 2 * self._var, 0.0) * scale
                w = 1.0 / np.sqrt(self._var + lag)
            self._last = (t, r)
        Jw = state.jacobians * w  # (n + 1, 6, n) whitened, base frame
        return _make_tick(first, Jw, r * w, state.rotations, state.positions)

    def _ring(self) -> tuple[NDArray[Any], ...]:
        """The window's ticks as a stack (in ring-slot order)."""
        held = min(self._count, self.window)
        return self._P[:held], self._g[:held], self._rr[:held], self._first[:held]

    def _costs(self, pts: _Points, stack: tuple[Array, ...], idx: NDArray[np.intp] | None = None) -> Array:
        """Cost (T, M) of points at each tick of ``stack`` (inf on links a tick's isolation
        excludes): of all of ``pts``, or of those at ``idx``. The point-frame normal matrices
        and b of all the points at all the ticks are a few batched products, whatever their
        links (each point takes its link's P and g)."""
        P, g, rr, first = stack
        T = len(rr)
        link, (phi, O, Y) = ((pts.link, (pts.phi, pts.O, pts.Y)) if idx is None
                             else (pts.link[idx], _unpack(pts.features[idx])))  # one gather of the features
        M = len(link)
        if not M:
            return np.zeros((T, 0))
        if T == 1:  # one tick (the coarse scans): matrix-vector products
            h = np.einsum("mk,mkj->mj", phi, P[0, link].reshape(M, 10, 6))
            H, b, rrv = np.einsum("mij,mj->im", O, h), np.einsum("mij,mj->im", Y, g[0, link]), rr[0]
        else:
            Pl = P[:, link].reshape(T, M, 10, 6).transpose(1, 2, 0, 3).reshape(M, 10, 6 * T)
            h = (phi[:, None] @ Pl).reshape(M, T, 6).transpose(0, 2, 1)  # (M, 6, T)
            H = (O @ h).transpose(1, 0, 2).reshape(6, M * T)
            b = (Y @ g[:, link].transpose(1, 2, 0)).transpose(1, 0, 2).reshape(3, M * T)
            rrv = np.tile(rr, M)
        cost = _cone_fit(H, b, rrv, self.friction, self._edges, self._den).reshape(M, T)
        if link.min() < first.max():  # links some tick's isolation excludes
            cost[link[:, None] < first[None, :]] = np.inf
        self.evaluations += cost.size
        self._units += cost.size + OVERHEAD
        return cost.T

    def _chunks(self, pts: _Points, first: int, ticks: int, lead: int = 0,
                size: int = STEP) -> list[NDArray[np.intp]]:
        """The indices of the points of links >= first as steps of at most ``size`` units at
        ``ticks`` ticks: each step a share of every link (``pts`` is shuffled within links);
        those of links >= lead (the isolated link and distal: the likelier) in the first
        steps. Cached: the same scans come back every tick."""
        key = (id(pts), first, ticks, lead, size)
        if key not in self._chunk_cache:
            out = []
            for lo, hi in ((max(first, lead), np.inf), (first, max(first, lead))):
                spans = [s for i, s in pts.spans.items() if lo <= i < hi]
                total = sum(s.stop - s.start for s in spans)
                if not total:
                    continue
                per = max((size - OVERHEAD) // ticks - len(spans), 1)  # less the rounding up of each link's share
                count = -(-total // per)
                out += [np.concatenate([np.arange(s.start + k * (s.stop - s.start) // count,
                                                  s.start + (k + 1) * (s.stop - s.start) // count) for s in spans])
                        for k in range(count)]
            self._chunk_cache[key] = out
        return self._chunk_cache[key]

    def _scan(self, pts: _Points, stack: tuple[Array, ...], first: int, out: Array | None = None,
              lead: int = 0) -> Generator[None, None, Array]:
        """Mean cost (M,) over ``stack`` of the points of links >= first (inf elsewhere), a
        step at a time, links >= lead first; written into ``out`` as it goes (the newest
        tick's coarse row, from which a contact's first tick answers at once)."""
        cost = np.full(len(pts.link), np.inf) if out is None else out
        cost.fill(np.inf)
        provisional = out is not None and self._count == 1  # each step also answers
        chunks = self._chunks(pts, first, len(stack[2]), lead, STEP - PROVISIONAL_UNITS if provisional else STEP)
        for k, idx in enumerate(chunks):
            cost[idx] = self._costs(pts, stack, idx).mean(axis=0)
            if provisional:
                self._provisional(cost, (k + 1) / len(chunks))
                self._units += PROVISIONAL_UNITS
            yield
        return cost

    # -- the search ------------------------------------------------------------------------
    def update(self, state: ModelState, residual: Any, link: int, t: float | None = None,
               answer: bool = True) -> list[ResidualContact]:
        """Add this tick's evidence (every ``stride`` calls), run the search for at most
        ``budget`` units, and return the contacts.

        Args:
            state: the tick's ModelState.
            residual: (n,) residual [Nm], bias removed.
            link: the detector's isolated link (1-based): the contact is on it or distal
                (or up to ``slack`` links proximal).
            t: time [s] of the sample, for the observer's lag (``lag``); None: no lag term.
            answer: False for a call ahead of a contact (the detector's confirmation
                pending): the evidence is gathered and the search runs within the budget,
                but nothing is reported, so a contact's first call may find its answer
                ready and run no more than any other.

        Returns:
            One contact, or two when one point cannot explain r and two can (each flagged
            ``explained`` or not); none until the first step of a contact has been scored.
        """
        r = self._advance(state, residual, link, t, answer)
        return self._report(state, r) if answer else []

    def locate(self, state: ModelState, residual: Any, link: int, t: float | None = None,
               answer: bool = True) -> list[tuple[int, Array, float]]:
        """``update`` without the forces, for a caller that estimates them itself (the
        sensor): the same evidence and search, and the points as (link, point in the link's
        frame [m], spread [m]); whether they explain r is ``explained``."""
        self._advance(state, residual, link, t, answer)
        return [(int(pt.link[0]), pt.local[0], spread) for pt, spread in self._result] if answer else []

    @property
    def explained(self) -> bool:
        """Whether the located points, or points within their spread, explain the residual
        within the noise."""
        return bool(self._result) and self._explained

    def _advance(self, state: ModelState, residual: Any, link: int, t: float | None, answer: bool) -> Array:
        """The evidence of a call and the search within the budget; the checked residual."""
        if not isinstance(state, ModelState):
            raise InputError(f"state must be the tick's ModelState, got {type(state).__name__}")
        r = vector(residual, self.robot.n, "residual")
        isolated = self.robot.link_index(link)
        first = max(1, isolated - self.slack)
        if self._ticks and first < self._ticks[-1].first:
            self.reset()  # a more proximal link than the evidence was gathered for
        start = self._units
        if self._calls % self.stride == 0:
            tick = self._tick(state, r, first, t)
            tick.isolated = isolated
            self._units += TICK_UNITS
            if self._idle:
                self._add(tick)
            else:  # the previous tick's search goes on; this tick waits (a newer one replaces it)
                self._pending = tick
        # a contact's first call also runs a step (unless one ran ahead of it): it answers
        must = answer and self._count == 1 and not self._result
        while self.budget is None or self._units - start + STEP <= self.budget or must:
            must = False
            if next(self._work, _DONE) is not _DONE:
                continue
            if self._pending is None:
                self._idle = True
                break
            self._add(self._pending)
            self._pending = None
        self._calls += 1
        return r

    def _add(self, tick: _Tick) -> None:
        """Store a tick in the ring of the window (overwriting the oldest); its coarse
        scores and the search follow, a step at a time."""
        slot = self._count % self.window
        self._count += 1
        self._ticks = [*self._ticks, tick][-self.window:]
        self._P[slot], self._g[slot], self._rr[slot], self._first[slot] = tick.P, tick.g, tick.rr, tick.first
        self._slot = slot
        self._work, self._idle = self._steps(), False

    def _steps(self) -> Iterator[None]:
        """The work of a new tick: its coarse scores a step at a time, then the search."""
        tick = self._ticks[-1]
        yield from self._scan(self.coarse, _stack([tick]), tick.first, self._coarse_cost[self._slot], tick.isolated)
        yield from self._search()

    def _provisional(self, cost: Array, share: float) -> None:
        """A contact's first answer, from the share of the coarse candidates scored so far:
        the best of them. Its spread covers the best PROVISIONAL of them (the truth's nearest
        coarse candidates are among the best few, seldom the best: the coarse spacing alone
        costs more misfit than the noise), widened by the spacing of what has been scored."""
        scored = np.count_nonzero(cost < np.inf)
        if not scored:
            return
        best = int(np.argmin(cost))
        best_cost = float(cost[best])
        few = min(int(np.ceil(PROVISIONAL * scored)), len(cost) - 1)  # (the unscored, inf, sort last)
        limit = max(best_cost + self._margin(best_cost, 3), float(np.partition(cost, few)[few]))
        fits = np.flatnonzero(cost <= limit)  # the best among them
        world = self._world(self.coarse, fits)
        here = world[np.searchsorted(fits, best)][None]
        spread = float(cdist(world, here).max(initial=0.0)) + self.spacing / np.sqrt(share)
        dof = max(self.robot.n - 3, 1)
        self._result = [(self.coarse.take([best]), spread)]
        self._cost, self._fit = best_cost, float(np.sqrt(best_cost)) * self.std_mean
        self._explained = bool(best_cost <= dof + EXPLAINED_SIGMAS * np.sqrt(2 * dof))

    def _fine_costs(self, idx: NDArray[np.intp]) -> Generator[None, None, Array]:
        """Mean window cost of fine samples, from the cache of per-tick costs (samples new to
        the search are scored over the whole window, a step at a time)."""
        T = min(self._count, self.window)
        ring = self._ring()
        behind = idx[self._upto[idx] < self._count - 1]  # not scored for the whole window
        size = STEP - OVERHEAD
        per = max(2 * size // (2 * T + 1), 1)  # a sample costs half a unit more (its features gathered)
        for k in range(0, len(behind), per):
            sel = behind[k: k + per]
            self._fine_cost[sel, :T] = self._costs(self.fine, ring, sel).T
            self._units += len(sel) // 2
            self._upto[sel] = self._count
            yield
        last = idx[self._upto[idx] == self._count - 1]
        newest = tuple(a[self._slot: self._slot + 1] for a in ring)
        per = max(2 * size // 3, 1)
        for k in range(0, len(last), per):  # scored up to the previous tick: only the newest
            sel = last[k: k + per]
            self._fine_cost[sel, self._slot] = self._costs(self.fine, newest, sel)[0]
            self._units += len(sel) // 2
            yield
        self._upto[idx] = self._count
        self._units += OVERHEAD // 2 + T * len(idx) // 100  # the gather of the window's costs
        return self._fine_cost[idx, :T].mean(axis=1)

    def _seeds(self, cost: Array) -> list[int]:
        """The best coarse candidate of every link searched (on a link with few informative
        joints the set that fits is thinner than the coarse spacing, so none of its coarse
        points ranks among the best of all), then the best SEEDS others at distinct places: on
        different links or at least SEED_DISTANCE apart (two links meet at a joint: both
        sides are searched)."""
        spans = self.coarse.spans.values()
        best = np.minimum.reduceat(cost, [s.start for s in spans])
        seeds = [s.start + int(cost[s].argmin()) for s, m in zip(spans, best.tolist()) if m < np.inf]
        few = min(20 * SEEDS, len(cost) - 1)
        order = np.argpartition(cost, few)[:few]
        order = order[np.argsort(cost[order])]
        order = np.concatenate([seeds, order[np.isfinite(cost[order])]]).astype(np.intp)
        links, local = self.coarse.link[order], self.coarse.local[order]
        # the same place: one link (a rigid body: link-frame distances), within SEED_DISTANCE
        near = (links[:, None] == links[None]) & (cdist(local, local) <= SEED_DISTANCE)
        free = ~near[: len(seeds)].any(axis=0)
        for _ in range(SEEDS):
            if not np.any(free):
                break
            k = int(np.argmax(free))  # the best one left
            seeds.append(int(order[k]))
            free &= ~near[k]
        return seeds

    def _line_points(self, tick: _Tick) -> Generator[None, None, list[_Points]]:
        """Where the lines of action of a tick (``_lines``) enter their links: per line, the
        fine sample nearest it among those whose inward normal the force points along
        (``ENTRY``), within the coarse spacing, moved in its tangent plane onto the line.
        Where one tick pins the point (5 or more informative joints) its basin is narrower
        than the fine spacing (a millimetre of lever costs tens of chi-square units), so
        neither the coarse ranking nor the fine samples find it reliably; the line does.

        Returns:
            one single-point _Points per line that enters its link (a step per line).
        """
        found: list[_Points] = []
        lines = _lines(tick, self._line_links)
        self._units += BOOKKEEPING
        yield
        for link, p0, d in lines:
            found += self._entry(link, p0, d)
            self._units += BOOKKEEPING // 2
            yield
        return found

    def _entry(self, link: int, p0: Array, d: Array) -> list[_Points]:
        """Where the line p0 + s d (link frame) enters ``link`` (``_line_points``): [] or [point]."""
        span = self.fine.spans.get(link)
        if span is None:
            return []
        local, inward = self.fine.local[span], self.fine.frame[span, 0]
        along = local @ d
        # squared distance to the line (p0 is its foot from the link origin: p0 . d = 0)
        off = self._square_norms[span] - 2 * (local @ p0) + p0 @ p0 - along * along
        off[inward @ d < ENTRY] = np.inf
        k = int(np.argmin(off))
        if not off[k] <= self.spacing**2:
            return []
        x, normal = local[k] - p0, inward[k]  # the line's crossing of the sample's tangent plane
        return [self.fine.take([span.start + k]).moved((d * float(x @ normal) / float(d @ normal) - x)[None])]

    def _world(self, pts: _Points, idx: Any) -> Array:
        tick = self._ticks[-1]
        link = pts.link[idx]
        return (tick.R[link] @ pts.local[idx][:, :, None])[:, :, 0] + tick.o[link]

    def _search(self) -> Iterator[None]:
        """Seeds, fine samples around them, the continuous refinement, the point to report and
        its spread (``_centre``); a pair when one point does not explain r. The result changes
        at the end only."""
        coarse = self._coarse_cost[: min(self._count, self.window)].mean(axis=0)
        seeds = self._seeds(coarse)
        if not seeds:
            self._result = []
            return
        fine_idx = _unique(np.concatenate([self.neighbours[s] for s in seeds]))
        self._units += BOOKKEEPING
        yield
        fine_cost = (yield from self._fine_costs(fine_idx)) if len(fine_idx) else np.zeros(0)
        yield
        # refined: the best fine sample and where the best line of action enters; the best of them
        starts = ([(self.fine.take([fine_idx[int(np.argmin(fine_cost))]]), float(fine_cost.min()))]
                  if len(fine_idx) else [])
        best, best_cost = self.coarse.take([int(np.argmin(coarse))]), float(coarse.min())
        step = -(-len(self._ticks) // REFINE_TICKS)  # at most REFINE_TICKS of the window, newest kept
        some = _stack(self._ticks[::-1][::step][::-1])
        lines = yield from self._line_points(self._ticks[-1])
        if lines:  # the one that fits best (each of one point): of the other roots and links
            starts.append((lines[int(np.argmin(self._costs(_Points.concat(lines), some).mean(axis=0)))], np.inf))
        for start, before in starts:
            yield
            pt, _ = yield from self._refine(start, np.inf, some)
            cost = float(self._costs(pt, self._ring()).mean())
            if before < cost:  # refined on part of the window, worse over all of it: the start stands
                pt, cost = start, before
            if cost <= best_cost:
                best, best_cost = pt, cost
        yield
        # every evaluated point, coarse and fine: those as good as the best within the noise
        point, cost, spread = yield from self._centre(best, best_cost, coarse, fine_idx, fine_cost, 3, seeds)
        self._units += BOOKKEEPING
        dof = max(self.robot.n - 3, 1)
        threshold = dof + EXPLAINED_SIGMAS * np.sqrt(2 * dof)
        single = ([(point, spread)], cost, float(np.sqrt(cost)) * self.std_mean, bool(best_cost <= threshold))
        outcome = single
        if self.max_contacts == 2 and best_cost > PAIR_MISFIT * threshold:
            if self._pair_state is None or self._count % PAIR_PERIOD == 0 or self.stride == 1:
                yield
                pair = yield from self._pair(best, coarse)
                self._pair_state = pair if pair is not None and pair[1] < PAIR_GAIN * best_cost else None
            if self._pair_state is not None:  # the pair found lately stands until searched again
                outcome = self._pair_state
        else:
            self._pair_state = None
        self._result, self._cost, self._fit, self._explained = outcome

    def _centre(self, best: _Points, best_cost: float, coarse: Array, fine_idx: NDArray[np.intp], fine_cost: Array,
                unknowns: int, seeds: list[int]) -> Generator[None, None, tuple[_Points, float, float]]:
        """The point to report, its mean cost and its spread [m] (see the module doc), from the
        scored points that fit as well as ``best`` within the noise (``_margin``). Around the
        seeds the fine samples decide; elsewhere a coarse point stands for the patch around it:
        it fits if it is within the margin plus what the coarse spacing alone costs, measured
        at the seeds (a seed's cost less the best fine sample's around it, the median of the
        seeds): where the set that fits is thinner than the spacing, coarse points miss it."""
        margin = best_cost + self._margin(best_cost, unknowns)
        near_seeds = [s for s in seeds if len(self.neighbours[s])]
        excess = 0.0
        if near_seeds:  # each seed's cost less its best fine sample's (fine_idx is sorted)
            around = [self.neighbours[s] for s in near_seeds]
            starts = np.cumsum([0] + [len(a) for a in around[:-1]])
            best_fine = np.minimum.reduceat(fine_cost[np.searchsorted(fine_idx, np.concatenate(around))], starts)
            excess = max(float(np.median(coarse[near_seeds] - best_fine)), 0.0)
        fits = coarse <= margin + excess
        for s in near_seeds:  # the fine samples covered these
            fits[self._patches[s]] = False
        coarse_fit, fine_fit = np.flatnonzero(fits), fine_cost <= margin
        fine_fit_idx = fine_idx[fine_fit]
        self._units += BOOKKEEPING // 2
        yield
        # the best, then the coarse and the fine points that fit: where, how well, how much surface
        world = np.vstack([self._world(best, [0]), self._world(self.coarse, coarse_fit),
                           self._world(self.fine, fine_fit_idx)])
        cost = np.concatenate([[best_cost], coarse[coarse_fit], fine_cost[fine_fit]])
        area = np.full(len(cost), self.fine_spacing**2)
        area[1: 1 + len(coarse_fit)] = self.spacing**2
        away = np.linalg.norm(world - world[0], axis=1)
        area[1:][away[1:] == 0.0] = 0.0  # the best itself among the samples (an unrefined start): once
        near = np.flatnonzero(away <= CENTRE_RADIUS)
        # likelihood x area, at the noise the best's misfit shows (the stated noise can overstate it:
        # a best that fits to rounding, as noise-free data can, is reported itself)
        shown = max(best_cost / max(self.robot.n - unknowns, 1), 1e-12)
        weight = area[near] * np.exp((best_cost - cost[near]) / (2.0 * shown))
        centre = weight @ world[near] / weight.sum()
        k = int(near[np.argmin(np.linalg.norm(world[near] - centre, axis=1))])
        if k == 0:
            point = best
        elif k <= len(coarse_fit):
            point = self.coarse.take([coarse_fit[k - 1]])
        else:
            point = self.fine.take([fine_fit_idx[k - 1 - len(coarse_fit)]])
        reach = np.linalg.norm(world - world[k], axis=1)
        reach[1: 1 + len(coarse_fit)] += self.spacing / 2
        return point, float(cost[k]), float(reach.max())

    def _margin(self, best_cost: float, unknowns: int) -> float:
        """How much worse than the best a point may fit and still count as fitting: the
        chi-square(2) 99 % margin, scaled by the best's reduced chi-square when that exceeds
        1 (the misfit then shows errors the stated noise leaves out: model, observer lag)."""
        dof = max(self.robot.n - unknowns, 1)
        return CONSISTENT * max(1.0, best_cost / dof)

    def _refine(self, pt: _Points, cost: float,
                stack: tuple[Array, ...]) -> Generator[None, None, tuple[_Points, float]]:
        """Continuous search in the tangent plane of a fine sample, keeping its frame (normal
        and cone): a 5 x 5 grid of a quarter of the fine spacing, then a 3 x 3 of an eighth."""
        tangents = pt.frame[0, 1:]
        for grid, step in zip(_GRIDS, (self.fine_spacing / 4, self.fine_spacing / 8)):
            trial = pt.moved(step * grid @ tangents)
            costs = self._costs(trial, stack).mean(axis=0)
            self._units += OVERHEAD // 2  # the trial points
            j = int(np.argmin(costs))
            if costs[j] < cost:
                pt, cost = trial.take([j]), float(costs[j])
            yield
        return pt, cost

    def _pair(self, first: _Points, coarse: Array) -> Generator[
            None, None, tuple[list[tuple[_Points, float]], float, float, bool] | None]:
        """Two contacts, by alternation: with one point's force eliminated (``_deflated``),
        the other is the best single point of what remains (the first point's links are the
        isolation's, the second may be on any link). Started from the best single point, from
        the previous pair, if any, and from the best point of the detector's link by the
        window's mean coarse ``coarse`` (M,); the best pair is returned as (result, cost, fit,
        explained)."""
        isolated = self._ticks[-1].first
        starts = [first] + ([self._pair_state[0][0][0]] if self._pair_state else [])
        own = self.coarse.spans.get(self._ticks[-1].isolated)
        if own is not None and int(first.link[0]) != self._ticks[-1].isolated:
            starts.append(self.coarse.take([own.start + int(np.argmin(coarse[own]))]))
        best: tuple[float, _Points, _Points, float, float] | None = None
        for one in starts:
            two = yield from self._deflated_search(one, 1)
            if two is None:
                continue
            again = yield from self._deflated_search(two[0], isolated)
            if again is not None and again[2] < two[2]:
                one, two = again[0], (two[0], two[1], again[2])
            if best is None or two[2] < best[0]:
                best = (two[2], one, two[0], again[1] if again is not None else 0.0, two[1])
        if best is None:
            return None
        cost, one, other, spread_one, spread_other = best
        dof = max(self.robot.n - 6, 1)
        return ([(one, spread_one), (other, spread_other)], cost, float(np.sqrt(cost)) * self.std_mean,
                bool(cost <= dof + EXPLAINED_SIGMAS * np.sqrt(2 * dof)))

    def _deflated_search(self, other: _Points,
                         first_link: int) -> Generator[None, None, tuple[_Points, float, float] | None]:
        """The best point (on links >= ``first_link``) with ``other``'s force eliminated:
        coarse over the newest ticks, fine and continuous around the best over the window.

        Returns:
            (the point, its spread [m], the pair's mean cost), or None.
        """
        link, local = int(other.link[0]), other.local[0]
        step = -(-len(self._ticks) // PAIR_TICKS)  # at most PAIR_TICKS of the window, newest kept
        ticks = []
        for t in self._ticks[::-1][::step][::-1]:
            ticks.append(_deflated(t, link, local, first_link))
            self._units += 2 * TICK_UNITS
            yield
        coarse = yield from self._scan(self.coarse, _stack(ticks[-PAIR_COARSE_TICKS:]), first_link)
        here = self._world(other, [0])[0]
        coarse[np.linalg.norm(self._world(self.coarse, np.arange(len(coarse))) - here, axis=1) < SEED_DISTANCE] = np.inf
        if not np.any(np.isfinite(coarse)):
            return None
        seed = int(np.argmin(coarse))
        fine_idx = self.neighbours[seed]
        if not len(fine_idx):
            return self.coarse.take([seed]), self.spacing / 2, float(coarse[seed])
        stack = _stack(ticks)
        fine_cost = np.empty(len(fine_idx))
        per = max((STEP - OVERHEAD) // len(ticks), 1)
        for k in range(0, len(fine_idx), per):
            fine_cost[k: k + per] = self._costs(self.fine, stack, fine_idx[k: k + per]).mean(axis=0)
            yield
        k = int(np.argmin(fine_cost))
        point, cost = yield from self._refine(self.fine.take([fine_idx[k]]), float(fine_cost[k]), stack)
        fits = fine_cost <= cost + self._margin(cost, 6)
        world = self._world(self.fine, fine_idx)
        spread = float(np.max(np.linalg.norm(world[fits] - self._world(point, [0])[0], axis=1), initial=0.0))
        return point, spread, cost

    def _report(self, state: ModelState, r: Array) -> list[ResidualContact]:
        """The located points at this tick's configuration, with this tick's forces."""
        if not self._result:
            return []
        w = self._w
        rw = r * w
        found = []
        for pt, spread in self._result:
            i = int(pt.link[0])
            R, o = state.frame(i)
            found.append((i, R @ pt.local[0] + o, spread, R))
        if len(found) == 1:
            i, p, spread, R = found[0]
            C = R @ self._result[0][0].frame[0].T  # the point's frame (inward normal, tangents)
            At = C.T @ _jt(state, i, p).T * w  # (3, n) whitened J^T in the point's frame, transposed
            H = At @ At.T
            H.flat[::4] += self.force_scale**-2  # the prior of estimate_forces' "map"
            b = At @ rw
            F = np.array(_solve_spd3(H.tolist(), b.tolist()))
            if math.hypot(F[1], F[2]) > self.friction * F[0]:  # outside the cone: its best ray (as _cone_fit)
                num, den = self._edges @ b, ((self._edges @ H) * self._edges).sum(axis=1)
                k = int(np.argmax(np.square(np.maximum(num, 0.0)) / den))
                F = max(float(num[k]), 0.0) / float(den[k]) * self._edges[k]
            return [ResidualContact(i, p, spread, C @ F, self._fit, self._explained)]
        # two contacts: both forces by regularized least squares
        A = np.hstack([_jt(state, i, p) for i, p, _, _ in found]) * w[:, None]
        both = np.linalg.solve(A.T @ A + np.eye(6) / self.force_scale**2, A.T @ rw)
        forces = [np.asarray(both[:3], dtype=np.float64), np.asarray(both[3:], dtype=np.float64)]
        return [ResidualContact(i, p, spread, F, self._fit, self._explained)
                for (i, p, spread, _), F in zip(found, forces)]


def _solve_spd3(H: list[list[float]], b: list[float]) -> tuple[float, float, float]:
    """x with H x = b for a symmetric positive definite 3 x 3 H, by its adjugate (in floats:
    a tenth of what np.linalg.solve's checks cost for one small system)."""
    (a, p, q), (_, d, e), (_, _, f) = H
    A, D, F = d * f - e * e, a * f - q * q, a * d - p * p
    P, Q, E = q * e - p * f, p * e - q * d, p * q - a * e
    det = a * A + p * P + q * Q
    x, y, z = b
    return ((A * x + P * y + Q * z) / det, (P * x + D * y + E * z) / det, (Q * x + E * y + F * z) / det)


def _jt(state: ModelState, link: int, point: Array) -> Array:
    """J_c^T (n, 3) of a base-frame point on ``link``."""
    return _jacobian_t(state, link, point, False)
