"""Reading a robot description as it is published: xacro expansion, ``package://`` and
relative mesh paths, inertial checks, and the MuJoCo copy of the same description.

A ``package://PKG/rest`` URI resolves, in this order, from the given package folders, the
folders of ``ROS_PACKAGE_PATH``, the ``share`` folders of ``AMENT_PREFIX_PATH``, and the
folders above the URDF file (one named ``PKG`` is the package itself: the layout of
example-robot-data, ROS workspaces and most downloaded description folders). A relative
mesh path resolves from the URDF's folder.
"""

from __future__ import annotations

import contextlib
import copy
import os
import sys
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from vfsensor.errors import ModelError

Array = NDArray[np.float64]
CACHE = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "vfsensor"
MUJOCO_MESHES = (".stl", ".obj", ".msh")  # what MuJoCo loads itself; others are converted


def search_folders(urdf: Path, package_dirs: Iterable[str | Path] = ()) -> list[Path]:
    """The folders a ``package://`` URI is looked up in, in order."""
    folders = [Path(d) for d in package_dirs]
    folders += [Path(d) for d in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep) if d]
    folders += [Path(d) / "share" for d in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if d]
    folders += list(urdf.resolve().parents)
    return folders


def resolve_uri(uri: str, urdf: Path, folders: list[Path]) -> Path | None:
    """The file a mesh ``filename`` names, or None if it is nowhere to be found."""
    if uri.startswith("file://"):
        uri = uri[len("file://"):]
    if not uri.startswith("package://"):
        path = Path(uri) if Path(uri).is_absolute() else urdf.parent / uri
        return path if path.is_file() else None
    package, _, rest = uri[len("package://"):].partition("/")
    for folder in folders:
        for root in (folder / package, folder if folder.name == package else None):
            if root is not None and (root / rest).is_file():
                return root / rest
    return None


def read_text(path: Path) -> str:
    """The URDF text of a ``.urdf`` file (any other suffix: read as URDF) or an expanded ``.xacro``."""
    if path.suffix == ".xacro" or path.name.endswith(".urdf.xacro"):
        try:
            from xacrodoc import XacroDoc
        except ImportError:
            raise ModelError(f"{path}: expanding xacro files needs xacrodoc: pip install xacrodoc "
                             "(or expand it with ROS's xacro and give the .urdf)") from None
        try:
            return str(XacroDoc.from_file(str(path)).to_urdf_string())
        except Exception as exc:  # xacrodoc raises many kinds
            raise ModelError(f"cannot expand xacro file {path}: {exc}") from exc
    try:
        return path.read_text()
    except UnicodeDecodeError as exc:
        raise ModelError(f"cannot load URDF {path}: not text ({exc.reason} at byte {exc.start})") from None


def parse(path: Path, package_dirs: Iterable[str | Path] = ()) -> tuple[ET.Element, list[str]]:
    """The description's XML tree with every mesh filename an absolute path, and the
    problems met (collision meshes that cannot be found are removed, each named)."""
    try:
        root = ET.fromstring(read_text(path))
    except ET.ParseError as exc:
        raise ModelError(f"cannot load URDF {path}: {exc}") from exc
    if root.tag != "robot":
        raise ModelError(f"{path} is not a URDF file: its root element is <{root.tag}>, not <robot>")
    folders = search_folders(path, package_dirs)
    problems = []
    for link in root.iter("link"):
        for kind in ("collision", "visual"):
            for element in list(link.findall(kind)):
                mesh = element.find("geometry/mesh")
                if mesh is None:
                    continue
                uri = mesh.get("filename", "")
                found = resolve_uri(uri, path, folders)
                if found is None:
                    link.remove(element)
                    if kind == "collision":
                        problems.append(f"link {link.get('name')}: mesh {uri} not found (give --package-dir "
                                        "the folder holding the package)")
                else:
                    mesh.set("filename", str(found.resolve()))
    check_inertials(root, path)
    check_joints(root, path)
    return root, problems


MOVING = ("revolute", "continuous", "prismatic")


def check_joints(root: ET.Element, path: Path) -> None:
    """ModelError naming the joint of a moving joint whose axis is not a direction (``0 0 0``
    would give a joint that moves nothing, and phantom residuals) or whose limits are in the
    wrong order (every logged position would then be refused as outside them)."""
    for joint in root.iter("joint"):
        kind, name = joint.get("type"), str(joint.get("name"))
        if kind not in MOVING:
            continue
        axis_el = joint.find("axis")
        text = axis_el.get("xyz", "1 0 0") if axis_el is not None else "1 0 0"  # URDF's default axis
        try:
            axis = np.array([float(v) for v in text.split()])
        except ValueError:
            axis = np.array([])
        if axis.shape != (3,) or not np.all(np.isfinite(axis)):
            raise ModelError(f"{path}: joint {name}: axis xyz={text!r} is not three numbers")
        if np.linalg.norm(axis) < 1e-9:
            raise ModelError(f"{path}: joint {name}: axis xyz={text!r} is no direction (a {kind} joint needs a "
                             "non-zero axis, e.g. '0 0 1')")
        limit = joint.find("limit")
        if limit is None or kind == "continuous":
            continue
        try:
            lower, upper = float(limit.get("lower", "0")), float(limit.get("upper", "0"))
        except ValueError:
            raise ModelError(f"{path}: joint {name}: limit lower={limit.get('lower')!r} upper={limit.get('upper')!r} "
                             "are not numbers") from None
        if lower > upper:
            raise ModelError(f"{path}: joint {name}: limit lower={lower:g} is above upper={upper:g} (swapped?): "
                             "the URDF's limits must be lower <= upper")


