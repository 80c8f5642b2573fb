"""Published robot descriptions (example-robot-data: meshes, package:// URIs, grippers,
continuous joints) loaded as they are, against independent references: coal's exact mesh
distances, MuJoCo built from the same files, closed-form dynamics."""

from __future__ import annotations

import logging
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin
import pytest

from vfsensor.errors import InputError, ModelError, UnknownLinkError
from vfsensor.model import RobotModel
from vfsensor.perception.surface import RobotSurface, surface_samples
from vfsensor.proprioception import ResidualLocalizer
from vfsensor.robots import example_robot_data
from vfsensor.robots.description import write_stl

ERD = example_robot_data()
if ERD is None:  # example-robot-data is data only: no module to importorskip
    pytest.skip("needs the robots extra: pip install example-robot-data", allow_module_level=True)
assert ERD is not None
SHARE = ERD.parent.parent  # the folder holding the package "example-robot-data"


@pytest.fixture(scope="module")
def panda() -> RobotModel:
    return RobotModel("panda")


@pytest.fixture(scope="module")
def ur5() -> RobotModel:
    return RobotModel("ur5")


def test_named_robots_load_with_their_arm_chain(panda: RobotModel, ur5: RobotModel, caplog) -> None:
    assert panda.n == 7 and panda.joint_names == [f"panda_joint{i}" for i in range(1, 8)]
    assert panda.locked == {"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0}
    assert ur5.n == 6 and ur5.locked == {}
    with caplog.at_level(logging.WARNING, logger="vfsensor"):
        kinova = RobotModel("kinova")
    assert kinova.n == 6
    # continuous joints: revolute without limits
    assert np.all(np.isinf(kinova.lower[[0, 3, 5]])) and np.all(np.isfinite(kinova.lower[[1, 2, 4]]))
    assert not any("no collision geometry" in r.message for r in caplog.records)
    for robot in (panda, ur5, kinova):
        assert {s.link for s in robot.shapes} >= set(range(1, robot.n + 1))  # every link has its meshes
        assert any(s.kind == "mesh" for s in robot.shapes)


def test_locked_gripper_is_part_of_the_last_link(panda: RobotModel, caplog) -> None:
    """The hand and fingers' mass moves with joint 7: the model's gravity torque is that of
    the full URDF with the fingers at their locked position."""
    full = pin.buildModelFromUrdf(str(panda.urdf_path))
    q = np.array([0.3, -0.5, 0.2, -2.0, 0.4, 1.5, 0.6])
    q_full = np.concatenate([q, [0.0, 0.0]])
    np.testing.assert_allclose(panda.gravity(q), pin.computeGeneralizedGravity(full, full.createData(), q_full)[:7],
                               atol=1e-9)
    # the gripper's links are named as the link that carries them
    assert [panda.link_index(name) for name in ("panda_hand", "panda_leftfinger", "panda_link8", "panda_link4")] \
        == [7, 7, 7, 4]
    with pytest.raises(UnknownLinkError, match="or a link fixed to one"):
        panda.link_index("panda_link9")
    state = panda.update(np.zeros(7), np.zeros(7))
    with pytest.raises(UnknownLinkError, match=r"fixed to link 7 \(panda_link7\)"):
        state.to_world("panda_hand", [0.0, 0.0, 0.1])  # hand-frame coordinates are not link 7's
    with caplog.at_level(logging.INFO, logger="vfsensor"):
        opened = RobotModel("panda", lock={"panda_finger_joint1": 0.04})
    assert opened.locked["panda_finger_joint1"] == 0.04
    said = {r.message: r.levelno for r in caplog.records}
    assert said["vfsensor: panda: locked panda_finger_joint1=0.04 (as asked)"] == logging.WARNING
    # the automatic lock is a note (shown with --verbose), not a warning on every load
    assert said["vfsensor: panda: locked panda_finger_joint2=0 (not joints of the arm)"] == logging.INFO
    with pytest.raises(InputError, match=r"cannot lock finger.*movable joints of panda\.urdf are panda_joint1"):
        RobotModel("panda", lock={"finger": 0.0})
    for value, said in ((np.nan, "finite and within its limits"), (0.5, r"within its limits \[0, 0\.04\]"),
                        ("x", "must be a number")):
        with pytest.raises(InputError, match=said):
            RobotModel("panda", lock={"panda_finger_joint1": value})


def test_package_uris_resolve_from_dirs_environment_and_parents(tmp_path: Path, monkeypatch, caplog) -> None:
    mesh = "package://example-robot-data/robots/ur_description/meshes/ur5/collision/forearm.stl"
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(_two_link_urdf(f'<mesh filename="{mesh}"/>'))
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    monkeypatch.delenv("AMENT_PREFIX_PATH", raising=False)
    with caplog.at_level(logging.WARNING, logger="vfsensor"):
        bare = RobotModel(urdf)
    assert not bare.shapes
    assert any("forearm.stl not found" in r.message and "--package-dir" in r.message for r in caplog.records)
    assert any("links link1 have no collision geometry" in r.message for r in caplog.records)
    given = RobotModel(urdf, package_dirs=[SHARE])
    assert [s.kind for s in given.shapes] == ["mesh"]
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(SHARE))
    from_env = RobotModel(urdf)
    np.testing.assert_array_equal(from_env.shapes[0].vertices, given.shapes[0].vertices)


