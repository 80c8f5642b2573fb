"""A Panda result bag shows the robot from the file alone, as read by independent readers:
Foxglove's MCAP library with its ROS 2 decoder for the messages, assimp (through coal) for
the embedded glTF meshes, Pinocchio for where every link is, and the URDF's own collision
meshes for where each visual mesh must sit. ``vfsensor plot`` draws the same data, its times
from the log's start (the bag's stamps are epoch times)."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from vfsensor.cli import main
from vfsensor.io.bag import write_joint_states
from vfsensor.model import RobotModel
from vfsensor.plot import plot_result, read_result, read_scene
from vfsensor.ros.adapter import mesh_triangles
from vfsensor.sim.scenarios import scenario

EPOCH = 1_766_000_000.0  # [s]: the recording's first stamp, a wall-clock time as a robot's driver stamps


@pytest.fixture(scope="module")
def panda() -> RobotModel:
    return RobotModel("panda")


@pytest.fixture(scope="module")
def result(tmp_path_factory: pytest.TempPathFactory, panda: RobotModel) -> tuple[Path, Any]:
    """The Panda moving and pushed from t = 1 s, recorded as a JointState bag with epoch
    stamps and run through ``vfsensor estimate --localize residual``: (result bag folder, recording)."""
    run = scenario("push-link4").run(1.6, None, False, panda, 4)
    rec = SimpleNamespace(**{k: np.asarray(getattr(run, k)) for k in ("t", "q", "dq", "tau")})
    folder = tmp_path_factory.mktemp("panda")
    write_joint_states(folder / "joints", EPOCH + rec.t, panda.joint_names, rec.q, rec.tau, rec.dq)
    assert main(["estimate", str(folder / "joints"), "--robot", "panda", "--localize", "residual",
                 "--out", str(folder / "result")]) == 0
    return folder / "result", rec


def decoded(bag: Path) -> dict[str, list[tuple[int, Any, Any]]]:
    """Every message by topic, as Foxglove's MCAP reader decodes it: (log time [ns], schema name, message)."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    out: dict[str, list[tuple[int, Any, Any]]] = {}
    with (bag / f"{bag.name}.mcap").open("rb") as fh:
        for schema, channel, message, msg in make_reader(fh, decoder_factories=[DecoderFactory()]) \
                .iter_decoded_messages():
            out.setdefault(channel.topic, []).append((message.log_time, schema.name, msg))
    return out


def matrix(p: Any, r: Any) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = Rotation.from_quat([r.x, r.y, r.z, r.w]).as_matrix(), [p.x, p.y, p.z]
    return T


def urdf_origin(element: ET.Element | None) -> np.ndarray:
    T = np.eye(4)
    if element is not None:
        T[:3, 3] = [float(v) for v in (element.get("xyz") or "0 0 0").split()]
        T[:3, :3] = Rotation.from_euler("xyz", [float(v) for v in (element.get("rpy") or "0 0 0").split()]).as_matrix()
    return T


