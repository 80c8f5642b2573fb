"""``vfsensor estimate`` with a depth recording or a hand track of the same run: the camera
(or tracker) locates the contact, the residual fills in when they see none, and the
disagreement between the two is written."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from vfsensor.cli import main
from vfsensor.io.log import read_table
from vfsensor.sim.hands import EPISODE_GAP
from vfsensor.sim.scenarios import record_touches

pytestmark = pytest.mark.slow  # a simulated, rendered episode


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return record_touches(tmp_path_factory.mktemp("rec") / "touch", seed=3, duration=3.0, hands=1, noise=False)


@pytest.mark.parametrize("source", ["camera", "hands"])
def test_estimate_with_a_recording_or_a_hand_track(recording: Path, tmp_path: Path, source: str,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out.csv"
    seeing = ["--recording", str(recording)] if source == "camera" else ["--hands", str(recording / "hands.csv")]
    main(["estimate", str(recording / "joints.csv"), "--robot", "lwr4", *seeing, "--gain", "100", "--out", str(out)])
    assert "contact(s) detected" in capsys.readouterr().out
    res = read_table(out, text=["kind", "c1_source", "c2_source"])
    truth = read_table(recording / "truth.csv")
    t = np.asarray(res["t"])
    pressing = np.flatnonzero(np.asarray(truth["h1_contact"]) > 0)
    pressing = pressing[np.linalg.norm([truth[f"h1_{a}"][pressing] for a in "xyz"], axis=0) > 4.0]  # a firm press
    assert len(pressing) > 5
    checked, gaps = 0, []
    for i in pressing:
        k = int(np.searchsorted(t, truth["t"][i]))  # the log's sample at the frame
        if res["contact"][k] != 1 or res["c1_source"][k] != source:
            continue
        checked += 1
        p_true = np.array([truth[f"h1_p{a}"][i] for a in "xyz"])
        f_true = np.array([truth[f"h1_{a}"][i] for a in "xyz"])
        point = np.array([res[f"c1_{a}"][k] for a in "xyz"])
        force = np.array([res[f"f1_{a}"][k] for a in "xyz"])
        assert np.linalg.norm(point - p_true) < 0.02
        assert np.linalg.norm(force - f_true) < 0.25 * np.linalg.norm(f_true) + 1.0
        gaps.append(res["c1_disagreement"][k])
    assert checked > 0.7 * len(pressing)  # the camera (tracker) gave the point at most frames
    assert np.all(np.asarray(gaps) < 0.02)  # the camera's point is among those the residual allows
    sources = set(np.asarray(res["c1_source"], dtype=object)[np.asarray(res["contact"]) == 1])
    assert sources <= {source, "residual"}
    # the second episode starts elsewhere after a pause: the sensor restarts, no false contact
    second = t >= t[0] + 1.5 + EPISODE_GAP
    start = np.flatnonzero(second)[0]
    assert res["valid"][start] == 0 and not np.any(np.asarray(res["contact"])[start: start + 250])
