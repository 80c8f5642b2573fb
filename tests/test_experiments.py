"""The paper's control experiments, closed loop: everything driven by the estimates.

Scored against the simulator's truth; the numbers the demo prints come from the same runs.
"""

from __future__ import annotations

import numpy as np
import pytest

from vfsensor import report
from vfsensor.model import RobotModel
from vfsensor.sim.experiments import Run, double_contact, single_contact


@pytest.fixture(scope="module")
def single() -> Run:
    return single_contact(camera=False)


@pytest.fixture(scope="module")
def double() -> Run:
    return double_contact(camera=False)


def test_single_contact_complies_balances_and_returns(single: Run) -> None:
    scores = report.single_scores(single)
    assert scores["displacement_alignment"] > 0.9  # moved along the force
    assert scores["displacement_mm"] > 50.0
    assert scores["steady_error_pct"] < 10.0  # |p_c - p_d| = |F| / k_p at equilibrium
    assert scores["return_error_mm"] < 2.0
    assert scores["posture_error_rad"] < 0.01
    errors, peak = report.force_errors(single, "seen_force")
    assert np.sqrt(np.mean(errors**2)) < 0.1 * peak


def test_double_contact_leaves_the_first_point_in_place(double: Run) -> None:
    scores = report.double_scores(double)
    assert scores["first_contact_shift_mm"] < 10.0
    assert scores["first_contact_return_error_mm"] < 2.0
    second = double.array("error", double.hands[1].label)
    assert np.nanmax(np.linalg.norm(second, axis=1)) > 0.02  # the second contact did move the arm


def test_commands_and_motion_respect_the_joint_limits(single: Run, double: Run) -> None:
    robot = RobotModel("lwr4")
    for run in (single, double):
        assert np.all(np.abs(run.array("command")) <= robot.velocity_limit + 1e-12)
        q = run.array("q")
        assert np.all(q > robot.lower) and np.all(q < robot.upper)


def test_contacts_are_located_on_the_touched_link(single: Run, double: Run) -> None:
    errors = np.concatenate([report.localization_errors(single), report.localization_errors(double)])
    assert errors.size > 1000 and np.median(errors) < 0.01
