"""Contact force estimation from the residual, eqs. (9)-(11) of the paper.

With k contacts at known points, the residual r ~ tau_ext (n,) is explained by the stacked
contact forces F = (F_1, ..., F_k) through the stacked transposed contact Jacobian

    r = J^T F,   J^T = (J_1^T  ...  J_k^T)   (n x 3k; n x 6k with moments),

and the estimate is the (damped) pseudo-inverse solution F^ = (J^T)^# r (eq. (10)/(11)).
Joints distal to a contact have structurally zero rows in its J_k^T; they need no special
treatment: they only lower the rank. Whatever lies in the null space of J^T produces no
residual, so it is never recovered: the estimate reports the orthogonal projector onto
the observable subspace, a basis of the unobservable one, and the part of a given force
that is lost (``unobserved_part``).

Stacked unknown ordering: (F_1, F_2, ...) with 3 components each, or with
``full_wrench=True`` (F_1, M_1, F_2, M_2, ...) with 6 components each (eq. (4)).

Regularization. ``method="map"`` reads eq. (10) as a Bayesian estimate:
residual noise e ~ N(0, diag(sigma^2)) and a prior F ~ N(0, sigma_F^2 I) per component
(``force_scale``). The most probable F given r is the Tikhonov solution of the whitened
system W J^T F = W r (W = diag(sigma_ref / sigma_j), sigma_ref = max sigma_j),

    F^ = V diag(s_i / (s_i^2 + lambda^2)) U^T W r,   lambda = sigma_ref / sigma_F  [m],

so the damping follows from the noise, not from geometry: noise-free data (sigma = 0) gets
the exact pseudo-inverse however close the configuration is to a singularity, and noisy
data is damped just enough that the noise gain stays below 1 / (2 lambda) [N/Nm].

``method="damped"`` (the default, for the callers written against it) is the paper's damped
least squares (footnote 1):
the classic Nakamura/Maciejewski rule on the smallest singular value s_min of J^T that is
not structurally zero,

    lambda^2 = (1 - (s_min / eps)^2) * lambda_max^2   if s_min < eps,   else 0.

In both, singular values below ``rank_tolerance * s_max`` count as exactly zero (rank
deficiency, e.g. fewer informative residuals than unknowns): those directions are
unobservable, excluded from the solution and reported, not damped.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from vfsensor._checks import scalar, vector
from vfsensor.errors import InputError
from vfsensor.model import ModelState

Array = NDArray[np.float64]


@dataclass(frozen=True)
class ContactPoint:
    """A hypothesis of where a contact is.

    Attributes:
        link: 1-based link index (the body moved by joint ``link``).
        point: (3,) contact point [m] in the base frame, at the current configuration.
    """

    link: int
    point: np.ndarray


@dataclass(frozen=True)
class DampingRule:
    """Damped least squares rule lambda^2 = (1 - (s_min/eps)^2) lambda_max^2 for s_min < eps.

    Attributes:
        threshold: eps, the smallest singular value of J^T [m for forces] under which
            damping starts (default 0.005: a 5 mm effective lever; the paper's double
            contact of Table II has s_min = 0.0067 m and stays undamped).
        max_damping: lambda_max, the damping reached when s_min -> 0 [same unit]; it caps
            the noise gain at 1 / (2 lambda_max) [N/Nm].
        rank_tolerance: singular values below ``rank_tolerance * s_max`` are exact zeros
            (rank deficiency, not near-singularity).

    With ``full_wrench`` the columns of J^T for moments are dimensionless while those for
    forces are in metres, so the singular values mix both: the thresholds then compare
    against that mixed scale (a moment column has singular values of order 1).
    """

    threshold: float = 5e-3
    max_damping: float = 5e-3
    rank_tolerance: float = 1e-9

    def __post_init__(self) -> None:
        for name in ("threshold", "max_damping", "rank_tolerance"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise InputError(f"DampingRule.{name} must be a finite number >= 0, got {value!r}")

    @classmethod
    def none(cls) -> DampingRule:
        """No damping at all: the plain (rank-truncated) pseudo-inverse."""
        return cls(threshold=0.0, max_damping=0.0)

    def damping(self, s_min: float) -> float:
        """lambda [same unit as s_min] for the smallest nonzero singular value ``s_min``."""
        if self.threshold <= 0 or s_min >= self.threshold:
            return 0.0
        return float(np.sqrt(1.0 - (s_min / self.threshold) ** 2) * self.max_damping)

    def dampings(self, s_min: Array) -> Array:
        """``damping`` of each of many smallest singular values (N,)."""
        if self.threshold <= 0:
            return np.zeros_like(s_min)
        ratio = np.minimum(s_min / self.threshold, 1.0)
        return np.sqrt(1.0 - ratio**2) * self.max_damping


@dataclass(slots=True)
class ForceEstimate:
    """The estimated contact forces and what can and cannot be known of them.

    The estimate keeps the factors of the (whitened) stacked J^T = U diag(s) V^T that it was
    solved with; the projector, covariance and gain are derived from them on first use.

    Attributes:
        forces: (k, 3) estimated force [N] per contact, base frame.
        moments: (k, 3) estimated moment [Nm] per contact with ``full_wrench``, else None.
        rank: rank of the stacked J^T (n x m, m = 3k or 6k).
        condition: s_max / s_min of the stacked J^T over all m unknowns (inf when
            rank-deficient); of the whitened one when the residual noise differs per joint.
        damping: the damping lambda actually used [m for forces] (``method="map"``:
            sigma_ref / sigma_F; ``"damped"``: the DampingRule's).
        observable: (m, m) orthogonal projector onto the observable subspace (row space of
            J^T): P x is what the residual can reveal of a stacked unknown x.
        covariance: (m, m) [N^2, N^2 m, N^2 m^2] covariance of the stacked estimate from
            white residual noise of the given standard deviation.
        unobservable_basis: (m, m - rank) orthonormal basis of the null space of J^T.
        gain: (m, n) the linear map actually applied, x^ = gain @ r.
    """

    forces: np.ndarray
    moments: np.ndarray | None
    rank: int
    condition: float
    damping: float
    _factors: tuple[Array, Array, Array, Array | None, Array | float] = field(repr=False, compare=False)
    # (U_r (n, rank), filtered 1/s (rank,), Vt (m, m), joint weights or None, residual variance)
    _derived: dict[str, Array] = field(default_factory=dict, repr=False, compare=False)  # computed on first use

    @property
    def observable(self) -> Array:
        """(m, m) projector onto the observable subspace (see the class doc)."""
        P = self._derived.get("observable")
        if P is None:
            Vt = self._factors[2]
            if self.rank == len(Vt):
                P = _identity(self.rank)
            else:
                V_r = Vt[: self.rank].T
                P = self._derived["observable"] = V_r @ V_r.T
        return P

    @property
    def gain(self) -> Array:
        """(m, n) the linear map actually applied, x^ = gain @ r."""
        gain = self._derived.get("gain")
        if gain is None:
            U_r, inv, Vt, weight, _ = self._factors
            gain = (Vt[: self.rank].T * inv) @ U_r.T
            gain = self._derived["gain"] = gain if weight is None else gain * weight
        return gain

    @property
    def covariance(self) -> Array:
        """(m, m) covariance of the stacked estimate [N^2, N^2 m, N^2 m^2] (see the class doc)."""
        cov = self._derived.get("covariance")
        if cov is None:
            _, inv, Vt, weight, var = self._factors
            if weight is None and not isinstance(var, np.ndarray):  # gain gain^T = V diag(inv^2) V^T
                cov = (Vt[: self.rank].T * (inv * inv * var)) @ Vt[: self.rank]
            else:
                gain = self.gain
                cov = (gain * var) @ gain.T if isinstance(var, np.ndarray) else var * (gain @ gain.T)
            self._derived["covariance"] = cov
        return cov

    @property
    def unobservable_basis(self) -> Array:
        """(m, m - rank) orthonormal basis of the null space of J^T."""
        return self._factors[2][self.rank:].T  # Vt is (m, m): thin only when m <= n

    @property
    def stacked(self) -> Array:
        """The stacked estimate (m,): (F_1, F_2, ...) or (F_1, M_1, F_2, M_2, ...)."""
        if self.moments is None:
            return np.asarray(self.forces, float).reshape(-1)
        return np.hstack([self.forces, self.moments]).reshape(-1)

    @property
    def block(self) -> int:
        """Unknowns per contact: 3 (forces) or 6 (force and moment)."""
        return 3 if self.moments is None else 6

    def unobserved_part(self, true_stacked: Any) -> Array:
        """Per contact, the part of a true stacked unknown that no residual reveals.

        Args:
            true_stacked: (m,) true stacked unknown, or (k, 3) forces when estimating
                forces only.

        Returns:
            (k, 3) or (k, 6) [N, Nm]: (I - P) x, the projection onto the null space of J^T.
        """
        return unobserved_part(self, true_stacked)

    def observable_fraction(self, true_stacked: Any) -> float:
        """|P x| / |x| of a true stacked unknown x: 1 fully observable, 0 invisible."""
        x = _stacked(self, true_stacked)
        norm = float(np.linalg.norm(x))
        return float(np.linalg.norm(self.observable @ x)) / norm if norm > 0 else 1.0

    def force_std(self) -> Array:
        """(k, 3) standard deviation [N] of each estimated force component."""
        std = self._derived.get("force_std")
        if std is not None:  # a batch's (``estimate_many``): the caller's own copy
            return std.copy()
        _, inv, Vt, weight, var = self._factors
        if weight is None and not isinstance(var, np.ndarray) and self.rank:  # sqrt(diag(V diag(inv^2) V^T) var)
            std = np.sqrt((inv * inv * var) @ np.square(Vt[: self.rank]))
        elif "covariance" not in self._derived:  # the diagonal alone: sum_j gain_ij^2 var_j
            square = np.square(self.gain)
            std = np.sqrt(square @ var if isinstance(var, np.ndarray) else var * square.sum(axis=1))
        else:
            std = np.sqrt(np.maximum(self.covariance.diagonal(), 0.0))
        return std.reshape(-1, 3) if self.moments is None else std.reshape(-1, 6)[:, :3]


_IDENTITIES: dict[int, Array] = {}


def _identity(m: int) -> Array:
    """The (m, m) identity, shared and read-only (the projector of a fully observed estimate)."""
    eye = _IDENTITIES.get(m)
    if eye is None:
        eye = _IDENTITIES[m] = np.eye(m)
        eye.flags.writeable = False
    return eye


def _stacked(estimate: ForceEstimate, true_stacked: Any) -> Array:
    m = estimate.observable.shape[0]
    x = np.asarray(true_stacked, dtype=float).reshape(-1)
    if x.shape != (m,) or not np.all(np.isfinite(x)):
        raise InputError(f"true stacked unknown must be {m} finite values "
                         f"({m // estimate.block} contacts x {estimate.block}), got shape "
                         f"{np.shape(true_stacked)}")
    return x


def unobserved_part(estimate: ForceEstimate, true_stacked: Any) -> Array:
    """The component of a true stacked unknown lying in the unobservable subspace.

    Args:
        estimate: an estimate from ``estimate_forces``.
        true_stacked: (m,) or (k, block) true forces (and moments).

    Returns:
        (k, block) per contact [N, Nm]: what the residual cannot show, so what the
        estimate misses (with zero damping, x - x^ = this for r = J^T x).
    """
    x = _stacked(estimate, true_stacked)
    return ((np.eye(x.size) - estimate.observable) @ x).reshape(-1, estimate.block)


def stacked_jacobian_t(state: ModelState, contacts: Sequence[ContactPoint],
                       full_wrench: bool = False) -> Array:
    """The stacked transposed contact Jacobian (n, 3k) or (n, 6k) of eq. (11)."""
    return np.hstack([_jacobian_t(state, c.link, c.point, full_wrench) for c in contacts])


def _jacobian_t(state: ModelState, link: int, point: Array, full_wrench: bool, local: Array | None = None) -> Array:
    """J_c^T (n, 3) (or (n, 6)) of a base-frame point on ``link``, eq. (3) (``local``: the
    same point in the link's frame, if known)."""
    J = state.point_jacobian(link, point) if local is None else state.link_point_jacobian(link, local)
    return J.T if full_wrench else J[:3].T


def _check_contacts(state: ModelState, contacts: Sequence[ContactPoint]) -> list[ContactPoint]:
    if isinstance(contacts, ContactPoint):
        contacts = [contacts]
    try:
        items = list(contacts)
    except TypeError:
        raise InputError(f"contacts must be a sequence of ContactPoint, got {contacts!r}") from None
    if not items:
        raise InputError("at least one contact point is needed to estimate a force")
    checked = []
    n = state.robot.n
    for j, c in enumerate(items):
        p = getattr(c, "point", None)
        if (type(c) is ContactPoint and type(c.link) is int and 1 <= c.link <= n and type(p) is np.ndarray
                and p.shape == (3,) and p.dtype == np.float64 and math.isfinite(p.sum())):
            checked.append(c)  # already what it must be (the sensor's own points)
            continue
        if not isinstance(c, ContactPoint):
            raise InputError(f"contact {j} must be a ContactPoint(link, point), got {c!r}")
        checked.append(ContactPoint(state.robot.link_index(c.link),
                                    vector(c.point, 3, f"contact {j} point")))
    return checked


def _residual_var(residual_std: Any, n: int) -> Array | float:
    """The residual noise variance [Nm^2]: a float for a scalar std, else (n,)."""
    if isinstance(residual_std, (float, int)) and not isinstance(residual_std, bool):
        if not residual_std >= 0 or not np.isfinite(residual_std):
            raise InputError(f"residual_std must be a finite number >= 0 [Nm], got {residual_std!r}")
        return float(residual_std) ** 2
    try:
        std = np.asarray(residual_std, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"residual_std must be a number or (n,) numbers >= 0 [Nm], got {residual_std!r}") from None
    if std.ndim == 0:
        std = np.full(n, float(std))
    std = vector(std, n, "residual_std")
    if np.any(std < 0):
        raise InputError(f"residual_std must be >= 0 [Nm], got {std}")
    return std**2


_DEFAULT_RULE = DampingRule()
_STD_FLOOR = 1e-3  # a zero std among nonzero ones counts as this fraction of the largest
METHODS = ("map", "damped")


class ForceEstimator:
    """Eqs. (10)/(11) with the noise model and the regularization fixed once: what
    ``estimate_forces`` computes, without re-checking its settings at every call (the
    sensor builds one and calls ``estimate`` every tick).

    Args: as ``estimate_forces`` (residual_std, method, damping, force_scale, full_wrench).
    """

    def __init__(self, n: int, residual_std: float | np.ndarray = 0.0, method: str = "damped",
                 damping: DampingRule | None = None, force_scale: float = 50.0,
                 full_wrench: bool = False) -> None:
        if method not in METHODS:
            raise InputError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
        rule = _DEFAULT_RULE if damping is None else damping
        if not isinstance(rule, DampingRule):
            raise InputError(f"damping must be a DampingRule or None, got {damping!r}")
        force_scale = scalar(force_scale, "force_scale [N]", 0.0, strict=True)
        self.method, self.rule, self.full_wrench = method, rule, bool(full_wrench)
        self.var = var = _residual_var(residual_std, n)
        sigma = math.sqrt(var) if isinstance(var, float) else float(np.sqrt(np.max(var)))
        self.weight: Array | None = None
        if method == "map" and isinstance(var, np.ndarray) and sigma > 0 and var.min() < var.max():
            self.weight = sigma / np.maximum(np.sqrt(var), _STD_FLOOR * sigma)  # whitened: all joints at sigma_ref
        self.lam = sigma / force_scale if method == "map" else None
        self._svd: Any = None  # LAPACK's SVD, imported on first use: a residual-only run needs no SciPy

    def prepare(self) -> None:
        """Load LAPACK now (SciPy's import takes about 0.1 s), so that no estimate stalls on it."""
        from scipy.linalg.lapack import dgesvd

        self._svd = dgesvd

    def estimate(self, state: ModelState, r: Array, links: Sequence[int], points: Sequence[Array],
                 local: Sequence[Array] | None = None) -> ForceEstimate:
        """The estimate for contacts already checked (int links in 1..n, finite (3,) float
        base-frame points [m]) and a finite (n,) residual r [Nm]; ``local``: the same points
        in their links' frames, when the caller has them."""
        full = self.full_wrench
        at = local if local is not None else [None] * len(links)
        if len(links) == 1:
            A = _jacobian_t(state, links[0], points[0], full, at[0])  # (n, m)
        else:
            A = np.hstack([_jacobian_t(state, link, p, full, x) for link, p, x in zip(links, points, at, strict=True)])
        n, m = A.shape
        if self.weight is not None:
            A = A * self.weight[:, None]
        # LAPACK's SVD by QR iteration (faster than divide and conquer at this size) called
        # directly (numpy's wrapper costs twice the decomposition of so small a matrix); thin
        # unless the null space is needed (m > n)
        if self._svd is None:
            self.prepare()
        U, s, Vt, info = self._svd(A, 1, int(m > n))  # compute_uv, full_matrices
        if info != 0:
            U, s, Vt = np.linalg.svd(A, full_matrices=m > n)
        values = s.tolist()  # a few floats: cheaper in Python than as NumPy scalars
        s_max, s_min = (values[0], values[-1]) if values else (0.0, 0.0)
        tolerance = self.rule.rank_tolerance * s_max
        full_rank = s_min > tolerance and len(values) == m
        rank = m if full_rank else sum(v > tolerance for v in values) if s_max > 0 else 0
        lam = self.lam if self.lam is not None else self.rule.damping(values[rank - 1]) if rank else 0.0
        if rank < len(values):
            s, U = s[:rank], U[:, :rank]
        # s / (s^2 + lambda^2) in floats: one array instead of three for so few values
        inv = 1.0 / s if lam == 0.0 else np.array([v / (v * v + lam * lam) for v in values[:rank]])
        w_r = r if self.weight is None else r * self.weight
        x = (inv * (w_r @ U)) @ (Vt if rank == m else Vt[:rank])
        condition = s_max / s_min if rank == m and s_min > 0 else np.inf
        if full:
            per = x.reshape(-1, 6)
            return ForceEstimate(per[:, :3], per[:, 3:], rank, condition, lam, (U, inv, Vt, self.weight, self.var))
        return ForceEstimate(x.reshape(-1, 3), None, rank, condition, lam, (U, inv, Vt, self.weight, self.var))

    def estimate_many(self, A: Array, r: Array) -> list[ForceEstimate]:
        """``estimate`` for N configurations at once (the offline fast path), from their
        stacked J^T (N, n, m) and residuals r (N, n) [Nm]: one batched SVD, the rank and the
        regularization per configuration (equal to N calls of ``estimate`` to rounding)."""
        N, n, m = A.shape
        if self.weight is not None:
            A = A * self.weight[:, None]
        U, s, Vt = np.linalg.svd(A, full_matrices=m > n)
        s_max = s[:, 0]
        keep = s > (self.rule.rank_tolerance * s_max)[:, None]
        rank = keep.sum(axis=1)
        if self.lam is not None:
            lam = np.full(N, self.lam)
        else:
            s_min = np.take_along_axis(s, np.maximum(rank - 1, 0)[:, None], axis=1)[:, 0]
            lam = np.where(rank > 0, self.rule.dampings(s_min), 0.0)
        inv = np.divide(s, s * s + (lam * lam)[:, None], out=np.zeros_like(s), where=keep)
        w_r = r if self.weight is None else r * self.weight
        x = np.einsum("kj,kjm->km", inv * np.einsum("knj,kn->kj", U, w_r), Vt[:, : s.shape[1]])
        full_rank = (rank == m) & (s[:, -1] > 0)
        condition = np.divide(s_max, s[:, -1], out=np.full(N, np.inf), where=full_rank)
        per = x.reshape(N, -1, 6 if self.full_wrench else 3)
        forces, moments = per[:, :, :3], per[:, :, 3:] if self.full_wrench else None
        out = [ForceEstimate(forces[k], None if moments is None else moments[k], int(rank[k]),
                             float(condition[k]), float(lam[k]),
                             (U[k, :, : rank[k]], inv[k, : rank[k]], Vt[k], self.weight, self.var))
               for k in range(N)]
        if self.weight is None and not isinstance(self.var, np.ndarray):  # every force_std at once
            std = np.sqrt(np.einsum("kij,ki->kj", np.square(Vt[:, : s.shape[1]]), np.square(inv)) * self.var)
            for e, std_k in zip(out, std.reshape(N, -1, 6 if self.full_wrench else 3)[:, :, :3]):
                e._derived["force_std"] = std_k
        return out


def estimate_forces(state: ModelState, residual: Any, contacts: Sequence[ContactPoint],
                    full_wrench: bool = False, residual_std: float | np.ndarray = 0.0,
                    damping: DampingRule | None = None, method: Literal["map", "damped"] = "damped",
                    force_scale: float = 50.0) -> ForceEstimate:
    """Contact forces from the residual at known contact points, eqs. (10)/(11).

    Args:
        state: the tick's ModelState (the observer's ``state``).
        residual: (n,) residual r [Nm] (~ tau_ext).
        contacts: k >= 1 contact points (link, base-frame point [m]).
        full_wrench: also estimate a moment per contact (6 unknowns each, eq. (4)).
        residual_std: standard deviation [Nm] of the residual noise, scalar or (n,):
            it sets the regularization of ``method="map"`` and is propagated to
            ``covariance``.
        damping: the damped-least-squares rule of ``method="damped"`` (default
            ``DampingRule()``; ``DampingRule.none()`` for the plain pseudo-inverse).
        method: ``"map"`` (noise-aware, see the module docstring) or ``"damped"`` (the
            paper's rule, the default: what every caller got so far).
        force_scale: sigma_F, the prior standard deviation [N] of each force component (and
            [Nm] of each moment) of ``method="map"``: the size of forces one expects.

    Returns:
        The estimate with its rank, conditioning, observable projector, unobservable basis
        and covariance.
    """
    if not isinstance(state, ModelState):
        raise InputError(f"state must be the tick's ModelState (RobotModel.update(q, dq)), got {type(state).__name__}")
    n = state.robot.n
    r = vector(residual, n, "residual")
    estimator = ForceEstimator(n, residual_std, method, damping, force_scale, full_wrench)
    checked = _check_contacts(state, contacts)
    return estimator.estimate(state, r, [c.link for c in checked], [c.point for c in checked])
