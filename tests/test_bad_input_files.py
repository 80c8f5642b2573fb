"""Families of bad or unusual input files, each answered by one clear line, a warning, or a
correct result (compared with the clean file's), never a traceback, a silent wrong result or
lost data.

Each case is ``family/name``. Logs go through ``vfsensor residual`` (the CLI reads them with a
joint count today); the checks that need the robot model (limits, joints by name) and the
output protection (``TableWriter(inputs=...)``) go through the functions directly.
"""

from __future__ import annotations

import json
import re
import struct
import zlib
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from PIL import Image

from vfsensor.cli import main
from vfsensor.errors import InputError, LogFormatError, VfsensorWarning
from vfsensor.io.log import read_log
from vfsensor.io.recording import read_depth, write_recording
from vfsensor.io.table import TableWriter, read_table, write_table
from vfsensor.model import RobotModel
from vfsensor.perception.camera import DepthCamera


@pytest.fixture(scope="module")
def clean(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, np.ndarray]]:
    """A simulated push (0.4 s at 1 kHz) and its residual from the clean file."""
    folder = tmp_path_factory.mktemp("clean")
    log = folder / "push.csv"
    assert main(["simulate", "push-link4", "--duration", "0.4", "--out", str(log)]) == 0
    out = folder / "r.csv"
    assert main(["residual", str(log), "--robot", "lwr4", "--out", str(out)]) == 0
    return log, read_table(out)


def said(err: str) -> list[str]:
    """The CLI's own lines on stderr (progress bars aside)."""
    return [ln for ln in err.splitlines() if ln.strip() and "tick/s" not in ln]


def lines(log: Path) -> list[bytes]:
    return log.read_bytes().rstrip(b"\r\n").replace(b"\r\n", b"\n").split(b"\n")


def text_edit(edit: Callable[[list[bytes]], bytes]) -> Callable[[Path, Path], Path]:
    def make(log: Path, tmp: Path) -> Path:
        path = tmp / "bad.csv"
        path.write_bytes(edit(lines(log)))
        return path
    return make


def column_edit(edit: Callable[[dict], None], name: str = "bad.csv") -> Callable[[Path, Path], Path]:
    def make(log: Path, tmp: Path) -> Path:
        cols = read_table(log)
        edit(cols)
        path = tmp / name
        write_table(path, cols)
        return path
    return make


def cell(row: int, col: int, value: bytes) -> Callable[[list[bytes]], bytes]:
    def edit(ls: list[bytes]) -> bytes:
        fields = ls[row].split(b",")
        fields[col] = value
        ls[row] = b",".join(fields)
        return b"\n".join(ls) + b"\n"
    return edit


def parquet_of(make_table: Callable[[dict], pa.Table]) -> Callable[[Path, Path], Path]:
    def make(log: Path, tmp: Path) -> Path:
        path = tmp / "bad.parquet"
        pq.write_table(make_table(read_table(log)), path)
        return path
    return make


def setitem(key: str, index, value) -> Callable[[dict], None]:
    def edit(cols: dict) -> None:
        cols[key] = np.array(cols[key], dtype=float)
        cols[key][index] = value
    return edit


def slow(cols: dict) -> None:
    for k in cols:
        cols[k] = cols[k][::20]


def gap(cols: dict) -> None:
    cols["t"][200:] += 0.5


def float32_time(cols: dict) -> None:
    cols["t"] = (cols["t"] + 3000.0).astype(np.float32).astype(np.float64)


def raw(data: bytes) -> Callable[[Path, Path], Path]:
    def make(log: Path, tmp: Path) -> Path:
        path = tmp / "bad.csv"
        path.write_bytes(data)
        return path
    return make