def test_relative_meshes_and_files_without_urdf_suffix(tmp_path: Path) -> None:
    vertices = np.array([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0, 0, 0.1]], float)
    faces = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    write_stl(tmp_path / "meshes" / "tet.stl", vertices, faces)
    path = tmp_path / "arm.description"
    path.write_text(_two_link_urdf('<mesh filename="meshes/tet.stl" scale="2 2 2"/>'))
    robot = RobotModel(path)
    assert robot.n == 1 and robot.shapes[0].kind == "mesh"
    np.testing.assert_allclose(robot.shapes[0].vertices.max(axis=0), [0.2, 0.2, 0.2], atol=1e-6)  # scaled
    # the point outside the tetrahedron's slanted face, against its closed-form distance
    surface = RobotSurface(robot)
    p = np.array([0.2, 0.2, 0.2])
    n = np.ones(3) / np.sqrt(3)
    d = surface.query(np.zeros(1), p[None])
    np.testing.assert_allclose(d.distance[0], p @ n - 0.2 / np.sqrt(3), atol=1e-9)
    np.testing.assert_allclose(d.normal[0], n, atol=1e-9)
    assert surface.query(np.zeros(1), [[0.02, 0.02, 0.02]]).distance[0] == pytest.approx(-0.02, abs=1e-9)


def test_unphysical_inertials_and_missing_chains_are_model_errors(tmp_path: Path) -> None:
    inertia = '<inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/>'
    cases = {f'<mass value="-1"/>{inertia}': "link link1 has a negative mass",
             f'<mass value="abc"/>{inertia}': "link link1: inertial value='abc' is not a number",
             '<mass value="1"/><inertia ixx="1" iyy="1" izz="-1" ixy="0" ixz="0" iyz="0"/>':
                 "link link1: its inertia tensor .* is not positive definite",
             '<mass value="1"/>': "link link1: <inertial> needs both a <mass> and an <inertia>",
             f'<mass value="0"/>{inertia}': "link link1 moves with joint j1 but has no mass"}
    for k, (inertial, message) in enumerate(cases.items()):
        path = tmp_path / f"bad{k}.urdf"
        path.write_text(_two_link_urdf("", inertial=inertial))
        with pytest.raises(ModelError, match=message):
            RobotModel(path)
    slider = tmp_path / "slider.urdf"
    slider.write_text(_two_link_urdf("", joint="prismatic"))
    with pytest.raises(ModelError, match=r"no chain of revolute joints found \(joints: j1 \(PZ\)\)"):
        RobotModel(slider)


