"""Articulated cabinets from MJCF files nobody here made (`cabinets.source=mjcf cabinets.root=PATH`, and LIBERO's
cabinets through `decoup/sim/libero.py`).

A file is converted once into a cache keyed by its content, the size and modification time of the files it names,
the scale and this module's version (`decoup.cache.root()/mjcf/<key>/`, written whole then renamed into place),
into an MJCF that ManiSkill's loader reads the way MuJoCo would have, and that the task reads the way it reads a
procedural cabinet:

- `<include>` files are inlined wherever they stand, every `<worldbody>` is merged into the first;
- default classes (with `childclass` inherited down the bodies) are written onto each element, so nothing depends
  on the loader's handling of classes or wrapper bodies;
- orientations (`euler`, `axisangle`, `xyaxes`, `zaxis`) become quaternions and hinge ranges radians, from the
  file's `<compiler angle>` (MuJoCo's default is degrees) and `eulerseq`;
- mesh and texture paths become absolute (`meshdir`, `texturedir`, `assetdir`); MuJoCo's binary `.msh` meshes are
  written as `.obj` with their normals and texture coordinates;
- collision flags follow MuJoCo's rule (a geom collides when `contype` or `conaffinity` is non-zero; the loader
  only reads `contype`); geoms that cannot collide are the visuals, and a body's colliding geoms are drawn only
  when it has no visual of its own;
- every length is multiplied by the scale (positions, sizes, mesh scales, slide ranges);
- the cabinet is turned so that its drawers open towards -x, centred on the origin, standing on the floor (on a
  plinth when its lowest handle is below the robot's reach);
- each drawer (a body with a slide joint) is re-expressed in the frame a procedural drawer has: origin at the
  centre of its front panel's inner face, x into the cabinet, z up, its joint opening with q from 0 to its travel;
- each drawer's handle (geoms named "handle", or the geometry standing in front of the front panel) moves into a
  child body `<drawer>_handle`, so that segmentation tells handle pixels from drawer pixels.

A drawer that cannot be used (no handle, too wide for the fingers, out of reach, a door) is listed with the reason.
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
import os
import shutil
import tempfile
import xml.etree.ElementTree as ET
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from decoup.errors import UserError
from decoup.sim import urdf_mjcf
from decoup.sim.cabinets import MAX_GRASP_WIDTH, REACH_Z, Target

CONVERTER_VERSION = 2
VISUAL_GROUP = 1  # the group the converted file draws; the loader is told to draw this group only
HIDDEN_GROUP = 3
MIN_TRAVEL = 0.1  # m, as the procedural generator
MIN_GRASP = 0.008
REACH_MARGIN = 0.03  # lift the cabinet until its lowest handle is this far above the bottom of the reach
MAX_LINKS = 30  # the loader gives each parent-child pair a bit of a 32-bit collision mask
PLINTH_RGBA = "0.45 0.45 0.47 1"


# ---- the cabinet the task sees ------------------------------------------------------------------------------
@dataclass
class Handle:
    family: str


@dataclass
class Drawer:
    """The part of a drawer the stages read (travel, handle family), for cabinets that are not procedural specs."""

    travel: float
    handle: Handle


@dataclass
class ArticulatedCabinet:
    id: str
    source: str  # the original file
    model: str  # the converted MJCF
    target_list: list[Target]
    unusable: dict[str, str] = field(default_factory=dict)  # drawer body -> why the task cannot use it
    size: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])  # width (y), depth (x), height (z), m
    lift: float = 0.0  # plinth height (m)

    @property
    def width(self) -> float:
        return self.size[0]

    @property
    def depth(self) -> float:
        return self.size[1]

    @property
    def height(self) -> float:
        return self.size[2]

    @property
    def drawers(self) -> list[Drawer]:
        return [Drawer(t.travel, Handle(t.family)) for t in self.target_list]

    @property
    def handle_families(self) -> list[str]:
        return sorted({t.family for t in self.target_list})

    def targets(self) -> list[Target]:
        return self.target_list

    def build(self, scene, name: str, scene_idxs=None):
        import sapien

        loader = scene.create_mjcf_loader()
        loader.name = name
        loader.visual_groups = [VISUAL_GROUP]
        builders = loader.parse(self.model)["articulation_builders"]
        builder = builders[0]
        if scene_idxs is not None:
            builder.set_scene_idxs(scene_idxs)
        builder.initial_pose = sapien.Pose()
        return builder.build(name=name, fix_root_link=True)

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> ArticulatedCabinet:
        return cls(**{**d, "target_list": [Target(**t) for t in d["target_list"]]})


# ---- small geometry -----------------------------------------------------------------------------------------
def _vec(el, key: str, default) -> np.ndarray:
    text = el.get(key)
    return np.array([float(x) for x in text.split()]) if text is not None else np.array(default, dtype=float)


def _fmt(v) -> str:
    return " ".join(f"{float(x):.6g}" for x in np.atleast_1d(v))


def _quat_of(el, degrees: bool, eulerseq: str) -> np.ndarray:
    """MuJoCo's orientation of an element (wxyz), from whichever attribute it uses."""
    from transforms3d import axangles, euler, quaternions

    if el.get("quat") is not None:
        q = _vec(el, "quat", [1, 0, 0, 0])
        return q / np.linalg.norm(q)
    if el.get("euler") is not None:
        a = _vec(el, "euler", [0, 0, 0]) * (math.pi / 180 if degrees else 1.0)
        # lower case: rotations about the moving axes (transforms3d's "r"), upper case: fixed axes ("s")
        axes = ("r" + eulerseq[::-1].lower()) if eulerseq.islower() else ("s" + eulerseq.lower())
        return np.array(euler.euler2quat(*(a[::-1] if eulerseq.islower() else a), axes=axes))
    if el.get("axisangle") is not None:
        aa = _vec(el, "axisangle", [0, 0, 1, 0])
        R = axangles.axangle2mat(aa[:3], aa[3] * (math.pi / 180 if degrees else 1.0))
        return quaternions.mat2quat(R)
    if el.get("xyaxes") is not None:
        v = _vec(el, "xyaxes", [1, 0, 0, 0, 1, 0])
        x = v[:3] / np.linalg.norm(v[:3])
        y = v[3:] - x * (x @ v[3:])
        y /= np.linalg.norm(y)
        return quaternions.mat2quat(np.stack([x, y, np.cross(x, y)], 1))
    if el.get("zaxis") is not None:
        z = _vec(el, "zaxis", [0, 0, 1])
        z /= np.linalg.norm(z)
        axis = np.cross([0, 0, 1], z)
        s, c = np.linalg.norm(axis), float(z[2])
        if s < 1e-9:
            return np.array([1.0, 0, 0, 0]) if c > 0 else np.array([0.0, 1, 0, 0])
        return quaternions.axangle2quat(axis / s, math.atan2(s, c))
    return np.array([1.0, 0, 0, 0])


