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
            ax.axvspan(r.t[a], r.t[min(b, r.t.size - 1)], color=KIND_COLORS.get(kind, "0.6"), alpha=0.10, lw=0)
        ax.grid(True, alpha=0.3)
    colors = plt.get_cmap("tab10")
    for j in range(n):
        ax_r.plot(r.t[s], r.residual[s, j], lw=1.1, color=colors(j % 10), label=f"$r_{{{j + 1}}}$")
    ax_r.set_ylabel("residual [Nm]")
    ax_r.legend(loc="upper left", ncol=min(n, 7), fontsize=8, frameon=False)
    ax_r.set_title(title or ("residual, contact forces and detection" if r.detected else "residual"))
    if has_forces:
        ax_f = axes[1]
        styles = ("-", "--", ":", "-.")
        for k, (f, std) in enumerate(zip(r.forces, r.force_std)):
            if not np.isfinite(f).any():
                continue  # a contact slot never filled: no lines, no legend entries
            for a, axis in enumerate("xyz"):
                ax_f.plot(r.t[s], f[s, a], lw=1.3, ls=styles[k % 4], color=AXIS_COLORS[a],
                          label=f"$F_{{{k + 1},{axis}}}$")
                if std is not None:
                    ax_f.fill_between(r.t[s], f[s, a] - std[s, a], f[s, a] + std[s, a], color=AXIS_COLORS[a],
                                      alpha=0.25, lw=0)
        ax_f.set_ylabel("contact force [N]")
        handles, labels = ax_f.get_legend_handles_labels()
        if any(std is not None for std in r.force_std):
            handles.append(Patch(color="0.5", alpha=0.3))
            labels.append("±1 std")
        ax_f.legend(handles, labels, loc="upper left", ncol=4, fontsize=8, frameon=False)
    if r.detected:
        ax_d = axes[-1]
        for kind, color in KIND_COLORS.items():
            mask = r.contact & (r.kind == kind)
            ax_d.scatter(r.t[mask][::step], r.link[mask][::step], s=6, color=color, label=kind, marker="s", lw=0)
        ax_d.set_ylim(0.3, n + 0.7)
        ax_d.set_yticks(range(1, n + 1))
        ax_d.set_ylabel("isolated link")
        ax_d.legend(loc="upper left", ncol=2, fontsize=8, frameon=False, markerscale=2.5)
    axes[-1].set_xlabel("t [s]")
    axes[-1].set_xlim(r.t[0], r.t[-1])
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


