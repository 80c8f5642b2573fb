"""A figure like the paper's Fig. 10 / 12: the depth image with the robot filtered out, the
human points near the robot, and the located contact points (matplotlib, Agg backend)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from vfsensor.perception.camera import DepthCamera
from vfsensor.perception.localization import LocatedContact
from vfsensor.perception.pipeline import FrameInfo

CONTACT_COLOURS = ("red", "lime", "cyan", "magenta")


def plot_perception(path: str | Path, camera: DepthCamera, depth: Any, info: FrameInfo,
                    contacts: Sequence[LocatedContact], truth: Any = None, title: str = "",
                    crop: bool = True) -> Path:
    """Save a PNG of one processed frame.

    Args:
        path: output PNG.
        camera: the depth camera.
        depth: (H, W) depth image [m].
        info: ``DepthPerception.last`` after processing the frame.
        contacts: the located contacts (red: first, green: second, ...).
        truth: optional (k, 3) true contact points [m] (drawn as white crosses).
        title: figure title.
        crop: zoom on the robot's region (with a border).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    d = np.where(camera.valid(depth), depth, np.nan).astype(float)
    shown = d.copy()
    robot = info.filter.robot if info.filter is not None else np.zeros(camera.shape, bool)
    shown[robot] = np.nan
    fig, ax = plt.subplots(figsize=(7.5, 6.0), dpi=110)
    im = ax.imshow(shown, cmap="viridis", interpolation="nearest")
    overlay = np.zeros((*camera.shape, 4))
    overlay[robot] = (0.55, 0.55, 0.55, 0.85)  # the filtered robot, in grey
    ax.imshow(overlay, interpolation="nearest")
    for cluster in info.clusters:
        uv, _ = camera.project(cluster.points)
        ax.scatter(uv[:, 0], uv[:, 1], s=2, c="orange", alpha=0.6, linewidths=0)
    for i, c in enumerate(contacts):
        colour = CONTACT_COLOURS[i % len(CONTACT_COLOURS)]
        uv, _ = camera.project(np.vstack([c.point, c.source]))
        ax.plot(*uv[0], "o", ms=9, mfc="none", mec=colour, mew=2.0)
        ax.plot(*uv[1], "+", ms=9, color=colour, mew=1.5)
        ax.annotate(f"link {c.link}", uv[0], xytext=(8, -8), textcoords="offset points", color=colour, fontsize=9)
    if truth is not None:
        t = np.asarray(truth, float).reshape(-1, 3)
        t = t[np.isfinite(t).all(axis=1)]
        if len(t):
            uv, _ = camera.project(t)
            ax.plot(uv[:, 0], uv[:, 1], "x", ms=7, color="white", mew=1.5)
    if crop and info.filter is not None and info.filter.roi[1] > info.filter.roi[0]:
        r0, r1, c0, c1 = info.filter.roi
        m = 40
        ax.set_xlim(max(0, c0 - m), min(camera.width, c1 + m))
        ax.set_ylim(min(camera.height, r1 + m), max(0, r0 - m))
    fig.colorbar(im, ax=ax, label="depth [m]", shrink=0.8)
    ax.set_title(title or "robot filtered (grey), human points (orange), contacts (o), sources (+), truth (x)",
                 fontsize=9)
    ax.set_xlabel("u [px]")
    ax.set_ylabel("v [px]")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path