def _T(el) -> np.ndarray:
    """4x4 pose of a converted element (pos and quat only)."""
    from transforms3d import quaternions

    T = np.eye(4)
    T[:3, :3] = quaternions.quat2mat(_vec(el, "quat", [1, 0, 0, 0]))
    T[:3, 3] = _vec(el, "pos", [0, 0, 0])
    return T


def _set_T(el, T: np.ndarray) -> None:
    from transforms3d import quaternions

    el.set("pos", _fmt(T[:3, 3]))
    el.set("quat", _fmt(quaternions.mat2quat(T[:3, :3])))


def _box_corners(half) -> np.ndarray:
    return np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * np.asarray(half)


# ---- meshes -------------------------------------------------------------------------------------------------
def msh_to_obj(src: Path, dst: Path) -> None:
    """MuJoCo's legacy binary mesh (int32 counts nv, nn, nt, nf; float32 vertices, normals, texcoords; int32
    faces) as a Wavefront OBJ."""
    raw = src.read_bytes()
    nv, nn, nt, nf = (int(x) for x in np.frombuffer(raw[:16], dtype=np.int32))
    need = 16 + 4 * (3 * nv + 3 * nn + 2 * nt + 3 * nf)
    if nv <= 0 or nf <= 0 or len(raw) != need:
        raise UserError(f"{src} is not a MuJoCo .msh mesh ({len(raw)} bytes, header says {need})",
                        "replace it with an .obj or .stl file of the same mesh")
    floats = np.frombuffer(raw[16:16 + 4 * (3 * nv + 3 * nn + 2 * nt)], dtype=np.float32)
    v = floats[:3 * nv].reshape(-1, 3)
    n = floats[3 * nv:3 * nv + 3 * nn].reshape(-1, 3)
    t = floats[3 * nv + 3 * nn:].reshape(-1, 2)
    f = np.frombuffer(raw[16 + 4 * (3 * nv + 3 * nn + 2 * nt):], dtype=np.int32).reshape(-1, 3) + 1
    lines = [f"v {a:.7g} {b:.7g} {c:.7g}" for a, b, c in v]
    lines += [f"vn {a:.7g} {b:.7g} {c:.7g}" for a, b, c in n]
    lines += [f"vt {a:.7g} {1.0 - b:.7g}" for a, b in t]  # MuJoCo's v runs down the image, OBJ's up
    if nn == nv and nt == nv:
        lines += ["f " + " ".join(f"{i}/{i}/{i}" for i in face) for face in f]
    elif nn == nv:
        lines += ["f " + " ".join(f"{i}//{i}" for i in face) for face in f]
    else:
        lines += ["f " + " ".join(str(i) for i in face) for face in f]
    dst.write_text("\n".join(lines) + "\n")