def read_scene(path: str | Path, t: float) -> tuple[str, dict[str, Array], list[tuple[Array, Array, tuple]],
                                                     str | None]:
    """What a viewer shows of a result bag at time ``t`` [s], from the bag alone: the URDF of
    ``/robot_description``, the link frames (4x4, base frame) composed from the last ``/tf``
    at or before t and the URDF's fixed joints, the arrows (tail, tip, rgb) of the last
    ``/vfsensor/contacts`` marker array, and the last ``/vfsensor/detection``'s touched link
    ("" for a contact not isolated; None without a detected contact or that topic)."""
    import xml.etree.ElementTree as ET

    from rosbags.highlevel import AnyReader
    from scipy.spatial.transform import Rotation

    from vfsensor.ros.adapter import CONTACTS, DETECTION, ROBOT_DESCRIPTION, TF

    stop = int(round(t * 1e9)) + 1
    last: dict[str, Any] = {}
    with AnyReader([Path(path)]) as reader:
        if stop > reader.end_time + 1_000_000:  # (a millisecond past its last message)
            raise LogFormatError(f"{path}: t = {t} s is after the bag's last message at {reader.end_time * 1e-9:.3f} s")
        wanted = [c for c in reader.connections if c.topic in (ROBOT_DESCRIPTION, TF, CONTACTS, DETECTION)]
        for c, _, raw in reader.messages(connections=wanted, stop=stop):
            last[c.topic] = reader.deserialize(raw, c.msgtype)
    if ROBOT_DESCRIPTION not in last or TF not in last:
        raise LogFormatError(f"{path}: no {ROBOT_DESCRIPTION} and {TF} up to t = {t} s: not a result bag")
    urdf = last[ROBOT_DESCRIPTION].data
    edges: dict[str, tuple[str, Array]] = {}
    for joint in ET.fromstring(urdf).findall("joint"):  # fixed joints: the URDF's own transforms
        if joint.get("type") == "fixed":
            o = joint.find("origin")
            T = np.eye(4)
            if o is not None:
                T[:3, 3] = [float(v) for v in (o.get("xyz") or "0 0 0").split()]
                rpy = [float(v) for v in (o.get("rpy") or "0 0 0").split()]
                T[:3, :3] = Rotation.from_euler("xyz", rpy).as_matrix()
            child, parent = joint.find("child"), joint.find("parent")
            if child is not None and parent is not None:
                edges[str(child.get("link"))] = (str(parent.get("link")), T)
    for ts in last[TF].transforms:
        T = np.eye(4)
        r, p = ts.transform.rotation, ts.transform.translation
        T[:3, :3] = Rotation.from_quat([r.x, r.y, r.z, r.w]).as_matrix()
        T[:3, 3] = [p.x, p.y, p.z]
        edges[ts.child_frame_id] = (ts.header.frame_id, T)
    frames: dict[str, Array] = {}

    def frame(name: str, depth: int = 0) -> Array:
        if name not in frames:
            parent = edges.get(name)
            frames[name] = np.eye(4) if parent is None or depth > 100 else frame(parent[0], depth + 1) @ parent[1]
        return frames[name]

    for link in ET.fromstring(urdf).iter("link"):
        frame(str(link.get("name")))
    arrows = []
    for m in getattr(last.get(CONTACTS), "markers", []):
        if m.action == 0 and m.type == 0 and len(m.points) == 2:
            arrows.append((np.array([m.points[0].x, m.points[0].y, m.points[0].z]),
                           np.array([m.points[1].x, m.points[1].y, m.points[1].z]), (m.color.r, m.color.g, m.color.b)))
    contact, touched, _ = _detection(last[DETECTION]) if DETECTION in last else (False, "", "none")
    return urdf, frames, arrows, touched if contact else None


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
    """The robot and its force arrows at ``times`` [s], drawn from a result bag alone (its
    URDF's visual cylinders and spheres placed by its /tf; ``force_scale`` [m/N], the
    writer's, labels the arrows in newtons): what Foxglove's 3D panel shows of the file."""
    import xml.etree.ElementTree as ET

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from scipy.spatial.transform import Rotation

    fig = plt.figure(figsize=(4.4 * len(times), 4.8), constrained_layout=True)
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 18), np.linspace(0, 1, 2))
    scenes = [read_scene(path, t) for t in times]
    points = np.array([F[:3, 3] for _, frames, _, _ in scenes for F in frames.values()]
                      + [a[0] for _, _, arrows, _ in scenes for a in arrows])
    centre, half = (points.max(0) + points.min(0)) / 2, np.max(np.ptp(points, 0)) / 2 + 0.15
    bottom = min(points[:, 2].min() - 0.05, centre[2] - half)
    for i, (t, (urdf, frames, arrows, detected)) in enumerate(zip(times, scenes)):
        ax = fig.add_subplot(1, len(times), i + 1, projection="3d")
        root = ET.fromstring(urdf)
        colors = {m.get("name"): m.find("color") for m in root.iter("material") if m.find("color") is not None}
        for link in root.iter("link"):
            for visual in link.iter("visual"):
                T = frames[str(link.get("name"))].copy()
                o = visual.find("origin")
                if o is not None:
                    L = np.eye(4)
                    L[:3, 3] = [float(x) for x in (o.get("xyz") or "0 0 0").split()]
                    L[:3, :3] = Rotation.from_euler("xyz", [float(x) for x in (o.get("rpy") or "0 0 0").split()]
                                                    ).as_matrix()
                    T = T @ L
                material = visual.find("material")
                rgba = colors.get(material.get("name")) if material is not None else None
                color = [float(c) for c in rgba.get("rgba", "0.7 0.7 0.7 1").split()][:3] if rgba is not None \
                    else (0.7, 0.7, 0.7)
                geometry = visual.find("geometry")
                shape = geometry[0] if geometry is not None and len(geometry) else None
                if shape is None:
                    continue
                if shape.tag == "cylinder":
                    rad, length = float(shape.get("radius", 0)), float(shape.get("length", 0))
                    local = np.stack([rad * np.cos(u), rad * np.sin(u), (v - 0.5) * length])
                elif shape.tag == "sphere":
                    rad = float(shape.get("radius", 0))
                    a, b = np.meshgrid(np.linspace(0, 2 * np.pi, 18), np.linspace(0, np.pi, 10))
                    local = rad * np.stack([np.cos(a) * np.sin(b), np.sin(a) * np.sin(b), np.cos(b)])
                else:
                    continue  # boxes and meshes: not drawn here
                world = np.einsum("ij,jkl->ikl", T[:3, :3], local) + T[:3, 3, None, None]
                ax.plot_surface(*world, color=color, shade=True, linewidth=0, alpha=0.85)
        ax.computed_zorder = False  # arrows over the arm, as a viewer's overlay draws them
        for tail, tip, rgb in arrows:
            d = tip - tail
            ax.quiver(*tail, *d, color=rgb, linewidth=3, arrow_length_ratio=0.25, zorder=10)
            ax.scatter(*tip, color=rgb, s=25, zorder=11)
            ax.text(*tail, f" {np.linalg.norm(d) / force_scale:.1f} N", color=rgb, zorder=12, fontsize=9)
        ax.set_box_aspect((1, 1, 1), zoom=0.88)
        ax.set(xlim=(centre[0] - half, centre[0] + half), ylim=(centre[1] - half, centre[1] + half),
               zlim=(bottom, bottom + 2 * half), xlabel="x [m]", ylabel="y [m]", zlabel="z [m]")
        ax.view_init(elev=20, azim=-60)
        ax.set_title(f"t = {t:.2f} s: " + _scene_title(arrows, detected))
    return fig