# (case, make the file, what the answer contains: "error: ...", "warning: ...", or "same")
LOG_CASES: list[tuple[str, Callable[[Path, Path], Path], str]] = [
    ("stray quote", text_edit(cell(6, 3, b'"0.5')), "error: line 7, column 'q3': '\"0.5' is not a number"),
    ("unclosed quote", text_edit(cell(6, 3, b'"0.5,1')), "error: line 7 has 36 fields, the header has 35"),
    ("quote in header", text_edit(lambda ls: b'"t,q1\n' + b"\n".join(ls[1:])), "error: "),
    ("huge line", text_edit(lambda ls: b"\n".join([*ls[:5], b"1" * 2_000_000, *ls[5:]])),
     "error: line 6 has 1 fields, the header has 35"),
    ("endless line", text_edit(lambda ls: b"\n".join([*ls[:5], b"1," * 5_000_000])),
     "error: line 6 is longer than 1048576 bytes"),
    ("huge field", text_edit(cell(8, 2, b"9" * 300_000)), "error: line 9, column 'q2' has missing, NaN or infinite"),
    ("binary", raw(bytes(range(256)) * 64), "error: "),
    ("utf-16", text_edit(lambda ls: b"\n".join(ls).decode().encode("utf-16")), "error: "),
    ("empty", raw(b""), "error: empty file"),
    ("blank only", raw(b"\n\n  \n"), "error: empty file"),
    ("header only", text_edit(lambda ls: ls[0] + b"\n"), "error: no data rows"),
    ("one row", text_edit(lambda ls: b"\n".join(ls[:2])), "error: the log has only 1 sample"),
    ("text cell", text_edit(cell(20, 9, b"fast")), "error: line 21, column 'dq2': 'fast' is not a number"),
    ("nan cell", text_edit(cell(20, 4, b"nan")), "error: line 21, column 'q4' has missing, NaN"),
    ("empty cell", text_edit(cell(30, 16, b"")), "error: line 31, column 'tau2' has missing"),
    ("inf cell", text_edit(cell(30, 16, b"inf")), "error: line 31, column 'tau2' has missing, NaN or infinite"),
    ("short row", text_edit(lambda ls: b"\n".join([*ls[:9], ls[9].rsplit(b",", 2)[0], *ls[10:]])),
     "error: line 10 has 33 fields, the header has 35"),
    ("duplicate column", text_edit(lambda ls: ls[0].replace(b"tau_ext1", b"tau1") + b"\n" + b"\n".join(ls[1:])),
     "error: duplicate column names tau1"),
    ("missing tau", column_edit(lambda c: c.pop("tau3")), "error: need columns tau1..tau7 [Nm]; missing tau3"),
    ("no t", column_edit(lambda c: c.pop("t")), "error: missing column 't'"),
    ("partial dq", column_edit(lambda c: c.pop("dq5")), "error: dq columns must be all of dq1..dq7 or none"),
    ("time back", column_edit(setitem("t", 50, 0.01)),
     "error: line 52: time stamps must increase strictly; t = 0.01 follows t = 0.049"),
    ("missing q", column_edit(lambda c: c.pop("q5")), "error: no column q5 (the log has q6)"),
    ("time equal", column_edit(setitem("t", 50, 0.049)), "error: line 52: time stamps must increase strictly"),
    ("named without model", column_edit(lambda c: c.update({"q:x": c.pop("q1")})), "error: "),
    ("wrong suffix", lambda log, tmp: Path(log.read_bytes() and (tmp / "log.txt").write_bytes(log.read_bytes())
                                           and tmp / "log.txt"), "error: a log must be a .csv or .parquet"),
    ("csv named parquet",
     lambda log, tmp: Path((tmp / "x.parquet").write_bytes(log.read_bytes()) and tmp / "x.parquet"),
     "error: cannot read"),
    ("parquet text column", parquet_of(lambda c: pa.table(c | {"q2": pa.array(["x"] * len(c["t"]))})),
     "error: row 1, column 'q2': 'x' is not a number"),
    ("parquet nan", parquet_of(lambda c: pa.table(c | {"q2": np.where(np.arange(len(c["t"])) == 7, np.nan, c["q2"])})),
     "error: row 8, column 'q2' has missing, NaN"),
    ("parquet truncated", lambda log, tmp: Path(
        (tmp / "t.parquet").write_bytes(_parquet_bytes(log)[:-200]) and tmp / "t.parquet"), "error: cannot read"),
    ("missing file", lambda log, tmp: tmp / "none.csv", "error: cannot read"),
    ("empty folder", lambda log, tmp: Path((tmp / "adir").mkdir() or tmp / "adir"),
     "error: cannot read bag"),
    ("bom", text_edit(lambda ls: b"\xef\xbb\xbf" + b"\n".join(ls)), "same"),
    ("leading blank lines", text_edit(lambda ls: b"\n \n\r\n" + b"\n".join(ls)), "same"),
    ("one blank line", text_edit(lambda ls: b"\n".join([*ls[:100], b"", *ls[100:]])), "same"),
    ("blank lines inside", text_edit(lambda ls: b"\n".join([*ls[:100], b"", b"   ", *ls[100:]])), "same"),
    ("crlf", text_edit(lambda ls: b"\r\n".join(ls) + b"\r\n"), "same"),
    ("trailing blank lines", text_edit(lambda ls: b"\n".join(ls) + b"\n\n\n  \n"), "same"),
    ("spaces", text_edit(lambda ls: b"\n".join([ls[0]] + [b" " + ln.replace(b",", b" ,\t") for ln in ls[1:]])),
     "same"),
    ("quoted numbers", text_edit(lambda ls: b"\n".join([ls[0]] + [b'"' + ln.replace(b",", b'","') + b'"'
                                                                   for ln in ls[1:]])), "same"),
    ("parquet", parquet_of(pa.table), "same"),
    ("parquet float32 q", parquet_of(lambda c: pa.table(c | {"q1": c["q1"].astype(np.float32)})), "close"),
    ("50 Hz", column_edit(slow), "warning: the sample rate is 50 Hz, slower than the 100 Hz"),
    ("time gap", column_edit(gap), "warning: a time gap over 5 sample periods (0.001 s), the largest 0.501 s at "
                                   "line 202"),
    ("float32 time", column_edit(float32_time), "warning: the time stamps look like float32"),
]


