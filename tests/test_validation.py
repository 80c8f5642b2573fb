"""The paper's validation (Sect. V-A) in MuJoCo, and a moving robot pushed with a varying force."""

from __future__ import annotations

import json

import numpy as np
import pytest

from vfsensor.errors import InputError
from vfsensor.estimation import ContactPoint, estimate_forces, stacked_jacobian_t
from vfsensor.experiments.tables import (
    PAPER_Q,
    POINT_LINK4,
    TABLE3_FORCE,
    format_tables,
    run_validation,
    table3_contact,
)
from vfsensor.experiments.tracking import dynamic_tracking
from vfsensor.model import RobotModel
from vfsensor.sim.sampling import surface_points

pytestmark = pytest.mark.slow  # long simulations: not in the fast tier

G = 9.81


@pytest.fixture(scope="module")
def results() -> dict:
    return run_validation("none")


def dev(est: float, true: float) -> float:
    return abs(est - true) / abs(true)


def test_json_keys_exactly(results: dict) -> None:
    assert set(results) == {"table1", "table2", "table3", "planar3r"}
    assert [set(row) for row in results["table1"]] == [{"link", "mass", "fz_true", "fz_reduced", "fz_full"}] * 2
    assert [set(row) for row in results["table2"]] == [{"link", "mass", "fz_true", "fz_est"}] * 2
    assert set(results["table3"]) == {"f_true_point", "f_mean_point", "largest_component_error_pct"}
    assert set(results["planar3r"]) == {"f1_est", "f2_est"}
    assert all(len(v) == 2 for v in results["planar3r"].values())
    json.dumps(results)  # plain JSON types


def test_table1_reduced_estimates_are_exact_and_full_wrench_on_link4_is_not(results: dict) -> None:
    print("\n" + format_tables(results))
    rows = {row["link"]: row for row in results["table1"]}
    for row in rows.values():
        assert row["fz_true"] == pytest.approx(-row["mass"] * G, rel=1e-9)
        assert dev(row["fz_reduced"], -row["mass"] * G) < 0.005
    assert dev(rows[7]["fz_full"], -1.93 * G) < 0.005  # 7 residuals > 6 unknowns
    # link 4: 4 residuals for 6 unknowns, the minimum-norm wrench's F_z (the paper: -4.46 N,
    # 76 % off), here from the true wrench and the Jacobian at the configuration
    A = stacked_jacobian_t(RobotModel("lwr4").update(PAPER_Q, np.zeros(7)), [ContactPoint(4, POINT_LINK4)],
                           full_wrench=True)
    fz_min_norm = (np.linalg.pinv(A) @ A @ [0.0, 0.0, rows[4]["fz_true"], 0.0, 0.0, 0.0])[2]
    assert -6.0 < fz_min_norm < -3.0
    assert rows[4]["fz_full"] == pytest.approx(fz_min_norm, rel=0.01)


def test_full_wrench_on_link4_fails_for_the_structural_reason(lwr4: RobotModel) -> None:
    state = lwr4.update(PAPER_Q, np.zeros(7))
    contact = ContactPoint(4, POINT_LINK4)
    A = stacked_jacobian_t(state, [contact], full_wrench=True)
    np.testing.assert_array_equal(A[4:], 0.0)  # joints 5..7 are distal: no information
    wrench = np.array([0.0, 0.0, -1.93 * G, 0.0, 0.0, 0.0])
    est = estimate_forces(state, A @ wrench, [contact], full_wrench=True)
    assert est.rank == 4 and est.unobservable_basis.shape == (6, 2)
    # the minimum-norm solution moves part of the load into a moment
    assert est.moments is not None and np.linalg.norm(est.moments) > 1.0
    lost = est.unobserved_part(wrench)[0]
    assert abs(lost[2]) > 0.5 * 1.93 * G
    reduced = estimate_forces(state, A @ wrench, [contact])
    assert reduced.rank == 3
    np.testing.assert_allclose(reduced.forces[0], wrench[:3], atol=1e-9)


def test_table2_double_contact(results: dict) -> None:
    for row in results["table2"]:
        assert row["fz_true"] == pytest.approx(-row["mass"] * G, rel=1e-9)
        assert dev(row["fz_est"], -row["mass"] * G) < 0.005


def test_table3_sensitivity_to_the_contact_point(results: dict) -> None:
    t3 = results["table3"]
    np.testing.assert_allclose(t3["f_true_point"], TABLE3_FORCE, rtol=0.005, atol=0.05)
    j = int(np.argmax(np.abs(t3["f_true_point"])))
    expected = abs(t3["f_mean_point"][j] - t3["f_true_point"][j]) / abs(t3["f_true_point"][j]) * 100
    assert t3["largest_component_error_pct"] == pytest.approx(expected)
    assert 0.1 < t3["largest_component_error_pct"] < 20.0


def test_table3_dummy_points_are_on_the_surface_within_10_cm(lwr4: RobotModel) -> None:
    point, mean = table3_contact(lwr4)
    pts, normals = surface_points(lwr4, [0.306, 1.542, 0.355, -1.667, 0.4, 0.5, 0.0], 6, 10,
                                  np.random.default_rng(3), near=point, radius=0.10)
    assert np.all(np.linalg.norm(pts - point, axis=1) <= 0.10)
    np.testing.assert_allclose(pts.mean(axis=0), mean)
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0)


def test_planar_3r_example(results: dict) -> None:
    np.testing.assert_allclose(results["planar3r"]["f1_est"], [0.0, -1.0], atol=1e-3)
    np.testing.assert_allclose(results["planar3r"]["f2_est"], [0.0, 0.0], atol=1e-3)


def test_format_tables_shows_the_paper_beside(results: dict) -> None:
    text = format_tables(results)
    for number in ("-18.75", "-4.46", "-19.43", "82.621", "78.460", "5.03"):
        assert number in text


@pytest.fixture(scope="module")
def tracking() -> dict:
    return {gain: dynamic_tracking("none", gain=gain) for gain in (50.0, 200.0)}


def test_moving_robot_estimate_follows_a_varying_push(tracking: dict) -> None:
    print("\ndynamic tracking:", tracking)
    for gain, result in tracking.items():
        assert result["peak_force"] > 15.0
        # the only error left without noise is the observer's first-order lag
        assert result["rms_error_pct"] < 2.0 * result["lag_error_pct"] + 0.5, gain
    assert tracking[50.0]["rms_error_pct"] < 5.0
    assert tracking[200.0]["rms_error_pct"] < tracking[50.0]["rms_error_pct"] / 2


def test_bad_noise_name() -> None:
    with pytest.raises(InputError, match="noise"):
        run_validation("loud")