def _mesh_points(path: str, scale) -> np.ndarray:
    import trimesh

    mesh = trimesh.load(path, force="mesh", process=False)
    return np.asarray(mesh.vertices) * np.asarray(scale)


# ---- canonical MJCF -----------------------------------------------------------------------------------------
def _inline_includes(root: ET.Element, base: Path, depth: int = 0) -> None:
    if depth > 8:
        raise UserError(f"MJCF includes nest deeper than 8 levels under {base}", "flatten the includes")
    for parent in list(root.iter()):
        for i, child in enumerate(list(parent)):
            if child.tag != "include":
                continue
            path = base / child.get("file", "")
            if not path.is_file():
                raise UserError(f"MJCF include {path} not found", "put the included file beside the model")
            sub = ET.parse(path).getroot()
            _inline_includes(sub, path.parent, depth + 1)
            parent.remove(child)
            for k, grand in enumerate(list(sub)):
                parent.insert(i + k, grand)


def _default_classes(root: ET.Element) -> dict[str, dict[str, dict]]:
    classes: dict[str, dict[str, dict]] = {}

    def walk(node, inherited: dict[str, dict], name: str):
        own = copy.deepcopy(inherited)
        for child in node:
            if child.tag != "default":
                own[child.tag] = {**own.get(child.tag, {}), **child.attrib}
        classes[name] = own
        for child in node:
            if child.tag == "default":
                walk(child, own, child.get("class", name))

    for d in root.findall("default"):
        walk(d, {}, d.get("class", "main"))
    return classes


def _apply_defaults(body: ET.Element, classes, cls: str) -> None:
    cls = body.attrib.pop("childclass", cls)
    for el in body:
        if el.tag in ("geom", "joint", "site"):
            own = el.attrib.pop("class", cls)
            el.attrib = {**classes.get(own, {}).get(el.tag, {}), **el.attrib}
        elif el.tag == "body":
            _apply_defaults(el, classes, cls)


@dataclass
class _Compiler:
    degrees: bool
    eulerseq: str
    meshdir: Path
    texturedir: Path


def _compiler(root: ET.Element, base: Path) -> _Compiler:
    c = root.find("compiler")
    attrib = c.attrib if c is not None else {}
    asset = base / attrib.get("assetdir", "")
    return _Compiler(degrees=attrib.get("angle", "degree").lower() == "degree",
                     eulerseq=attrib.get("eulerseq", "xyz"),
                     meshdir=base / attrib["meshdir"] if "meshdir" in attrib else asset,
                     texturedir=base / attrib["texturedir"] if "texturedir" in attrib else asset)


def _canonical_element(el: ET.Element, comp: _Compiler, scale: float) -> None:
    """Orientation as a quaternion, lengths scaled, fromto as pos/quat/size (capsule, cylinder, box)."""
    if el.get("fromto") is not None and el.tag == "geom":
        a, b = np.split(_vec(el, "fromto", [0] * 6), 2)
        axis = b - a
        length = float(np.linalg.norm(axis))
        el.set("pos", _fmt((a + b) / 2))
        el.set("zaxis", _fmt(axis / max(length, 1e-12)))
        size = _vec(el, "size", [0.01])
        el.set("size", _fmt([*size[:1], length / 2] if el.get("type") in ("capsule", "cylinder")
                            else [*size[:2], length / 2]))
        del el.attrib["fromto"]
    if el.tag in ("body", "geom", "site", "inertial"):
        q = _quat_of(el, comp.degrees, comp.eulerseq)
        for key in ("euler", "axisangle", "xyaxes", "zaxis"):
            el.attrib.pop(key, None)
        el.set("quat", _fmt(q))
    if el.get("pos") is not None:
        el.set("pos", _fmt(_vec(el, "pos", [0, 0, 0]) * scale))
    if el.tag in ("geom", "site") and el.get("size") is not None and el.get("type", "sphere") != "mesh":
        el.set("size", _fmt(_vec(el, "size", [0.01]) * scale))
    if el.tag == "joint":
        kind = el.get("type", "hinge")
        el.set("type", kind)
        el.set("axis", _fmt(_vec(el, "axis", [0, 0, 1])))
        if el.get("range") is not None:
            r = _vec(el, "range", [0, 0])
            if kind == "slide":
                r = r * scale
            elif kind == "hinge" and comp.degrees:
                r = np.deg2rad(r)
            el.set("range", _fmt(r))