def _parquet_bytes(log: Path) -> bytes:
    sink = pa.BufferOutputStream()
    pq.write_table(pa.table(read_table(log)), sink)
    return bytes(sink.getvalue())


@pytest.mark.parametrize(("make", "expect"), [c[1:] for c in LOG_CASES], ids=[f"logs/{c[0]}" for c in LOG_CASES])
def test_bad_logs_through_the_cli(clean, tmp_path: Path, capsys, make, expect: str) -> None:
    log, r_clean = clean
    path = make(log, tmp_path)
    out = tmp_path / "out" / "r.csv"
    status = main(["residual", str(path), "--robot", "lwr4", "--out", str(out)])
    err = capsys.readouterr().err
    assert "Traceback" not in err
    if expect.startswith("error: "):
        assert status == 1 and len(said(err)) == 1, err
        assert said(err)[0].startswith(f"vfsensor residual: error: {path}") or "cannot read" in err, err
        assert expect[len("error: "):] in err, err
        assert not out.exists()
        return
    assert status == 0, err
    r = read_table(out)
    if expect.startswith("warning: "):
        lines = said(err)
        assert len(lines) == 1 and lines[0].startswith(f"vfsensor residual: warning: {path}"), err
        assert expect[len("warning: "):] in lines[0], err
        return
    assert said(err) == []
    for k, v in r_clean.items():
        if expect == "same":  # read exactly as the clean file: the same residual to the bit
            np.testing.assert_array_equal(r[k], v, err_msg=k)
        else:
            np.testing.assert_allclose(r[k], v, atol=1e-4, err_msg=k)


