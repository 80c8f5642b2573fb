"""Figures of any run: residual, contact forces with their uncertainty, detection and class
over time (as the paper's Figs. 7-9 and 11-13), from a result CSV, Parquet file or bag."""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vfsensor.errors import LogFormatError, OutputError
from vfsensor.io.table import refuse_overwriting_inputs

Array = NDArray[np.float64]
KIND_COLORS = {"intentional": "#2ca02c", "collision": "#d62728"}
AXIS_COLORS = ("#1f77b4", "#ff7f0e", "#9467bd")
MAX_POINTS = 20000  # drawn per line; longer runs are strided (events are kept whole)


@dataclass
class Result:
    """A run's results, sample by sample.

    Attributes:
        t: (N,) [s]; residual: (N, n) [Nm]; contact: (N,) bool; link: (N,) isolated link
        (1-based, NaN without contact); kind: (N,) "none", "intentional" or "collision";
        forces: per contact, (N, 3) [N] (NaN where that contact is absent);
        force_std: per contact, (N, 3) [N] or None when the result has no uncertainty;
        detected: whether the result carries the detection (not a residual-only one).
    """

    t: Array
    residual: Array
    contact: NDArray[np.bool_]
    link: Array
    kind: NDArray[np.str_]
    forces: list[Array]
    force_std: list[Array | None]
    detected: bool = True


def read_result(path: str | Path) -> Result:
    """A result from ``vfsensor estimate``/``residual`` (CSV or Parquet) or ``BagWriter`` (a bag)."""
    path = Path(path)
    if not path.exists():
        raise LogFormatError(f"result not found: {path} (a .csv, .parquet or a result bag)")
    if path.suffix == ".csv":
        return _from_columns(_read_csv(path), str(path))
    if path.suffix == ".parquet":
        try:
            import pyarrow.parquet as pq
        except ImportError as exc:
            raise LogFormatError(f"{path}: reading Parquet needs pyarrow (pip install pyarrow)") from exc
        try:
            table = pq.read_table(path)
        except (OSError, ValueError) as exc:  # (pyarrow's errors derive from these)
            raise LogFormatError(f"{path}: not a Parquet result ({exc})") from None
        return _from_columns({c: table.column(c).to_numpy(zero_copy_only=False) for c in table.column_names},
                             str(path))
    return _read_bag(path)


def _read_csv(path: Path) -> dict[str, Any]:
    with path.open(newline="") as fh:
        reader = csv.reader(fh)
        try:
            header = [h.strip() for h in next(reader)]
            rows = [r for r in reader if r]
        except StopIteration:
            raise LogFormatError(f"{path}: empty file, expected a CSV header line") from None
        except (UnicodeDecodeError, csv.Error) as exc:
            raise LogFormatError(f"{path}: not a CSV result ({exc})") from None
    if not rows:
        raise LogFormatError(f"{path}: no data rows")
    columns = list(zip(*rows))
    if len(columns) != len(header):
        raise LogFormatError(f"{path}: rows and header have different numbers of fields")
    return {h: np.array(c) for h, c in zip(header, columns)}


def _numbers(values: Any, name: str, where: str) -> Array:
    a = np.asarray(values)
    if a.dtype.kind in "fiub":
        return a.astype(float)
    try:
        return np.array([float(v) if str(v).strip() not in ("", "None", "nan") else np.nan for v in a])
    except ValueError:
        raise LogFormatError(f"{where}: column {name!r} must be numbers") from None


def _from_columns(cols: dict[str, Any], where: str) -> Result:
    if "t" not in cols or "r1" not in cols:
        raise LogFormatError(f"{where}: a result needs columns t and r1..rn (columns: {', '.join(cols)})")
    n = 0
    while f"r{n + 1}" in cols:
        n += 1
    t = _numbers(cols["t"], "t", where)
    residual = np.column_stack([_numbers(cols[f"r{j + 1}"], f"r{j + 1}", where) for j in range(n)])
    N = t.size
    contact = _numbers(cols["contact"], "contact", where) > 0 if "contact" in cols else np.zeros(N, bool)
    link = _numbers(cols["link"], "link", where) if "link" in cols else np.full(N, np.nan)
    kind = np.array([str(k) or "none" for k in cols["kind"]]) if "kind" in cols else np.full(N, "none")
    forces, stds = [], []
    k = 1
    while f"f{k}_x" in cols:
        forces.append(np.column_stack([_numbers(cols[f"f{k}_{a}"], f"f{k}_{a}", where) for a in "xyz"]))
        std = [f"f{k}_{a}_std" for a in "xyz"]
        stds.append(np.column_stack([_numbers(cols[s], s, where) for s in std]) if std[0] in cols else None)
        k += 1
    return Result(t, residual, contact, np.where(contact, link, np.nan), kind, forces, stds, "contact" in cols)