@contextlib.contextmanager
def native_stderr() -> Iterator[list[str]]:
    """Capture what native libraries (urdfdom, assimp) write to the process's stderr in the
    block, as lines in the yielded list (filled at the end), instead of letting them add lines
    to vfsensor's one-line errors. Where fd 2 cannot be redirected, nothing is captured."""
    lines: list[str] = []
    try:
        saved = os.dup(2)
    except OSError:
        yield lines
        return
    with tempfile.TemporaryFile() as sink:
        sys.stderr.flush()
        os.dup2(sink.fileno(), 2)
        try:
            yield lines
        finally:
            sys.stderr.flush()
            os.dup2(saved, 2)
            os.close(saved)
            sink.seek(0)
            lines += [ln.strip() for ln in sink.read().decode("utf-8", errors="replace").splitlines() if ln.strip()]


def load_error(path: Path, root: ET.Element, exc: BaseException, said: list[str]) -> str:
    """A one-line message for Pinocchio's refusal of the description at ``path``: a mesh file
    the mesh loader cannot read is named (its own message names only its source file);
    otherwise the error's first line, or that of the native library's output ``said``."""
    text = str(exc).strip()
    first = text.splitlines()[0] if text else type(exc).__name__
    if "mesh" in text.lower() or "assimp" in text.lower():
        bad = broken_mesh(root)
        if bad is not None:
            return f"cannot load URDF {path}: cannot read the mesh {bad[0]} ({bad[1]})"
    if said and ("From file" in first or not first):
        first = said[0]
    return f"cannot load URDF {path}: {first}"


def broken_mesh(root: ET.Element) -> tuple[str, str] | None:
    """The first collision mesh (its resolved file) the mesh loader cannot read, and why."""
    import coal  # Pinocchio's collision library, loaded with it

    loader = coal.MeshLoader()
    for mesh in root.iter("mesh"):
        name = mesh.get("filename", "")
        try:
            with native_stderr():
                loader.load(name, np.ones(3))
        except Exception as exc:  # the loader raises its own kinds
            # assimp's reason, without coal's "From file/in function/at line" and "Hint" lines
            lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
            reason = [ln for ln in lines if not ln.startswith(("From file", "in function", "at line", "Hint",
                                                                "message: Could not load"))]
            return name, (reason[0] if reason else lines[-1] if lines else type(exc).__name__)[:200]
    return None


def _float(element: ET.Element, name: str, link: str, path: Path, default: str = "0") -> float:
    try:
        value = float(element.get(name, default))
    except ValueError:
        raise ModelError(f"{path}: link {link}: inertial {name}={element.get(name)!r} is not a number") from None
    if not np.isfinite(value):
        raise ModelError(f"{path}: link {link}: inertial {name}={value} is not finite")
    return value