def _geom_collides(g: ET.Element) -> bool:
    return int(g.get("contype", "1")) != 0 or int(g.get("conaffinity", "1")) != 0


def _collapse_wrappers(world: ET.Element) -> None:
    """A top-level body holding only one body (and sites) hands its pose down to it: the loader skips such a
    wrapper, and with it its pose."""
    for i, body in enumerate(list(world.findall("body"))):
        while True:
            kids = list(body)
            bodies = [k for k in kids if k.tag == "body"]
            if len(bodies) != 1 or any(k.tag in ("geom", "joint", "freejoint") for k in kids):
                break
            child = bodies[0]
            _set_T(child, _T(body) @ _T(child))
            child.set("name", child.get("name") or body.get("name") or "root")
            idx = list(world).index(body)
            world.remove(body)
            world.insert(idx, child)
            body = child


def canonical(src: Path, scale: float, mesh_out: Path) -> ET.Element:
    """The MJCF tree of src as the loader should read it (see the module docstring), before placement."""
    try:
        root = ET.parse(src).getroot()
    except ET.ParseError as exc:
        raise UserError(f"{src} is not valid XML ({exc})", "check the MJCF file") from None
    if root.tag == "robot":
        root = urdf_mjcf.to_mjcf(root, src.parent)
    if root.tag != "mujoco":
        raise UserError(f"{src} is not an MJCF or URDF file (root <{root.tag}>)", "pass an MJCF .xml or a .urdf")
    _inline_includes(root, src.parent)
    comp = _compiler(root, src.parent)
    worlds = root.findall("worldbody")
    if not worlds:
        raise UserError(f"{src} has no <worldbody>", "pass an MJCF model of a cabinet")
    for extra in worlds[1:]:
        for child in list(extra):
            worlds[0].append(child)
        root.remove(extra)
    world = worlds[0]
    classes = _default_classes(root)
    for body in world.findall("body"):
        _apply_defaults(body, classes, "main")
    for g in world.findall("geom"):
        g.attrib = {**classes.get(g.attrib.pop("class", "main"), {}).get("geom", {}), **g.attrib}
    for d in root.findall("default"):
        root.remove(d)
    for c in root.findall("compiler"):
        root.remove(c)
    root.insert(0, ET.Element("compiler", {"angle": "radian"}))

    for asset in root.findall("asset"):
        for mesh in asset.findall("mesh"):
            mesh.attrib = {**classes.get(mesh.attrib.pop("class", "main"), {}).get("mesh", {}), **mesh.attrib}
            path = comp.meshdir / mesh.get("file", "")
            if not path.is_file():
                raise UserError(f"mesh {path} (named in {src.name}) not found", "check the model's meshdir")
            name = mesh.get("name") or path.stem
            mesh.set("name", name)
            if path.suffix.lower() == ".msh":
                out = mesh_out / f"{hashlib.sha256(str(path).encode()).hexdigest()[:12]}-{path.stem}.obj"
                msh_to_obj(path, out)
                path = out
            mesh.set("file", str(path.resolve()))
            mesh.set("scale", _fmt(_vec(mesh, "scale", [1, 1, 1]) * scale))
        for tex in asset.findall("texture"):
            if tex.get("file") is not None:
                tex.set("file", str((comp.texturedir / tex.get("file")).resolve()))

    for el in world.iter():
        if el is not world:
            _canonical_element(el, comp, scale)
    for body in world.iter("body"):
        geoms = body.findall("geom")
        has_visual = any(not _geom_collides(g) for g in geoms)
        for g in geoms:
            if _geom_collides(g):
                g.set("contype", "1")
                g.set("conaffinity", "1")
                g.set("group", str(HIDDEN_GROUP if has_visual else VISUAL_GROUP))
                if not has_visual:
                    g.set("rgba", _fmt([*_vec(g, "rgba", [0.5, 0.5, 0.5, 1])[:3], 1.0]))
            else:
                g.set("group", str(VISUAL_GROUP))
    _collapse_wrappers(world)
    for body in world.iter("body"):
        for site in body.findall("site"):
            body.remove(site)
    return root