def _read_bag(path: Path) -> Result:
    from rosbags.highlevel import AnyReader, AnyReaderError

    from vfsensor.ros.adapter import DETECTION, RESIDUAL

    stamps: dict[str, list[int]] = {}
    values: dict[str, list[Any]] = {}
    try:
        with AnyReader([path]) as reader:
            wanted = [c for c in reader.connections if c.topic == RESIDUAL or c.topic == DETECTION
                      or (c.topic.startswith("/vfsensor/contact_") and c.topic.endswith(("/wrench", "/force_std")))]
            if not any(c.topic == RESIDUAL for c in wanted):
                raise LogFormatError(f"{path}: not a vfsensor result bag (no topic {RESIDUAL})")
            for c, _, raw in reader.messages(connections=wanted):
                msg: Any = reader.deserialize(raw, c.msgtype)
                s = msg.header.stamp
                stamps.setdefault(c.topic, []).append(int(s.sec) * 1_000_000_000 + int(s.nanosec))
                if c.topic == RESIDUAL:
                    values.setdefault(c.topic, []).append(np.asarray(msg.effort, dtype=float))
                elif c.topic == DETECTION:
                    values.setdefault(c.topic, []).append(_detection(msg))
                else:
                    v = msg.wrench.force if c.topic.endswith("/wrench") else msg.vector
                    values.setdefault(c.topic, []).append((v.x, v.y, v.z))
    except AnyReaderError as exc:
        raise LogFormatError(f"cannot read bag {path}: {exc}") from exc
    ns = np.array(stamps[RESIDUAL], dtype=np.int64)
    N = ns.size
    detections = values.get(DETECTION, [(False, "", "none")] * N)
    contact = np.array([d[0] for d in detections])
    link = np.array([float(d[1]) if d[1] else np.nan for d in detections])
    kind = np.array([d[2] for d in detections])

    def aligned(topic: str) -> Array:
        out = np.full((N, 3), np.nan)
        out[np.searchsorted(ns, np.array(stamps[topic], dtype=np.int64))] = values[topic]
        return out

    forces, stds = [], []
    k = 1
    while f"/vfsensor/contact_{k}/wrench" in stamps:
        forces.append(aligned(f"/vfsensor/contact_{k}/wrench"))
        std_topic = f"/vfsensor/contact_{k}/force_std"
        stds.append(aligned(std_topic) if std_topic in stamps else None)
        k += 1
    return Result(ns / 1e9, np.array(values[RESIDUAL]), contact, link, kind, forces, stds, DETECTION in values)