def test_the_panda_result_bag_is_self_contained(result: tuple[Path, Any], panda: RobotModel,
                                                tmp_path: Path) -> None:
    import coal
    import pinocchio as pin

    bag, rec = result
    topics = decoded(bag)
    types = {topic: {name for _, name, _ in msgs} for topic, msgs in topics.items()}
    assert {k: v for k, v in types.items() if not k.startswith("/vfsensor/contact_")} == {
        "/robot_description": {"std_msgs/msg/String"}, "/tf_static": {"tf2_msgs/msg/TFMessage"},
        "/tf": {"tf2_msgs/msg/TFMessage"}, "/vfsensor/robot": {"foxglove_msgs/msg/SceneUpdate"},
        "/vfsensor/residual": {"sensor_msgs/msg/JointState"},
        "/vfsensor/detection": {"diagnostic_msgs/msg/DiagnosticArray"},
        "/vfsensor/contacts": {"visualization_msgs/msg/MarkerArray"}}
    source = ET.parse(panda.urdf_path).getroot()

    # /robot_description: every mesh a file:// URI of a file that is there, none left out.
    ((_, _, description),) = topics["/robot_description"]
    uris = [m.get("filename", "") for m in ET.fromstring(description.data).iter("mesh")]
    assert len(uris) == len(list(source.iter("mesh"))) == 20
    assert all(u.startswith("file:///") and Path(u[len("file://"):]).is_file() for u in uris)

    # /tf_static: once, every URDF joint the model does not move (fixed joints, the locked fingers).
    ((_, _, static),) = topics["/tf_static"]
    still = {(j.find("parent").get("link"), j.find("child").get("link"))  # type: ignore[union-attr]
             for j in source.findall("joint") if j.get("name") not in panda.joint_names}
    assert {(ts.header.frame_id, ts.child_frame_id) for ts in static.transforms} == still
    assert ("panda_hand", "panda_leftfinger") in still and len(still) == 5

    # Every link where Pinocchio puts it, at a /tf tick's joint positions.
    ns, _, tf = topics["/tf"][len(topics["/tf"]) // 2]
    k = int(np.argmin(np.abs(EPOCH + rec.t - ns * 1e-9)))
    edges = {ts.child_frame_id: (ts.header.frame_id, matrix(ts.transform.translation, ts.transform.rotation))
             for ts in [*static.transforms, *tf.transforms]}

    def frame(link: str) -> np.ndarray:
        return frame(edges[link][0]) @ edges[link][1] if link in edges else np.eye(4)

    data = panda.pin.createData()
    pin.framesForwardKinematics(panda.pin, data, rec.q[k])
    links = [str(link.get("name")) for link in source.iter("link")]
    for link in links:
        np.testing.assert_allclose(frame(link), data.oMf[panda.pin.getFrameId(link)].homogeneous, atol=1e-6)

    # /vfsensor/robot: an entity per link with a visual, in its frame and following it; each
    # mesh an embedded glTF that assimp reads, and that sits where the link's collision mesh is.
    ((_, _, update),) = topics["/vfsensor/robot"]
    visual = {str(link.get("name")): link for link in source.iter("link") if link.find("visual") is not None}
    assert sorted(e.frame_id for e in update.entities) == sorted(visual)
    up = Rotation.from_euler("x", 90, degrees=True).as_matrix()  # glTF's y-up, as Foxglove turns it
    folders = [Path(panda.urdf_path).parents[4]]  # (the folder of the package example-robot-data)
    compared = 0
    for entity in update.entities:
        assert entity.frame_locked and (entity.lifetime.sec, entity.lifetime.nanosec) == (0, 0)
        (model,) = entity.models
        assert model.media_type == "model/gltf-binary" and not model.url
        (tmp_path / "m.glb").write_bytes(bytes(model.data))
        mesh = coal.MeshLoader().load(str(tmp_path / "m.glb"), np.ones(3))
        v = np.array(mesh.vertices()) @ up.T
        T = matrix(model.pose.position, model.pose.orientation)
        v = v @ T[:3, :3].T + T[:3, 3]
        collision = next((c for c in visual[entity.frame_id].findall("collision")
                          if c.find("geometry/mesh") is not None), None)
        if collision is None:  # (the fingers' collision is primitives)
            continue
        compared += 1
        uri = collision.find("geometry/mesh").get("filename")  # type: ignore[union-attr]
        path = next(f / uri[len("package://"):] for f in folders if (f / uri[len("package://"):]).is_file())
        c, _ = mesh_triangles(path, np.ones(3))
        C = urdf_origin(collision.find("origin"))
        c = c @ C[:3, :3].T + C[:3, 3]
        np.testing.assert_allclose(v.min(0), c.min(0), atol=0.01)
        np.testing.assert_allclose(v.max(0), c.max(0), atol=0.01)
    assert compared == 9  # the links 0-7 and the hand


def test_plot_draws_the_same_scene_with_times_from_the_start(result: tuple[Path, Any], panda: RobotModel,
                                                             tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                                             ) -> None:
    bag, rec = result
    topics = decoded(bag)
    scene = read_scene(bag, 1.3)  # 1.3 s into the log, not 1.3 s after 1970
    assert scene.t == 1.3 and scene.detected is not None
    # the arrow of the last marker array before then, ending at that tick's contact point
    ns, _, _ = [m for m in topics["/vfsensor/contacts"] if m[0] <= round((EPOCH + 1.3) * 1e9)][-1]
    points = {ns_: msg.point for ns_, _, msg in topics["/vfsensor/contact_1/point"]}
    ((_, tip, _),) = scene.arrows
    np.testing.assert_allclose(tip, [points[ns].x, points[ns].y, points[ns].z], atol=1e-12)
    # the robot drawn from /vfsensor/robot: 11 meshes (the finger's twice), each by its link
    assert len(scene.shapes) == 11
    hand = next(v for v, _, _ in scene.shapes if np.allclose(v.mean(0), scene.frames["panda_hand"][:3, 3], atol=0.05))
    assert hand.shape[0] > 1000
    assert main(["plot", str(bag), "--scene", "0.5,1.3", "--out", str(tmp_path / "scene.png")]) == 0
    assert (tmp_path / "scene.png").stat().st_size > 20_000

    # The time plot: seconds from the log's start, no +1.7e9 offset, the shading named.
    fig = plot_result(read_result(bag))
    fig.canvas.draw()
    ax = fig.axes[-1]
    assert ax.get_xlim() == pytest.approx((0.0, rec.t[-1] - rec.t[0]), abs=1e-6)
    assert ax.xaxis.get_major_formatter().get_offset() == "" and "from the log's start" in ax.get_xlabel()
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert any(label.endswith("contact detected") for label in labels)

    # On a CSV, --scene is one line of error.
    capsys.readouterr()
    (tmp_path / "r.csv").write_text("t,r1\n0,0\n0.001,0\n")
    assert main(["plot", str(tmp_path / "r.csv"), "--scene", "0.5"]) == 1
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "--scene draws a result bag's 3D view" in err
