"""What the command line reads and writes: the robot it must be told, the output formats
it names, the inputs no output may replace, and the one line every error gets (native
libraries' own lines included)."""

from __future__ import annotations

import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from vfsensor.cli import main
from vfsensor.cli.common import output_kind
from vfsensor.errors import InputError
from vfsensor.io.table import TableReader, read_table, write_table
from vfsensor.robots import example_robot_data

LWR = Path(__file__).resolve().parents[1] / "src" / "vfsensor" / "robots" / "lwr4.urdf"


@pytest.fixture(scope="module")
def log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("outputs") / "push.csv"
    assert main(["simulate", "push-link4", "--duration", "0.3", "--out", str(path)]) == 0
    return path


def one_line(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def test_the_robot_must_be_named_in_any_case(log: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "r.csv"
    assert main(["residual", str(log), "--out", str(out)]) == 1
    said = one_line(capsys)
    assert "--robot is required" in said and "lwr4, planar3r, panda" in said and not out.exists()
    assert main(["residual", str(log), "--robot", "LWR4", "--out", str(out)]) == 0
    assert main(["residual", str(log), "--robot", "Lwr4", "--out", str(tmp_path / "r2.csv")]) == 0
    assert out.read_bytes() == (tmp_path / "r2.csv").read_bytes()


@pytest.mark.parametrize(("out", "said"), [
    ("x.txt", "unknown output format '.txt': give a .csv or .parquet table, or a ROS 2 bag: a folder name"),
    ("r.mcap", "a result bag is a folder holding metadata.yaml and its .mcap file: give the folder's name"),
    ("", "--out is empty"),
    ("  ", "--out is empty"),
])
def test_outputs_are_named_formats(log: Path, tmp_path: Path, capsys, out: str, said: str) -> None:
    target = str(tmp_path / out) if out.strip() else out
    assert main(["estimate", str(log), "--robot", "lwr4", "--out", target]) == 1
    assert said in one_line(capsys)
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_output_kinds(tmp_path: Path) -> None:
    assert [output_kind(f"{tmp_path}/{n}") for n in ("a.csv", "a.CSV", "a.parquet", "a.pq", "bag", "b.v2/")] \
        == ["table"] * 4 + ["bag"] * 2
    (tmp_path / "file").write_text("x")
    for bad in ("file", "a.json"):
        with pytest.raises(InputError):
            output_kind(str(tmp_path / bad))
    with pytest.raises(InputError, match=r"give a \.csv or \.parquet table"):
        output_kind(str(tmp_path / "bag"), bag=False)


def test_no_input_is_overwritten_whichever_option_names_it(log: Path, tmp_path: Path, capsys) -> None:
    hands = tmp_path / "hands.csv"
    write_table(hands, {"t": np.array([0.0, 0.1]), "h1_x": np.zeros(2), "h1_y": np.zeros(2), "h1_z": np.zeros(2)})
    recording = tmp_path / "rec"
    recording.mkdir()
    (recording / "frames.csv").write_text("t,depth\n")
    config = tmp_path / "run.toml"
    config.write_text('robot = "lwr4"\n')
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(LWR.read_text())
    kept = {p: p.read_bytes() for p in (hands, recording / "frames.csv", config, urdf, log)}
    cases = [
        (["estimate", str(log), "--robot", "lwr4", "--hands", str(hands), "--out", str(hands)], "is the input"),
        (["estimate", str(log), "--robot", "lwr4", "--recording", str(recording), "--out",
          str(recording / "frames.csv")], "is inside the input folder"),
        (["estimate", str(log), "--robot", "lwr4", "--recording", str(recording), "--out", str(recording)],
         "is the input"),
        (["--config", str(config), "residual", str(log), "--out", str(config.with_suffix(".csv"))], None),
        (["--config", str(config), "residual", str(log), "--out", str(tmp_path)], "holds the input"),
        (["residual", str(log), "--robot", str(urdf), "--out", str(tmp_path / "arm.urdf")], "unknown output format"),
        (["residual", str(log), "--robot", "lwr4", "--out", str(log)], "is the input"),
        (["localize", str(recording), "--robot", "lwr4", "--hands", str(hands), "--out", str(hands)], "is the input"),
    ]
    for argv, said in cases:
        status = main(argv)
        if said is None:  # a different output: allowed
            assert status == 0
            capsys.readouterr()
            continue
        assert status == 1, argv
        assert said in one_line(capsys), argv
    assert {p: p.read_bytes() for p in kept} == kept
    # a table output given the config file's own name (another suffix would be refused anyway)
    toml_csv = tmp_path / "run.csv"
    config2 = tmp_path / "c.csv"
    config2.write_text('robot = "lwr4"\n')
    assert main(["--config", str(config2), "residual", str(log), "--out", str(config2)]) == 1
    assert f"output {config2} is the input {config2}" in one_line(capsys)
    assert main(["--config", str(config2), "simulate", "push", "--out", str(config2)]) == 1
    assert f"output {config2} is the input {config2}" in one_line(capsys)
    assert config2.read_text() == 'robot = "lwr4"\n' and toml_csv.exists()


def test_a_contact_point_beyond_any_arm_is_one_line(log: Path, tmp_path: Path, capsys) -> None:
    for point in ("1e308,0,0", "0,-1e200,0", "101,0,0"):
        assert main(["estimate", str(log), "--robot", "lwr4", f"--contact=4:{point}", "--out",
                     str(tmp_path / "o.csv")]) == 1
        assert "is over 100 m from the base" in one_line(capsys)


def test_json_outputs_are_checked_before_the_work(tmp_path: Path, capsys) -> None:
    (tmp_path / "somefile").write_text("x")
    start = time.perf_counter()
    assert main(["validate", "--json", str(tmp_path / "somefile" / "v.json")]) == 1
    assert time.perf_counter() - start < 5.0  # the validation itself takes many seconds
    assert "somefile is a file, not a folder" in one_line(capsys)
    assert main(["bench", "--json", str(tmp_path)]) == 1
    assert "it is a folder" in one_line(capsys)
    assert main(["demo", "--out", str(tmp_path / "somefile")]) == 1
    assert "somefile is a file, not a folder" in one_line(capsys)


def test_the_finger_lock_is_a_note_shown_with_verbose(tmp_path: Path, capsys) -> None:
    if example_robot_data() is None:
        pytest.skip("needs example-robot-data")
    missing = str(tmp_path / "none.csv")
    assert main(["residual", missing, "--robot", "Panda", "--out", str(tmp_path / "r.csv")]) == 1
    assert "cannot read" in one_line(capsys)  # the error alone
    assert main(["residual", missing, "--robot", "panda", "--verbose", "--out", str(tmp_path / "r.csv")]) == 1
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 2 and "locked panda_finger_joint1=0, panda_finger_joint2=0 (not joints of the arm)" \
        in lines[0] and "cannot read" in lines[1]


def _urdf(tmp_path: Path, name: str, edit) -> Path:
    path = tmp_path / f"{name}.urdf"
    path.write_text(edit(LWR.read_text()))
    return path


def _first_collision_as_mesh(text: str) -> str:
    return re.sub(r"(<collision>.*?<geometry>)\s*<[^>]+/>", r'\1<mesh filename="garbage.stl"/>', text, count=1,
                  flags=re.S)


def _swap_first_limits(text: str) -> str:
    m = re.search(r'lower="([^"]+)" upper="([^"]+)"', text)
    assert m is not None
    return text[:m.start()] + f'lower="{m.group(2)}" upper="{m.group(1)}"' + text[m.end():]


@pytest.mark.parametrize(("name", "edit", "said"), [
    ("axis", lambda s: s.replace('<axis xyz="0 0 1"/>', '<axis xyz="0 0 0"/>', 1),
     "joint lwr_joint_1: axis xyz='0 0 0' is no direction"),
    ("limits", _swap_first_limits, "joint lwr_joint_1: limit lower=2.96706 is above upper=-2.96706"),
    ("mesh", _first_collision_as_mesh, "cannot read the mesh {tmp}/garbage.stl (Failed to determine STL"),
    ("xml", lambda s: s.replace('type="revolute"', 'type="spinning"', 1), "cannot load URDF"),
])
def test_bad_urdfs_are_one_line_naming_the_urdf(log: Path, tmp_path: Path, name: str, edit, said: str) -> None:
    """Run as a process: urdfdom and assimp write their own lines to the process's stderr."""
    (tmp_path / "garbage.stl").write_bytes(b"\x00garbage" * 64)
    urdf = _urdf(tmp_path, name, edit)
    done = subprocess.run([sys.executable, "-m", "vfsensor", "residual", str(log), "--robot", str(urdf),
                           "--out", str(tmp_path / "r.csv")], capture_output=True, text=True)
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 1 and len(lines) == 1, done.stderr
    assert str(urdf) in lines[0] and said.format(tmp=tmp_path) in lines[0], lines[0]


def test_bags_that_are_not_what_they_look_like(log: Path, tmp_path: Path, capsys) -> None:
    from vfsensor.io.bag import write_joint_states
    from vfsensor.io.log import read_log

    data = read_log(log, 7)
    names = [f"lwr_joint_{j}" for j in range(1, 8)]
    write_joint_states(tmp_path / "bag", data.t, names, data.q, data.tau, data.dq)
    mcap = next((tmp_path / "bag").glob("*.mcap"))
    (tmp_path / "renamed.bag").write_bytes(mcap.read_bytes())
    (tmp_path / "nometa").mkdir()
    (tmp_path / "nometa" / "x.mcap").write_bytes(mcap.read_bytes())
    (tmp_path / "text.mcap").write_text("t,q1\n")
    (tmp_path / "badyaml").mkdir()
    (tmp_path / "badyaml" / "x.mcap").write_bytes(mcap.read_bytes())
    (tmp_path / "badyaml" / "metadata.yaml").write_text("rosbag2_bagfile_information:\n  version: [9\n  : x\n")
    out = str(tmp_path / "r.csv")
    for path, said in (("renamed.bag", "named .bag but it is an MCAP file (ROS 2): rename it renamed.mcap"),
                       ("nometa", "a folder without metadata.yaml is not a ROS 2 bag folder"),
                       ("text.mcap", "not an MCAP file (ROS 2)"),
                       ("badyaml", "while parsing a flow sequence | in \"<unicode string>\", line 2, column 12:")):
        assert main(["residual", str(tmp_path / path), "--robot", "lwr4", "--out", out]) == 1
        assert said in one_line(capsys)
    assert main(["residual", str(mcap), "--robot", "lwr4", "--out", out]) == 0
    assert main(["residual", str(tmp_path / "bag"), "--robot", "lwr4", "--out", out]) == 0


def test_a_wide_csv_is_read_in_linear_time(tmp_path: Path) -> None:
    """100,000 columns: the header checks are linear (they took minutes)."""
    names = ["t", *[f"q{j}" for j in range(1, 8)], *[f"tau{j}" for j in range(1, 8)],
             *[f"x{k}" for k in range(100_000 - 15)]]
    rows = [",".join([f"{i * 0.001}", *["0"] * (len(names) - 1)]) for i in range(3)]
    path = tmp_path / "wide.csv"
    path.write_text(",".join(names) + "\n" + "\n".join(rows) + "\n")
    start = time.perf_counter()
    assert main(["residual", str(path), "--robot", "lwr4", "--out", str(tmp_path / "r.csv")]) == 0
    assert time.perf_counter() - start < 20.0  # about 1 s; quadratic was 80 s
    assert len(read_table(tmp_path / "r.csv")["t"]) == 3


def test_a_reader_stopped_early_releases_its_file(tmp_path: Path) -> None:
    """A consumer that stops (an error in the log) closes the Parquet reader at once, not at
    the interpreter's exit, where its threads could abort the process."""
    path = tmp_path / "t.parquet"
    write_table(path, {"t": np.arange(10_000.0), "a": np.zeros(10_000)})
    reader = TableReader(path)
    chunks = reader.chunks(100)
    next(chunks)
    chunks.close()
    assert reader._parquet is None


def test_progress_bars_show_a_total_and_work_without_a_width(tmp_path: Path) -> None:
    """On a terminal that reports no size (a fresh pty is 0 x 0), the bar still shows, with
    the total from the file and the time left."""
    import os
    import pty

    from vfsensor.benchmark import motion
    from vfsensor.model import RobotModel

    robot = RobotModel("lwr4")
    t, q, dq, tau = motion(robot, 20_000)
    log = tmp_path / "log.csv"
    write_table(log, {"t": t} | {f"{name}{j + 1}": x[:, j] for name, x in (("q", q), ("dq", dq), ("tau", tau))
                                  for j in range(7)})
    main_fd, child_fd = pty.openpty()
    run = subprocess.Popen([sys.executable, "-m", "vfsensor", "residual", str(log), "--robot", "lwr4", "--out",
                            str(tmp_path / "r.csv")], stderr=child_fd, stdout=subprocess.DEVNULL)
    os.close(child_fd)
    said = b""
    while True:
        try:
            data = os.read(main_fd, 4096)
        except OSError:  # the child closed the terminal
            break
        if not data:
            break
        said += data
    os.close(main_fd)
    assert run.wait(timeout=120) == 0
    text = said.decode(errors="replace")
    # done/total [elapsed<left] (the time left is "?" until the first update, 0.5 s in)
    assert re.search(r"samples: +\d+%\|.*\|.*/20\.0k \[\d\d:\d\d<(\?|\d\d:\d\d)", text), text[-500:]


@pytest.mark.slow
def test_error_paths_under_load_end_with_their_one_line(log: Path, tmp_path: Path) -> None:
    """Failed runs, many at once on a busy machine, each print one line and exit 1: no
    reader thread left running aborts the process after its error (SIGABRT)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    cols = read_table(log)
    n = 60_000
    stretched = {k: np.resize(v, n) for k, v in cols.items()}
    stretched["t"] = (20_000.0 + 0.001 * np.arange(n)).astype(np.float32)  # float32 stamps repeat
    pq.write_table(pa.table(stretched), tmp_path / "f32.parquet", row_group_size=5_000)
    bad_cell = "\n".join([*log.read_text().splitlines()[:200], "0.2,x" + ",0" * (len(cols) - 2)]) + "\n"
    (tmp_path / "cell.csv").write_text(bad_cell)
    cases = [tmp_path / "f32.parquet", tmp_path / "cell.csv"]
    busy = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(2)]
    try:
        runs = [subprocess.Popen([sys.executable, "-m", "vfsensor", "residual", str(cases[i % 2]), "--robot", "lwr4",
                                  "--out", str(tmp_path / f"r{i}.csv")], stderr=subprocess.PIPE, text=True)
                for i in range(12)]
        results = [(run.wait(timeout=300), run.stderr.read() if run.stderr else "") for run in runs]
    finally:
        for b in busy:
            b.kill()
            b.wait()
    for status, err in results:
        assert status == 1 and len(err.strip().splitlines()) == 1, err
        assert "terminate called" not in err


def test_a_bag_with_its_robot_description_needs_no_robot_option(log: Path, tmp_path: Path, capsys) -> None:
    """The robot of a bag's own /robot_description (as robot_state_publisher records it):
    the same result as with --robot, and a warning saying where the robot came from."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    from vfsensor.io.bag import TYPESTORE, rosbags_factory
    from vfsensor.io.log import read_log
    from vfsensor.ros.adapter import stamp_ns

    data = read_log(log, 7)
    make = rosbags_factory()
    names = [f"lwr_joint_{j}" for j in range(1, 8)]
    with Writer(tmp_path / "run", version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        urdf = writer.add_connection("/robot_description", "std_msgs/msg/String", typestore=TYPESTORE)
        states = writer.add_connection("/joint_states", "sensor_msgs/msg/JointState", typestore=TYPESTORE)
        writer.write(urdf, 0, TYPESTORE.serialize_cdr(make("std_msgs/msg/String", data=LWR.read_text()),
                                                      "std_msgs/msg/String"))
        for i in range(len(data.t)):
            ns = stamp_ns(data.t[i])
            header = make("std_msgs/msg/Header", stamp=make("builtin_interfaces/msg/Time", sec=ns // 10**9,
                                                             nanosec=ns % 10**9))
            msg = make("sensor_msgs/msg/JointState", header=header, name=names, position=data.q[i],
                       velocity=data.dq[i], effort=data.tau[i])
            writer.write(states, ns, TYPESTORE.serialize_cdr(msg, "sensor_msgs/msg/JointState"))
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    assert main(["residual", str(tmp_path / "run"), "--out", str(a)]) == 0
    assert "no --robot: the robot is lwr4, from" in one_line(capsys)
    assert main(["residual", str(tmp_path / "run"), "--robot", "lwr4", "--out", str(b)]) == 0
    assert a.read_bytes() == b.read_bytes()