# ---- kinematics at q = 0 -------------------------------------------------------------------------------------
class _Model:
    def __init__(self, root: ET.Element):
        self.root = root
        self.world = root.find("worldbody")
        self.meshes = {m.get("name"): m for a in root.findall("asset") for m in a.findall("mesh")}
        self.parent: dict[ET.Element, ET.Element] = {c: p for p in self.world.iter() for c in p}
        self._points: dict[int, np.ndarray] = {}

    def world_T(self, el: ET.Element) -> np.ndarray:
        T = np.eye(4)
        while el is not self.world:
            if el.tag in ("body", "geom"):
                T = _T(el) @ T
            el = self.parent[el]
        return T

    def local_points(self, g: ET.Element) -> np.ndarray:
        """The geom's points in its own frame (box corners, mesh vertices, a sphere's or capsule's bounds)."""
        key = id(g)
        if key not in self._points:
            kind = g.get("type", "sphere")
            size = _vec(g, "size", [0.01, 0.01, 0.01])
            if g.get("mesh") is not None:
                m = self.meshes[g.get("mesh")]
                p = _mesh_points(m.get("file"), _vec(m, "scale", [1, 1, 1]))
            elif kind == "box":
                p = _box_corners(size[:3])
            elif kind in ("capsule", "cylinder"):
                h = size[1] + (size[0] if kind == "capsule" else 0.0)
                p = _box_corners([size[0], size[0], h])
            elif kind == "ellipsoid":
                p = _box_corners(size[:3])
            else:
                p = _box_corners([size[0]] * 3)
            self._points[key] = p
        return self._points[key]

    def points_in(self, g: ET.Element, frame: np.ndarray) -> np.ndarray:
        """The geom's points in a frame given as a world pose."""
        T = np.linalg.inv(frame) @ self.world_T(g)
        return self.local_points(g) @ T[:3, :3].T + T[:3, 3]

    def geoms_of(self, body: ET.Element) -> list[ET.Element]:
        """The geoms moving with the body: its own and those of its jointless descendants."""
        out = list(body.findall("geom"))
        for child in body.findall("body"):
            if child.find("joint") is None and child.find("freejoint") is None:
                out += self.geoms_of(child)
        return out


def _name_says_handle(g: ET.Element) -> bool:
    return any("handle" in (g.get(k) or "").lower() for k in ("name", "mesh", "material"))


@dataclass
class _DrawerFound:
    body: ET.Element
    joint: ET.Element
    open_dir: np.ndarray  # world, unit
    travel: float
    handle: list[ET.Element]
    grasp: list[ET.Element]
    panel: ET.Element | None
    why: str = ""


def _find_drawer(model: _Model, body: ET.Element, joint: ET.Element) -> _DrawerFound:
    W = model.world_T(body)
    lo, hi = _vec(joint, "range", [0, 0])
    axis = _vec(joint, "axis", [0, 0, 1])
    axis = axis / np.linalg.norm(axis)
    sign = -1.0 if abs(lo) > abs(hi) else 1.0
    travel = abs(lo) if sign < 0 else abs(hi)
    d = W[:3, :3] @ (sign * axis)  # world direction in which the drawer opens
    found = _DrawerFound(body, joint, d, travel, [], [], None)
    if joint.get("limited", "auto") == "false" or joint.get("range") is None:
        found.why = "its slide joint has no range"
        return found
    geoms = model.geoms_of(body)
    solid = [g for g in geoms if _geom_collides(g)]
    if not solid:
        found.why = "no collision geometry"
        return found
    world = np.eye(4)
    pts = {id(g): model.points_in(g, world) for g in geoms}
    proj = {k: p @ d for k, p in pts.items()}

    def cross_area(g):
        p = pts[id(g)] - np.outer(proj[id(g)], d)
        ext = p.max(0) - p.min(0)
        return float(np.prod(sorted(ext)[1:]))  # the two largest extents across the opening direction

    named = [g for g in geoms if _name_says_handle(g)]
    if named:
        box_lo = np.min([pts[id(g)].min(0) for g in named], 0) - 0.005
        box_hi = np.max([pts[id(g)].max(0) for g in named], 0) + 0.005
        inside = [g for g in solid if np.all(pts[id(g)] >= box_lo) and np.all(pts[id(g)] <= box_hi)]
        handle = list(dict.fromkeys(named + inside))
        panel_candidates = [g for g in solid if g not in handle]
    else:
        panel_candidates = solid
        handle = []
    if not panel_candidates:
        found.why = "its handle is all there is of it"
        return found
    # The front panel: of the broadest plates across the opening direction, the one farthest out (a drawer's back
    # is often as broad as its front).
    broadest = max(cross_area(g) for g in panel_candidates)
    panel = max((g for g in panel_candidates if cross_area(g) >= 0.5 * broadest), key=lambda g: proj[id(g)].max())
    front = float(proj[id(panel)].max())
    found.panel = panel
    if not named:
        handle = [g for g in geoms if g is not panel and proj[id(g)].min() >= front - 0.002]
    solid_handle = [g for g in handle if _geom_collides(g)]
    if not solid_handle:
        found.why = "no handle: nothing named 'handle' and no geometry in front of its front panel"
        return found
    centres = {id(g): float(pts[id(g)].mean(0) @ d) for g in solid_handle}
    mid = (min(centres.values()) + max(centres.values())) / 2
    found.handle = handle
    found.grasp = [g for g in solid_handle if centres[id(g)] >= mid - 1e-6]
    return found


