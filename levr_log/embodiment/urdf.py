"""URDF files: where they come from, what they say, and how to join an arm and an end effector.

References: `levr:NAME` (a description levr authored, `urdf/`), `package://PKG/PATH` (a file of an
installed package — example-robot-data's `cmeel.prefix/share/PKG`, or a Python package's folder),
or a path. Mesh URIs inside a URDF are resolved the same way; a mesh that cannot be found is
absent (kinematics do not need it; the sim draws primitives instead).
"""

from __future__ import annotations

import functools
import importlib.util
import math
import re
import sys
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from levr_log.errors import UserError

_PACKAGE_URI = re.compile(r"package://([^/\"']+)/([^\"']*)")


class UrdfError(UserError):
    """A URDF that cannot be found or used; one sentence."""


@functools.cache
def _share_dirs() -> tuple[Path, ...]:
    """Where installed packages put ROS-style package folders (cmeel wheels: example-robot-data)."""
    out = []
    for p in sys.path:
        d = Path(p) / "cmeel.prefix" / "share"
        if d.is_dir():
            out.append(d)
    return tuple(out)


def package_dir(name: str) -> Path | None:
    """The folder a `package://NAME/...` URI points into, if an installed package provides it."""
    for share in _share_dirs():
        if (share / name).is_dir():
            return share / name
    spec = importlib.util.find_spec(name.replace("-", "_")) if re.fullmatch(r"[A-Za-z0-9_\-]+", name) else None
    if spec is not None and spec.submodule_search_locations:
        return Path(next(iter(spec.submodule_search_locations)))
    return None


def resolve(ref: str, base_dir: Path | None = None, what: str = "URDF") -> Path:
    """A reference (`levr:NAME`, `package://PKG/PATH`, or a path) → an existing file."""
    if ref.startswith("levr:"):
        from levr_log.models.paths import model_path

        try:
            return model_path(ref[len("levr:"):])
        except FileNotFoundError:
            raise UrdfError(f"{ref}: levr has no authored model of that name") from None
    m = _PACKAGE_URI.fullmatch(ref)
    if m:
        root = package_dir(m.group(1))
        if root is None:
            raise UrdfError(f"{ref}: no installed package provides '{m.group(1)}' (pip install it)")
        path = root / m.group(2)
    else:
        path = Path(ref).expanduser()
        if not path.is_absolute() and base_dir is not None:
            path = base_dir / path
    if not path.is_file():
        raise UrdfError(f"{ref}: no such {what} file ({path})")
    return path


def resolve_mesh_uris(text: str, base_dir: Path) -> tuple[str, list[str]]:
    """URDF text with every mesh filename absolute (`package://` resolved, relative paths made
    absolute); also the meshes that do not exist."""
    missing: list[str] = []

    def fix(m: re.Match) -> str:
        uri = m.group(2)
        pm = _PACKAGE_URI.fullmatch(uri)
        if pm:
            root = package_dir(pm.group(1))
            path = (root / pm.group(2)) if root else None
        elif uri.startswith("file://"):
            path = Path(uri[len("file://"):])
        else:
            path = Path(uri) if Path(uri).is_absolute() else base_dir / uri
        if path is None or not path.is_file():
            missing.append(uri)
            return m.group(0)
        return f'{m.group(1)}"{path}"'

    return re.sub(r'(<mesh\b[^>]*?\bfilename=)"([^"]+)"', fix, text), missing


@dataclass(frozen=True)
class Mimic:
    joint: str
    leader: str
    multiplier: float
    offset: float


@dataclass(frozen=True)
class UrdfJoint:
    name: str
    kind: str  # revolute, continuous, prismatic, fixed, ...
    parent: str
    child: str
    lower: float
    upper: float
    velocity: float
    effort: float


@dataclass(frozen=True)
class Urdf:
    """A parsed URDF: its text (mesh paths absolute), joints, links, mimic couplings."""

    path: Path
    text: str
    name: str
    links: tuple[str, ...]
    joints: dict[str, UrdfJoint]
    mimic: dict[str, Mimic]
    missing_meshes: tuple[str, ...]

    @property
    def root(self) -> str:
        children = {j.child for j in self.joints.values()}
        roots = [link for link in self.links if link not in children]
        return roots[0]

    def movable(self) -> list[str]:
        return [n for n, j in self.joints.items() if j.kind not in ("fixed", "floating", "planar")]

    def chain(self, base: str, tip: str) -> list[str]:
        """Joint names from `base` to `tip` (every kind), in order; UrdfError if tip is not below base."""
        parent_joint = {j.child: j for j in self.joints.values()}
        out, link = [], tip
        while link != base:
            j = parent_joint.get(link)
            if j is None:
                raise UrdfError(f"{self.path.name}: link {tip!r} is not below {base!r}")
            out.append(j.name)
            link = j.parent
        return out[::-1]