def check_inertials(root: ET.Element, path: Path) -> None:
    """ModelError naming the link of an inertial that does not parse or is not physical:
    a negative mass, or an inertia (with a mass) that is not positive definite."""
    for link in root.iter("link"):
        inertial, name = link.find("inertial"), str(link.get("name"))
        if inertial is None:
            continue
        mass_el, inertia_el = inertial.find("mass"), inertial.find("inertia")
        if mass_el is None or inertia_el is None:
            raise ModelError(f"{path}: link {name}: <inertial> needs both a <mass> and an <inertia> element")
        mass = _float(mass_el, "value", name, path)
        if mass < 0:
            raise ModelError(f"{path}: link {name} has a negative mass ({mass} kg)")
        if mass == 0:
            continue
        i = {k: _float(inertia_el, k, name, path) for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
        matrix = np.array([[i["ixx"], i["ixy"], i["ixz"]], [i["ixy"], i["iyy"], i["iyz"]],
                           [i["ixz"], i["iyz"], i["izz"]]])
        if np.min(np.linalg.eigvalsh(matrix)) <= 0:
            raise ModelError(f"{path}: link {name}: its inertia tensor (ixx..izz = "
                             f"{', '.join(f'{v:g}' for v in i.values())} kg m^2) is not positive definite")


def prune_below(root: ET.Element, link: str) -> list[str]:
    """Remove from ``root`` every link below ``link`` and the joints to them (a hand, a tool);
    the removed links' names."""
    removed: list[str] = []
    below = [j for j in root.findall("joint") if (j.find("parent") is not None
                                                  and j.find("parent").get("link") == link)]  # type: ignore[union-attr]
    for joint in below:
        child = joint.find("child")
        root.remove(joint)
        if child is None:
            continue
        name = child.get("link", "")
        removed += [name, *prune_below(root, name)]
        for element in root.findall(f"link[@name='{name}']"):
            root.remove(element)
    return removed


def pinocchio_text(root: ET.Element) -> tuple[str, list[str]]:
    """The URDF text for Pinocchio (continuous joints as revolute joints of unbounded range),
    and the names of the continuous joints."""
    tree = copy.deepcopy(root)
    continuous = []
    for joint in tree.iter("joint"):
        if joint.get("type") == "continuous":
            continuous.append(str(joint.get("name")))
            joint.set("type", "revolute")
            limit = joint.find("limit")
            if limit is None:
                limit = ET.SubElement(joint, "limit", effort="0", velocity="0")
            limit.set("lower", "-1e9")
            limit.set("upper", "1e9")
    return ET.tostring(tree, encoding="unicode"), continuous


def _origin(joint: ET.Element) -> Array:
    """The (4, 4) origin of a URDF joint."""
    T = np.eye(4)
    origin = joint.find("origin")
    if origin is not None:
        T[:3, :3] = pin.rpy.rpyToMatrix(*[float(v) for v in origin.get("rpy", "0 0 0").split()])
        T[:3, 3] = [float(v) for v in origin.get("xyz", "0 0 0").split()]
    return T


def mujoco_text(root: ET.Element, locked: Mapping[str, float], meshes: Mapping[str, str]) -> str:
    """The description for MuJoCo: locked joints fixed at their values, collision meshes
    only (``meshes`` maps a mesh file to the file MuJoCo loads, e.g. a converted DAE), no
    joint damping or friction (the simulated robot is exactly the model)."""
    tree = copy.deepcopy(root)
    for link in tree.iter("link"):
        for visual in list(link.findall("visual")):
            link.remove(visual)
        for mesh in link.iter("mesh"):
            name = mesh.get("filename", "")
            if name in meshes:
                mesh.set("filename", meshes[name])
                if meshes[name] != name:
                    mesh.attrib.pop("scale", None)  # converted meshes are written scaled
    for joint in tree.iter("joint"):
        for dynamics in list(joint.findall("dynamics")):
            joint.remove(dynamics)
        name = str(joint.get("name"))
        if name not in locked:
            continue
        axis_el = joint.find("axis")
        axis = np.array([float(v) for v in (axis_el.get("xyz", "1 0 0") if axis_el is not None else "1 0 0").split()])
        T, M = _origin(joint), np.eye(4)
        if joint.get("type") == "prismatic":
            M[:3, 3] = axis * locked[name]
        else:
            M[:3, :3] = pin.exp3(axis / np.linalg.norm(axis) * locked[name])
        T = T @ M
        for tag in ("origin", "axis", "limit", "mimic", "safety_controller", "calibration"):
            for element in list(joint.findall(tag)):
                joint.remove(element)
        ET.SubElement(joint, "origin", xyz=" ".join(f"{v:.17g}" for v in T[:3, 3]),
                      rpy=" ".join(f"{v:.17g}" for v in pin.rpy.matrixToRpy(T[:3, :3])))
        joint.set("type", "fixed")
    for transmission in list(tree.findall("transmission")) + list(tree.findall("gazebo")):
        tree.remove(transmission)
    compiler = ET.SubElement(ET.SubElement(tree, "mujoco"), "compiler")
    compiler.set("strippath", "false")
    compiler.set("balanceinertia", "true")
    return ET.tostring(tree, encoding="unicode")


def write_stl(path: Path, vertices: Array, faces: NDArray[np.intp]) -> None:
    """A binary STL file of a triangle mesh (vertices (V, 3) [m], faces (F, 3))."""
    tri = vertices[faces]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-30)
    record = np.zeros(len(faces), dtype=[("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")])
    record["n"], record["v"] = normal, tri
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(f".{os.getpid()}.tmp")
    with open(tmp, "wb") as f:
        f.write(b"vfsensor mesh".ljust(80, b" "))
        f.write(np.uint32(len(faces)).tobytes())
        f.write(record.tobytes())
    tmp.replace(path)  # atomic: parallel loads never read half a file


def mujoco_mesh(source: str, vertices: Array, faces: NDArray[np.intp]) -> str:
    """The mesh file MuJoCo should load for ``source``: itself if MuJoCo reads its format,
    else an STL of its (scaled) triangles, written once to the cache."""
    if Path(source).suffix.lower() in MUJOCO_MESHES:
        return source
    import hashlib  # only the MuJoCo copy of a mesh needs it

    digest = hashlib.sha1(np.ascontiguousarray(vertices).tobytes() + np.ascontiguousarray(faces).tobytes())
    target = CACHE / "meshes" / f"{Path(source).stem}-{digest.hexdigest()[:16]}.stl"
    if not target.is_file():
        write_stl(target, vertices, faces)
    return str(target)