def test_payload_inertia_enters_the_mass_matrix(ur5: RobotModel) -> None:
    """M gains J_v^T m J_v + J_w^T R I R^T J_w of the payload's centre of mass (closed form)."""
    mass, com, inertia = 1.5, np.array([0.01, 0.02, 0.05]), np.array([0.01, 0.02, 0.03])
    loaded = RobotModel("ur5", payload=(mass, com, inertia))
    q = np.array([0.3, -1.0, 1.2, -0.5, 0.8, 0.2])
    state = ur5.update(q, np.zeros(6))
    c = state.to_world(6, com)
    Jv, Jw = state.contact_jacobian(6, c), state.jacobians[6][3:]
    R = state.rotations[6]
    expected = mass * Jv.T @ Jv + Jw.T @ R @ np.diag(inertia) @ R.T @ Jw
    np.testing.assert_allclose(loaded.mass_matrix(q) - ur5.mass_matrix(q), expected, atol=1e-10)
    with pytest.raises(InputError, match="payload inertia"):
        RobotModel("ur5", payload=(1.0, com, [1.0, -1.0, 1.0]))


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_mesh_closest_points_match_coal(name: str) -> None:
    """Signed distances to the meshes against coal's exact point-mesh distances."""
    robot = RobotModel(name)
    surface = RobotSurface(robot)
    rng = np.random.default_rng(3)
    q = rng.uniform(-1.0, 1.0, robot.n).clip(robot.lower, robot.upper)
    _, p = robot.link_placements(q)
    points = p[rng.integers(1, robot.n + 1, 150)] + rng.normal(0.0, 0.08, (150, 3))
    res = surface.query(q, points)
    gdata = pin.GeometryData(robot.geometry_model)
    pin.updateGeometryPlacements(robot.pin, robot.data, robot.geometry_model, gdata, q)
    probe = coal.Sphere(1e-9)
    ref = np.full(len(points), np.inf)
    for obj, M in zip(robot.geometry_model.geometryObjects, gdata.oMg):
        for k, x in enumerate(points):
            at, pose = coal.Transform3s(np.eye(3), x), coal.Transform3s(M.rotation, M.translation)
            d = coal.distance(probe, at, obj.geometry, pose, coal.DistanceRequest(), coal.DistanceResult())
            ref[k] = min(ref[k], d)
    outside = res.distance > 1e-3
    assert outside.sum() > 50
    np.testing.assert_allclose(res.distance[outside], ref[outside], atol=6e-4)
    # closest points lie on their link's surface (links overlap), the query point along the normal from them
    for link in np.unique(res.link):
        mine = res.link == link
        np.testing.assert_allclose(RobotSurface(robot, links=[link]).distance(q, res.point[mine]), 0.0, atol=1e-6)
    np.testing.assert_allclose(res.point + res.distance[:, None] * res.normal, points, atol=1e-6)


def test_surface_samples_cover_meshes_outward(ur5: RobotModel) -> None:
    samples = surface_samples(ur5, 0.01)
    assert len(samples) == ur5.n + 1 and all(len(pts) > 20 for pts, _ in samples[1:])
    identity = (np.tile(np.eye(3), (ur5.n + 1, 1, 1)), np.zeros((ur5.n + 1, 3)))
    for i, (pts, normals) in enumerate(samples):
        own = RobotSurface(ur5, links=[i])
        np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-9)
        assert np.max(np.abs(own.query(None, pts, identity).distance)) < 1e-6
        # a centimetre out along the normal is (about) a centimetre off the surface
        assert np.median(own.query(None, pts + 0.01 * normals, identity).distance) == pytest.approx(0.01, abs=1e-4)


