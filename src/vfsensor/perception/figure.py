"""A figure like the paper's Fig. 10 / 12: the depth image with the robot filtered out, the
human points near the robot, and the located contact points (matplotlib, Agg backend).

What the figure shows, as its legend (below the image, off the data) says:

* colour: the depth [m] of every pixel the camera measured, the colour bar's scale;
* grey: the robot, removed from the image by the self-filter (its own model rendered at the
  measured joint positions);
* orange: the points of the person (a hand and forearm) found near the robot;
* a ring: a located contact point, labelled with its link (one colour per contact: red,
  green, cyan, magenta); a plus of the same colour: the palm centre it was found from;
* a white cross: the true contact point (simulation only).
"""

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
ROBOT_GREY = (0.55, 0.55, 0.55, 0.85)  # RGBA of the pixels the self-filter removed
HAND_ORANGE = "orange"  # the person's points near the robot


def plot_perception(path: str | Path, camera: DepthCamera, depth: Any, info: FrameInfo,
                    contacts: Sequence[LocatedContact], truth: Any = None, title: str = "",
                    crop: bool = True) -> Path:
    """Save :func:`perception_figure` of one processed frame as a PNG at ``path``; return ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig = perception_figure(camera, depth, info, contacts, truth, title, crop)
    fig.savefig(path)
    plt.close(fig)
    return path


def perception_figure(camera: DepthCamera, depth: Any, info: FrameInfo, contacts: Sequence[LocatedContact],
                      truth: Any = None, title: str = "", crop: bool = True) -> Any:
    """The figure of one processed frame, its legend below the image.

    Args:
        camera: the depth camera.
        depth: (H, W) depth image [m].
        info: ``DepthPerception.last`` after processing the frame.
        contacts: the located contacts (red: first, green: second, ...).
        truth: optional (k, 3) true contact points [m], base frame (drawn as white crosses).
        title: figure title.
        crop: zoom on the robot's region (with a border).

    Returns:
        The matplotlib Figure.
    """
    from matplotlib import patheffects
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    d = np.where(camera.valid(depth), depth, np.nan).astype(float)
    shown = d.copy()
    robot = info.filter.robot if info.filter is not None else np.zeros(camera.shape, bool)
    shown[robot] = np.nan
    fig, ax = plt.subplots(figsize=(7.5, 7.0), dpi=110)
    outline = [patheffects.withStroke(linewidth=3, foreground="black")]  # white marks on any depth
    im = ax.imshow(shown, cmap="viridis", interpolation="nearest")
    overlay = np.zeros((*camera.shape, 4))
    overlay[robot] = ROBOT_GREY  # the filtered robot
    ax.imshow(overlay, interpolation="nearest")
    for cluster in info.clusters:
        uv, _ = camera.project(cluster.points)
        ax.scatter(uv[:, 0], uv[:, 1], s=2, c=HAND_ORANGE, alpha=0.6, linewidths=0)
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
            ax.plot(uv[:, 0], uv[:, 1], "x", ms=7, color="white", mew=1.5, path_effects=outline)
    if crop and info.filter is not None and info.filter.roi[1] > info.filter.roi[0]:
        r0, r1, c0, c1 = info.filter.roi
        m = 40
        ax.set_xlim(max(0, c0 - m), min(camera.width, c1 + m))
        ax.set_ylim(min(camera.height, r1 + m), max(0, r0 - m))
    fig.colorbar(im, ax=ax, label="depth [m]", shrink=0.8)
    ring = CONTACT_COLOURS[0]
    handles = [Patch(facecolor=ROBOT_GREY, edgecolor="none", label="robot, removed by the self-filter"),
               Patch(facecolor=HAND_ORANGE, edgecolor="none", label="person's points near the robot (hand)"),
               Line2D([], [], ls="none", marker="o", ms=8, mfc="none", mec=ring, mew=2.0,
                      label="located contact point (one colour each)"),
               Line2D([], [], ls="none", marker="+", ms=8, color=ring, mew=1.5, label="palm centre it was found from"),
               Line2D([], [], ls="none", marker="x", ms=7, color="white", mew=1.5, path_effects=outline,
                      label="true contact point")]
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.09), ncol=2, fontsize=8,
              frameon=False)
    ax.set_title(title or "a processed depth frame", fontsize=9)
    ax.set_xlabel("u [px]")
    ax.set_ylabel("v [px]")
    fig.tight_layout()
    return fig