def _intervals(mask: NDArray[np.bool_]) -> list[tuple[int, int]]:
    """[start, end) index ranges where ``mask`` is true."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)))


def plot_result(result: Result, title: str | None = None) -> Any:
    """The figure of a result: residual, forces with their +-1 std band, detection and class."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    r = result
    n = r.residual.shape[1]
    t0 = float(r.t[0])
    x = r.t - t0  # time from the log's start: a bag's epoch stamps would put +1.7e9 on the axis
    step = max(1, r.t.size // MAX_POINTS)
    s = slice(None, None, step)
    has_forces = any(np.isfinite(f).any() for f in r.forces)
    rows = [3.0] + ([3.0] if has_forces else []) + ([1.4] if r.detected else [])
    fig, axes = plt.subplots(len(rows), 1, sharex=True, figsize=(10, 2.0 * sum(rows) / 1.4 * 0.75),
                             gridspec_kw={"height_ratios": rows}, constrained_layout=True, squeeze=False)
    axes = axes[:, 0]
    ax_r = axes[0]
    events = [(a, b, r.kind[a]) for a, b in _intervals(r.contact)]
    for ax in axes:
        for a, b, kind in events:
            ax.axvspan(x[a], x[min(b, r.t.size - 1)], color=KIND_COLORS.get(kind, "0.6"), alpha=0.12, lw=0)
        ax.grid(True, alpha=0.3)
    colors = plt.get_cmap("tab10")
    for j in range(n):
        ax_r.plot(x[s], r.residual[s, j], lw=1.1, color=colors(j % 10), label=f"$r_{{{j + 1}}}$")
    ax_r.set_ylabel("residual [Nm]")
    handles, labels = ax_r.get_legend_handles_labels()
    for kind in dict.fromkeys(kind for _, _, kind in events):  # what the shading means
        handles.append(Patch(color=KIND_COLORS.get(kind, "0.6"), alpha=0.12))
        labels.append(f"{kind} contact detected" if kind in KIND_COLORS else "contact detected")
    ax_r.legend(handles, labels, loc="upper left", ncol=min(len(labels), 5), fontsize=8, frameon=False)
    ax_r.set_title(title or ("residual, contact forces and detection" if r.detected else "residual"))
    if has_forces:
        ax_f = axes[1]
        styles = ("-", "--", ":", "-.")
        for k, (f, std) in enumerate(zip(r.forces, r.force_std)):
            if not np.isfinite(f).any():
                continue  # a contact slot never filled: no lines, no legend entries
            for a, axis in enumerate("xyz"):
                ax_f.plot(x[s], f[s, a], lw=1.3, ls=styles[k % 4], color=AXIS_COLORS[a],
                          label=f"$F_{{{k + 1},{axis}}}$")
                if std is not None:
                    ax_f.fill_between(x[s], f[s, a] - std[s, a], f[s, a] + std[s, a], color=AXIS_COLORS[a],
                                      alpha=0.25, lw=0)
        ax_f.set_ylabel("contact force [N]\n(base frame)")
        handles, labels = ax_f.get_legend_handles_labels()
        if any(std is not None for std in r.force_std):
            handles.append(Patch(color="0.5", alpha=0.3))
            labels.append("±1 std")
        ax_f.legend(handles, labels, loc="upper left", ncol=4, fontsize=8, frameon=False)
    if r.detected:
        ax_d = axes[-1]
        for kind, color in KIND_COLORS.items():
            mask = r.contact & (r.kind == kind)
            ax_d.scatter(x[mask][::step], r.link[mask][::step], s=6, color=color, label=kind, marker="s", lw=0)
        ax_d.set_ylim(0.3, n + 0.7)
        ax_d.set_yticks(range(1, n + 1))
        ax_d.set_ylabel("isolated link")
        ax_d.legend(loc="upper left", ncol=2, fontsize=8, frameon=False, markerscale=2.5)
    axes[-1].set_xlabel("time from the log's start [s]" + (f" (t0 = {t0:.3f} s)" if t0 else ""))
    axes[-1].set_xlim(0.0, x[-1])
    return fig


def save_plot(result_path: str | Path, out: str | Path | None = None, title: str | None = None,
              scene: list[float] | None = None) -> Path:
    """Draw the figure of a result file and save it (default: beside it, as PNG); with
    ``scene`` times [s], the 3D scene of a result bag at those times instead."""
    result_path = Path(result_path)
    out = Path(out) if out is not None else result_path.with_name(result_path.name + ".png") \
        if result_path.is_dir() else result_path.with_suffix(".png")
    if scene is not None and not result_path.exists():
        raise LogFormatError(f"result not found: {result_path}")
    if scene is not None and result_path.suffix.lower() in (".csv", ".parquet"):
        raise LogFormatError(f"--scene draws a result bag's 3D view (its robot and /tf), and {result_path} is a "
                             f"{result_path.suffix[1:].upper()} table: write a bag with 'vfsensor estimate LOG --out "
                             "RESULT_DIR', or plot the table without --scene")
    from matplotlib.backend_bases import FigureCanvasBase

    kinds = FigureCanvasBase.get_supported_filetypes()
    if out.suffix[1:].lower() not in kinds:
        raise OutputError(f"figure {out} must end in one of {', '.join('.' + k for k in sorted(kinds))}")
    refuse_overwriting_inputs(out, [result_path])
    fig = plot_scene(result_path, scene) if scene is not None else plot_result(read_result(result_path),
                                                                              title or result_path.name)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=130)
    import matplotlib.pyplot as plt

    plt.close(fig)
    return out