def test_a_one_row_log_does_not_blame_tare(clean, tmp_path: Path, capsys) -> None:
    path = tmp_path / "one.csv"
    path.write_bytes(b"\n".join(lines(clean[0])[:2]))
    assert main(["estimate", str(path), "--robot", "lwr4", "--out", str(tmp_path / "o.csv")]) == 1
    err = capsys.readouterr().err
    assert "only 1 sample" in err and "tare" not in err and len(said(err)) == 1


def shuffled_names(robot: RobotModel) -> Callable[[dict], None]:
    def edit(cols: dict) -> None:
        for j in np.random.default_rng(3).permutation(robot.n):
            for p in ("q", "dq", "tau"):
                cols[f"{p}:{robot.joint_names[j]}"] = cols.pop(f"{p}{j + 1}")
    return edit


def degrees(cols: dict) -> None:
    for j in range(1, 8):
        cols[f"q{j}"] = np.degrees(cols[f"q{j}"])


def swap_q(a: int, b: int) -> Callable[[dict], None]:
    def edit(cols: dict) -> None:
        cols[f"q{a}"], cols[f"q{b}"] = cols[f"q{b}"], cols[f"q{a}"] + 3.0  # 3 rad off: beyond joint a's limit
    return edit


def drop_named(cols: dict) -> None:
    shuffled_names(RobotModel("lwr4"))(cols)
    cols.pop("tau:lwr_joint_5")


def mixed(cols: dict) -> None:
    cols["q:lwr_joint_1"] = cols["q1"]


def scale(key: str, factor: float) -> Callable[[dict], None]:
    def edit(cols: dict) -> None:
        cols[key] = cols[key] * factor
    return edit


# Checks that need the robot model: read_log(path, RobotModel), as the CLI will once it passes the model.
MODEL_CASES: list[tuple[str, Callable[[dict], None], str]] = [
    ("degrees", degrees, "error: line 2, column 'q1'"),
    ("degrees hint", degrees, "error: look like degrees"),
    ("wrong order", swap_q(2, 3), "error: check the joint order: the robot expects lwr_joint_1"),
    ("tau spike 1e6", setitem("tau2", 50, 1e6), "error: line 52, column 'tau2': 1e+06 Nm is impossible"),
    ("dq 1e200", setitem("dq3", 60, 1e200), "error: line 62, column 'dq3': 1e+200 rad/s is impossible"),
    ("dq in deg/s", scale("dq1", 180 / np.pi), "error: line 2, column 'dq1': 57.2958 rad/s is impossible"),
    ("dq scaled", scale("dq2", 1.7), "warning: dq2 do not match the time derivative of q"),
    ("dq 3x the limit", setitem("dq6", slice(100, 120), 10.0), "warning: line 102, column 'dq6'"),
    ("tau 3x the limit", setitem("tau7", slice(100, 120), 120.0), "warning: line 102, column 'tau7'"),
    ("missing named joint", drop_named, "error: no column tau:lwr_joint_5; the robot has 7 joints: lwr_joint_1"),
    ("named and numbered", mixed, "error: both by number (q1..) and by name"),
    ("named shuffled", shuffled_names(RobotModel("lwr4")), "same"),
]


@pytest.mark.parametrize(("edit", "expect"), [c[1:] for c in MODEL_CASES],
                         ids=[f"logs+model/{c[0]}" for c in MODEL_CASES])
@pytest.mark.parametrize("suffix", ["csv", "parquet"])
def test_bad_logs_checked_against_the_model(clean, lwr4: RobotModel, tmp_path: Path, edit, expect: str,
                                            suffix: str) -> None:
    log = clean[0]
    path = column_edit(edit, f"bad.{suffix}")(log, tmp_path)
    if expect.startswith("error: "):
        with pytest.raises(LogFormatError) as err:
            read_log(path, lwr4)
        assert str(err.value).startswith(str(path)) and in_file(expect[7:], suffix) in str(err.value)
        return
    with pytest.warns(VfsensorWarning) if expect.startswith("warning") else _no_warning() as said:
        got = read_log(path, lwr4)
    if expect.startswith("warning: "):
        messages = [str(w.message) for w in said if issubclass(w.category, VfsensorWarning)]
        assert len(messages) == 1 and in_file(expect[9:], suffix) in messages[0], messages
        return
    ref = read_log(log, lwr4)
    for a, b in ((got.t, ref.t), (got.q, ref.q), (got.dq, ref.dq), (got.tau, ref.tau)):
        np.testing.assert_array_equal(a, b)


