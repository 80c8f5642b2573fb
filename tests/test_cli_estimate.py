"""The estimate and validate commands: output columns, forces, and one-line errors."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from vfsensor.cli import main
from vfsensor.experiments.tables import PAPER_Q, POINT_LINK7
from vfsensor.io.log import write_table
from vfsensor.model import RobotModel
from vfsensor.sim.agents import HangingMass, PointForce
from vfsensor.sim.controllers import JointTracker, hold
from vfsensor.sim.world import World

PUSH_POINT = np.array([-0.5414, -0.1414, 0.326 + 0.035])  # on link 4, base frame at sample 0
PUSH = np.array([6.0, -4.0, -15.0])  # [N]


def read_rows(path: Path) -> tuple[list[str], dict[str, list[str]]]:
    with path.open(newline="") as fh:
        reader = csv.reader(fh)
        header = next(reader)
        rows = list(reader)
    return header, {h: [r[j] for r in rows] for j, h in enumerate(header)}


def numbers(cells: list[str]) -> np.ndarray:
    return np.array([float(c) if c else np.nan for c in cells])


@pytest.fixture(scope="module")
def log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The held LWR pushed on link 4 from t = 0.3 s (a recording with ground truth)."""
    world = World("lwr4", [PointForce(4, PUSH_POINT, PUSH, start=0.3)])
    world.reset(PAPER_Q)
    rec = world.run(0.8, JointTracker(hold(PAPER_Q)))
    path = tmp_path_factory.mktemp("estimate") / "log.csv"
    write_table(path, rec.columns())
    return path


def contact_arg(link: int, point: np.ndarray) -> str:
    return f"{link}:" + ",".join(repr(float(v)) for v in point)


def test_estimate_columns_and_force(log: Path, tmp_path: Path) -> None:
    out = tmp_path / "est.csv"
    assert main(["estimate", str(log), "--robot", "lwr4", "--contact", contact_arg(4, PUSH_POINT),
                 "--residual-std", "0.05", "--gain", "100", "--out", str(out)]) == 0
    header, cols = read_rows(out)
    assert header == (["t"] + [f"r{j}" for j in range(1, 8)] + ["valid", "contact", "link", "kind"]
                      + ["f1_x", "f1_y", "f1_z", "f1_x_std", "f1_y_std", "f1_z_std", "rank"])
    t = numbers(cols["t"])
    settled = t > 0.6
    force = np.column_stack([numbers(cols[f"f1_{a}"]) for a in "xyz"])
    np.testing.assert_allclose(force[settled].mean(axis=0), PUSH, atol=0.01 * np.linalg.norm(PUSH))
    contact = numbers(cols["contact"])
    assert np.isnan(force[contact == 0]).all()  # no contact declared: no force of noise reported
    assert np.all(contact[t < 0.29] == 0) and np.all(contact[settled] == 1)
    assert {cols["link"][k] for k in np.flatnonzero(settled)} == {"4"}
    assert {cols["link"][k] for k in np.flatnonzero(t < 0.29)} == {""}
    assert set(cols["kind"]) <= {"none", "intentional", "collision"}
    assert cols["kind"][0] == "none"
    assert set(cols["rank"]) == {"3"}
    assert np.all(numbers(cols["f1_z_std"])[contact == 1] > 0)


def test_estimate_without_contacts_detects_only(log: Path, tmp_path: Path) -> None:
    out = tmp_path / "det.csv"
    assert main(["estimate", str(log), "--robot", "lwr4", "--out", str(out), "--tare", "0.2", "--no-dq"]) == 0
    header, cols = read_rows(out)
    assert header == ["t"] + [f"r{j}" for j in range(1, 8)] + ["valid", "contact", "link", "kind"]
    assert numbers(cols["contact"])[-1] == 1


