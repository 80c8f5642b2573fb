"""Logs and tables on disk: exact round trips, chunked reading with checks across chunk
boundaries, joints by name, warnings, tolerated faults and atomic output."""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from vfsensor.errors import InputError, LogFormatError, OutputError, VfsensorWarning
from vfsensor.io.log import iter_log, read_log
from vfsensor.io.table import TableWriter, read_table, write_table
from vfsensor.model import RobotModel

RATE = 1000.0  # [Hz]


def motion(robot: RobotModel, samples: int, seed: int = 0, rate: float = RATE) -> dict[str, np.ndarray]:
    """A smooth in-limits motion with its exact (analytic) velocities, as numbered columns."""
    rng = np.random.default_rng(seed)
    t = np.arange(samples) / rate
    amp = 0.4 * np.minimum(robot.upper, 2.0)
    freq = rng.uniform(0.1, 0.25, robot.n)  # [Hz]: within the velocity limits
    q = amp * np.sin(2 * np.pi * freq * t[:, None])
    dq = amp * 2 * np.pi * freq * np.cos(2 * np.pi * freq * t[:, None])
    tau = rng.normal(0, 5, q.shape)
    cols = {"t": t} | {f"q{j + 1}": q[:, j] for j in range(robot.n)}
    cols |= {f"dq{j + 1}": dq[:, j] for j in range(robot.n)} | {f"tau{j + 1}": tau[:, j] for j in range(robot.n)}
    return cols | {"tau_ext1": rng.normal(0, 1, samples)}


def quiet_read(path: Path, robot: RobotModel | int | None, **kw) -> tuple:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        log = read_log(path, robot, **kw)
    return log, [str(w.message) for w in caught if issubclass(w.category, VfsensorWarning)]


@pytest.mark.parametrize("suffix", ["csv", "parquet"])
def test_tables_round_trip_exactly_in_chunks(tmp_path: Path, suffix: str) -> None:
    rng = np.random.default_rng(1)
    data = {"a": rng.standard_normal(1000) * 10.0 ** rng.integers(-300, 300, 1000),
            "b": rng.standard_normal(1000), "n": np.arange(1000), "fault": rng.random(1000) < 0.1}
    data["b"][[3, 500]] = np.nan
    path = tmp_path / f"x.{suffix}"
    with TableWriter(path) as out:
        for start in range(0, 1000, 300):
            out.write({k: v[start:start + 300] for k, v in data.items()})
    back = read_table(path)
    assert list(back) == ["a", "b", "n", "fault"]
    for k, v in data.items():
        np.testing.assert_array_equal(back[k], v.astype(float))  # bit-exact, NaN where NaN


@pytest.mark.parametrize("suffix", ["csv", "parquet"])
def test_chunks_join_to_the_whole_log(lwr4: RobotModel, tmp_path: Path, suffix: str) -> None:
    cols = motion(lwr4, 1000)
    path = tmp_path / f"log.{suffix}"
    write_table(path, cols)
    chunks = list(iter_log(path, lwr4, chunk_size=128))
    assert len(chunks) > 3 and sum(len(c) for c in chunks) == 1000
    whole = np.concatenate([c.q for c in chunks])
    np.testing.assert_array_equal(whole, np.column_stack([cols[f"q{j}"] for j in range(1, 8)]))
    np.testing.assert_array_equal(np.concatenate([c.extra["tau_ext1"] for c in chunks]), cols["tau_ext1"])
    assert all(c.fault is None for c in chunks)
    lean = list(iter_log(path, lwr4, chunk_size=128, extra=False, use_dq=False))
    assert all(c.extra == {} and c.dq is None for c in lean)
    np.testing.assert_array_equal(np.concatenate([c.tau for c in lean]), np.concatenate([c.tau for c in chunks]))


def test_time_going_back_at_a_chunk_boundary_is_found_and_named(lwr4: RobotModel, tmp_path: Path) -> None:
    cols = motion(lwr4, 3000)
    boundary = 3000 // 2
    cols["t"][boundary] = cols["t"][boundary - 2]
    path = tmp_path / "log.csv"
    write_table(path, cols)
    for size in (boundary, 7, 65536):  # the bad row opens a chunk, or not
        with pytest.raises(LogFormatError, match=rf"line {boundary + 2}: time stamps must increase strictly"):
            list(iter_log(path, lwr4, chunk_size=size))
    path = tmp_path / "log.parquet"
    write_table(path, cols)
    with pytest.raises(LogFormatError, match=rf"row {boundary + 1}: time stamps must increase"):
        list(iter_log(path, lwr4, chunk_size=boundary))  # the bad row opens the second chunk


