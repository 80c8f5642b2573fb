"""The examples and the README's snippet run, and print what they claim."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


def run(script: str, *args: str) -> str:
    done = subprocess.run([sys.executable, str(ROOT / "examples" / script), *args], capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    return done.stdout


def numbers(text: str) -> list[np.ndarray]:
    return [np.array([float(v) for v in m.split()]) for m in re.findall(r"\[([-\d.\s]+)\]", text)]


@pytest.mark.slow
def test_live_loop_locates_and_measures_the_push() -> None:
    out = run("live_loop.py")
    assert "contact: True" in out and "from the residual" in out
    point, push, located, force, _ = numbers(out)[:5]
    assert np.linalg.norm(located - point) < 0.01  # [m]: the printed coordinates are rounded to 1 mm
    np.testing.assert_allclose(force, push, atol=0.05 * np.linalg.norm(push))


@pytest.mark.slow
def test_log_file_gives_the_applied_force(tmp_path: Path) -> None:
    out = run("log_file.py", str(tmp_path))
    np.testing.assert_allclose(numbers(out)[0], [6.0, -4.0, -15.0], atol=0.2)


@pytest.mark.slow
def test_camera_recording_finds_the_touched_point() -> None:
    out = run("camera_recording.py")
    point, true_point, force, true_force = numbers(out)[:4]
    assert np.linalg.norm(point - true_point) < 0.01
    assert np.linalg.norm(force - true_force) < 0.3 * np.linalg.norm(true_force)


@pytest.mark.slow
def test_own_robot() -> None:
    out = run("own_robot.py")
    np.testing.assert_allclose(numbers(out)[-1], [0.0, -1.0, 0.0], atol=0.01)


def test_the_readme_snippet_runs(capsys: pytest.CaptureFixture[str]) -> None:
    readme = (ROOT / "README.md").read_text()
    snippet = re.search(r"```python\n(.*?)```", readme, re.S)
    assert snippet is not None
    exec(snippet.group(1), {})
    valid, contact = capsys.readouterr().out.split()[:2]
    assert (valid, contact) == ("True", "False")  # a robot holding still under gravity alone


@pytest.mark.slow
def test_the_readme_panda_command_locates_the_simulated_push(tmp_path: Path) -> None:
    """The README's Panda ``--localize residual`` line, run on ``vfsensor simulate push --robot
    panda`` (a push leaning up to 39 degrees off the surface normal), finds the point within
    a few mm: its friction cone must hold such a push."""
    from vfsensor.cli import main
    from vfsensor.io.table import read_table
    from vfsensor.robots import example_robot_data

    if example_robot_data() is None:  # data only: no module to importorskip
        pytest.skip("needs example-robot-data")

    readme = (ROOT / "README.md").read_text()
    line = re.search(r"^vfsensor estimate LOG --robot panda --localize residual.*?(?=\s+#|$)", readme, re.M)
    assert line is not None
    log, out = tmp_path / "push.csv", tmp_path / "out.parquet"
    assert main(["simulate", "push", "--robot", "panda", "--out", str(log)]) == 0
    argv = line.group(0).split()[1:]
    assert main([str(log) if a == "LOG" else str(out) if a == "OUT.parquet" else a for a in argv]) == 0
    truth, got = read_table(log), read_table(out, text=["kind", "c1_source"])
    true_point = np.column_stack([truth[f"f1_p{a}"] for a in "xyz"])
    point = np.column_stack([got[f"c1_{a}"] for a in "xyz"])
    both = np.isfinite(true_point).all(axis=1) & np.isfinite(point).all(axis=1)
    assert both.sum() > 1000
    assert np.median(np.linalg.norm(point[both] - true_point[both], axis=1)) < 0.005  # [m]
