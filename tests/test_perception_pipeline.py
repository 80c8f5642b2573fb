"""The whole perception step on simulated noisy Kinect frames: single and double touches
at random points of links 3..7, scored against MuJoCo's true contacts and segmentation."""

from __future__ import annotations

import numpy as np
import pytest

from vfsensor.errors import InputError
from vfsensor.model import RobotModel
from vfsensor.perception.pipeline import DepthPerception
from vfsensor.sim.hands import TouchFrame, simulate_touches


@pytest.fixture(scope="module", params=[1, 2], ids=["single", "double"])
def scored(request: pytest.FixtureRequest, lwr4: RobotModel) -> dict[str, np.ndarray]:
    """Errors and pixel counts over 3 episodes (4.5 s, 135 frames) of 1 or 2 hands."""
    frames: list[TouchFrame] = simulate_touches(seed=20 + request.param, duration=4.5, hands=request.param)
    perception = DepthPerception(lwr4, frames[0].camera)
    out: dict[str, list] = {"tracker": [], "tracker_link": [], "depth": [], "depth_link": [], "pixels": []}
    for f in frames:
        tracked = perception.process(f.q, f.depth, f.hands)
        found = perception.process(f.q, f.depth)
        mask = perception.last.filter.robot
        robot, hand = (f.link >= 0) & (f.depth > 0), (f.hand > 0) & (f.depth > 0)
        out["pixels"].append([(robot & ~mask).sum(), robot.sum(), (hand & mask).sum(), hand.sum()])
        for k in np.flatnonzero(f.truth_link > 0):
            truth = f.truth_point[k]
            mine = [c for c in tracked if np.array_equal(c.source, f.hands[k])]
            out["tracker"].append(np.linalg.norm(mine[0].point - truth) if mine else np.inf)
            out["tracker_link"].append(bool(mine) and mine[0].link == f.truth_link[k])
            near = min(found, key=lambda c: np.linalg.norm(c.point - truth)) if found else None
            out["depth"].append(np.linalg.norm(near.point - truth) if near else np.inf)
            out["depth_link"].append(near is not None and near.link == f.truth_link[k])
    perception.close()
    return {k: np.array(v) for k, v in out.items()}


def test_enough_contacts(scored) -> None:
    assert len(scored["tracker"]) >= 60


def test_tracker_hands_localization(scored) -> None:
    e = scored["tracker"]
    assert np.median(e) < 0.01 and np.percentile(e, 95) < 0.02
    assert np.mean(scored["tracker_link"]) >= 0.99


def test_depth_hands_localization(scored) -> None:
    # hands found in the noisy depth (std 1.5e-3 z^2, 1.4 cm at 3 m) by a palm-sphere fit;
    # a palm mostly hidden (behind its forearm, or in front of the arm within the filter's
    # margin) can be missed for a whole touch, hence the looser link rate
    e = scored["depth"]
    assert np.median(e) < 0.01 and np.percentile(e, 95, method="nearest") < 0.02
    assert np.mean(scored["depth_link"]) >= 0.95


def test_self_filter_against_segmentation(scored) -> None:
    robot_left, robot, hand_removed, hand = scored["pixels"].sum(axis=0)
    assert robot_left / robot < 0.005
    assert hand_removed / hand < 0.005


def test_bad_input(lwr4: RobotModel) -> None:
    from vfsensor.perception.camera import DepthCamera

    cam = DepthCamera.from_fovy(45.6, 64, 48, np.eye(4))
    p = DepthPerception(lwr4, cam)
    try:
        assert p.process(np.zeros(7), np.zeros((48, 64))) == []  # robot behind the camera: nothing
        with pytest.raises(InputError, match="48x64"):
            p.process(np.zeros(7), np.zeros((480, 640)))
        with pytest.raises(InputError, match="partly NaN"):
            p.process(np.zeros(7), np.zeros((48, 64)), [[0.1, np.nan, 0.5]])
        # an untracked hand (all NaN) is skipped
        assert p.process(np.zeros(7), np.zeros((48, 64)), [[np.nan] * 3, [0.08, 0.0, 0.6]])[0].link >= 1
        with pytest.raises(InputError):
            p.process(np.full(7, np.nan), np.zeros((48, 64)))
    finally:
        p.close()