def test_a_gap_across_chunks_warns_once(lwr4: RobotModel, tmp_path: Path) -> None:
    cols = motion(lwr4, 2000)
    cols["t"][1000:] += 0.5
    cols["t"][1500:] += 0.5
    path = tmp_path / "log.parquet"
    write_table(path, cols)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        list(iter_log(path, lwr4, chunk_size=1000))
    gaps = [str(w.message) for w in caught if "time gap" in str(w.message)]
    assert len(gaps) == 1 and "2 time gaps" in gaps[0] and "0.501 s at row 1001" in gaps[0], gaps


def test_joints_by_name_in_any_order_equal_the_numbered_log(lwr4: RobotModel, tmp_path: Path) -> None:
    cols = motion(lwr4, 500)
    rng = np.random.default_rng(2)
    named = {"t": cols["t"]}
    for j in rng.permutation(7):
        for prefix in ("tau", "q", "dq"):
            named[f"{prefix}:{lwr4.joint_names[j]}"] = cols[f"{prefix}{j + 1}"]
    named["q:gripper_finger"] = np.zeros(500)  # a joint the arm does not have: carried, unused
    write_table(tmp_path / "named.csv", named)
    write_table(tmp_path / "numbered.csv", cols)
    a, b = read_log(tmp_path / "named.csv", lwr4), read_log(tmp_path / "numbered.csv", lwr4)
    assert a.dq is not None and b.dq is not None
    for x, y in ((a.q, b.q), (a.dq, b.dq), (a.tau, b.tau)):
        np.testing.assert_array_equal(x, y)
    assert "q:gripper_finger" in a.extra
    del named[f"q:{lwr4.joint_names[3]}"]
    write_table(tmp_path / "missing.csv", named)
    with pytest.raises(LogFormatError, match=rf"no column q:{lwr4.joint_names[3]}.*{lwr4.joint_names[6]}"):
        read_log(tmp_path / "missing.csv", lwr4)


def test_joint_count_mismatch_names_the_expected_joints(lwr4: RobotModel, tmp_path: Path) -> None:
    path = tmp_path / "log.csv"
    write_table(path, motion(lwr4, 100))
    with pytest.raises(LogFormatError, match=r"7 joint columns q1..q7, the robot has 3 joints: joint_1, joint_2"):
        read_log(path, RobotModel("planar3r"))


def test_exact_velocities_pass_and_wrong_units_warn(lwr4: RobotModel, tmp_path: Path) -> None:
    cols = motion(lwr4, 2000)
    write_table(tmp_path / "ok.csv", cols)
    assert quiet_read(tmp_path / "ok.csv", lwr4)[1] == []
    cols["dq3"] = cols["dq3"] * 1.7  # wrong units or scale: not the derivative of q3
    write_table(tmp_path / "bad.csv", cols)
    log, said = quiet_read(tmp_path / "bad.csv", lwr4)
    assert len(said) == 1 and "dq3 do not match the time derivative" in said[0]
    log, said = quiet_read(tmp_path / "bad.csv", lwr4, use_dq=False)
    assert said == [] and log.dq is None


def test_positions_in_degrees_or_out_of_order_are_refused_with_a_hint(lwr4: RobotModel, tmp_path: Path) -> None:
    cols = motion(lwr4, 200)
    deg = dict(cols) | {f"q{j}": np.degrees(cols[f"q{j}"]) for j in range(1, 8)}
    write_table(tmp_path / "deg.csv", deg)
    with pytest.raises(LogFormatError, match="look like degrees"):
        read_log(tmp_path / "deg.csv", lwr4)
    order = dict(cols) | {"q2": np.full(200, 2.5)}  # in joint 1's range, not in joint 2's (+-2.09 rad)
    write_table(tmp_path / "order.csv", order)
    with pytest.raises(LogFormatError, match=r"line 2, column 'q2': 2.5 rad is outside .*check the joint order"):
        read_log(tmp_path / "order.csv", lwr4)


def test_tolerated_faults_are_marked_and_the_rest_is_read(lwr4: RobotModel, tmp_path: Path) -> None:
    cols = motion(lwr4, 400)
    cols["tau2"][50] = 1e6  # impossible torque
    cols["dq4"][120] = np.nan
    cols["t"][200] = cols["t"][100]  # time going back
    cols["q1"][300] = 1e3
    cols["t"][250] = 1e6  # a time stamp far ahead: itself faulty, not the samples after it
    path = tmp_path / "log.csv"
    write_table(path, cols)
    text = path.read_text().splitlines()
    text[351] = text[351].replace(",", ",abc", 1)  # data row 350: not a number
    text[361] = text[361].rsplit(",", 1)[0]  # data row 360: a field short
    path.write_text("\n".join(text) + "\n")
    with pytest.raises(LogFormatError, match=r"line 352, column 'q1': 'abc0\.3"):  # unparseable first
        read_log(path, lwr4)
    for chunk_size in (65536, 64):
        log = read_log(path, lwr4, tolerate_faults=True, chunk_size=chunk_size)
        assert log.fault is not None and len(log) == 400
        assert set(np.flatnonzero(log.fault)) == {50, 120, 200, 250, 300, 350, 360}
        good = ~log.fault
        np.testing.assert_array_equal(log.t[good], cols["t"][good])