def in_file(text: str, suffix: str) -> str:
    """A message's CSV line N is Parquet's row N - 1 (no header line)."""
    if suffix == "csv":
        return text
    return re.sub(r"line (\d+)", lambda m: f"row {int(m.group(1)) - 1}", text)


class _no_warning:  # noqa: N801 - used like pytest.warns
    def __enter__(self) -> list:
        import warnings

        self._ctx = warnings.catch_warnings(record=True)
        caught = self._ctx.__enter__()
        warnings.simplefilter("always")
        self.caught = caught
        return caught

    def __exit__(self, *exc) -> None:
        self._ctx.__exit__(*exc)
        assert not [w for w in self.caught if issubclass(w.category, VfsensorWarning)]


def test_tolerated_faults_through_a_file(clean, lwr4: RobotModel, tmp_path: Path) -> None:
    bad_rows = {20: (4, b"x"), 80: (16, b"1e9"), 150: (2, b"")}  # data row -> (column, cell)
    ls = lines(clean[0])
    for row, (col, value) in bad_rows.items():
        ls = cell(row + 1, col, value)(ls).rstrip(b"\n").split(b"\n")
    path = tmp_path / "faults.csv"
    path.write_bytes(b"\n".join(ls))
    log = read_log(path, lwr4, tolerate_faults=True)
    ref = read_log(clean[0], lwr4)
    assert log.fault is not None and set(np.flatnonzero(log.fault)) == set(bad_rows)
    np.testing.assert_array_equal(log.q[~log.fault], ref.q[~log.fault])


# Output paths: the run must never lose data.
def out_is_input(log: Path, tmp: Path) -> None:
    with TableWriter(log, inputs=[log]) as out:
        out.write({"t": [1.0]})


def out_via_other_spelling(log: Path, tmp: Path) -> None:
    write_table(log.parent / "." / log.name, {"t": [1.0]}, inputs=[log])


def out_via_symlink(log: Path, tmp: Path) -> None:
    (tmp / "link.csv").symlink_to(log)
    write_table(tmp / "link.csv", {"t": [1.0]}, inputs=[log])


def out_hard_link(log: Path, tmp: Path) -> None:
    (tmp / "hard.csv").hardlink_to(log)
    write_table(tmp / "hard.csv", {"t": [1.0]}, inputs=[log])


def out_inside_recording(log: Path, tmp: Path) -> None:
    write_table(log.parent / "sub" / "r.csv", {"t": [1.0]}, inputs=[log.parent])


def out_parent_is_file(log: Path, tmp: Path) -> None:
    write_table(log / "r.csv", {"t": [1.0]})


def out_is_folder(log: Path, tmp: Path) -> None:
    (tmp / "d.csv").mkdir()
    write_table(tmp / "d.csv", {"t": [1.0]})


def out_bad_suffix(log: Path, tmp: Path) -> None:
    write_table(tmp / "r.mat", {"t": [1.0]})


def out_fails_midway(log: Path, tmp: Path) -> None:
    with TableWriter(log) as out:
        out.write({"t": np.arange(5.0), "x": np.arange(5.0)})
        out.write({"t": np.arange(5.0), "x": np.arange(4.0)})


def out_interrupted(log: Path, tmp: Path) -> None:
    with TableWriter(log.with_suffix(".parquet")) as out:
        out.write({"t": np.arange(5.0)})
        raise KeyboardInterrupt


