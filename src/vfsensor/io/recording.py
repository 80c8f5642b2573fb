"""Depth-camera recordings: a folder with the camera calibration, the frames and their joint
positions, and optionally tracked hand positions.

Layout of a recording folder::

    camera.json   {"fx", "fy", "cx", "cy" [px], "width", "height" [px],
                   "T_base_camera": 4x4 (camera optical frame, OpenCV axes, in the base frame),
                   optional "min_depth", "max_depth" [m]}
    frames.csv    t [s] (strictly increasing), q1..qn [rad], depth (file name relative to the folder)
    depth/...     one file per frame: 16-bit PNG in millimetres (0 = no reading) or .npy
                  float32 in metres (0 or NaN = no reading)
    hands.csv     optional: t, h1_x, h1_y, h1_z[, h2_x, h2_y, h2_z] [m], base frame, one row per
                  frame (same t); empty cells = hand not tracked
    truth.csv     optional ground truth of simulated recordings (not read here)

Everything read is bounded and checked before use: camera.json (at most 1 MiB) must hold
finite numbers in plausible ranges (focal lengths up to 100x the image side, the principal
point inside the image, depths and the camera's distance from the base up to 100 m, images up
to 16384 px a side); a depth image's size is checked against the camera before its pixels
are decoded; 8-bit PNGs and .npy images whose values look like millimetres are refused.
"""

from __future__ import annotations

import csv
import json
import warnings
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from PIL import Image

from vfsensor.errors import InputError, LogFormatError
from vfsensor.io.log import check_time, read_table, write_table
from vfsensor.perception.camera import DepthCamera

Array = NDArray[np.float64]
_CAMERA_KEYS = ("fx", "fy", "cx", "cy", "width", "height", "T_base_camera")


MAX_JSON = 1 << 20  # [bytes]: a calibration is a few hundred bytes
MAX_SIDE = 16384  # [px]: larger images are not depth cameras (and would exhaust memory)
MAX_RANGE = 100.0  # [m]: depth range and camera distance from the base
MAX_FRAMES = 1 << 28  # [bytes] of frames.csv: millions of frames, still read whole
MM_LOOKING = 20.0  # [m]: a float image whose median reading is farther holds millimetres


def read_depth(path: str | Path, camera: DepthCamera | None = None) -> NDArray[np.float32]:
    """One depth image [m] (H, W) float32 from a 16-bit millimetre PNG or a float32 .npy file.

    The image's size is checked (against ``camera`` if given) before its pixels are decoded,
    so a decompression bomb is refused unread.
    """
    path = Path(path)
    if not path.is_file():
        raise LogFormatError(f"depth file not found: {path}")
    suffix = path.suffix.lower()
    try:
        if suffix == ".png":
            depth = _read_png(path, camera)
        elif suffix == ".npy":
            depth = _read_npy(path, camera)
        else:
            raise LogFormatError(f"{path}: depth files must be .png (16-bit mm) or .npy (float32 m)")
    except Image.DecompressionBombError as exc:
        raise LogFormatError(f"{path}: refused unread: {exc}") from None
    except (OSError, ValueError, EOFError) as exc:
        raise LogFormatError(f"cannot read depth file {path}: {exc}") from None
    return depth


def _check_size(path: Path, width: int, height: int, camera: DepthCamera | None) -> None:
    if camera is not None and (height, width) != camera.shape:
        raise LogFormatError(f"{path}: depth image is {width}x{height}, the camera is {camera.width}x{camera.height}")
    if max(width, height) > MAX_SIDE:
        raise LogFormatError(f"{path}: a {width}x{height} image is not a depth image (at most {MAX_SIDE} px a side)")


def _read_png(path: Path, camera: DepthCamera | None) -> NDArray[np.float32]:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", Image.DecompressionBombWarning)  # the size is checked here
        img = Image.open(path)
    with img:
        _check_size(path, img.width, img.height, camera)  # before decoding any pixel
        if img.mode in ("1", "L", "P", "LA", "RGB", "RGBA"):
            raise LogFormatError(f"{path}: a {img.mode} ({'8-bit' if img.mode != '1' else '1-bit'}) PNG cannot hold "
                                 "depth; the format is a single-channel 16-bit PNG in millimetres")
        raw = np.array(img)
    if raw.ndim != 2 or raw.dtype not in (np.uint16, np.int32):
        raise LogFormatError(f"{path}: expected a single-channel 16-bit PNG in millimetres, "
                             f"got {raw.dtype} {raw.shape}")
    return raw.astype(np.float32) / 1000.0