def test_bom_blank_lines_crlf_and_spaces_read_the_same(lwr4: RobotModel, tmp_path: Path) -> None:
    cols = motion(lwr4, 300)
    clean = tmp_path / "clean.csv"
    write_table(clean, cols)
    lines = clean.read_text().splitlines()
    odd = tmp_path / "odd.csv"
    body = [lines[0]] + [" " + ln.replace(",", " , ", 3) for ln in lines[1:150]] + ["", "  "] + lines[150:]
    odd.write_bytes(b"\xef\xbb\xbf\r\n\r\n" + "\r\n".join(body).encode() + b"\r\n\r\n")
    a, b = read_log(clean, lwr4), read_log(odd, lwr4)
    np.testing.assert_array_equal(a.t, b.t)
    np.testing.assert_array_equal(a.q, b.q)


def test_a_one_row_log_says_so(tmp_path: Path) -> None:
    path = tmp_path / "one.csv"
    write_table(path, {"t": [0.0], "q1": [0.0], "tau1": [0.0]})
    with pytest.raises(LogFormatError, match="only 1 sample") as err:
        read_log(path)
    assert "tare" not in str(err.value)


def test_float32_time_stamps_and_slow_logs_warn(lwr4: RobotModel, tmp_path: Path) -> None:
    cols = motion(lwr4, 500)
    cols["t"] = (cols["t"] + 3000.0).astype(np.float32).astype(np.float64)  # 0.24 ms resolution at 3000 s
    write_table(tmp_path / "f32.csv", cols)
    said = quiet_read(tmp_path / "f32.csv", lwr4)[1]
    assert len(said) == 1 and "float32" in said[0]
    slow = motion(lwr4, 100, rate=50.0)
    write_table(tmp_path / "slow.parquet", slow)
    said = quiet_read(tmp_path / "slow.parquet", lwr4)[1]
    assert len(said) == 1 and "the sample rate is 50 Hz, slower than the 100 Hz" in said[0]


def test_velocities_far_beyond_the_urdf_limits_warn(lwr4: RobotModel, tmp_path: Path) -> None:
    cols = motion(lwr4, 300)
    cols["dq5"][100:110] = 3 * lwr4.velocity_limit[4]  # possible, but 3x the URDF's limit
    write_table(tmp_path / "fast.csv", cols)
    said = quiet_read(tmp_path / "fast.csv", lwr4)[1]
    assert any("line 102, column 'dq5'" in s and "far beyond the URDF's velocity limit" in s for s in said)


@pytest.mark.parametrize("suffix", ["csv", "parquet"])
def test_failed_writes_leave_the_previous_output_and_no_temporary(tmp_path: Path, suffix: str) -> None:
    path = tmp_path / f"out.{suffix}"
    write_table(path, {"x": [1.0, 2.0]})
    before = path.read_bytes()
    with pytest.raises(InputError, match="every chunk must have the columns"), TableWriter(path) as out:
        out.write({"x": np.arange(10.0)})
        out.write({"y": np.arange(10.0)})
    with pytest.raises(KeyboardInterrupt), TableWriter(path) as out:
        out.write({"x": np.arange(10.0)})
        raise KeyboardInterrupt
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == [path.name]
    (tmp_path / "touched").touch()  # a file made the ordinary way: the mode the umask gives
    assert path.stat().st_mode & 0o777 == (tmp_path / "touched").stat().st_mode & 0o777 != 0o600


def test_outputs_that_are_inputs_are_refused(tmp_path: Path) -> None:
    log = tmp_path / "log.csv"
    write_table(log, {"t": [0.0, 1.0]})
    rec = tmp_path / "rec"
    rec.mkdir()
    for out, inputs, what in ((log, [log], "is the input"), (tmp_path / "." / "log.csv", [log], "is the input"),
                              (rec / "sub" / "r.csv", [rec], "inside the input folder")):
        with pytest.raises(OutputError, match=what):
            write_table(out, {"t": [5.0]}, inputs=inputs)
    assert read_table(log)["t"].tolist() == [0.0, 1.0]
    (tmp_path / "link.csv").symlink_to(log)
    with pytest.raises(OutputError, match="is the input"):
        TableWriter(tmp_path / "link.csv", inputs=[log])