def test_estimate_full_wrench_and_two_contacts(log: Path, tmp_path: Path) -> None:
    out = tmp_path / "two.csv"
    other = RobotModel("lwr4").update(PAPER_Q, np.zeros(7)).positions[7] + [0.0, 0.0, 0.05]
    assert main(["estimate", str(log), "--robot", "lwr4", "--contact", contact_arg(4, PUSH_POINT), "--contact",
                 contact_arg(7, other), "--full-wrench", "--out", str(out)]) == 0
    header, cols = read_rows(out)
    for k in (1, 2):
        assert all(f"{p}{k}_{a}" in header for p in ("f", "m") for a in "xyz")
    assert header[-1] == "rank"
    assert int(cols["rank"][-1]) <= 7  # 12 unknowns, 7 residuals


@pytest.mark.parametrize("contact", ["4:1,2", "4", ":1,2,3", "9:0,0,0.5", "lwr_link_9:0,0,1", "4:a,b,c",
                                     "4:1,2,nan"])
def test_bad_contact_is_one_line_error(log: Path, tmp_path: Path, contact: str,
                                       capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["estimate", str(log), "--robot", "lwr4", "--contact", contact, "--out", str(tmp_path / "x.csv")]) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith("vfsensor estimate: error:") and "\n" not in err


def test_bad_residual_std_and_missing_log(log: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["estimate", str(log), "--robot", "lwr4",
                 "--residual-std", "-1", "--out", str(tmp_path / "x.csv")]) == 1
    assert "--residual-std" in capsys.readouterr().err
    assert main(["estimate", str(tmp_path / "missing.csv"), "--robot", "lwr4", "--out", str(tmp_path / "x.csv")]) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith("vfsensor estimate: error:") and "\n" not in err
    assert main(["estimate", str(log), "--robot", "planar3r", "--out", str(tmp_path / "x.csv")]) == 1
    assert "joint" in capsys.readouterr().err