def _read_npy(path: Path, camera: DepthCamera | None) -> NDArray[np.float32]:
    mapped = np.load(path, mmap_mode="r", allow_pickle=False)  # the header only, until indexed
    if mapped.ndim != 2 or not np.issubdtype(mapped.dtype, np.floating):
        raise LogFormatError(f"{path}: expected a 2-D float array in metres, got {mapped.dtype} {mapped.shape}")
    _check_size(path, mapped.shape[1], mapped.shape[0], camera)
    depth = np.array(mapped, dtype=np.float32)
    depth = np.nan_to_num(depth, nan=0.0, posinf=0.0, neginf=0.0)
    seen = depth[depth > 0]
    if seen.size and float(np.median(seen)) > MM_LOOKING:
        raise LogFormatError(f"{path}: the median depth is {float(np.median(seen)):.4g}, which looks like "
                             "millimetres; .npy depth images hold float32 metres (divide by 1000)")
    return depth


def write_depth(path: str | Path, depth: Any) -> None:
    """Write a depth image [m]: ``.png`` as 16-bit millimetres (0 = no reading), ``.npy`` float32."""
    path = Path(path)
    d = np.asarray(depth, dtype=np.float64)
    if d.ndim != 2:
        raise InputError(f"depth image must be 2-D, got shape {d.shape}")
    d = np.where(np.isfinite(d) & (d > 0), d, 0.0)
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix.lower() == ".png":
        mm = np.clip(np.round(d * 1000.0), 0, 65535).astype(np.uint16)
        Image.fromarray(mm).save(path)
    elif path.suffix.lower() == ".npy":
        np.save(path, d.astype(np.float32))
    else:
        raise InputError(f"depth files must end in .png or .npy, got {path.name}")


def read_camera(path: str | Path) -> DepthCamera:
    """The calibration in ``camera.json``; LogFormatError naming what is wrong and what is valid."""
    path = Path(path)
    text = _read_bounded(path, MAX_JSON, f"missing camera calibration {path}", "not a camera calibration")
    try:
        data = json.loads(text.decode("utf-8-sig"))
    except RecursionError:
        raise LogFormatError(f"{path}: JSON nested too deeply for a camera calibration") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise LogFormatError(f"{path}: not valid JSON: {exc}") from None
    if not isinstance(data, dict):
        raise LogFormatError(f"{path}: expected a JSON object with keys {', '.join(_CAMERA_KEYS)}")
    missing = [k for k in _CAMERA_KEYS if k not in data]
    if missing:
        raise LogFormatError(f"{path}: missing keys {', '.join(missing)} (need {', '.join(_CAMERA_KEYS)})")
    w, h = data["width"], data["height"]
    if not (isinstance(w, int) and isinstance(h, int)) or isinstance(w, bool) or isinstance(h, bool) \
            or not (1 <= w <= MAX_SIDE and 1 <= h <= MAX_SIDE):
        raise LogFormatError(f"{path}: width and height must be integers in 1..{MAX_SIDE} [px], got {w!r}, {h!r}")
    side = {"fx": w, "fy": h, "cx": w, "cy": h}
    nums = {k: _number(path, k, data[k], 0.0, 100.0 * side[k] if k[0] == "f" else float(side[k]))
            for k in ("fx", "fy", "cx", "cy")}
    if nums["fx"] <= 0 or nums["fy"] <= 0:
        raise LogFormatError(f"{path}: focal lengths fx, fy must be > 0 px, got {nums['fx']}, {nums['fy']}")
    extra = {k: _number(path, k, data[k], 0.0, MAX_RANGE) for k in ("min_depth", "max_depth") if k in data}
    T = data["T_base_camera"]
    if not (isinstance(T, list) and len(T) == 4 and all(isinstance(r, list) and len(r) == 4 for r in T)):
        raise LogFormatError(f"{path}: T_base_camera must be a 4x4 list of lists of numbers")
    M = np.array([[_number(path, f"T_base_camera[{i}][{j}]", v, -MAX_RANGE, MAX_RANGE)
                   for j, v in enumerate(row)] for i, row in enumerate(T)])
    try:
        return DepthCamera(width=w, height=h, T_base_camera=M, **nums, **extra)
    except InputError as exc:
        raise LogFormatError(f"{path}: invalid calibration: {exc}") from None