def _yaw_T(yaw: float, t=(0.0, 0.0, 0.0)) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    T[:3, 3] = t
    return T


def _reframe(body: ET.Element, D: np.ndarray) -> None:
    """Re-express body in the frame body * D: its children move by D^-1 so nothing moves in the world."""
    _set_T(body, _T(body) @ D)
    Dinv = np.linalg.inv(D)
    for el in body:
        if el.tag in ("body", "geom", "inertial"):
            _set_T(el, Dinv @ _T(el))
        elif el.tag == "joint":
            el.set("pos", _fmt(Dinv[:3, :3] @ _vec(el, "pos", [0, 0, 0]) + Dinv[:3, 3]))
            el.set("axis", _fmt(Dinv[:3, :3] @ _vec(el, "axis", [0, 0, 1])))


def convert(src: Path, scale: float, out_dir: Path, cid: str, family: str) -> ArticulatedCabinet:
    """Convert src into out_dir (model.xml, meshes/) and describe its drawers."""
    meshes = out_dir / "meshes"
    meshes.mkdir(parents=True, exist_ok=True)
    root = canonical(src, scale, meshes)
    model = _Model(root)
    tops = [b for b in model.world.findall("body") if any(True for _ in b.iter("joint"))]
    if len(tops) != 1:
        raise UserError(f"{src.name}: {len(tops)} articulated bodies at the top of <worldbody>",
                        "give the cabinet as one body tree (one top-level <body> holding its drawers)")
    top = tops[0]
    for other in model.world.findall("body") + model.world.findall("geom"):
        if other is not top:
            model.world.remove(other)  # static scenery is not part of the cabinet
    n_links = sum(1 for _ in top.iter("body"))
    if n_links > MAX_LINKS:
        raise UserError(f"{src.name} has {n_links} bodies; the loader's collision masks hold {MAX_LINKS}",
                        "merge fixed bodies into their parents")
    model = _Model(root)
    unusable: dict[str, str] = {}
    found: list[_DrawerFound] = []
    for body in top.iter("body"):
        for joint in body.findall("joint"):
            name = body.get("name") or f"body{len(found) + len(unusable)}"
            body.set("name", name)
            if joint.get("type") == "slide":
                f = _find_drawer(model, body, joint)
                if f.why:
                    unusable[name] = f.why
                else:
                    found.append(f)
            elif joint.get("type") in ("hinge", "ball"):
                unusable[name] = f"a {joint.get('type')} joint: a door or a lid, not a drawer"
    horizontal = [f for f in found if abs(f.open_dir[2]) < 0.3]
    for f in found:
        if f not in horizontal:
            unusable[f.body.get("name")] = "it does not open horizontally"
    if not horizontal:
        raise UserError(f"{src.name} has no usable drawer ({'; '.join(f'{k}: {v}' for k, v in unusable.items())})",
                        "a drawer is a body with a limited slide joint and a handle on its front")
    mean = np.mean([f.open_dir for f in horizontal], 0)
    yaw = math.pi - math.atan2(mean[1], mean[0])  # the drawers open towards -x, facing the robot
    for f in horizontal:
        if (_yaw_T(yaw)[:3, :3] @ f.open_dir)[0] > -0.9:
            unusable[f.body.get("name")] = "it opens on another side of the cabinet than the others"
    drawers = [f for f in horizontal if f.body.get("name") not in unusable]
    _set_T(top, _yaw_T(yaw) @ _T(top))
    solid = [g for g in top.iter("geom") if _geom_collides(g)]
    allp = np.concatenate([model.points_in(g, np.eye(4)) for g in solid])
    lo, hi = allp.min(0), allp.max(0)
    shift = np.array([-(lo[0] + hi[0]) / 2, -(lo[1] + hi[1]) / 2, -lo[2]])
    _set_T(top, _yaw_T(0.0, shift) @ _T(top))

    handle_z = {f.body.get("name"): float(np.concatenate([model.points_in(g, np.eye(4)) for g in f.grasp])
                                         .mean(0)[2]) for f in drawers}
    lift = max(0.0, REACH_Z[0] + REACH_MARGIN - min(handle_z.values())) if handle_z else 0.0
    if lift > 0:
        _set_T(top, _yaw_T(0.0, (0, 0, lift)) @ _T(top))
        plinth = ET.SubElement(top, "geom", {"name": "plinth", "type": "box", "group": str(VISUAL_GROUP),
                                             "contype": "1", "conaffinity": "1", "rgba": PLINTH_RGBA})
        size = hi - lo
        _set_T(plinth, np.linalg.inv(model.world_T(top)) @ _yaw_T(0.0, (0.0, 0.0, lift / 2)))
        plinth.set("size", _fmt([size[0] / 2, size[1] / 2, lift / 2]))

    targets = []
    for f in drawers:
        name = f.body.get("name")
        z = handle_z[name] + lift
        # The procedural drawer frame: x into the cabinet, z up, origin at the panel's inner face centre.
        W = model.world_T(f.body)
        panel_pts = model.points_in(f.panel, np.eye(4))
        centre = (panel_pts.min(0) + panel_pts.max(0)) / 2
        centre[0] = panel_pts[:, 0].max()  # the inner face (x grows into the cabinet)
        frame = np.eye(4)
        frame[:3, 3] = centre
        _reframe(f.body, np.linalg.inv(W) @ frame)
        joint = f.body.find("joint")
        sign = -1.0 if abs(_vec(joint, "range", [0, 0])[0]) > abs(_vec(joint, "range", [0, 0])[1]) else 1.0
        joint.set("axis", _fmt(sign * _vec(joint, "axis", [0, 0, 1])))
        joint.set("range", _fmt([0.0, f.travel]))
        joint.set("limited", "true")
        hb = ET.SubElement(f.body, "body", {"name": f"{name}_handle", "pos": "0 0 0", "quat": "1 0 0 0"})
        drawn = any(not _geom_collides(g) for g in f.handle)
        for g in f.handle:
            T = np.linalg.inv(frame) @ model.world_T(g)
            model.parent[g].remove(g)
            _set_T(g, T)
            if not drawn:  # the handle is part of the drawer's mesh: draw its collision shape for the masks
                g.set("group", str(VISUAL_GROUP))
                g.set("rgba", _fmt([*_vec(g, "rgba", [0.6, 0.6, 0.6, 1])[:3], 1.0]))
            hb.append(g)
        model = _Model(root)
        grasp = np.concatenate([model.points_in(g, frame) for g in f.grasp])
        g_lo, g_hi = grasp.min(0), grasp.max(0)
        half = (g_hi - g_lo) / 2
        flat_axis = 2 if half[2] < half[1] else 1
        width = 2 * half[flat_axis]
        why = ""
        if f.travel < MIN_TRAVEL:
            why = f"travel {f.travel:.3f} m < {MIN_TRAVEL} m"
        elif not MIN_GRASP <= width <= MAX_GRASP_WIDTH:
            why = f"its handle is {width * 100:.1f} cm where the fingers close (0.8-7.5 cm)"
        elif not REACH_Z[0] <= z <= REACH_Z[1]:
            why = f"its handle is {z:.2f} m high, outside the robot's reach {REACH_Z}"
        if why:
            unusable[name] = why
            continue
        targets.append(Target(link=name, handle_link=f"{name}_handle", grasp_center=((g_lo + g_hi) / 2).tolist(),
                              grasp_half=half.tolist(), fwd=[1.0, 0.0, 0.0],
                              flat=[0.0, 0.0, 1.0] if flat_axis == 2 else [0.0, 1.0, 0.0], q_lower=0.0,
                              travel=float(f.travel), family=family))
    if not targets:
        raise UserError(f"{src.name} has no usable drawer ({'; '.join(f'{k}: {v}' for k, v in unusable.items())})",
                        "try another cabinets.scale, or another cabinet")
    model = _Model(root)
    final = np.concatenate([model.points_in(g, np.eye(4)) for g in top.iter("geom") if _geom_collides(g)])
    ext = final.max(0) - final.min(0)
    ET.indent(root)
    (out_dir / "model.xml").write_text(ET.tostring(root, encoding="unicode"))
    return ArticulatedCabinet(id=cid, source=str(src), model=str(out_dir / "model.xml"), target_list=targets,
                              unusable=unusable, size=[float(ext[1]), float(ext[0]), float(ext[2])], lift=lift)