def out_empty(log: Path, tmp: Path) -> None:
    with TableWriter(log):
        pass


def out_bad_text(log: Path, tmp: Path) -> None:
    write_table(log, {"t": [1.0], "kind": ["a,b"]})


OUTPUT_CASES = [
    ("output is the input", out_is_input, "is the input"),
    ("output is the input, other spelling", out_via_other_spelling, "is the input"),
    ("output is a symlink to the input", out_via_symlink, "is the input"),
    ("output is a hard link to the input", out_hard_link, "is the input"),
    ("output inside an input folder", out_inside_recording, "inside the input folder"),
    ("output folder is a file", out_parent_is_file, "cannot write"),
    ("output is a folder", out_is_folder, "it is a folder"),
    ("output suffix unknown", out_bad_suffix, "must end in .csv or .parquet"),
    ("failure after a chunk", out_fails_midway, "unequal lengths"),
    ("interrupted after a chunk", out_interrupted, None),
    ("nothing written", out_empty, "nothing was written"),
    ("text with a comma", out_bad_text, "cannot hold commas"),
]


@pytest.mark.parametrize(("act", "message"), [c[1:] for c in OUTPUT_CASES],
                         ids=[f"outputs/{c[0]}" for c in OUTPUT_CASES])
def test_outputs_lose_nothing(clean, tmp_path: Path, act, message: str | None) -> None:
    folder = tmp_path / "data"
    folder.mkdir()
    log = folder / "log.csv"
    log.write_bytes(clean[0].read_bytes())
    (folder / "log.parquet").write_bytes(b"previous output")
    before = {p.name: p.read_bytes() for p in folder.iterdir()}
    with pytest.raises((InputError, KeyboardInterrupt)) as err:
        act(log, tmp_path)
    if message is None:
        assert err.type is KeyboardInterrupt
    else:
        assert isinstance(err.value, InputError) and message in str(err.value)
        assert str(tmp_path) in str(err.value)  # names the path
    assert {p.name: p.read_bytes() for p in folder.iterdir()} == before  # nothing lost, no temporary left
    assert not [p for p in tmp_path.rglob("*.tmp")]


def test_cli_output_errors_are_one_line(clean, tmp_path: Path, capsys) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert main(["residual", str(clean[0]), "--robot", "lwr4", "--out", str(blocker / "r.csv")]) == 1
    err = capsys.readouterr().err
    assert len(said(err)) == 1 and f"cannot write {blocker}/r.csv" in err
    assert blocker.read_text() == "x"


# Recordings: camera.json, frames.csv and depth images.
CAMERA = DepthCamera.from_fovy(45.0, 64, 48, [[1, 0, 0, 0], [0, -1, 0, 0], [0, 0, -1, 2.5], [0, 0, 0, 1]])


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, np.ndarray]]:
    """Three frames of a camera looking down at the robot from 2.5 m, and their localize output."""
    folder = tmp_path_factory.mktemp("rec") / "rec"
    depth = np.full((48, 64), 2.4)
    write_recording(folder, CAMERA, [0.0, 0.1, 0.2], np.zeros((3, 7)), [depth] * 3)
    out = folder.parent / "contacts.csv"
    assert main(["localize", str(folder), "--robot", "lwr4", "--out", str(out)]) == 0
    return folder, read_table(out)


def camera_edit(edit: Callable[[dict], object]) -> Callable[[Path], None]:
    def make(folder: Path) -> None:
        data = json.loads((folder / "camera.json").read_text())
        edit(data)
        (folder / "camera.json").write_text(json.dumps(data))
    return make


def camera_text(text: str | bytes) -> Callable[[Path], None]:
    def make(folder: Path) -> None:
        (folder / "camera.json").write_bytes(text if isinstance(text, bytes) else text.encode())
    return make