def _number(path: Path, name: str, value: Any, lo: float, hi: float) -> float:
    """A JSON number in [lo, hi], or LogFormatError saying what it is (NaN, infinite, text)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise LogFormatError(f"{path}: {name} must be a number, got {str(value)[:40]!r}")
    try:
        out = float(value)
    except OverflowError:
        out = float("inf") if value > 0 else float("-inf")
    if np.isnan(out):
        raise LogFormatError(f"{path}: {name} is NaN")
    if not lo <= out <= hi:
        raise LogFormatError(f"{path}: {name} = {out:.6g} is outside the plausible range [{lo:g}, {hi:g}]")
    return out


def write_camera(path: str | Path, camera: DepthCamera) -> None:
    """Write ``camera.json``."""
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text(json.dumps(camera.to_dict(), indent=2))


@dataclass
class DepthRecording:
    """A recording folder, read and checked; depth images load on demand.

    Attributes:
        folder: the folder; camera: the calibration; t: (N,) [s]; q: (N, n) [rad];
        depth_files: N paths; hands: (N, k, 3) tracked hand positions [m] (NaN: untracked) or None.
    """

    folder: Path
    camera: DepthCamera
    t: Array
    q: Array
    depth_files: list[Path]
    hands: Array | None = None

    def __len__(self) -> int:
        return len(self.t)

    def depth(self, i: int) -> NDArray[np.float32]:
        """Frame i's depth image (H, W) [m]."""
        return read_depth(self.depth_files[i], self.camera)


def read_hands(path: str | Path, t: Array) -> Array:
    """Hand positions (N, k, 3) [m] from ``hands.csv``, on the frames' time stamps ``t``."""
    stamps, hands = read_hand_track(path)
    if len(stamps) != len(t) or not np.allclose(stamps, t, atol=1e-6):
        raise LogFormatError(f"{path}: time stamps must be those of frames.csv ({len(t)} rows), "
                             f"got {len(stamps)} rows")
    return hands


def read_hand_track(path: str | Path) -> tuple[Array, Array]:
    """A hand tracker's log (columns t, h1_x, h1_y, h1_z[, h2_x, ...]): its time stamps (N,)
    [s] and hand positions (N, k, 3) [m], base frame (NaN: untracked)."""
    path = Path(path)
    if not path.is_file():
        raise LogFormatError(f"hands file not found: {path}")
    cols = read_table(path)
    if "t" not in cols:
        raise LogFormatError(f"{path}: missing column 't'")
    k = 0
    while all(f"h{k + 1}_{a}" in cols for a in "xyz"):
        k += 1
    if k == 0:
        raise LogFormatError(f"{path}: need columns h1_x, h1_y, h1_z (and optionally h2_x, h2_y, h2_z); "
                             f"found {', '.join(cols)}")
    check_time(cols["t"], str(path))
    hands = np.stack([np.column_stack([cols[f"h{j + 1}_{a}"] for a in "xyz"]) for j in range(k)], axis=1)
    partial = np.isnan(hands).any(axis=2) & ~np.isnan(hands).all(axis=2)
    if partial.any():
        row = int(np.argwhere(partial)[0, 0])
        raise LogFormatError(f"{path}: data row {row + 2} has a hand with only some coordinates; "
                             "leave all three empty for an untracked hand")
    if np.isinf(hands).any():
        raise LogFormatError(f"{path}: infinite hand coordinates")
    return np.asarray(cols["t"], dtype=float), hands


def _read_bounded(path: Path, limit: int, missing: str, too_large: str) -> bytes:
    """A small file's bytes, at most ``limit`` of them; LogFormatError saying ``missing``
    when it is absent, ``too_large`` when it is larger, or why it cannot be read."""
    try:
        with path.open("rb") as fh:
            data = fh.read(limit + 1)
    except FileNotFoundError:
        raise LogFormatError(missing) from None
    except OSError as exc:
        raise LogFormatError(f"cannot read {path}: {exc.strerror or exc}") from None
    if len(data) > limit:
        raise LogFormatError(f"{path}: larger than {limit} bytes, {too_large}")
    return data


def _read_rows(path: Path) -> list[tuple[int, list[str]]]:
    """The non-blank rows of a small CSV with their line numbers (a BOM skipped); a stray
    quote or a huge field is a LogFormatError naming the line."""
    data = _read_bounded(path, MAX_FRAMES, f"missing {path} (columns t, q1..qn, depth)", "too large for a frame list")
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise LogFormatError(f"{path}: not UTF-8 text ({exc})") from None
    rows = []
    for number, line in enumerate(text.splitlines(), start=1):  # one line at a time: a quote cannot run on
        if not line.strip():
            continue
        try:
            rows.append((number, next(csv.reader([line], strict=True))))
        except csv.Error as exc:
            raise LogFormatError(f"{path}: line {number}: {exc}") from None
    return rows