# ---- the cache ------------------------------------------------------------------------------------------------
def cache_root() -> Path:
    from decoup import cache

    return cache.root() / "mjcf"


def _key(src: Path, scale: float) -> str:
    """The file's text with its includes, the scale, the converter, and the size and modification time of every
    file it names (meshes, textures): an edited mesh is converted again, an unchanged cabinet is not."""
    root = ET.parse(src).getroot()
    _inline_includes(root, src.parent)
    comp = _compiler(root, src.parent)
    named = []
    for el in root.iter():
        name = el.get("file") or el.get("filename")
        if name:
            path = urdf_mjcf.find_file(name, (comp.meshdir, comp.texturedir, src.parent, *src.parent.parents))
            st = path.stat() if path is not None else None
            named.append(f"{name}:{st.st_size}:{st.st_mtime_ns}" if st else f"{name}:missing")
    text = ET.tostring(root) + f"|{scale:.6g}|{CONVERTER_VERSION}|{src.resolve()}|{'|'.join(named)}".encode()
    return hashlib.sha256(text).hexdigest()[:20]


def load(src: Path, scale: float, cid: str, family: str) -> ArticulatedCabinet:
    """The converted cabinet, from the cache when it is there (a whole folder, renamed into place)."""
    if not src.is_file():
        raise UserError(f"cabinet file {src} not found", "pass cabinets.root=<an MJCF .xml, a .urdf or a folder>")
    try:
        key = _key(src, scale)
    except ET.ParseError as exc:
        raise UserError(f"{src} is not valid XML ({exc})", "check the MJCF file") from None
    folder = cache_root() / key
    info = folder / "cabinet.json"
    if info.is_file():
        return ArticulatedCabinet.from_dict({**json.loads(info.read_text()), "id": cid})
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{key}-", dir=folder.parent))
    try:
        cab = convert(src, scale, tmp, cid, family)
        cab.model = str(folder / "model.xml")
        (tmp / "model.xml").write_text((tmp / "model.xml").read_text().replace(str(tmp), str(folder)))
        (tmp / "cabinet.json").write_text(json.dumps(cab.to_dict(), indent=1))
        try:
            os.rename(tmp, folder)
        except OSError:  # another process converted it first
            if not info.is_file():
                raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return cab


