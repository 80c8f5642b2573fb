"""The simulate and residual commands, and their answers to bad input."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from vfsensor.cli import main
from vfsensor.io.log import read_log, read_table, write_table


@pytest.fixture(scope="module")
def log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("cli") / "push.csv"
    assert main(["simulate", "push-link4", "--duration", "1.5", "--out", str(path)]) == 0
    return path


def test_simulate_then_residual_recovers_the_true_torque(log: Path, tmp_path: Path) -> None:
    out = tmp_path / "r.csv"
    assert main(["residual", str(log), "--robot", "lwr4", "--gain", "200", "--out", str(out)]) == 0
    r, truth = read_table(out), read_log(log, 7)
    assert list(r) == ["t"] + [f"r{j}" for j in range(1, 8)] + ["valid"]  # as estimate's: 0 for a skipped sample
    assert np.all(r["valid"] == 1)
    tau_ext = truth.extra_block("tau_ext")
    assert tau_ext is not None
    settled = truth.t > 1.3
    error = np.column_stack([r[f"r{j}"] for j in range(1, 8)])[settled] - tau_ext[settled]
    assert np.sqrt(np.mean(error**2)) < 0.02 * np.sqrt(np.mean(tau_ext[settled] ** 2))


def test_residual_from_positions_only(log: Path, tmp_path: Path) -> None:
    out = tmp_path / "r.csv"
    assert main(["residual", str(log), "--robot", "lwr4", "--no-dq", "--gain", "50", "--out", str(out)]) == 0
    assert np.isfinite(read_table(out)["r4"]).all()


def corrupt(log: Path, tmp_path: Path, edit) -> Path:
    cols = read_table(log)
    edit(cols)
    path = tmp_path / "bad.csv"
    write_table(path, cols)
    return path


def drop_tau3(cols: dict) -> None:
    del cols["tau3"]


def nan_q2(cols: dict) -> None:
    cols["q2"][10] = np.nan


def time_back(cols: dict) -> None:
    cols["t"][20] = cols["t"][5]


@pytest.mark.parametrize(("edit", "message"), [
    (drop_tau3, "missing tau3"),
    (nan_q2, "'q2' has missing, NaN"),
    (time_back, "increase strictly"),
])
def test_bad_logs_get_one_clear_line(log: Path, tmp_path: Path, capsys, edit, message: str) -> None:
    bad = corrupt(log, tmp_path, edit)
    assert main(["residual", str(bad), "--robot", "lwr4", "--out", str(tmp_path / "o.csv")]) == 1
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_wrong_joint_count_unknown_robot_and_malformed_urdf(log: Path, tmp_path: Path, capsys) -> None:
    out = str(tmp_path / "o.csv")
    assert main(["residual", str(log), "--robot", "planar3r", "--out", out]) == 1
    assert "7 joint columns" in capsys.readouterr().err
    assert main(["residual", str(log), "--robot", "abb_irb", "--out", out]) == 1  # ur5 is a named robot now
    assert "named robots are lwr4, planar3r" in capsys.readouterr().err
    urdf = tmp_path / "bad.urdf"
    urdf.write_text("<robot name='r'><link name='a'/><joint name='j' type='revolute'>")
    assert main(["residual", str(log), "--robot", str(urdf), "--out", out]) == 1
    err = capsys.readouterr().err
    assert "cannot load URDF" in err and len(err.strip().splitlines()) == 1
    assert main(["residual", str(tmp_path / "none.csv"), "--robot", "lwr4", "--out", out]) == 1
    assert "cannot read" in capsys.readouterr().err
    assert main(["simulate", "nowhere", "--out", out]) == 1
    assert "valid scenarios are" in capsys.readouterr().err
    assert main(["residual", str(log), "--robot", "lwr4", "--gain", "fast", "--out", out]) == 1
    assert "--gain must be numbers" in capsys.readouterr().err


def test_installed_command_exits_non_zero_without_traceback(tmp_path: Path) -> None:
    proc = subprocess.run([sys.executable, "-m", "vfsensor", "residual", str(tmp_path / "x.csv"), "--robot", "lwr4",
                           "--out", str(tmp_path / "o.csv")], capture_output=True, text=True, check=False)
    assert proc.returncode == 1 and "Traceback" not in proc.stderr and "cannot read" in proc.stderr


@pytest.mark.slow
def test_simulate_writes_a_recording_that_localize_reads(tmp_path: Path) -> None:
    rec = tmp_path / "rec"
    assert main(["simulate", "touches", "--duration", "1.5", "--noise", "realistic", "--out", str(rec)]) == 0
    assert (rec / "camera.json").is_file() and (rec / "frames.csv").is_file() and (rec / "truth.csv").is_file()
    out = tmp_path / "contacts.csv"
    assert main(["localize", str(rec), "--robot", "lwr4", "--out", str(out)]) == 0
    located, truth = read_table(out), read_table(rec / "truth.csv")
    touching = (located["n_contacts"] > 0) & (truth["h1_contact"] > 0)
    assert touching.sum() > 5
    error = np.hypot.reduce([located[f"c1_{a}"][touching] - truth[f"h1_p{a}"][touching] for a in "xyz"])
    assert np.median(error) < 0.01


@pytest.mark.parametrize(("argv", "said"), [
    (["residual", "log.csv"], "required: --out"),
    (["estimate", "log.csv", "--robot", "lwr4", "--out", "x.csv", "--method", "foo"], "invalid choice: 'foo'"),
    (["frobnicate"], "invalid choice: 'frobnicate'"),
    (["estimate", "log.csv", "--robot", "lwr4", "--out", "x.csv", "--contact", "-1:0,0,0"], "--option=VALUE"),
])
def test_usage_errors_get_one_line_and_status_2(argv: list[str], said: str, capsys) -> None:
    with pytest.raises(SystemExit) as stop:
        main(argv)
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and said in err and "--help" in err


@pytest.mark.parametrize("argv", [
    ["simulate", "push-link4", "--duration", "-1"],
    ["simulate", "push-link4", "--duration", "nan"],
    ["simulate", "push-link4", "--duration", "0"],
    ["simulate", "push-link4", "--duration", "0.0005"],
    ["simulate", "push-link4", "--seed", "-1"],
    ["bench", "--frames", "0"],
])
def test_bad_options_get_one_line(argv: list[str], tmp_path: Path, capsys) -> None:
    if argv[0] == "simulate":
        argv = [*argv, "--out", str(tmp_path / "x.csv")]
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err


@pytest.mark.parametrize("option", [["--viscous", "nan"], ["--coulomb", "-1"], ["--gain", "1,2"]])
def test_bad_observer_options(log: Path, tmp_path: Path, capsys, option: list[str]) -> None:
    assert main(["residual", str(log), "--robot", "lwr4", *option, "--out", str(tmp_path / "o.csv")]) == 1
    assert "takes 1 or 7 finite values >" in capsys.readouterr().err


def test_a_zero_gain_is_refused_as_the_option(log: Path, tmp_path: Path, capsys) -> None:
    assert main(["residual", str(log), "--robot", "lwr4", "--gain", "0", "--out", str(tmp_path / "o.csv")]) == 1
    assert "--gain takes 1 or 7 finite values > 0" in capsys.readouterr().err


@pytest.mark.parametrize(("tare", "message"), [("-1", "--tare must be"), ("nan", "--tare must be"),
                                               ("100", "the tare window ends at 100.0 s but the log lasts")])
def test_bad_tare(log: Path, tmp_path: Path, capsys, tare: str, message: str) -> None:
    out = tmp_path / "o.csv"
    assert main(["estimate", str(log), "--robot", "lwr4", "--tare", tare, "--out", str(out)]) == 1
    assert message in capsys.readouterr().err
    assert not out.exists()


NEVER = ("mujoco", "scipy", "matplotlib", "rosbags", "tqdm", "numpy.ma", "pyarrow.parquet", "importlib.metadata")


def loaded(argv: list[str], modules: tuple[str, ...]) -> list[str]:
    """Which of ``modules`` a fresh ``vfsensor ARGV`` process has imported when it ends."""
    code = ("import sys\nfrom vfsensor.cli import main\ntry:\n    main(sys.argv[1:])\nexcept SystemExit:\n    pass\n"
            f"print('LOADED', *[m for m in {modules!r} if m in sys.modules])")
    done = subprocess.run([sys.executable, "-c", code, *argv], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    return done.stdout.strip().splitlines()[-1].split()[1:]


def test_help_imports_nothing_heavy() -> None:
    """``vfsensor --help`` (every command's parser) loads no numerical library."""
    assert loaded(["--help"], ("numpy", "pinocchio", "pyarrow", "dataclasses", *NEVER)) == []


def test_residual_imports_only_what_it_uses(log: Path, tmp_path: Path) -> None:
    """A CSV log to a CSV residual: no simulator, plotting, bag, Parquet or progress bar
    (stderr is not a terminal) library, nor the package metadata."""
    assert loaded(["residual", str(log), "--robot", "lwr4",
                   "--out", str(tmp_path / "r.csv")], ("numpy", *NEVER)) == ["numpy"]


def test_version_is_read_on_demand() -> None:
    import vfsensor

    assert isinstance(vfsensor.__version__, str) and vfsensor.__version__


def test_config_without_a_file_name_is_one_line(tmp_path: Path, capsys) -> None:
    assert main(["residual", str(tmp_path / "x.csv"), "--robot", "lwr4",
                 "--out", str(tmp_path / "o.csv"), "--config"]) == 1
    assert "--config needs a file name" in capsys.readouterr().err


@pytest.fixture(scope="module")
def long_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """100 s of a moving LWR at 1 kHz: a run that lasts long enough to be stopped."""
    from vfsensor.benchmark import motion
    from vfsensor.model import RobotModel

    robot = RobotModel("lwr4")
    t, q, dq, tau = motion(robot, 100_000)
    path = tmp_path_factory.mktemp("long") / "long.csv"
    write_table(path, {"t": t} | {f"{name}{j + 1}": x[:, j] for name, x in
                                  (("q", q), ("dq", dq), ("tau", tau)) for j in range(7)})
    return path


def _start_writing(log: Path, out: Path) -> subprocess.Popen[str]:
    """``vfsensor estimate`` of ``log`` into ``out``, returned once its temporary output exists."""
    import time

    run = subprocess.Popen([sys.executable, "-m", "vfsensor", "estimate", str(log), "--robot", "lwr4",
                            "--localize", "residual", "--out", str(out)], stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while not list(out.parent.glob(f".{out.name}.*")) and run.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)  # until the output is being written
    return run


@pytest.mark.slow
@pytest.mark.parametrize("out", ["prev.csv", "prevbag"])
@pytest.mark.parametrize("name", ["SIGTERM", "SIGHUP", "SIGQUIT", "SIGINT"])
def test_a_terminated_run_leaves_no_temporary_and_the_previous_output(long_log: Path, tmp_path: Path,
                                                                       name: str, out: str) -> None:
    """SIGTERM (a supervisor stopping the job), SIGHUP (the terminal closed) and SIGQUIT
    (Ctrl-\\) unwind as Ctrl-C does: one line, the previous output as it was and no temporary
    file or folder beside it, even when the signal lands as the writer opens; exit status
    128 + the signal, as the shell reports a terminated job."""
    import signal

    signum = getattr(signal, name)
    if out.endswith(".csv"):
        (tmp_path / out).write_text("previous\n")
    run = _start_writing(long_log, tmp_path / out)
    run.send_signal(signum)
    _, err = run.communicate(timeout=60)
    said = "interrupted" if name == "SIGINT" else f"terminated ({name})"
    assert run.returncode == 128 + signum and err.strip().splitlines() == [f"vfsensor estimate: {said}"]
    if out.endswith(".csv"):
        assert (tmp_path / out).read_text() == "previous\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ([out] if out.endswith(".csv") else [])


@pytest.mark.slow
@pytest.mark.parametrize("out", ["r.csv", "bag"])
def test_the_next_run_removes_what_a_killed_run_left(long_log: Path, tmp_path: Path, out: str) -> None:
    """SIGKILL leaves the temporary output (nothing runs): the next run to the same output
    removes it, says so in one warning, and writes its own."""
    import signal

    (tmp_path / "keep.csv").write_text("x\n")  # another file beside it stays
    run = _start_writing(long_log, tmp_path / out)
    run.send_signal(signal.SIGKILL)
    run.communicate(timeout=60)
    left = [p.name for p in tmp_path.glob(f".{out}.*")]
    assert len(left) == 1, left
    short = tmp_path / "short.csv"
    assert main(["simulate", "push-link4", "--duration", "0.3", "--out", str(short)]) == 0
    done = subprocess.run([sys.executable, "-m", "vfsensor", "residual", str(short), "--robot", "lwr4",
                           "--out", str(tmp_path / out)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert f"warning: removed 1 temporary output(s) of killed runs beside {tmp_path / out}: {left[0]}" in done.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["keep.csv", "short.csv", out])