def depth_file(write: Callable[[Path], None], name: str = "depth/000001.png") -> Callable[[Path], None]:
    def make(folder: Path) -> None:
        (folder / "depth" / "000001.png").unlink()
        (folder / name).parent.mkdir(exist_ok=True)
        write(folder / name)
        if name != "depth/000001.png":
            frames = folder / "frames.csv"
            frames.write_text(frames.read_text().replace("depth/000001.png", name))
    return make


def png_header_only(width: int, height: int) -> Callable[[Path], None]:
    """A PNG whose header declares a huge 16-bit image: a decompression bomb if decoded."""
    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    def write(path: Path) -> None:
        ihdr = struct.pack(">IIBBBBB", width, height, 16, 0, 0, 0, 0)
        idat = zlib.compress(b"\x00" * 1000)
        path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", idat) + chunk(b"IEND", b""))
    return write


def frames_edit(edit: Callable[[str], str]) -> Callable[[Path], None]:
    def make(folder: Path) -> None:
        frames = folder / "frames.csv"
        frames.write_text(edit(frames.read_text()))
    return make


def nested(depth: int) -> str:
    return "[" * depth + "]" * depth


def npy_huge_header(path: Path) -> None:
    np.save(path, np.zeros((2, 2), np.float32))
    data = path.read_bytes().replace(b"(2, 2)", b"(99999, 99999)")
    path.write_bytes(data)


RECORDING_CASES: list[tuple[str, Callable[[Path], None], str]] = [
    ("fx 1e300", camera_edit(lambda d: d.update(fx=1e300)), "fx = 1e+300 is outside the plausible range"),
    ("fx NaN", camera_text(json.dumps(CAMERA.to_dict()).replace('"fx": ', '"fx": NaN, "_": ')), "fx is NaN"),
    ("cx infinite", camera_text(json.dumps(CAMERA.to_dict()).replace('"cx": ', '"cx": 1e999, "_": ')),
     "cx = inf is outside"),
    ("fy huge integer", camera_text(json.dumps(CAMERA.to_dict()).replace('"fy": ', '"fy": 1' + "0" * 400 + ', "_": ')),
     "fy = inf is outside"),
    ("fx text", camera_edit(lambda d: d.update(fx="570")), "fx must be a number"),
    ("T NaN", camera_edit(lambda d: d["T_base_camera"][0].__setitem__(3, float("nan"))), "T_base_camera[0][3] is NaN"),
    ("T 1e300", camera_edit(lambda d: d["T_base_camera"][1].__setitem__(3, 1e300)), "T_base_camera[1][3] = 1e+300"),
    ("T not rigid", camera_edit(lambda d: d["T_base_camera"][0].__setitem__(0, 2.0)), "rigid transform"),
    ("T 3x3", camera_edit(lambda d: d.update(T_base_camera=[[1, 0, 0]] * 3)), "4x4 list of lists"),
    ("width 1e9", camera_edit(lambda d: d.update(width=10**9)), "width and height must be integers in 1..16384"),
    ("width float", camera_edit(lambda d: d.update(width=64.0)), "width and height must be integers"),
    ("depth range NaN", camera_text(json.dumps(CAMERA.to_dict()).replace('"max_depth": ', '"max_depth": NaN, "_": ')),
     "max_depth is NaN"),
    ("nested 100000", camera_text(nested(100_000)), "nested too deeply"),
    ("nested object", camera_text('{"fx": ' + nested(50_000) + "}"), "nested too deeply"),
    ("huge json", camera_text(" " * 2_000_000 + "{}"), "larger than 1048576 bytes"),
    ("not an object", camera_text("[1, 2]"), "expected a JSON object"),
    ("invalid json", camera_text('{"fx": 1,'), "not valid JSON"),
    ("binary json", camera_text(bytes(range(256))), "not valid JSON"),
    ("missing key", camera_edit(lambda d: d.pop("cy")), "missing keys cy"),
    ("8-bit png", depth_file(lambda p: Image.fromarray(np.full((48, 64), 200, np.uint8)).save(p)), "8-bit"),
    ("rgb png", depth_file(lambda p: Image.fromarray(np.zeros((48, 64, 3), np.uint8)).save(p)), "8-bit"),
    ("png bomb", depth_file(png_header_only(100_000, 100_000)), "refused unread"),
    ("png large", depth_file(png_header_only(12_000, 9_000)), "depth image is 12000x9000, the camera is 64x48"),
    ("png wrong size", depth_file(lambda p: Image.fromarray(np.zeros((40, 64), np.uint16)).save(p)),
     "depth image is 64x40"),
    ("png truncated", depth_file(lambda p: p.write_bytes(b"\x89PNG\r\n\x1a\n" + b"\0" * 30)), "cannot read depth file"),
    ("npy millimetres", depth_file(lambda p: np.save(p, np.full((48, 64), 2400.0, np.float32)), "d/1.npy"),
     "looks like millimetres"),
    ("npy integers", depth_file(lambda p: np.save(p, np.zeros((48, 64), np.uint16)), "d/1.npy"),
     "expected a 2-D float array"),
    ("npy huge header", depth_file(npy_huge_header, "d/1.npy"), "cannot read depth file"),
    ("npy pickle", depth_file(lambda p: np.save(p, np.array([{}], dtype=object)), "d/1.npy"), "cannot read depth"),
    ("frames stray quote", frames_edit(lambda s: s.replace("0.1,", '"0.1,', 1)), "frames.csv: line 3: unexpected end"),
    ("frames quote inside", frames_edit(lambda s: s.replace("0.1,", '0."1,', 1)), "frames.csv: line 3: t and q1"),
    ("frames huge field", frames_edit(lambda s: s.replace("0.1,", "0." + "1" * 200_000 + ",", 1)),
     "frames.csv: line 3"),
    ("frames text time", frames_edit(lambda s: s.replace("0.1,", "soon,", 1)), "line 3: t and q1..q7 must be numbers"),
    ("frames depth outside", frames_edit(lambda s: s.replace("depth/000001.png", "../../etc/passwd")),
     "must be a path inside the recording"),
    ("frames depth missing", frames_edit(lambda s: s.replace("depth/000001.png", "depth/none.png")), "not found"),
    ("frames time back", frames_edit(lambda s: s.replace("0.2,", "0.05,", 1)), "increase strictly"),
    ("frames bom", frames_edit(lambda s: "\ufeff" + s), "same"),
    ("frames leading blank lines", frames_edit(lambda s: "\n\n" + s), "same"),
]


