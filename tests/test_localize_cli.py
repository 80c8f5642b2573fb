"""Recording folders (write, read, reject malformed ones) and ``vfsensor localize``."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from vfsensor.cli import main
from vfsensor.errors import InputError, LogFormatError
from vfsensor.io.log import read_table
from vfsensor.io.recording import read_depth, read_recording, write_depth, write_recording
from vfsensor.perception.camera import DepthCamera
from vfsensor.sim.scenarios import record_touches

pytestmark = pytest.mark.slow  # long simulations: not in the fast tier

@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One simulated episode (1.5 s, 45 frames) of two hands, written as a recording."""
    return record_touches(tmp_path_factory.mktemp("rec") / "touch", seed=5, duration=1.5, hands=2)


def test_recording_round_trip(recording: Path) -> None:
    rec = read_recording(recording, 7)
    assert len(rec) == 45 and rec.q.shape == (45, 7) and rec.hands is not None and rec.hands.shape == (45, 2, 3)
    assert rec.camera.width == 640 and rec.camera.fx == pytest.approx(570.937, abs=1e-3)
    depth = rec.depth(10)
    assert depth.shape == (480, 640) and depth.dtype == np.float32
    assert np.all((depth == 0) | (depth >= 0.5))
    truth = read_table(recording / "truth.csv")
    assert truth["h1_contact"].max() == 1 and set(np.unique(truth["h1_link"])) <= {0, 3, 4, 5, 6, 7}


def test_depth_files_png_and_npy(tmp_path: Path) -> None:
    d = np.array([[0.0, 1.2346, np.nan], [3.0, 65.0, -1.0]])
    write_depth(tmp_path / "a.png", d)
    write_depth(tmp_path / "a.npy", d)
    png, npy = read_depth(tmp_path / "a.png"), read_depth(tmp_path / "a.npy")
    np.testing.assert_allclose(png, [[0, 1.235, 0], [3.0, 65.0, 0]], atol=1e-6)  # mm steps, 0 = none
    np.testing.assert_allclose(npy, [[0, 1.2346, 0], [3.0, 65.0, 0]], atol=1e-6)


def test_localize_cli(recording: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "contacts.csv"
    assert main(["localize", str(recording), "--robot", "lwr4", "--hands", str(recording / "hands.csv"),
                 "--out", str(out)]) == 0
    got, truth = read_table(out), read_table(recording / "truth.csv")
    said = capsys.readouterr().out
    assert f"wrote {len(got['t'])} frames to {out}: contacts located in {int(np.sum(got['n_contacts'] > 0))}" in said
    assert list(got)[:6] == ["t", "n_contacts", "c1_link", "c1_x", "c1_y", "c1_z"]
    both = (truth["h1_contact"] > 0) & (truth["h2_contact"] > 0)
    assert both.any() and np.all(got["n_contacts"][both] == 2)
    # tracker hands in order: contact 1 is hand 1's
    err = np.linalg.norm(np.column_stack([got[f"c1_{a}"] - truth[f"h1_p{a}"] for a in "xyz"]), axis=1)
    assert np.nanmedian(err[truth["h1_contact"] > 0]) < 0.01
    # and from the depth alone
    out2 = tmp_path / "depth.csv"
    assert main(["localize", str(recording), "--robot", "lwr4", "--out", str(out2)]) == 0
    assert np.mean(read_table(out2)["n_contacts"][both] == 2) > 0.8


def _copy(recording: Path, tmp_path: Path) -> Path:
    dst = tmp_path / "copy"
    shutil.copytree(recording, dst)
    return dst


@pytest.mark.parametrize("case", ["no_camera", "bad_json", "camera_keys", "no_frames", "missing_depth",
                                  "time_back", "nan_q", "depth_shape", "hands_partial", "hands_rows"])
def test_malformed_recordings(recording: Path, tmp_path: Path, case: str) -> None:
    rec = _copy(recording, tmp_path)
    frames = (rec / "frames.csv").read_text().splitlines()
    if case == "no_camera":
        (rec / "camera.json").unlink()
    elif case == "bad_json":
        (rec / "camera.json").write_text("{fx: 1")
    elif case == "camera_keys":
        data = json.loads((rec / "camera.json").read_text())
        del data["T_base_camera"]
        (rec / "camera.json").write_text(json.dumps(data))
    elif case == "no_frames":
        (rec / "frames.csv").unlink()
    elif case == "missing_depth":
        (rec / "depth" / "000003.png").unlink()
    elif case == "time_back":
        frames[3], frames[4] = frames[4], frames[3]
        (rec / "frames.csv").write_text("\n".join(frames) + "\n")
    elif case == "nan_q":
        cells = frames[2].split(",")
        cells[2] = "nan"
        frames[2] = ",".join(cells)
        (rec / "frames.csv").write_text("\n".join(frames) + "\n")
    elif case == "depth_shape":
        write_depth(rec / "depth" / "000000.png", np.ones((240, 320)))
    elif case == "hands_partial":
        lines = (rec / "hands.csv").read_text().splitlines()
        cells = lines[5].split(",")
        cells[1] = ""
        lines[5] = ",".join(cells)
        (rec / "hands.csv").write_text("\n".join(lines) + "\n")
    elif case == "hands_rows":
        lines = (rec / "hands.csv").read_text().splitlines()
        (rec / "hands.csv").write_text("\n".join(lines[:-3]) + "\n")
    with pytest.raises(LogFormatError):
        r = read_recording(rec, 7)
        r.depth(0)
    assert main(["localize", str(rec), "--robot", "lwr4", "--out", str(tmp_path / "o.csv")]) == 1


def test_wrong_joint_count(recording: Path) -> None:
    with pytest.raises(LogFormatError, match="3 joints"):
        read_recording(recording, 3)


def test_writer_checks(tmp_path: Path) -> None:
    cam = DepthCamera.from_fovy(45.0, 8, 6, np.eye(4))
    with pytest.raises(InputError):
        write_recording(tmp_path / "r", cam, [0.0, 0.1], np.zeros((2, 7)), [np.zeros((6, 8))])  # 1 image, 2 t
    with pytest.raises(LogFormatError):
        write_recording(tmp_path / "r", cam, [0.1, 0.0], np.zeros((2, 7)), [np.zeros((6, 8))] * 2)
    with pytest.raises(InputError):
        write_recording(tmp_path / "r", cam, [0.0], np.zeros((1, 7)), [np.zeros((5, 8))])
    folder = write_recording(tmp_path / "ok", cam, [0.0], np.zeros((1, 7)), [np.zeros((6, 8))],
                             hands=np.full((1, 1, 3), np.nan), fmt="npy")
    rec = read_recording(folder, 7)
    assert rec.hands is not None and np.isnan(rec.hands).all()
