"""``vfsensor plot``: results read back from CSV and bags as written, and a figure drawn."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from rosbags.highlevel import AnyReader

from vfsensor.cli import main
from vfsensor.errors import LogFormatError
from vfsensor.io.bag import BagWriter
from vfsensor.io.log import write_table
from vfsensor.model import RobotModel
from vfsensor.plot import plot_result, plot_scene, read_result, read_scene
from vfsensor.sensor import VirtualForceSensor
from vfsensor.sim.scenarios import scenario


def test_csv_result_read_and_plotted(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rng = np.random.default_rng(7)
    N, n = 400, 7
    t = np.arange(N) * 1e-3
    r = rng.normal(size=(N, n))
    contact = (t > 0.1) & (t < 0.3)
    link = np.where(contact, 4, np.nan)
    kind = np.where(contact, np.where(t < 0.2, "collision", "intentional"), "none")
    f = np.where(contact[:, None], rng.normal(size=(N, 3)), np.nan)
    std = np.where(contact[:, None], np.full((N, 3), 0.1), np.nan)
    cols = {"t": t} | {f"r{j + 1}": r[:, j] for j in range(n)}
    cols |= {"contact": contact.astype(int), "link": [None if np.isnan(v) else int(v) for v in link],
             "kind": kind}
    cols |= {f"f1_{a}": f[:, j] for j, a in enumerate("xyz")}
    cols |= {f"f1_{a}_std": std[:, j] for j, a in enumerate("xyz")}
    cols |= {f"f2_{a}": np.full(N, np.nan) for a in "xyz"}  # a second slot never filled: not drawn
    write_table(tmp_path / "est.csv", cols)
    res = read_result(tmp_path / "est.csv")
    np.testing.assert_array_equal(res.t, t)
    np.testing.assert_array_equal(res.residual, r)
    np.testing.assert_array_equal(res.contact, contact)
    np.testing.assert_array_equal(res.link, link)
    np.testing.assert_array_equal(res.kind, kind)
    np.testing.assert_array_equal(res.forces[0], f)
    np.testing.assert_array_equal(res.force_std[0], std)  # type: ignore[arg-type]
    pa = pytest.importorskip("pyarrow")
    pq = pytest.importorskip("pyarrow.parquet")
    pq.write_table(pa.table({k: pa.array(list(v) if not isinstance(v, np.ndarray) else v) for k, v in cols.items()}),
                   tmp_path / "est.parquet")
    again = read_result(tmp_path / "est.parquet")
    for name in ("t", "residual", "contact", "link", "kind"):
        np.testing.assert_array_equal(getattr(again, name), getattr(res, name))
    np.testing.assert_array_equal(again.forces[0], f)
    fig = plot_result(res)
    assert len(fig.axes) == 3 and len(fig.axes[0].lines) == n and len(fig.axes[1].lines) == 3

    assert main(["plot", str(tmp_path / "est.csv"), "--out", str(tmp_path / "fig.png")]) == 0
    assert "fig.png" in capsys.readouterr().out
    with Image.open(tmp_path / "fig.png") as im:
        assert im.format == "PNG" and im.size[0] > 1000


@pytest.mark.slow
def test_bag_result_read_and_plotted(tmp_path: Path, lwr4: RobotModel) -> None:
    rec = scenario("push-link4").run(1.5, None, False)
    sensor = VirtualForceSensor(lwr4)
    estimates = []
    with BagWriter(tmp_path / "out", lwr4) as writer:
        for i in range(len(rec.t)):
            estimates.append(sensor.update(rec.t[i], rec.q[i], rec.tau[i], rec.dq[i]))
            writer.write(estimates[-1])
    res = read_result(tmp_path / "out")
    np.testing.assert_allclose(res.t, [e.t for e in estimates], atol=1e-9)
    np.testing.assert_allclose(res.residual, [e.residual for e in estimates], atol=1e-12)
    np.testing.assert_array_equal(res.contact, [e.detection.contact for e in estimates])
    np.testing.assert_array_equal(res.kind, [e.detection.kind for e in estimates])
    np.testing.assert_array_equal(res.link, [np.nan if e.detection.link is None else e.detection.link
                                             for e in estimates])
    expected = np.array([e.contacts[0].force if e.contacts else np.full(3, np.nan) for e in estimates])
    assert np.isfinite(expected).any()
    np.testing.assert_allclose(res.forces[0], expected, atol=1e-12)
    assert main(["plot", str(tmp_path / "out")]) == 0
    assert (tmp_path / "out.png").stat().st_size > 10_000

    # The 3D view, from the bag alone: link frames where Pinocchio puts them, arrows at the contacts.
    i = int(np.searchsorted(rec.t, 1.2))
    est = estimates[i]
    scene = read_scene(tmp_path / "out", est.t)  # (the run starts at t = 0: time from the start is t)
    frames, arrows = scene.frames, scene.arrows
    assert "package://" not in scene.urdf and scene.detected == str(est.detection.link)
    # the LWR drawn from /vfsensor/robot: its cylinders and spheres, each around its link's origin
    assert len(scene.shapes) == sum(len(link.findall("visual")) for link in ET.parse(lwr4.urdf_path).iter("link"))
    with AnyReader([tmp_path / "out"]) as reader:  # /tf comes at 50 Hz: the last one before t
        tf = [ns for c, ns, _ in reader.messages() if c.topic == "/tf" and ns <= round(est.t * 1e9)]
    tf_tick = int(np.searchsorted(np.round(np.array(rec.t) * 1e9), tf[-1]))
    R, p = lwr4.link_placements(rec.q[tf_tick])
    for j in range(1, lwr4.n + 1):
        np.testing.assert_allclose(frames[lwr4.link_names[j]][:3, :3], R[j], atol=1e-9)
        np.testing.assert_allclose(frames[lwr4.link_names[j]][:3, 3], p[j], atol=1e-9)
    ((_, tip, _),) = arrows
    np.testing.assert_allclose(tip, estimates[tf_tick].contacts[0].point, atol=1e-12)
    assert main(["plot", str(tmp_path / "out"), "--scene", "0.5,1.2", "--out", str(tmp_path / "scene.png")]) == 0
    assert (tmp_path / "scene.png").stat().st_size > 10_000
    with pytest.raises(LogFormatError, match=r"after the bag's last message at 1\.500 s from its start"):
        read_scene(tmp_path / "out", 99.0)

    # A bag of a sensor that locates nothing: the view says the contact was detected, not that there is none.
    blind = VirtualForceSensor(lwr4, locate=False)
    with BagWriter(tmp_path / "blind", lwr4) as writer:
        for i in range(len(rec.t)):
            writer.write(blind.update(rec.t[i], rec.q[i], rec.tau[i], rec.dq[i]))
    titles = [ax.get_title() for ax in plot_scene(tmp_path / "blind", [0.5, 1.2]).axes]
    assert titles == ["t = 0.50 s: no contact",
                      f"t = 1.20 s: contact detected on link {est.detection.link}, not located"]


def test_plot_errors_are_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["plot", str(tmp_path / "none.csv")]) == 1
    assert "result not found" in capsys.readouterr().err
    (tmp_path / "bad.csv").write_text("a,b\n1,2\n")
    assert main(["plot", str(tmp_path / "bad.csv")]) == 1
    err = capsys.readouterr().err
    assert "needs columns t and r1..rn" in err and len(err.strip().splitlines()) == 1
    garbage = bytes(np.random.default_rng(0).integers(128, 256, 3000, dtype=np.uint8))
    for name, said in (("g.csv", "not a CSV result"), ("g.parquet", "not a Parquet result")):
        (tmp_path / name).write_bytes(garbage)
        assert main(["plot", str(tmp_path / name)]) == 1
        err = capsys.readouterr().err
        assert said in err and len(err.strip().splitlines()) == 1
    for out, said in (("fig.xyz", "must end in one of"), ("bad.csv", "must end in one of")):
        assert main(["plot", str(tmp_path / "bad.csv"), "--out", str(tmp_path / out)]) == 1
        err = capsys.readouterr().err
        assert said in err and len(err.strip().splitlines()) == 1
    bag = tmp_path / "bag"
    bag.mkdir()
    assert main(["plot", str(bag), "--out", str(bag / "fig.png")]) == 1
    assert "inside the input folder" in capsys.readouterr().err
    assert (tmp_path / "bad.csv").read_text() == "a,b\n1,2\n"