@functools.lru_cache(maxsize=64)
def load(path: Path) -> Urdf:
    try:
        raw = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise UrdfError(f"{path}: cannot be read ({type(e).__name__})") from None
    text, missing = resolve_mesh_uris(raw, path.parent)
    try:
        root = ET.fromstring(text)
    except ET.ParseError as e:
        raise UrdfError(f"{path}: is not valid XML ({e})") from None
    if root.tag != "robot":
        raise UrdfError(f"{path}: is not a URDF (its root element is <{root.tag}>, not <robot>)")
    links = tuple(link.get("name", "") for link in root.findall("link"))
    joints: dict[str, UrdfJoint] = {}
    mimic: dict[str, Mimic] = {}
    for j in root.findall("joint"):
        name = j.get("name", "")
        lim = j.find("limit")
        vals = {k: _num(lim, k, path, name) if lim is not None and lim.get(k) is not None else None
                for k in ("lower", "upper", "velocity", "effort")}
        kind = j.get("type", "")
        if kind == "continuous":
            vals["lower"], vals["upper"] = -math.pi, math.pi
        joints[name] = UrdfJoint(name, kind, _child(j, "parent"), _child(j, "child"),
                                 vals["lower"] if vals["lower"] is not None else -math.inf,
                                 vals["upper"] if vals["upper"] is not None else math.inf,
                                 vals["velocity"] or 0.0, vals["effort"] or 0.0)
        mm = j.find("mimic")
        if mm is not None:
            mimic[name] = Mimic(name, mm.get("joint", ""), _num(mm, "multiplier", path, name, 1.0),
                                _num(mm, "offset", path, name, 0.0))
    for n, j in joints.items():
        if j.kind in ("revolute", "prismatic") and not (np.isfinite(j.lower) and np.isfinite(j.upper) and j.lower < j.upper):
            raise UrdfError(f"{path}: joint {n} has no usable position limits ({j.lower} … {j.upper})")
    for n, m in mimic.items():
        if m.leader not in joints:
            raise UrdfError(f"{path}: joint {n} mimics {m.leader!r}, which is not a joint of this URDF")
    return Urdf(path, text, root.get("name", path.stem), links, joints, mimic, tuple(missing))


def _child(j: ET.Element, tag: str) -> str:
    e = j.find(tag)
    return "" if e is None else e.get("link", "")


def _num(e: ET.Element, key: str, path: Path, joint: str, default: float | None = None) -> float:
    v = e.get(key)
    if v is None:
        if default is None:
            raise UrdfError(f"{path}: joint {joint} lacks {key}")
        return default
    try:
        x = float(v)
    except ValueError:
        raise UrdfError(f"{path}: joint {joint} has {key}={v!r}, not a number") from None
    if not math.isfinite(x) or abs(x) > 1e6:
        raise UrdfError(f"{path}: joint {joint} has an absurd {key} ({v})")
    return x


def compose(arm: Urdf, ee: Urdf | None, flange: str, ee_root: str, mount_xyz, mount_rpy, name: str) -> str:
    """One URDF of the arm with the end effector fixed at the flange (for viewers and the sim)."""
    root = ET.fromstring(arm.text)
    root.set("name", name)
    if ee is not None and ee.path != arm.path:
        taken = set(arm.links) | set(arm.joints)
        clash = sorted((set(ee.links) | set(ee.joints)) & taken)
        if clash:
            raise UrdfError(f"{ee.path.name}: its link or joint {clash[0]!r} is also in {arm.path.name}")
        e_root = ET.fromstring(ee.text)
        for child in list(e_root):
            if child.tag in ("link", "joint", "material"):
                root.append(child)
        j = ET.SubElement(root, "joint", name=f"{ee_root}_mount_joint", type="fixed")
        ET.SubElement(j, "parent", link=flange)
        ET.SubElement(j, "child", link=ee_root)
        ET.SubElement(j, "origin", xyz=" ".join(repr(float(v)) for v in mount_xyz),
                      rpy=" ".join(repr(float(v)) for v in mount_rpy))
        _draw_adapter(root, ee_root, mount_xyz, mount_rpy)
    return ET.tostring(root, encoding="unicode")


def _draw_adapter(root: ET.Element, ee_root: str, mount_xyz, mount_rpy) -> None:
    """The mount's adapter, drawn on the end effector's root as a disc-shaped stub back to the flange."""
    from levr_log.models.description import segment, transform

    T = np.linalg.inv(transform(tuple(float(v) for v in mount_xyz), tuple(float(v) for v in mount_rpy)))
    flange_in_root = T[:3, 3]
    if float(np.linalg.norm(flange_in_root)) < 1e-6:
        return
    shape = segment(tuple(float(v) for v in flange_in_root), (0.0, 0.0, 0.0), 0.0315, (0.3, 0.3, 0.32, 1.0))
    link = next((lk for lk in root.findall("link") if lk.get("name") == ee_root), None)
    if link is None:
        return
    v = ET.SubElement(link, "visual")
    ET.SubElement(v, "origin", xyz=" ".join(f"{x:.10g}" for x in shape.xyz), rpy=" ".join(f"{x:.10g}" for x in shape.rpy))
    g = ET.SubElement(v, "geometry")
    ET.SubElement(g, "cylinder", radius=f"{shape.size[0]:.10g}", length=f"{shape.size[1]:.10g}")
