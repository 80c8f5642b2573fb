"""Bags follow a table's rules: a message lacking a joint, a repeated stamp, a stamp going
back, a bag of one message and positions in degrees are each an error naming the message's
index and stamp, or, tolerated, skipped and counted in one warning; the samples kept are the
ones written, wherever the chunks end."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer

from vfsensor.errors import LogFormatError, VfsensorWarning
from vfsensor.io.bag import TYPESTORE, iter_bag, read_bag, rosbags_factory
from vfsensor.io.log import read_log
from vfsensor.model import RobotModel

N = 301
RATE = 1000.0  # [Hz]
T0 = 1_000_000_000  # [ns]: the first stamp (zero would mean "no stamp")


def signals(robot: RobotModel, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(q, dq, tau), each (N, n): a slow motion within the limits, the gravity torque (a
    robot moving slowly and untouched)."""
    rng = np.random.default_rng(seed)
    t = np.arange(N) / RATE
    mid = 0.5 * (robot.lower + robot.upper)
    amp, w = rng.uniform(0.05, 0.2, robot.n), rng.uniform(0.5, 1.5, robot.n)
    q = mid + amp * np.sin(w * t[:, None])
    dq = amp * w * np.cos(w * t[:, None])
    tau = np.array([robot.gravity(qi) for qi in q])
    return q, dq, tau


def write(path: Path, robot: RobotModel, stamps: list[int], q: np.ndarray, dq: np.ndarray, tau: np.ndarray,
          drop: dict[int, str] | None = None) -> None:
    """A JointState MCAP, one message per row stamped ``stamps[i]`` [ns] (in any order);
    ``drop``: {message index: joint left out of it}."""
    make = rosbags_factory()
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        c = w.add_connection("/joint_states", "sensor_msgs/msg/JointState", typestore=TYPESTORE)
        for i, ns in enumerate(stamps):
            keep = [j for j, nm in enumerate(robot.joint_names) if nm != (drop or {}).get(i)]
            header = make("std_msgs/msg/Header", stamp=make("builtin_interfaces/msg/Time", sec=ns // 10**9,
                                                             nanosec=ns % 10**9))
            msg = make("sensor_msgs/msg/JointState", header=header, name=[robot.joint_names[j] for j in keep],
                       position=q[i, keep], velocity=dq[i, keep], effort=tau[i, keep])
            w.write(c, T0 + i * 1_000_000, TYPESTORE.serialize_cdr(msg, "sensor_msgs/msg/JointState"))


def regular() -> list[int]:
    return [T0 + i * 1_000_000 for i in range(N)]


@pytest.mark.parametrize("chunk_size", [65536, 64])
def test_a_message_lacking_a_joint(tmp_path: Path, lwr4: RobotModel, chunk_size: int) -> None:
    """Every 10th message lacks joint 7 (the issue's case): named, or 30 skipped in one warning."""
    q, dq, tau = signals(lwr4)
    lacking = {i: "lwr_joint_7" for i in range(9, N, 10)}
    write(tmp_path / "b", lwr4, regular(), q, dq, tau, lacking)
    with pytest.raises(LogFormatError, match=r"b /joint_states: message 9 \(t = 1\.009000000 s\) lacks joint\(s\) "
                                             r"lwr_joint_7 of the robot"):
        list(iter_bag(tmp_path / "b", lwr4, chunk_size=chunk_size))
    with pytest.warns(VfsensorWarning) as caught:
        log = read_bag(tmp_path / "b", lwr4, chunk_size=chunk_size, tolerate_faults=True)
    lines = [str(w.message) for w in caught]
    assert lines == [f"{tmp_path / 'b'} /joint_states: skipped 30 of {N} messages (tolerated faults: 30 lacking a "
                     "joint); the first: message 9 (t = 1.009000000 s) lacks joint(s) lwr_joint_7 of the robot, and "
                     "no message at that stamp gives them"]
    kept = np.array([i for i in range(N) if i not in lacking])
    np.testing.assert_array_equal(np.round(log.t * 1e9).astype(np.int64), np.array(regular())[kept])
    np.testing.assert_array_equal(log.q, q[kept])
    np.testing.assert_array_equal(log.tau, tau[kept])


@pytest.mark.parametrize("case", ["repeat", "back"])
def test_a_repeated_or_earlier_stamp(tmp_path: Path, lwr4: RobotModel, case: str) -> None:
    q, dq, tau = signals(lwr4, 1)
    stamps = regular()
    bad = 150
    stamps[bad] = stamps[bad - 1] if case == "repeat" else stamps[bad] - 20_000_000  # 20 ms back
    write(tmp_path / "b", lwr4, stamps, q, dq, tau)
    t_bad = f"{stamps[bad] * 1e-9:.9f}"
    with pytest.raises(LogFormatError, match=rf"message {bad} \(t = {t_bad} s\): time stamps must increase "
                                             "strictly"):
        read_bag(tmp_path / "b", lwr4)
    # (which of a repeated pair is skipped does not matter; the table's rule takes the first)
    with pytest.warns(VfsensorWarning, match=rf"skipped 1 of {N} messages \(tolerated faults: 1 with a stamp not "
                                             rf"after the last\); the first: message {bad - 1}|{bad} "):
        log = read_bag(tmp_path / "b", lwr4, tolerate_faults=True)
    kept = np.arange(N) != bad
    if case == "repeat" and not np.array_equal(log.q, q[kept]):
        kept = np.arange(N) != bad - 1
    np.testing.assert_array_equal(log.q, q[kept])
    assert np.all(np.diff(log.t) > 0)