def test_write_errors_name_the_path(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(OutputError, match=f"cannot write {blocker}/out.csv"):
        write_table(blocker / "out.csv", {"t": [0.0]})
    (tmp_path / "dir.csv").mkdir()
    with pytest.raises(OutputError, match=r"dir\.csv: it is a folder"):
        write_table(tmp_path / "dir.csv", {"t": [0.0]})
    with pytest.raises(InputError, match=r"must end in \.csv or \.parquet"):
        write_table(tmp_path / "out.txt", {"t": [0.0]})


def test_bags_are_dispatched_to_the_bag_reader(lwr4: RobotModel, tmp_path: Path, monkeypatch) -> None:
    bag = tmp_path / "run.mcap"
    bag.write_bytes(b"\x89MCAP0\r\n")  # its magic: a file that looks like an MCAP
    monkeypatch.setitem(sys.modules, "vfsensor.io.bag", None)  # the reader absent: a clear error
    with pytest.raises(LogFormatError, match=r"reading ROS bags needs vfsensor\.io\.bag"):
        iter_log(bag, lwr4)
    calls = []

    class Reader:  # records the dispatch decision only; the bag reading is tested with the bag reader
        @staticmethod
        def iter_bag(path, robot, topic, chunk_size, tolerate_faults, use_dq):
            calls.append((Path(path), robot, topic, chunk_size, tolerate_faults, use_dq))
            return iter(())

    monkeypatch.setitem(sys.modules, "vfsensor.io.bag", Reader)
    (tmp_path / "metadata.yaml").write_text("")  # a bag folder, as far as the dispatch tells
    for path in (bag, tmp_path / "x.db3", tmp_path / "x.bag", tmp_path):
        assert list(iter_log(path, lwr4, joint_states="/arm/joint_states", chunk_size=10, tolerate_faults=True,
                             use_dq=False)) == []
    assert [c[0] for c in calls] == [bag, tmp_path / "x.db3", tmp_path / "x.bag", tmp_path]
    assert all(c[1:] == (lwr4, "/arm/joint_states", 10, True, False) for c in calls)


@pytest.mark.parametrize("suffix", ["csv", "parquet"])
def test_text_columns_round_trip_even_when_the_first_chunk_has_none(tmp_path: Path, suffix: str) -> None:
    path = tmp_path / f"r.{suffix}"
    kinds = [[None] * 4, [None, "collision", "intentional", None]]
    links = [[None] * 4, [None, 4, 5, None]]
    with TableWriter(path) as out:
        for k, (kind, link) in enumerate(zip(kinds, links)):
            out.write({"t": np.arange(4.0) + 4 * k, "kind": kind, "link": link, "contact": np.array(link) != None})  # noqa: E711
    back = read_table(path, text=["kind"])
    assert back["kind"].tolist() == kinds[0] + kinds[1]
    np.testing.assert_array_equal(back["link"], [np.nan] * 5 + [4, 5, np.nan])
    np.testing.assert_array_equal(back["contact"], [0] * 5 + [1, 1, 0])
    with pytest.raises(LogFormatError, match=r"(line 7|row 6), column 'kind': 'collision' is not a number"):
        read_table(path)


def test_estimate_results_read_the_same_from_csv_and_parquet(tmp_path: Path) -> None:
    from vfsensor.cli import main

    log = tmp_path / "push.csv"
    assert main(["simulate", "push-link4", "--duration", "1.5", "--out", str(log)]) == 0
    for suffix in ("csv", "parquet"):
        out = tmp_path / f"e.{suffix}"
        assert main(["estimate", str(log), "--robot", "lwr4",
                     "--contact", "4:-0.54,-0.14,0.33", "--out", str(out)]) == 0
    a, b = (read_table(tmp_path / f"e.{s}", text=["kind"]) for s in ("csv", "parquet"))
    assert list(a) == list(b) and "kind" in a and a["contact"].max() == 1
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def test_the_first_bad_line_is_the_one_named(lwr4: RobotModel, tmp_path: Path) -> None:
    cols = motion(lwr4, 400)
    cols["q3"][300] = np.nan  # checked first, but later in the file
    cols["tau2"][50] = 1e6
    cols["t"][120] = cols["t"][119]
    write_table(tmp_path / "log.csv", cols)
    with pytest.raises(LogFormatError, match=r"line 52, column 'tau2'"):
        read_log(tmp_path / "log.csv", lwr4)
    cols["tau2"][50] = 0.0
    write_table(tmp_path / "log.csv", cols)
    with pytest.raises(LogFormatError, match=r"line 122: time stamps must increase strictly"):
        read_log(tmp_path / "log.csv", lwr4)
