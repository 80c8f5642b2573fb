"""Camera-free contact localization: the point of a link whose force best explains r.

Without a camera, the residual alone must say where the contact is. For the isolated
link (and the links distal to it, which the isolation cannot rule out when the force
happens to do no work on the distal joints) every candidate point of the sampled surface
is scored by how well one pure force there reproduces the residual, min_F ||r - J^T F||,
the scoring of the contact particle filter (Manuelli & Tedrake 2016) without the friction
cone. Surface points on one line of action explain r equally well; the candidate nearest
to the line's middle among the equally good ones is taken, so expect centimetres of error
along the force direction: use a camera where that matters.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from vfsensor._checks import vector
from vfsensor.errors import InputError
from vfsensor.model import ModelState, RobotModel
from vfsensor.perception.surface import sample_surface

Array = NDArray[np.float64]


class ProprioceptiveLocalizer:
    """Contact point from the residual alone.

    Args:
        robot: the robot model.
        spacing: spacing [m] of the candidate surface points.
        tolerance: candidates whose fit residual is within ``tolerance`` [Nm] of the best
            are equally good; their centroid-nearest member is returned.
    """

    def __init__(self, robot: str | RobotModel, spacing: float = 0.02, tolerance: float = 0.05) -> None:
        self.robot = RobotModel.load(robot)
        if not spacing > 0 or not tolerance >= 0:
            raise InputError(f"spacing must be > 0 m and tolerance >= 0 Nm, got {spacing}, {tolerance}")
        self.candidates, _ = sample_surface(self.robot, spacing)
        self.tolerance = float(tolerance)

    def locate(self, state: ModelState, residual: Any, link: int) -> tuple[int, Array, float]:
        """Best single-contact hypothesis on ``link`` or a more distal link.

        Args:
            state: the model at the current (q, dq).
            residual: (n,) residual [Nm] (bias removed).
            link: the isolated link (1-based).

        Returns:
            (link, point (3,) [m] base frame, fit residual [Nm]).
        """
        r = vector(residual, self.robot.n, "residual")
        first = self.robot.link_index(link)
        best: tuple[float, int, Array] | None = None
        for i in range(first, self.robot.n + 1):
            local = self.candidates[i]
            if not len(local):
                continue
            points = local @ state.rotations[i].T + state.positions[i]
            jl = state.point_jacobians(i, points)  # (m, 3, n)
            # least squares min_F ||r - J^T F|| for all candidates at once (normal equations,
            # regularized a hair so rank-deficient links solve too)
            A = jl @ jl.transpose(0, 2, 1) + 1e-9 * np.eye(3)
            F = np.linalg.solve(A, (jl @ r)[:, :, None])[:, :, 0]
            fits = np.linalg.norm(r[None, :] - np.einsum("mkn,mk->mn", jl, F), axis=1)
            good = np.flatnonzero(fits <= fits.min() + self.tolerance)
            centre = points[good].mean(axis=0)
            k = good[np.argmin(np.linalg.norm(points[good] - centre, axis=1))]
            if best is None or fits[k] < best[0] - self.tolerance:
                best = (float(fits[k]), i, points[k])
        if best is None:
            raise InputError(f"robot {self.robot.name} has no collision geometry on links {first}..{self.robot.n}")
        return best[1], best[2], best[0]