def test_a_bag_of_one_message_is_refused_as_a_one_row_table(tmp_path: Path, lwr4: RobotModel) -> None:
    q, dq, tau = signals(lwr4)
    write(tmp_path / "b", lwr4, regular()[:1], q, dq, tau)
    with pytest.raises(LogFormatError, match=r"only 1 sample; the observer needs at least two"):
        read_bag(tmp_path / "b", lwr4)
    write(tmp_path / "c", lwr4, regular()[:2], q, dq, tau)
    assert len(read_bag(tmp_path / "c", lwr4).t) == 2


def test_positions_in_degrees_are_range_checked(tmp_path: Path, lwr4: RobotModel) -> None:
    """A robot at rest, its positions recorded in degrees: refused as the CSV is (no more
    phantom residual marked valid)."""
    q, dq, tau = signals(lwr4, 2)
    rest = 0.5 * (lwr4.lower + lwr4.upper) + 0.15 * (lwr4.upper - lwr4.lower) * (-1.0) ** np.arange(lwr4.n)
    q[:], dq[:] = rest, 0.0
    tau[:] = lwr4.gravity(rest)
    deg = np.degrees(q)
    out = (deg[0] < lwr4.lower - 0.05) | (deg[0] > lwr4.upper + 0.05)
    assert out.sum() >= 5
    j = int(np.argmax(out))  # the first joint out of its limits
    write(tmp_path / "b", lwr4, regular(), deg, dq, tau)
    with pytest.raises(LogFormatError, match=rf"message 0 \(t = 1\.000000000 s\), column 'q:{lwr4.joint_names[j]}': "
                                             r".* rad is outside joint .* the positions look like degrees"):
        read_bag(tmp_path / "b", lwr4)
    # the same samples as a CSV get the same verdict
    columns = {"t": np.arange(N) / RATE, **{f"q{k + 1}": deg[:, k] for k in range(lwr4.n)},
               **{f"tau{k + 1}": tau[:, k] for k in range(lwr4.n)}}
    from vfsensor.io.table import write_table

    write_table(tmp_path / "b.csv", columns)
    with pytest.raises(LogFormatError, match="the positions look like degrees"):
        read_log(tmp_path / "b.csv", lwr4)
    with pytest.raises(LogFormatError, match=r"fewer than two usable samples; the first fault: message 0 "):
        read_bag(tmp_path / "b", lwr4, tolerate_faults=True)


def test_the_cli_names_the_message_or_warns_once(tmp_path: Path, lwr4: RobotModel) -> None:
    q, dq, tau = signals(lwr4, 3)
    write(tmp_path / "b", lwr4, regular(), q, dq, tau, {i: "lwr_joint_7" for i in range(9, N, 10)})
    cmd = [sys.executable, "-m", "vfsensor", "residual", str(tmp_path / "b"), "--robot", "lwr4", "--out",
           str(tmp_path / "r.csv")]
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert run.returncode != 0 and not (tmp_path / "r.csv").exists()
    assert run.stderr.count("\n") == 1 and "message 9 (t = 1.009000000 s) lacks joint(s) lwr_joint_7" in run.stderr
    run = subprocess.run([*cmd, "--tolerate-faults"], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    warnings = [line for line in run.stderr.splitlines() if "warning" in line]
    assert len(warnings) == 1 and f"skipped 30 of {N} messages" in warnings[0]
    rows = (tmp_path / "r.csv").read_text().splitlines()
    assert len(rows) == 1 + N - 30


def test_velocities_are_checked_unless_left_unused(tmp_path: Path, lwr4: RobotModel) -> None:
    """A NaN velocity is a fault, named by message and joint; with use_dq=False (--no-dq) the
    velocities are neither read nor checked, as a table's."""
    q, dq, tau = signals(lwr4, 4)
    dq[77, 2] = np.nan
    write(tmp_path / "b", lwr4, regular(), q, dq, tau)
    with pytest.raises(LogFormatError, match=rf"message 77 \(t = 1\.077000000 s\), column 'dq:{lwr4.joint_names[2]}' "
                                             "has missing, NaN or infinite values"):
        read_bag(tmp_path / "b", lwr4)
    log = read_bag(tmp_path / "b", lwr4, use_dq=False)
    assert log.dq is None and len(log.t) == N
    np.testing.assert_array_equal(log.q, q)
