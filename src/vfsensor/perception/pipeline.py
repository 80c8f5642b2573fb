"""The whole per-frame perception step (paper Fig. 4): depth image -> robot filtered out ->
human points -> contact points on the robot surface.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from vfsensor._checks import scalar
from vfsensor.errors import InputError
from vfsensor.model import RobotModel
from vfsensor.perception.camera import DepthCamera
from vfsensor.perception.humans import HumanCluster, HumanExtractor, tracked_hands
from vfsensor.perception.localization import ContactLocalizer, LocatedContact
from vfsensor.perception.self_filter import FilterResult, SelfFilter

Array = NDArray[np.float64]


def _block_reduce(ufunc: np.ufunc, image: NDArray[np.floating], b: int, fill: float) -> NDArray[np.floating]:
    """``ufunc`` (np.minimum / np.maximum) over the b x b pixel blocks of ``image`` (h, w), the
    last partial blocks padded with ``fill``: (ceil(h / b), ceil(w / b)), rows then columns."""
    h, w = image.shape
    padded = np.full((-(-h // b) * b, -(-w // b) * b), fill, dtype=image.dtype)
    padded[:h, :w] = image
    rows = padded[0::b].copy()
    for i in range(1, b):
        ufunc(rows, padded[i::b], out=rows)
    out = rows[:, 0::b].copy()
    for j in range(1, b):
        ufunc(out, rows[:, j::b], out=out)
    return out


@dataclass
class FrameInfo:
    """What the last ``process`` call saw and how long each part took.

    Attributes:
        filter: the self-filter result (None when tracker hands were given).
        clusters: the human clusters found in the depth image.
        hands: the hand / human points used, (k, 3) [m].
        timings: milliseconds per part: "self_filter", "human_extraction", "localization".
    """

    filter: FilterResult | None = None
    clusters: list[HumanCluster] = field(default_factory=list)
    hands: Array = field(default_factory=lambda: np.zeros((0, 3)))
    timings: dict[str, float] = field(default_factory=dict)


class DepthPerception:
    """Contacts from a depth image (and optionally tracked hand positions).

    With ``hands`` given (an external hand tracker, the paper's setting) the contacts are the
    closest surface points of the hands. Without, the robot is filtered out of the depth
    image, the human points near the robot are clustered (at most two clusters), and each
    cluster's representative point is localized.

    A forearm pointing at the camera hides its own palm: the few palm points left form a
    small cluster, and the forearm's near end, if it passes close to a link, is a second
    cluster that looks like a touching palm. So when more clusters touch than there are
    hands, a cluster clearly in front of another one of the same body (their depth-continuous
    image regions are one or border each other, the first nearer the camera by
    ``occlusion_jump``) is taken as the forearm hiding that palm and dropped.

    Args:
        robot: the robot model.
        camera: the calibrated depth camera.
        max_distance: a tracked hand (a palm centre, a palm radius of about 4.5 cm off the
            surface when touching) farther than this from the surface [m] is no contact.
        contact_gap: a human cluster touches when its estimated gap to the robot is below this [m].
        human_distance: non-robot points closer than this to the robot surface [m] are human.
        max_points: at most this many candidate points are examined (evenly subsampled).
        min_height: points lower than this above the base plane [m] belong to the floor or
            table the robot stands on and are ignored (None: keep all).
        filter_kw: options of ``SelfFilter`` (margin, sigma_coef, k_sigma, ...).
        human_kw: options of ``HumanExtractor`` (link_gap, min_points, band, ...).
        edge_jump: neighbouring pixels whose depths differ by more than this [m] belong to
            different surfaces (about 3 depth-noise sigmas of a pixel difference at 3 m).
        occlusion_jump: a cluster this much nearer the camera [m] than a bordering one hides it.
    """

    def __init__(self, robot: str | RobotModel, camera: DepthCamera, max_distance: float = 0.07,
                 contact_gap: float = 0.015, human_distance: float = 0.08, max_points: int = 3000,
                 min_height: float | None = 0.03,
                 filter_kw: dict[str, Any] | None = None, human_kw: dict[str, Any] | None = None,
                 edge_jump: float = 0.06, occlusion_jump: float = 0.08) -> None:
        robot = RobotModel.load(robot)
        if not isinstance(camera, DepthCamera):
            raise InputError(f"camera must be a DepthCamera, got {type(camera).__name__}")
        if isinstance(max_points, bool) or not isinstance(max_points, (int, np.integer)) or max_points < 1:
            raise InputError(f"max_points must be a positive integer, got {max_points!r}")
        self.robot, self.camera = robot, camera
        self.localizer = ContactLocalizer(robot, max_distance)
        self.self_filter = SelfFilter(robot, camera, **(filter_kw or {}))
        # cluster representatives lie off the surface: a wider reach, the same structures
        self._cluster_localizer = ContactLocalizer(robot, human_distance + 0.1, self.localizer.surface)
        self.humans = HumanExtractor(self.localizer.surface, max_distance=human_distance, **(human_kw or {}))
        self.human_distance, self.max_points = human_distance, int(max_points)
        self.contact_gap = scalar(contact_gap, "contact_gap [m]", 0.0)
        self.min_height = min_height
        self.edge_jump = scalar(edge_jump, "edge_jump [m]", 0.0)
        self.occlusion_jump = scalar(occlusion_jump, "occlusion_jump [m]", 0.0)
        self.last = FrameInfo()

    def close(self) -> None:
        """Release the renderer."""
        self.self_filter.close()

    def candidates(self, depth: NDArray[np.floating], result: FilterResult) -> Array:
        """Non-robot points (N, 3) [m] that may lie within ``human_distance`` of the robot."""
        r0, r1, c0, c1 = result.roi
        if r1 <= r0:
            return np.zeros((0, 3))
        R = result.rendered
        dr = depth[r0:r1, c0:c1]
        # image-space prefilter: near the silhouette, at depths around the robot's
        z_near = float(R.min())  # inf off the silhouette
        if z_near == np.inf:
            z_near = self.camera.max_depth
        reach = int(np.ceil(max(self.camera.fx, self.camera.fy) * self.human_distance / z_near)) + 1
        # on blocks of b x b pixels (their min / max), the window grown by a block: as
        # conservative, and b^2 times less work for a robot that fills the image
        b = max(1, reach // 6)
        h, w = R.shape
        near = _block_reduce(np.minimum, R, b, np.inf)
        far = _block_reduce(np.maximum, np.where(np.isfinite(R), R, -np.inf), b, -np.inf)
        size = 2 * (reach // b + 1) + 1
        lo = ndimage.minimum_filter(near, size=size, mode="constant", cval=np.inf)
        hi = ndimage.maximum_filter(far, size=size, mode="constant", cval=-np.inf)
        # the depth bounds per block, the sensor's range folded in: two comparisons per pixel
        lo = np.maximum(lo - self.human_distance, self.camera.min_depth)
        hi = np.minimum(hi + self.human_distance, self.camera.max_depth)
        lo = np.repeat(np.repeat(lo, b, axis=0), b, axis=1)[:h, :w]
        hi = np.repeat(np.repeat(hi, b, axis=0), b, axis=1)[:h, :w]
        with np.errstate(invalid="ignore"):  # NaN depths compare False: no reading
            ok = dr >= lo
            ok &= dr <= hi
        ok &= ~result.robot[r0:r1, c0:c1]
        rows, cols = np.divmod(np.flatnonzero(ok), w)  # flat indices: cheaper than a 2-D nonzero
        pts = self.camera.camera_to_base(self.camera.to_camera(depth, rows + r0, cols + c0))
        if self.min_height is not None:
            pts = pts[pts[:, 2] >= self.min_height]  # the floor / table the robot stands on
        if len(pts) > self.max_points:
            pts = pts[np.linspace(0, len(pts) - 1, self.max_points).astype(int)]
        return pts

    def drop_occluders(self, clusters: list[HumanCluster], depth: NDArray[np.floating],
                       result: FilterResult) -> list[HumanCluster]:
        """The clusters without those in front of another one of the same body (a forearm
        hiding its palm).

        Each cluster's image region is the depth-continuous surface (no neighbour jump over
        ``edge_jump``) of non-robot pixels holding its points. A cluster is in front of
        another when their regions are one surface or border each other and its points are
        ``occlusion_jump`` nearer the camera (median depths).
        """
        r0, r1, c0, c1 = result.roi
        pix, z_med = [], []
        for c in clusters:
            uv, z = self.camera.project(c.points)
            pix.append((np.clip(np.rint(uv[:, 1]).astype(int), r0, r1 - 1),
                        np.clip(np.rint(uv[:, 0]).astype(int), c0, c1 - 1)))
            z_med.append(float(np.median(z)))
        # work in the clusters' bounding box, with room for their regions around it
        pad = 40
        rows = np.concatenate([p[0] for p in pix])
        cols = np.concatenate([p[1] for p in pix])
        b0, b1 = max(r0, int(rows.min()) - pad), min(r1, int(rows.max()) + pad + 1)
        a0, a1 = max(c0, int(cols.min()) - pad), min(c1, int(cols.max()) + pad + 1)
        z_img = depth[b0:b1, a0:a1].astype(float)
        with np.errstate(invalid="ignore"):
            valid = (z_img >= self.camera.min_depth) & (z_img <= self.camera.max_depth) & ~result.robot[b0:b1, a0:a1]
            z_img = np.where(valid, z_img, np.nan)
            jump_r = np.abs(np.diff(z_img, axis=0)) > self.edge_jump
            jump_c = np.abs(np.diff(z_img, axis=1)) > self.edge_jump
        edge = ~valid
        edge[1:] |= jump_r
        edge[:-1] |= jump_r
        edge[:, 1:] |= jump_c
        edge[:, :-1] |= jump_c
        labels, count = ndimage.label(~edge)
        grow = np.ones((5, 5), dtype=bool)  # across an edge band of up to 4 px
        regions, grown = [], []
        for r, c in pix:
            ids = np.unique(labels[r - b0, c - a0])
            table = np.zeros(count + 1, dtype=bool)
            table[ids[ids > 0]] = True
            regions.append(table[labels])
            grown.append(ndimage.binary_dilation(regions[-1], grow))
        front = {i for i in range(len(clusters)) for j in range(len(clusters))
                 if i != j and z_med[j] - z_med[i] > self.occlusion_jump and (grown[i] & regions[j]).any()}
        return [c for k, c in enumerate(clusters) if k not in front]

    def process(self, q: Any, depth: Any, hands: Any = None) -> list[LocatedContact]:
        """Contacts in one frame.

        Args:
            q: (n,) measured joint positions [rad] at the frame's time.
            depth: (H, W) depth image [m] (0/NaN/out of range: no reading).
            hands: optional (k, 3) tracked hand positions [m], base frame; all-NaN rows are
                untracked hands and are skipped.

        Returns:
            the located contacts (at most one per hand / cluster).
        """
        q = self.robot.check_q(q)
        D = self.camera.check_depth(depth)
        info = FrameInfo()
        t0 = time.perf_counter()
        placements = self.robot.link_placements(q)
        if hands is not None:
            h = tracked_hands(hands)
            t1 = time.perf_counter()
            contacts = self.localizer.locate(q, h, placements)
            info.hands, info.timings = h, {"self_filter": 0.0, "human_extraction": 0.0,
                                           "localization": 1e3 * (time.perf_counter() - t1)}
            self.last = info
            return contacts
        info.filter = self.self_filter.apply(q, D, placements, pad=self.human_distance)
        t1 = time.perf_counter()
        hands_max = self.humans.max_clusters
        # a couple of spare clusters: a forearm in front of a hidden palm may take a hand's place
        info.clusters = self.humans.extract(self.candidates(D, info.filter), placements, count=hands_max + 2)
        # a cluster touches when its estimated gap to the robot is below contact_gap; its
        # representative (the fitted palm centre) lies a palm radius out
        touching = [c for c in info.clusters if c.gap <= self.contact_gap]
        if len(touching) > hands_max:
            touching = self.drop_occluders(touching, D, info.filter)
        touching = touching[:hands_max]
        t2 = time.perf_counter()
        h = np.array([c.representative for c in touching]).reshape(-1, 3)
        contacts = self._cluster_localizer.locate(q, h, placements)
        t3 = time.perf_counter()
        info.hands = h
        info.timings = {"self_filter": 1e3 * (t1 - t0), "human_extraction": 1e3 * (t2 - t1),
                        "localization": 1e3 * (t3 - t2)}
        self.last = info
        return contacts
