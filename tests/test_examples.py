"""The examples, the README's snippet and every command the README's quick start and the docs
show run, and print what they claim; the documentation builds without a warning."""

from __future__ import annotations

import csv
import os
import re
import shlex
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


# ---- the commands the pages show ----------------------------------------------------------------
# A page shows a command in a ```sh block, one a line; in its prose, a command in backticks is
# either one of those or a bare name (`vfsensor validate`, `make bench`), with nothing to run.
DOCS = sorted((ROOT / "docs").glob("*.md"))
PAGES = [ROOT / "README.md", *DOCS]
INLINE = re.compile(r"`((?:vfsensor|python|pytest|make)(?:\s[^`]*)?)`")
BARE_NAME = re.compile(r"(vfsensor( [a-z][a-z0-9-]*){0,2}|make [a-z-]+)")
# the benchmarks that take over a minute each (1.5-3 min, the 1 h logs more; together about an
# hour on 2 cores): run when VFSENSOR_DOCS_LONG=1, as
# `VFSENSOR_DOCS_LONG=1 pytest tests/test_examples.py -k long`. Every other command runs in the
# slow tier (the demo, the speed benchmark and the bag figures among them, under a minute each).
LONG = ("python bench/camera_free.py", "python bench/robots.py", "python bench/accuracy.py", "python bench/io.py",
        "python bench/bag.py --minutes", "python bench/live.py", "python bench/host.py",
        "vfsensor bench --offline-minutes", "python bench/calibration.py")
RUN_LONG = os.environ.get("VFSENSOR_DOCS_LONG") == "1"


def shown(page: Path) -> list[str]:
    """The commands of a page's ```sh blocks, in order."""
    blocks = re.findall(r"^```sh\n(.*?)^```", page.read_text(), re.S | re.M)
    return [line.strip() for b in blocks for line in b.splitlines() if line.strip() and not line.startswith("#")]


def is_long(command: str) -> bool:
    return command.startswith(LONG)


def run_shown(command: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    """Run one shown command as a user would in ``cwd``: ``vfsensor`` and ``python`` from this
    environment, ``pytest`` as a collection of what it selects (the suite runs those tests)."""
    argv = shlex.split(command)
    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    if argv[0] == "vfsensor":
        argv = [sys.executable, "-m", "vfsensor", *argv[1:]]
    elif argv[0] == "python":
        argv = [sys.executable, *argv[1:]]
    elif argv[0] == "pytest":
        argv, cwd = [sys.executable, "-m", "pytest", "--collect-only", *argv[1:]], ROOT
    else:
        raise AssertionError(f"a page shows {command!r}: the tests do not know how to run it")
    done = subprocess.run(argv, cwd=cwd, env=env, capture_output=True, text=True, timeout=3600)
    assert done.returncode == 0, f"{command}\n{done.stdout[-2000:]}\n{done.stderr[-2000:]}"
    assert "Traceback" not in done.stderr, f"{command}\n{done.stderr[-2000:]}"
    if argv[2:3] == ["pytest"]:
        assert re.search(r"\b[1-9]\d*(/\d+)? tests? collected", done.stdout), f"{command} selects no test"
    return done


def workspace(tmp: Path) -> Path:
    """A folder to run the pages' commands in: the benchmark scripts reachable as ``bench/*.py``
    (linked), so that every file they write lands here, not over the stored results."""
    (tmp / "bench").mkdir()
    for script in (ROOT / "bench").glob("*.py"):
        (tmp / "bench" / script.name).symlink_to(script)
    return tmp


def test_every_command_in_the_prose_is_shown_in_a_block() -> None:
    for page in PAGES:
        text = re.sub(r"^```.*?^```", "", page.read_text(), flags=re.S | re.M)
        blocks = set(shown(page))
        for span in INLINE.findall(text):
            command = " ".join(span.split())
            assert command in blocks or BARE_NAME.fullmatch(command), \
                f"{page.name}: `{command}` is neither in one of its ```sh blocks nor a bare name"


def test_the_docs_show_commands() -> None:
    assert len(DOCS) >= 5
    every = [c for page in DOCS for c in shown(page)]
    assert any(c.startswith("vfsensor ") for c in every) and any(is_long(c) for c in every)
    assert all(c.startswith(("vfsensor ", "python ", "pytest ")) for c in every)  # each one run_shown knows


@pytest.mark.slow
@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_the_commands_a_page_shows_run(page: Path, tmp_path: Path) -> None:
    """Every short command of the page, in order, in one folder (a command may read what the one
    before it wrote, as a reader running them would)."""
    cwd = workspace(tmp_path)
    for command in shown(page):
        if not is_long(command):
            run_shown(command, cwd)


@pytest.mark.slow
@pytest.mark.skipif(not RUN_LONG, reason="minutes each: run with VFSENSOR_DOCS_LONG=1")
@pytest.mark.parametrize("command", sorted({c for page in DOCS for c in shown(page) if is_long(c)}))
def test_long_command_runs(command: str, tmp_path: Path) -> None:
    run_shown(command, workspace(tmp_path))


@pytest.mark.slow
def test_the_quick_start_gives_the_push(tmp_path: Path) -> None:
    quick = ROOT.joinpath("README.md").read_text().split("## Quick start", 1)[1].split("\n## ", 1)[0]
    commands = [c for c in shown(ROOT / "README.md") if c in quick]
    assert [c.split()[1] for c in commands] == ["simulate", "estimate", "plot"]
    for command in commands:
        run_shown(command, tmp_path)
    with open(tmp_path / "forces.csv", newline="") as f:
        rows = [row for row in csv.DictReader(f) if row["contact"] == "1"]
    assert rows and all(row["link"] == "4" for row in rows)
    with open(tmp_path / "push.csv", newline="") as f:
        truth = {row["t"]: row for row in csv.DictReader(f)}
    late = rows[len(rows) // 2]  # mid-contact, the observer settled
    force = np.array([float(late[f"f1_{a}"]) for a in "xyz"])
    true = np.array([float(truth[late["t"]][f"f1_{a}"]) for a in "xyz"])
    assert np.linalg.norm(force - true) < 0.1 * np.linalg.norm(true)
    assert (tmp_path / "forces.png").stat().st_size > 10_000


@pytest.mark.slow
def test_the_docs_build_without_a_warning(tmp_path: Path) -> None:
    """What ``make docs`` runs: any warning (a docstring that is not valid reST, a broken link or
    image) fails the build."""
    done = subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-E", "-q", "-b", "html",
                           str(ROOT / "docs"), str(tmp_path / "html")], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert done.stderr.strip() == ""
    api = (tmp_path / "html" / "api.html").read_text()
    assert "VirtualForceSensor" in api and "update_many" in api  # the reference is generated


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