@dataclass
class Scene:
    """What a viewer shows of a result bag at one moment, from the bag alone.

    Attributes:
        t: the time [s] from the bag's start (its first message: the log's first sample);
        urdf: the URDF of ``/robot_description``;
        frames: every link's frame (4x4) in the base frame, composed from ``/tf_static`` and
            the last ``/tf`` at or before t (older bags without ``/tf_static``: the URDF's fixed joints);
        shapes: the robot's surfaces in the base frame, as (vertices (V, 3) [m], faces (F, 3), rgb):
            ``/vfsensor/robot``'s meshes and primitives placed in their links' frames (older bags
            without it: the URDF's cylinders and spheres);
        arrows: (tail, tip, rgb) of the last ``/vfsensor/contacts``;
        detected: the last ``/vfsensor/detection``'s touched link ("" for a contact not isolated;
            None without a detected contact or that topic).
    """

    t: float
    urdf: str
    frames: dict[str, Array]
    shapes: list[tuple[Array, NDArray[np.int64], tuple[float, float, float]]]
    arrows: list[tuple[Array, Array, tuple[float, float, float]]]
    detected: str | None


def read_scene(path: str | Path, t: float) -> Scene:
    """The scene of a result bag at ``t`` [s] from its start (see ``Scene``)."""
    import xml.etree.ElementTree as ET

    from rosbags.highlevel import AnyReader, AnyReaderError

    from vfsensor.io.bag import TYPESTORE
    from vfsensor.ros.adapter import CONTACTS, DETECTION, ROBOT_DESCRIPTION, SCENE, TF, TF_STATIC

    path = Path(path)
    if not np.isfinite(t) or t < 0:
        raise LogFormatError(f"--scene times are seconds from the start of the result, >= 0; got {t}")
    last: dict[str, Any] = {}
    static: list[Any] = []
    try:
        with AnyReader([path], default_typestore=TYPESTORE) as reader:
            start, end = reader.start_time, reader.end_time
            stop = start + int(round(t * 1e9)) + 1
            if stop > end + 1_000_000:  # (a millisecond past its last message)
                raise LogFormatError(f"{path}: t = {t} s is after the bag's last message at "
                                     f"{(end - start) * 1e-9:.3f} s from its start")
            topics = (ROBOT_DESCRIPTION, TF, TF_STATIC, SCENE, CONTACTS, DETECTION)
            wanted = [c for c in reader.connections if c.topic in topics]
            for c, _, raw in reader.messages(connections=wanted, stop=stop):
                msg = reader.deserialize(raw, c.msgtype)
                if c.topic == TF_STATIC:
                    static.append(msg)
                else:
                    last[c.topic] = msg
    except AnyReaderError as exc:
        raise LogFormatError(f"cannot read bag {path}: {exc}") from exc
    if ROBOT_DESCRIPTION not in last or TF not in last:
        raise LogFormatError(f"{path}: no {ROBOT_DESCRIPTION} and {TF} up to t = {t} s from its start: "
                             "not a result bag")
    urdf = last[ROBOT_DESCRIPTION].data
    root = ET.fromstring(urdf)
    edges: dict[str, tuple[str, Array]] = {}
    if not static:  # an older result bag: the URDF's fixed joints, as a viewer would take them
        from vfsensor.ros.adapter import _origin

        for joint in root.findall("joint"):
            child, parent = joint.find("child"), joint.find("parent")
            if joint.get("type") == "fixed" and child is not None and parent is not None:
                edges[str(child.get("link"))] = (str(parent.get("link")), _origin(joint.find("origin")))
    for message in [*static, last[TF]]:
        for ts in message.transforms:
            edges[ts.child_frame_id] = (ts.header.frame_id, _transform(ts.transform.translation, ts.transform.rotation))
    frames: dict[str, Array] = {}

    def frame(name: str, depth: int = 0) -> Array:
        if name not in frames:
            parent = edges.get(name)
            frames[name] = np.eye(4) if parent is None or depth > 100 else frame(parent[0], depth + 1) @ parent[1]
        return frames[name]

    for link in root.iter("link"):
        frame(str(link.get("name")))
    shapes = _scene_shapes(last[SCENE], frame) if SCENE in last else _urdf_shapes(urdf, frames)
    arrows = []
    for m in getattr(last.get(CONTACTS), "markers", []):
        if m.action == 0 and m.type == 0 and len(m.points) == 2:
            arrows.append((np.array([m.points[0].x, m.points[0].y, m.points[0].z]),
                           np.array([m.points[1].x, m.points[1].y, m.points[1].z]), (m.color.r, m.color.g, m.color.b)))
    contact, touched, _ = _detection(last[DETECTION]) if DETECTION in last else (False, "", "none")
    return Scene(t, urdf, frames, shapes, arrows, touched if contact else None)