@pytest.mark.slow
def test_validate_realistic_writes_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "v.json"
    assert main(["validate", "--noise", "realistic", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "Table I" in text and "Table II" in text and "Table III" in text and "-18.75" in text
    results = json.loads(out.read_text())
    assert set(results) == {"table1", "table2", "table3", "planar3r"}
    for row in results["table1"]:
        assert abs(row["fz_reduced"] - row["fz_true"]) < 0.01 * abs(row["fz_true"])
    for row in results["table2"]:
        assert abs(row["fz_est"] - row["fz_true"]) < 0.01 * abs(row["fz_true"])


def test_tare_removes_the_model_bias_from_the_forces_too(tmp_path: Path) -> None:
    """An unmodelled 0.3 kg tool on link 7: its bias at rest, tared over the first 0.4 s, no
    longer reaches the force estimate at link 4 (the push starts at 0.5 s)."""
    tool = HangingMass(7, POINT_LINK7, 0.3, start=0.0, label="tool")
    world = World("lwr4", [tool, PointForce(4, PUSH_POINT, PUSH, start=0.5)])
    world.reset(PAPER_Q)
    log = tmp_path / "log.csv"
    write_table(log, world.run(1.0, JointTracker(hold(PAPER_Q))).columns())
    errors = {}
    for tare in ("0", "0.4"):
        out = tmp_path / f"est{tare}.csv"
        assert main(["estimate", str(log), "--robot", "lwr4", "--contact", contact_arg(4, PUSH_POINT), "--tare", tare,
                     "--gain", "100", "--out", str(out)]) == 0
        _, cols = read_rows(out)
        settled = numbers(cols["t"]) > 0.8
        force = np.column_stack([numbers(cols[f"f1_{a}"]) for a in "xyz"])[settled].mean(axis=0)
        errors[tare] = np.linalg.norm(force - PUSH)
    assert errors["0"] > 1.0  # the model error looks like a force of its own
    assert errors["0.4"] < 0.1 * errors["0"] and errors["0.4"] < 0.3


def test_suspect_contact_point_and_tare_window_are_warned(log: Path, tmp_path: Path,
                                                           capsys: pytest.CaptureFixture[str]) -> None:
    far = PUSH_POINT + np.array([0.0, 0.0, 0.15])  # 15 cm above link 4's surface
    assert main(["estimate", str(log), "--robot", "lwr4",
                 "--contact", contact_arg(4, far), "--out", str(tmp_path / "a.csv")]) == 0
    err = capsys.readouterr().err
    assert "warning: contact point" in err and "outside the surface of link 4" in err
    assert main(["estimate", str(log), "--robot", "lwr4", "--contact", contact_arg(4, PUSH_POINT), "--out",
                 str(tmp_path / "b.csv")]) == 0
    assert "warning" not in capsys.readouterr().err
    # the push starts at 0.3 s: a 0.5 s tare window holds it
    assert main(["estimate", str(log), "--robot", "lwr4", "--tare", "0.5", "--out", str(tmp_path / "c.csv")]) == 0
    err = capsys.readouterr().err
    assert "warning: the residual's level changes by" in err and "not at rest" in err
    assert main(["estimate", str(log), "--robot", "lwr4", "--tare", "0.25", "--out", str(tmp_path / "d.csv")]) == 0
    assert "warning" not in capsys.readouterr().err


def test_a_tare_window_on_a_moving_arm_is_warned(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from vfsensor.sim.scenarios import free_motion

    moving = tmp_path / "moving.csv"
    write_table(moving, free_motion(0.5).columns())  # exact model: the residual stays level
    assert main(["estimate", str(moving), "--robot", "lwr4", "--tare", "0.3", "--out", str(tmp_path / "e.csv")]) == 0
    err = capsys.readouterr().err
    assert "warning: joint" in err and "moved by" in err and "not at rest" in err


def test_localize_residual_writes_points_and_spreads(log: Path, tmp_path: Path) -> None:
    """Without --contact, ``--localize residual`` reports where the contact is, with the
    radius of the points that explain the residual as well; the truth lies within it."""
    out = tmp_path / "located.csv"
    assert main(["estimate", str(log), "--robot", "lwr4", "--localize", "residual", "--out", str(out)]) == 0
    header, cols = read_rows(out)
    for name in ("c1_link", "c1_x", "c1_y", "c1_z", "c1_spread", "c1_source", "f1_x", "f1_y", "f1_z"):
        assert name in header
    # a second slot: the residual's localizer reports two points when one cannot explain r
    assert all(f"c2_{a}" in header for a in ("link", "x", "y", "z", "spread")) and "f2_x" in header
    t = numbers(cols["t"])
    late = np.flatnonzero(t > 0.7)
    point = np.column_stack([numbers(cols[f"c1_{a}"]) for a in "xyz"])[late]
    spread = numbers(cols["c1_spread"])[late]
    assert np.all(np.isfinite(point)) and set(cols["c1_source"][late[0]:]) == {"residual"}
    # the push point moves with link 4 only through the small tracking error of the held arm
    error = np.linalg.norm(point - PUSH_POINT, axis=1)
    assert np.all(error <= np.maximum(spread, 0.01) + 0.002)
    assert main(["estimate", str(log), "--robot", "lwr4", "--localize", "residual",
                 "--contact", contact_arg(4, PUSH_POINT), "--out", str(tmp_path / "x.csv")]) == 1


def test_a_parquet_result_keeps_numeric_link_and_rank_columns_whatever_its_first_chunk(log: Path,
                                                                                      tmp_path: Path) -> None:
    """Chunks of 100 samples: the first has no contact (the push starts at 0.3 s), later ones
    do. The link, point-link and rank columns stay numeric (an all-empty first chunk had made
    them text), and the CSV of the same run spells them as whole numbers."""
    import pyarrow.parquet as pq

    from vfsensor.runner import run_file
    from vfsensor.sensor import VirtualForceSensor

    for out in (tmp_path / "r.parquet", tmp_path / "r.csv"):
        run_file(VirtualForceSensor("lwr4", gain=100.0), log, out, chunk_size=100, progress=False,
                 slots=2, located=True)
    schema = pq.read_table(tmp_path / "r.parquet").schema
    for name in ("link", "c1_link", "c2_link", "rank"):
        assert str(schema.field(name).type) == "double", name
    _, cols = read_rows(tmp_path / "r.csv")
    assert "4" in cols["link"] and "4.0" not in cols["link"]