@pytest.mark.parametrize(("make", "expect"), [c[1:] for c in RECORDING_CASES],
                         ids=[f"recordings/{c[0]}" for c in RECORDING_CASES])
def test_bad_recordings_through_the_cli(recording, tmp_path: Path, capsys, make, expect: str) -> None:
    import shutil

    folder = tmp_path / "rec"
    shutil.copytree(recording[0], folder)
    make(folder)
    out = tmp_path / "contacts.csv"
    status = main(["localize", str(folder), "--robot", "lwr4", "--out", str(out)])
    err = capsys.readouterr().err
    assert "Traceback" not in err
    if expect == "same":
        assert status == 0 and said(err) == []
        got = read_table(out)
        for k, v in recording[1].items():
            np.testing.assert_array_equal(got[k], v)
        return
    assert status == 1 and len(said(err)) == 1, err
    assert str(folder) in err and expect in err, err
    assert not out.exists()


def test_a_bomb_is_refused_unread_without_a_camera(tmp_path: Path) -> None:
    path = tmp_path / "bomb.png"
    png_header_only(60_000, 60_000)(path)  # 3.6 G pixels: 7 GB if decoded
    with pytest.raises(LogFormatError, match="refused unread"):
        read_depth(path)
    png_header_only(17_000, 10_000)(path)  # under Pillow's own limit, over any depth camera's
    with pytest.raises(LogFormatError, match="a 17000x10000 image is not a depth image"):
        read_depth(path)