def read_recording(folder: str | Path, n: int | None = None, hands: str | Path | None = None) -> DepthRecording:
    """Read and check a recording folder.

    Args:
        folder: the recording folder.
        n: the robot's joint count (checked against q1..qn), or None to infer it.
        hands: a hands CSV to use instead of the folder's optional ``hands.csv``.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise LogFormatError(f"recording folder not found: {folder}")
    camera = read_camera(folder / "camera.json")
    frames = folder / "frames.csv"
    rows = _read_rows(frames)
    if len(rows) < 2:
        raise LogFormatError(f"{frames}: need a header and at least one frame")
    header = [h.strip() for h in rows[0][1]]
    found = 0
    while f"q{found + 1}" in header:
        found += 1
    if "t" not in header or "depth" not in header or found == 0:
        raise LogFormatError(f"{frames}: need columns t, q1..qn, depth; got {', '.join(header)}")
    if n is not None and found != n:
        raise LogFormatError(f"{frames}: has joint columns q1..q{found}, the robot has {n} joints")
    it, idep = header.index("t"), header.index("depth")
    iq = [header.index(f"q{j + 1}") for j in range(found)]
    t = np.zeros(len(rows) - 1)
    q = np.zeros((len(rows) - 1, found))
    files = []
    for i, (line, row) in enumerate(rows[1:]):
        if len(row) != len(header):
            raise LogFormatError(f"{frames}: line {line} has {len(row)} fields, header has {len(header)}")
        try:
            t[i] = float(row[it])
            q[i] = [float(row[j]) for j in iq]
        except ValueError:
            raise LogFormatError(f"{frames}: line {line}: t and q1..q{found} must be numbers") from None
        name = row[idep].strip()
        if not name:
            raise LogFormatError(f"{frames}: line {line}: empty depth file name")
        path = folder / name
        if Path(name).is_absolute() or ".." in Path(name).parts:
            raise LogFormatError(f"{frames}: line {line}: depth file {name!r} must be a path inside the recording")
        if not path.is_file():
            raise LogFormatError(f"{frames}: line {line}: depth file {name!r} not found in {folder}")
        files.append(path)
    check_time(t, str(frames))
    if not np.all(np.isfinite(q)):
        bad = np.flatnonzero(~np.isfinite(q).all(axis=1))
        raise LogFormatError(f"{frames}: NaN or infinite joint positions at lines {(bad[:5] + 2).tolist()}")
    hands_path = Path(hands) if hands is not None else folder / "hands.csv"
    h = read_hands(hands_path, t) if hands is not None or hands_path.is_file() else None
    return DepthRecording(folder, camera, t, q, files, h)


def write_recording(folder: str | Path, camera: DepthCamera, t: Any, q: Any, depths: Iterable[Any],
                    hands: Any = None, fmt: str = "png") -> Path:
    """Write a recording folder (see the module docstring); returns the folder.

    Args:
        folder: output folder (created).
        camera: the calibration.
        t: (N,) [s] strictly increasing; q: (N, n) [rad].
        depths: N depth images (H, W) [m].
        hands: optional (N, k, 3) hand positions [m] (NaN: untracked).
        fmt: "png" (16-bit mm) or "npy" (float32 m).
    """
    if fmt not in ("png", "npy"):
        raise InputError(f"depth format must be 'png' or 'npy', got {fmt!r}")
    folder = Path(folder)
    t = np.asarray(t, dtype=float)
    q = np.asarray(q, dtype=float)
    if q.ndim != 2 or len(q) != len(t):
        raise InputError(f"q must be (N, n) with N = len(t) = {len(t)}, got {q.shape}")
    check_time(t, "recording", first_line=None)
    write_camera(folder / "camera.json", camera)
    names = []
    count = 0
    for i, depth in enumerate(depths):
        if np.shape(depth) != camera.shape:
            raise InputError(f"depth image {i} has shape {np.shape(depth)}, camera is {camera.shape}")
        name = f"depth/{i:06d}.{fmt}"
        write_depth(folder / name, depth)
        names.append(name)
        count += 1
    if count != len(t):
        raise InputError(f"got {count} depth images for {len(t)} time stamps")
    write_table(folder / "frames.csv", {"t": t} | {f"q{j + 1}": q[:, j] for j in range(q.shape[1])}
                | {"depth": np.array(names, dtype=str)})
    if hands is not None:
        h = np.asarray(hands, dtype=float)
        if h.ndim != 3 or h.shape[0] != len(t) or h.shape[2] != 3:
            raise InputError(f"hands must be (N, k, 3) with N = {len(t)}, got {h.shape}")
        cols: dict[str, Any] = {"t": t}
        for j in range(h.shape[1]):
            cols |= {f"h{j + 1}_{a}": h[:, j, k] for k, a in enumerate("xyz")}
        write_table(folder / "hands.csv", cols)
    return folder