def test_camera_free_localizer_covers_meshes() -> None:
    """The residual of a known force on a mesh link is explained on that link, without raising."""
    robot = RobotModel("xarm7")
    q = np.array([0.2, -0.4, 0.1, 0.9, 0.3, 0.8, 0.1])
    state = robot.update(q, np.zeros(7))
    pts, normals = surface_samples(robot, 0.01)[6]
    k = len(pts) // 2
    point = state.to_world(6, pts[k])
    force = -15.0 * state.rotations[6] @ normals[k]
    r = state.contact_jacobian(6, point).T @ force
    localizer = ResidualLocalizer(robot, residual_std=0.02)
    for _ in range(20):  # real time: the search goes on over the calls after a contact's first
        found = localizer.update(state, r, 6)
    assert len(found) == 1 and found[0].explained
    c = found[0]
    assert np.linalg.norm(c.point - point) <= max(c.spread, 0.005)  # the truth within what fits
    np.testing.assert_allclose(c.force, force, atol=0.05 * np.linalg.norm(force))


def _two_link_urdf(collision: str, inertial: str = '<mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" '
                   'ixy="0" ixz="0" iyz="0"/>', joint: str = "revolute") -> str:
    geometry = f"<collision><geometry>{collision}</geometry></collision>" if collision else ""
    return f"""<robot name="two"><link name="base"/>
      <link name="link1"><inertial><origin xyz="0 0 0.1"/>{inertial}</inertial>{geometry}</link>
      <joint name="j1" type="{joint}"><parent link="base"/><child link="link1"/><axis xyz="0 0 1"/>
        <limit lower="-1" upper="1" effort="10" velocity="1"/></joint></robot>"""


def test_a_robot_without_geometry_runs(tmp_path: Path, caplog) -> None:
    """Named once at load time; then depth perception and the model update run (no contacts)."""
    from vfsensor.perception.camera import DepthCamera
    from vfsensor.perception.pipeline import DepthPerception

    path = tmp_path / "bare.urdf"
    path.write_text(_two_link_urdf(""))
    with caplog.at_level(logging.WARNING, logger="vfsensor"):
        robot = RobotModel(path)
    assert [r.message for r in caplog.records if "no collision geometry" in r.message] == [
        "vfsensor: two: links link1 have no collision geometry: contacts on them cannot be located"]
    pose = np.eye(4)
    pose[:3, 3] = [0.0, 0.0, -2.0]  # looking up the z axis at the arm
    perception = DepthPerception(robot, DepthCamera.from_fovy(45.6, 640, 480, pose))
    assert perception.process([0.0], np.full((480, 640), 2.0, np.float32)) == []
    assert perception.process([0.0], np.full((480, 640), 2.0, np.float32), hands=[[0.0, 0.0, 0.1]]) == []
    perception.close()
    assert robot.update([0.1], [0.0]).M.shape == (1, 1)


def test_a_bare_flange_is_one_option_away(caplog: pytest.LogCaptureFixture) -> None:
    """The Panda's URDF carries the Franka Hand: a notice says so once, and payload 'none'
    removes it (its mass from the last link, its shapes from the surface), leaving link 7's own
    URDF inertial."""
    import logging
    import xml.etree.ElementTree as ET

    from vfsensor.model import _TOLD

    _TOLD.clear()
    with caplog.at_level(logging.WARNING, logger="vfsensor"):
        RobotModel("panda")
        RobotModel("panda")
    told = [r.getMessage() for r in caplog.records if "--payload none" in r.getMessage()]
    assert len(told) == 1 and "panda_hand" in told[0]
    bare, hand = RobotModel("panda", payload="none"), RobotModel("panda")
    root = ET.parse(bare.urdf_path).getroot()
    own = float(root.find("link[@name='panda_link7']/inertial/mass").get("value"))  # type: ignore[union-attr]
    assert bare.pin.inertias[7].mass == pytest.approx(own)
    assert hand.pin.inertias[7].mass > own + 0.5
    assert {s.link for s in bare.shapes} == set(range(8)) and len(bare.shapes) < len(hand.shapes)
    with pytest.raises(InputError, match="'none'"):
        RobotModel("panda", payload="bare")
