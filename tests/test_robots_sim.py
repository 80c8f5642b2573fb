"""Third-party mesh robots in the MuJoCo world built from the same files: the world is the
model, localization (tracker hands and depth images) is checked against MuJoCo's contacts,
and the command line runs on them."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from vfsensor.cli import main
from vfsensor.io.log import read_table
from vfsensor.model import RobotModel
from vfsensor.perception.pipeline import DepthPerception
from vfsensor.robots import example_robot_data
from vfsensor.sim.camera import DepthNoise, SimDepthCamera
from vfsensor.sim.hands import random_configuration, simulate_touches
from vfsensor.sim.world import World

if example_robot_data() is None:  # example-robot-data is data only: no module to importorskip
    pytest.skip("needs the robots extra: pip install example-robot-data", allow_module_level=True)


pytestmark = pytest.mark.slow  # long simulations: not in the fast tier

@pytest.mark.parametrize("name", ["panda", "kinova"])
def test_world_from_the_same_files_is_the_model(name: str) -> None:
    """Panda's fingers locked in both, Kinova's DAE meshes converted for MuJoCo: same
    kinematics and dynamics."""
    robot = RobotModel(name)
    world = World(robot)
    q = np.clip(np.random.default_rng(4).uniform(-1.5, 1.5, robot.n), robot.lower, robot.upper)
    world.reset(q)
    R, p = robot.link_placements(q)
    for i in range(robot.n + 1):
        Rw, pw = world.link_pose(i)
        np.testing.assert_allclose(pw, p[i], atol=1e-9)
        np.testing.assert_allclose(Rw, R[i], atol=1e-9)
    np.testing.assert_allclose(world.mass_matrix(), robot.mass_matrix(q), atol=1e-9)
    np.testing.assert_allclose(world.bias(), robot.gravity(q), atol=1e-9)
    mesh_geoms = int(np.sum(world.model.geom_type == mujoco.mjtGeom.mjGEOM_MESH))
    assert mesh_geoms == sum(s.kind == "mesh" for s in robot.shapes)  # every collision mesh, none dropped


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_localization_against_mujoco_contacts(name: str) -> None:
    """A hand touching random points of links 3..n, seen by the simulated Kinect: the closest
    mesh point of the true palm centre is MuJoCo's contact point, and the depth-only
    pipeline finds it to under a centimetre (median) on the right link."""
    robot = RobotModel(name)
    frames = simulate_touches(seed=3, duration=3.0, hands=1, robot=robot)
    perception = DepthPerception(robot, frames[0].camera)
    tracked, found, right, left, seen = [], [], [], 0, 0
    for f in frames:
        from_tracker = perception.process(f.q, f.depth, f.hands)
        from_depth = perception.process(f.q, f.depth)
        assert perception.last.filter is not None
        robot_px = (f.link >= 0) & (f.depth > 0)
        left += int((robot_px & ~perception.last.filter.robot).sum())
        seen += int(robot_px.sum())
        if f.truth_link[0] <= 0:
            continue
        truth = f.truth_point[0]
        assert from_tracker and from_tracker[0].link == f.truth_link[0]
        tracked.append(np.linalg.norm(from_tracker[0].point - truth))
        near = min(from_depth, key=lambda c: np.linalg.norm(c.point - truth)) if from_depth else None
        found.append(np.linalg.norm(near.point - truth) if near else np.inf)
        right.append(near is not None and near.link == f.truth_link[0])
    perception.close()
    assert len(tracked) > 20
    assert np.median(tracked) < 1e-3
    assert np.median(found) < 0.01 and np.mean(right) >= 0.95
    assert left / seen < 0.01  # the self-filter removes the meshes


def test_no_contacts_invented_with_nobody_in_view() -> None:
    robot = RobotModel("xarm7")
    world = World(robot)
    cam = SimDepthCamera(world, noise=DepthNoise(seed=2))
    perception = DepthPerception(robot, cam.camera)
    rng = np.random.default_rng(2)
    for _ in range(6):
        world.reset(random_configuration(robot, rng, cam.camera))
        assert perception.process(world.q, cam.render()) == []
    cam.close()
    perception.close()


def test_command_line_on_a_named_robot(tmp_path: Path, capsys) -> None:
    log = tmp_path / "push.csv"
    assert main(["simulate", "push", "--robot", "ur5", "--link", "3", "--duration", "2", "--out", str(log)]) == 0
    out = tmp_path / "r.csv"
    assert main(["residual", str(log), "--robot", "ur5", "--out", str(out)]) == 0
    sim, res = read_table(log), read_table(out)
    error = np.array([res[f"r{j}"] - sim[f"tau_ext{j}"] for j in range(1, 7)])[:, sim["t"] > 1.2]
    assert np.sqrt(np.mean(error**2)) < 0.1 * np.sqrt(np.mean(np.array([sim[f"tau_ext{j}"] for j in range(1, 7)])
                                                             [:, sim["t"] > 1.2] ** 2))
    assert main(["robots"]) == 0
    listing = capsys.readouterr().out
    assert "locks panda_finger_joint1=0, panda_finger_joint2=0" in listing and "kinova" in listing
    with pytest.raises(SystemExit) as stop:
        main(["residual", str(log), "--robot", "ur5", "--payload", "1:2", "--out", str(out)])
    assert stop.value.code == 2
    assert "--payload takes MASS[:X,Y,Z[:IXX,IYY,IZZ]]" in capsys.readouterr().err
    assert main(["residual", str(log), "--robot", "ur5", "--lock", "elbow=1", "--out", str(out)]) == 1
    assert "cannot lock elbow: the movable joints of ur5_robot.urdf are shoulder_pan_joint" in capsys.readouterr().err


def test_xacro_is_expanded(tmp_path: Path) -> None:
    pytest.importorskip("xacrodoc")
    path = tmp_path / "arm.urdf.xacro"
    path.write_text("""<robot name="arm" xmlns:xacro="http://www.ros.org/wiki/xacro">
      <xacro:property name="len" value="0.3"/>
      <xacro:macro name="link" params="name">
        <link name="${name}"><inertial><origin xyz="0 0 ${len/2}"/><mass value="1"/>
          <inertia ixx="0.01" iyy="0.01" izz="0.001" ixy="0" ixz="0" iyz="0"/></inertial>
          <collision><origin xyz="0 0 ${len/2}"/><geometry><cylinder radius="0.04" length="${len}"/></geometry>
          </collision></link></xacro:macro>
      <link name="base"/><xacro:link name="l1"/><xacro:link name="l2"/>
      <joint name="j1" type="continuous"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/></joint>
      <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0 0 ${len}"/>
        <axis xyz="0 1 0"/><limit lower="-2" upper="2" effort="10" velocity="2"/></joint></robot>""")
    robot = RobotModel(path)
    assert robot.n == 2 and robot.lower[0] == -np.inf and robot.upper[1] == 2.0
    np.testing.assert_allclose(robot.update([0.0, 0.0], [0.0, 0.0]).positions[2], [0, 0, 0.3])


def test_world_meshes_are_the_model_meshes(tmp_path: Path) -> None:
    """A user's scaled STL with a relative path: MuJoCo's mesh, placed in the world, has the
    model's vertices."""
    from vfsensor.robots.description import write_stl

    vertices = np.array([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0, 0, 0.1]], float)
    write_stl(tmp_path / "m" / "tet.stl", vertices, np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]))
    (tmp_path / "a.urdf").write_text("""<robot name="one"><link name="base"/><link name="link1">
      <inertial><origin xyz="0 0 0.1"/><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0"
        ixz="0" iyz="0"/></inertial>
      <collision><origin xyz="0.3 0 0" rpy="0 0 0.5"/><geometry><mesh filename="m/tet.stl" scale="2 2 2"/>
      </geometry></collision></link>
      <joint name="j1" type="revolute"><parent link="base"/><child link="link1"/><axis xyz="0 0 1"/>
        <limit lower="-1" upper="1" effort="10" velocity="1"/></joint></robot>""")
    robot = RobotModel(tmp_path / "a.urdf")
    world = World(robot)
    world.reset([0.4])
    m, d = world.model, world.data
    g = int(np.flatnonzero(m.geom_type == mujoco.mjtGeom.mjGEOM_MESH)[0])
    start, count = m.mesh_vertadr[m.geom_dataid[g]], m.mesh_vertnum[m.geom_dataid[g]]
    in_world = m.mesh_vert[start: start + count] @ d.geom_xmat[g].reshape(3, 3).T + d.geom_xpos[g]
    shape = robot.shapes[0]
    R, p = robot.link_placements([0.4])
    expected = (shape.vertices @ shape.placement[:3, :3].T + shape.placement[:3, 3]) @ R[1].T + p[1]
    np.testing.assert_allclose(np.sort(in_world, axis=0), np.sort(expected, axis=0), atol=1e-6)