def _transform(p: Any, r: Any) -> Array:
    """A 4x4 transform from a translation and an (x, y, z, w) quaternion message."""
    from scipy.spatial.transform import Rotation

    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat([r.x, r.y, r.z, r.w]).as_matrix()
    T[:3, 3] = [p.x, p.y, p.z]
    return T


def _primitive(kind: str, size: Any) -> tuple[Array, NDArray[np.int64]]:
    """A box, cylinder or sphere of ``size`` (3,) [m] (its extents along x, y, z) as triangles."""
    if kind == "cube":
        corners = np.array([[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)]) * size
        faces = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1], [2, 3, 7], [2, 7, 6],
                          [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
        return corners, faces
    k = 20
    a = np.linspace(0, 2 * np.pi, k, endpoint=False)
    if kind == "cylinder":
        ring = np.stack([np.cos(a), np.sin(a)], axis=1) * 0.5 * np.asarray(size[:2])
        v = np.vstack([np.c_[ring, np.full(k, -0.5 * size[2])], np.c_[ring, np.full(k, 0.5 * size[2])],
                       [[0, 0, -0.5 * size[2]], [0, 0, 0.5 * size[2]]]])
        i, j = np.arange(k), (np.arange(k) + 1) % k
        f = np.vstack([np.c_[i, j, k + j], np.c_[i, k + j, k + i], np.c_[np.full(k, 2 * k), j, i],
                       np.c_[np.full(k, 2 * k + 1), k + i, k + j]])
        return v, f
    b = np.linspace(0, np.pi, k // 2 + 1)
    A, B = np.meshgrid(a, b)
    v = 0.5 * np.stack([np.cos(A) * np.sin(B), np.sin(A) * np.sin(B), np.cos(B)], axis=-1).reshape(-1, 3) * size
    rows, cols = len(b), k
    tri = [[r * cols + c, r * cols + (c + 1) % cols, (r + 1) * cols + c] for r in range(rows - 1) for c in range(cols)]
    tri += [[r * cols + (c + 1) % cols, (r + 1) * cols + (c + 1) % cols, (r + 1) * cols + c]
            for r in range(rows - 1) for c in range(cols)]
    return v, np.array(tri)


def _scene_shapes(update: Any, frame: Any) -> list[tuple[Array, NDArray[np.int64], tuple[float, float, float]]]:
    """``/vfsensor/robot``'s entities placed in their frames: meshes decoded from their glTF."""
    from vfsensor.ros.adapter import read_glb

    out = []
    for entity in update.entities:
        F = frame(entity.frame_id)
        for model in entity.models:
            v, f, rgba = read_glb(bytes(model.data))
            T = F @ _transform(model.pose.position, model.pose.orientation)
            scale = np.array([model.scale.x, model.scale.y, model.scale.z])
            color = (model.color.r, model.color.g, model.color.b) if model.override_color else \
                (float(rgba[0]), float(rgba[1]), float(rgba[2]))
            out.append(((v * scale) @ T[:3, :3].T + T[:3, 3], f, color))
        for kind in ("cube", "cylinder", "sphere"):
            for p in getattr(entity, f"{kind}s"):
                v, f = _primitive(kind, np.array([p.size.x, p.size.y, p.size.z]))
                T = F @ _transform(p.pose.position, p.pose.orientation)
                out.append((v @ T[:3, :3].T + T[:3, 3], f, (p.color.r, p.color.g, p.color.b)))
    return out


def _urdf_shapes(urdf: str, frames: dict[str, Array]) -> list[tuple[Array, NDArray[np.int64],
                                                                     tuple[float, float, float]]]:
    """The URDF's primitive visuals placed in their links' frames (meshes are not drawn)."""
    from vfsensor.ros.adapter import visuals

    out = []
    for v in visuals(urdf):
        if v.kind == "mesh" or v.link not in frames:
            continue
        verts, faces = _primitive("cube" if v.kind == "box" else v.kind, v.size)
        T = frames[v.link] @ v.origin
        out.append((verts @ T[:3, :3].T + T[:3, 3], faces, (v.rgba[0], v.rgba[1], v.rgba[2])))
    return out


def _detection(msg: Any) -> tuple[bool, str, str]:
    """A ``/vfsensor/detection`` DiagnosticArray's (contact, link ("" if not isolated), kind)."""
    kv = {v.key: v.value for v in msg.status[0].values}
    return kv.get("contact") == "true", kv.get("link", ""), kv.get("kind", "none")


def _scene_title(arrows: list[Any], detected: str | None) -> str:
    """What the view says of a moment: its located contacts, or a detected one without a point."""
    if arrows:
        return f"{len(arrows)} contact(s)"
    if detected is None:
        return "no contact"
    return f"contact detected on link {detected}, not located" if detected else "contact detected, not located"


def plot_scene(path: str | Path, times: list[float], force_scale: float = 0.01) -> Any:
    """The robot and its force arrows at ``times`` [s] from the result's start, drawn from a
    result bag alone (``read_scene``: the meshes and primitives of /vfsensor/robot placed by
    /tf_static and /tf; ``force_scale`` [m/N], the writer's, labels the arrows in newtons):
    what Foxglove's 3D panel shows of the file."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    fig = plt.figure(figsize=(4.4 * len(times), 4.8), constrained_layout=True)
    scenes = [read_scene(path, t) for t in times]
    points = np.array([F[:3, 3] for s in scenes for F in s.frames.values()] + [a[0] for s in scenes for a in s.arrows])
    for s in scenes:
        for v, _, _ in s.shapes:
            points = np.vstack([points, v.min(axis=0), v.max(axis=0)])
    centre, half = (points.max(0) + points.min(0)) / 2, np.max(np.ptp(points, 0)) / 2 + 0.05
    light = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    for i, s in enumerate(scenes):
        ax = fig.add_subplot(1, len(times), i + 1, projection="3d")
        for v, f, rgb in s.shapes:
            tri = v[f]
            n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
            n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)
            shade = 0.45 + 0.55 * np.abs(n @ light)  # two-sided: mesh windings vary
            ax.add_collection3d(Poly3DCollection(tri, facecolors=np.asarray(rgb)[None, :] * shade[:, None],
                                                 linewidths=0, zorder=1))
        ax.computed_zorder = False  # arrows over the arm, as a viewer's overlay draws them
        for tail, tip, rgb in s.arrows:
            d = tip - tail
            ax.quiver(*tail, *d, color=rgb, linewidth=3, arrow_length_ratio=0.25, zorder=10)
            ax.scatter(*tip, color=rgb, s=25, zorder=11)
            ax.text(*tail, f" {np.linalg.norm(d) / force_scale:.1f} N", color=rgb, zorder=12, fontsize=9)
        ax.set_box_aspect((1, 1, 1), zoom=0.88)
        ax.set(xlim=(centre[0] - half, centre[0] + half), ylim=(centre[1] - half, centre[1] + half),
               zlim=(centre[2] - half, centre[2] + half), xlabel="x [m]", ylabel="y [m]", zlabel="z [m]")
        ax.view_init(elev=20, azim=-60)
        ax.set_title(f"t = {s.t:.2f} s: " + _scene_title(s.arrows, s.detected))
    return fig
