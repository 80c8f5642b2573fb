"""The MuJoCo world against the Pinocchio model and the physics of its agents."""

from __future__ import annotations

import os
import subprocess
import sys

import mujoco
import numpy as np
import pytest

from vfsensor.errors import InputError, UnknownLinkError
from vfsensor.model import RobotModel
from vfsensor.sim.agents import HangingMass, PointForce
from vfsensor.sim.controllers import JointTracker, hold
from vfsensor.sim.world import SensorNoise, World

PAPER_Q = np.array([0, np.pi / 2, -np.pi / 2, -np.pi / 4, np.pi / 2, 0, np.pi / 4])


@pytest.mark.parametrize("name", ["lwr4", "planar3r"])
def test_mujoco_dynamics_equal_pinocchio(name: str) -> None:
    world, robot = World(name), RobotModel(name)
    rng = np.random.default_rng(4)
    for _ in range(20):
        q = rng.uniform(robot.lower, robot.upper)
        world.reset(q)
        np.testing.assert_allclose(world.mass_matrix(), robot.mass_matrix(q), atol=1e-9)
        np.testing.assert_allclose(world.bias(), robot.gravity(q), atol=1e-9)  # at rest: C dq = 0
        for link in range(1, robot.n + 1):
            R, p = world.link_pose(link)
            Rp, pp = robot.link_placements(q)
            np.testing.assert_allclose(R, Rp[link], atol=1e-9)
            np.testing.assert_allclose(p, pp[link], atol=1e-9)


def test_scene_has_floor_light_and_kinect_camera() -> None:
    world = World("lwr4")
    cam = world.model.camera("kinect")
    np.testing.assert_allclose(world.model.cam_pos[cam.id], [2.8, 0, 1.6])
    assert world.model.geom("floor").id >= 0 and world.model.nlight >= 1


def test_point_force_truth_is_its_jacobian_transpose(lwr4: RobotModel) -> None:
    world = World("lwr4", agents=[PointForce(5, [-0.45, -0.05, 0.35], [3.0, -4.0, 12.0], start=0.0)])
    world.reset(PAPER_Q)
    force = world.agents[0]
    assert isinstance(force, PointForce)
    force.point = world.link_pose(5)[0] @ [0.06, 0, 0.3] + world.link_pose(5)[1]
    force.bind(world)
    world.step(world.bias())
    state = lwr4.update(world.q, world.dq)
    expected = state.contact_jacobian(5, force.world_point(world)).T @ [3.0, -4.0, 12.0]
    np.testing.assert_allclose(world.external_torque(), expected, atol=2e-3)


def test_hanging_mass_pulls_with_its_weight_at_its_point(lwr4: RobotModel) -> None:
    point = np.array([-0.7371, -0.3371, 0.326])
    world = World("lwr4", agents=[HangingMass(7, point, 1.93, start=0.2)])
    world.reset(PAPER_Q)
    rec = world.run(2.5, JointTracker(hold(PAPER_Q)))
    t, tau_ext = rec.array("t"), rec.array("tau_ext")
    np.testing.assert_allclose(tau_ext[t < 0.2], 0.0, atol=1e-9)
    state = lwr4.update(rec.q[-1], np.zeros(7))
    expected = state.contact_jacobian(7, point).T @ [0, 0, -1.93 * 9.81]
    np.testing.assert_allclose(tau_ext[-1], expected, atol=0.02 * np.abs(expected).max())
    assert rec.truth["f1_z"][-1] == pytest.approx(-1.93 * 9.81)


def test_sensor_noise_is_what_was_asked() -> None:
    world = World("lwr4", noise=SensorNoise(encoder_resolution=1e-3, torque_std=0.5, seed=1))
    world.reset(PAPER_Q + 0.0004)
    q, _, _ = world.measure()
    np.testing.assert_allclose(q / 1e-3, np.round(q / 1e-3), atol=1e-9)
    np.testing.assert_allclose(q, PAPER_Q + 0.0004, atol=5e-4 + 1e-12)
    taus = np.array([world.measure()[2] for _ in range(2000)])
    assert 0.45 < taus.std() < 0.55


def test_drive_torques_are_clipped_to_the_limits() -> None:
    world = World("lwr4")
    world.step(np.full(7, 1e4))
    np.testing.assert_allclose(world.tau, world.robot.effort_limit)
    assert world.data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number == 0


def test_bad_world_input() -> None:
    with pytest.raises(UnknownLinkError):
        World("lwr4", agents=[PointForce(9, [0, 0, 0], [1, 0, 0])])
    with pytest.raises(InputError):
        World("lwr4", dt=0)
    with pytest.raises(InputError):
        HangingMass(3, [0, 0, 0], -1.0)
    with pytest.raises(InputError, match="tau"):
        World("lwr4").step(np.zeros(3))


def test_headless_rendering_is_chosen_whatever_module_loads_mujoco_first() -> None:
    """MuJoCo picks its OpenGL backend when first imported: with MUJOCO_GL unset, importing
    any part of vfsensor that loads it (here the simulated agents, before the world) leaves
    it on EGL, which needs no display."""
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    code = "import vfsensor.sim.agents, mujoco; print(mujoco.GLContext.__module__)"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "mujoco.egl"