ROOT_TAGS = {"mjcf": "mujoco", "urdf": "robot"}


def _require_format(path: Path, source: str) -> None:
    """The file is what cabinets.source says (an MJCF file read as URDF loads nothing, or the wrong joints)."""
    import xml.etree.ElementTree as ET

    try:
        tag = next(ET.iterparse(path, events=("start",)))[1].tag
    except (ET.ParseError, StopIteration, OSError) as exc:
        raise UserError(f"cabinets.root={path} is not valid XML ({exc})",
                        "point it at an MJCF (.xml) or URDF (.urdf) file") from None
    other = next((s for s, t in ROOT_TAGS.items() if t == tag and s != source), None)
    if other is not None:
        raise UserError(f"cabinets.root={path} holds {other.upper()} (<{tag}>), not {source.upper()}",
                        f"pass cabinets.source={other}")
    if tag != ROOT_TAGS[source]:
        raise UserError(f"cabinets.root={path} is not {source.upper()} (its root element is <{tag}>, not "
                        f"<{ROOT_TAGS[source]}>)", "point it at a cabinet file of that format")


def select(cab_cfg) -> list[ArticulatedCabinet]:
    """`cabinets.source=mjcf|urdf cabinets.root=PATH`, at `cabinets.scale` (1 when unset)."""
    scale = cab_cfg.scale if cab_cfg.scale is not None else 1.0
    return select_files(Path(cab_cfg.root).expanduser(), scale, list(cab_cfg.ids), cab_cfg.source)


def select_files(root: Path, scale: float, ids: list[str], source: str = "mjcf") -> list[ArticulatedCabinet]:
    """`cabinets.source=mjcf|urdf`: one file, or every .xml (.urdf) of a folder; ids are the file stems."""
    from decoup.sources import SOURCES

    suffix = SOURCES[source].suffix
    files = [root] if root.is_file() else sorted(root.glob(f"*{suffix}")) if root.is_dir() else []
    if not files:
        raise UserError(f"cabinets.root={root} holds no {source.upper()} file",
                        f"point it at a {suffix} file or a folder of them")
    for f in files if root.is_file() else ():
        _require_format(f, source)
    by_id = {f.stem: f for f in files}
    unknown = [i for i in ids if i not in by_id]
    if unknown:
        raise UserError(f"unknown cabinet id '{unknown[0]}' under {root}", f"use one of {', '.join(by_id)}")
    return [load(by_id[i], scale, i, source) for i in (ids or list(by_id))]
