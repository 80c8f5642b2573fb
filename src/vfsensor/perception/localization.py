"""Contact point localization (paper Sect. IV, Algorithm 1): the robot-surface point
closest to each hand (or other human point), and its link.

``ContactLocalizer`` is the fast, exact version: the closest point on the surface of the
collision primitives (``RobotSurface``), per-link structures precomputed in link frames.
``Algorithm1Localizer`` is the paper's algorithm as written: the nearest vertex of the
sampled link meshes, all vertices moved to the base frame every call. It is the
reference the tests and the benchmark compare against.

A contact on the fixed base (link 0) produces no joint torque and is not reported.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vfsensor._checks import scalar
from vfsensor.model import RobotModel
from vfsensor.perception.surface import RobotSurface, check_points, sample_surface

Array = NDArray[np.float64]


@dataclass(frozen=True)
class LocatedContact:
    """One located contact.

    Attributes:
        link: the touched link, 1-based.
        point: (3,) contact point [m], base frame, on the robot surface.
        distance: distance [m] from the hand / human point to the surface (< 0: inside).
        source: (3,) the hand / human point [m] it came from, base frame.
    """

    link: int
    point: Array
    distance: float
    source: Array


def check_hands(hands: Any, name: str = "hands") -> Array:
    """``hands`` as a finite (k, 3) array [m]; a single (3,) point is accepted as (1, 3)."""
    return check_points(hands, name, ": drop untracked hands first")


class ContactLocalizer:
    """The closest robot-surface point of each hand, exact on the collision primitives.

    Args:
        robot: the robot model.
        max_distance: a hand farther than this from the surface [m] is not in contact.
        surface: the robot's surface structures, when another localizer already built them.
    """

    def __init__(self, robot: RobotModel, max_distance: float = 0.05, surface: RobotSurface | None = None) -> None:
        self.robot, self.max_distance = robot, scalar(max_distance, "max_distance [m]", 0.0, strict=True)
        self.surface = surface or RobotSurface(robot)

    def locate(self, q: Any, hands: Any, placements: tuple[Array, Array] | None = None) -> list[LocatedContact]:
        """Contacts of the hands at joint positions q.

        Args:
            q: (n,) joint positions [rad].
            hands: (k, 3) hand positions [m], base frame (k <= 2 in the paper; any k works).
            placements: link frames (R (n+1,3,3), p (n+1,3)) at q if already computed.

        Returns:
            one LocatedContact per hand within ``max_distance`` of the arm (not the base),
            in the order of ``hands``.
        """
        q = self.robot.check_q(q)
        return self.nearest(check_hands(hands), placements or self.robot.link_placements(q))

    def nearest(self, hands: Array, placements: tuple[Array, Array]) -> list[LocatedContact]:
        """``locate`` for checked inputs: finite (k, 3) hands [m] and the link frames."""
        if len(hands) == 0:
            return []
        res = self.surface.query(None, hands, placements)
        distance, link = res.distance.tolist(), res.link.tolist()
        return [LocatedContact(link[i], res.point[i], distance[i], hands[i].copy())  # (the query's own rows)
                for i in range(len(hands)) if distance[i] <= self.max_distance and link[i] >= 1]


class Algorithm1Localizer:
    """The paper's Algorithm 1, vectorized: nearest vertex of the sampled link surfaces.

    Args:
        robot: the robot model.
        max_distance: contact threshold [m] on the hand-to-vertex distance.
        spacing: vertex spacing [m] of the sampled meshes (Fig. 5 uses triangles).
    """

    def __init__(self, robot: RobotModel, max_distance: float = 0.05, spacing: float = 0.005) -> None:
        self.robot, self.max_distance = robot, float(max_distance)
        meshes, _ = sample_surface(robot, spacing)
        self.vertices = np.vstack(meshes)
        self.vertex_link = np.concatenate([np.full(len(m), i, dtype=np.intp) for i, m in enumerate(meshes)])

    def locate(self, q: Any, hands: Any) -> list[LocatedContact]:
        """Same contract as ``ContactLocalizer.locate``."""
        q = self.robot.check_q(q)
        h = check_hands(hands)
        R, p = self.robot.link_placements(q)
        # every vertex to the base frame, as the paper's mesh[i].vertex[k]
        world = np.einsum("vij,vj->vi", R[self.vertex_link], self.vertices) + p[self.vertex_link]
        out = []
        for hand in h:
            d2 = np.einsum("vi,vi->v", world - hand, world - hand)
            k = int(np.argmin(d2))
            dist = float(np.sqrt(d2[k]))
            link = int(self.vertex_link[k])
            if dist <= self.max_distance and link >= 1:
                out.append(LocatedContact(link, world[k].copy(), dist, hand.copy()))
        return out
