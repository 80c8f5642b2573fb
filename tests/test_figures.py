"""The demo's figures explain what they show: every legend term named, the force's frame stated,
and each legend outside the data it labels."""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
import pytest

from vfsensor import report
from vfsensor.experiments.control import Run
from vfsensor.perception.camera import DepthCamera
from vfsensor.perception.figure import perception_figure


def overlaps(a: Any, b: Any) -> bool:
    """Whether two display-space boxes share area (a touching edge does not count)."""
    return a.x0 < b.x1 - 1 and b.x0 < a.x1 - 1 and a.y0 < b.y1 - 1 and b.y0 < a.y1 - 1


def legend_texts(ax: Any) -> list[str]:
    legend = ax.get_legend()
    assert legend is not None
    return [t.get_text() for t in legend.get_texts()] + [legend.get_title().get_text()]


@pytest.fixture
def run() -> Run:
    """Two contacts over 2 s at 100 Hz, with forces and a residual of the right shapes."""
    hands: Any = [SimpleNamespace(label="h1", link=6), SimpleNamespace(label="h2", link=3)]
    run = Run(hands)
    t = np.linspace(0.0, 2.0, 200)
    rng = np.random.default_rng(0)
    run.t = list(t)
    run.residual = list(rng.normal(size=(200, 7)))
    run.tau_ext = list(rng.normal(size=(200, 7)))
    for h in ("h1", "h2"):
        for store in (run.force, run.true_force, run.seen_force, run.error):
            store[h] = list(rng.normal(size=(200, 3)))
    return run


def test_the_run_figure_names_each_term_and_keeps_its_legends_off_the_data(run: Run) -> None:
    fig = report.run_figure(run, "two contacts")
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()  # type: ignore[attr-defined]
    axes = fig.axes
    assert len(axes) == 4  # the residual, a force panel per contact, the points' motion
    for ax in axes:
        box = ax.get_legend().get_window_extent(renderer)
        for other in axes:
            assert not overlaps(box, other.get_window_extent(renderer)), ax.get_ylabel()
    residual = " ".join(legend_texts(axes[0]))
    assert "r1: joint 1" in residual and "r7: joint 7" in residual and "tau_ext: true" in residual
    for ax, link in zip(axes[1:3], (6, 3)):
        terms = legend_texts(ax)
        assert {"F^: estimate", "F: true force", "PF: observable\npart of F"} <= set(terms)
        assert {"x (base frame)", "y (base frame)", "z (base frame)"} <= set(terms)
        assert f"link {link}" in ax.get_ylabel() and "[N]" in ax.get_ylabel()
    assert "base frame" in fig._suptitle.get_text()  # type: ignore[attr-defined]
    assert "contact 2 (link 3)" in legend_texts(axes[3])
    plt.close(fig)


def test_the_camera_figure_says_what_grey_and_orange_are() -> None:
    camera = DepthCamera.from_fovy(45.0, 160, 120, np.eye(4))
    depth = np.full(camera.shape, 2.0)
    robot = np.zeros(camera.shape, bool)
    robot[40:80, 70:90] = True
    hand = np.array([[0.05, 0.0, 2.0], [0.06, 0.01, 2.0]])  # in front of the camera, base = optical frame
    info: Any = SimpleNamespace(filter=SimpleNamespace(robot=robot, roi=(40, 80, 70, 90)),
                                clusters=[SimpleNamespace(points=hand)])
    contact: Any = SimpleNamespace(link=4, point=np.array([0.04, 0.0, 2.0]), source=hand[0])
    fig = perception_figure(camera, depth, info, [contact], truth=[[0.04, 0.0, 2.0]])
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()  # type: ignore[attr-defined]
    image = fig.axes[0]
    legend = image.get_legend()
    assert not overlaps(legend.get_window_extent(renderer), image.get_window_extent(renderer))
    texts = [t.get_text() for t in legend.get_texts()]
    assert "robot, removed by the self-filter" in texts
    assert "person's points near the robot (hand)" in texts
    assert {"located contact point (one colour each)", "true contact point"} <= set(texts)
    grey, orange = (h.get_facecolor() for h in legend.legend_handles[:2])
    assert np.allclose(grey[:3], (0.55, 0.55, 0.55)) and np.allclose(orange[:3], (1.0, 0.647, 0.0), atol=1e-3)
    plt.close(fig)
