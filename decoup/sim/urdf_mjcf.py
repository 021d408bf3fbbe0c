"""A URDF articulated object as the MJCF tree `decoup/sim/articulated.py` converts (`cabinets.source=urdf`).

URDF and MJCF describe the same thing with different frames, so a cabinet in either goes through one converter:

- each link becomes a body nested in its parent's, at its joint's origin (URDF's rpy are rotations about fixed
  axes, x then y then z); a link on a fixed joint becomes a jointless body, which moves with its parent;
- prismatic joints become slides, revolute ones hinges (continuous: unlimited), with their limits in metres and
  radians; floating and planar joints are refused;
- every `<visual>` becomes a geom that does not collide, every `<collision>` one that does (boxes, cylinders,
  spheres and meshes; a URDF box's size is its full extent, MJCF's its half);
- geoms are named after their link, so a link called "handle" marks its geometry as the drawer's handle;
- mesh paths (`package://<package>/...` or relative) resolve against the URDF's folder and its parents.

Inertials are left out: the simulator's loader gives every geom a density.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from decoup.errors import UserError


def _fmt(v) -> str:
    return " ".join(f"{float(x):.6g}" for x in np.atleast_1d(v))


def _floats(el, key: str, default) -> np.ndarray:
    text = None if el is None else el.get(key)
    return np.array([float(x) for x in text.split()]) if text else np.array(default, dtype=float)


def _place(el: ET.Element, origin) -> None:
    """pos and quat (wxyz) of a URDF <origin>."""
    from transforms3d import euler

    el.set("pos", _fmt(_floats(origin, "xyz", [0, 0, 0])))
    el.set("quat", _fmt(euler.euler2quat(*_floats(origin, "rpy", [0, 0, 0]), axes="sxyz")))


def find_file(filename: str, folders) -> Path | None:
    """A file a model names, in the first of the folders that has it, or None; package://<package>/<path> is read as
    <path> (robot descriptions ship their package's folder beside the file, not a ROS workspace)."""
    rel = filename.split("://", 1)[1].split("/", 1)[-1] if "://" in filename else filename
    return next(((f / rel).resolve() for f in folders if (f / rel).is_file()), None)


def _mesh_file(filename: str, base: Path) -> Path:
    path = find_file(filename, (base, *base.parents))
    if path is None:
        raise UserError(f"mesh {filename} (named in a URDF under {base}) not found", "check the URDF's mesh paths")
    return path


class _Writer:
    def __init__(self, root: ET.Element, base: Path):
        self.base = base
        self.asset = ET.Element("asset")
        self.meshes: dict[tuple[str, str], str] = {}
        self.colors = {m.get("name"): m.find("color") for m in root.findall("material")}

    def geoms(self, body: ET.Element, link: ET.Element) -> None:
        name = link.get("name", "link")
        for tag in ("visual", "collision"):
            for i, part in enumerate(link.findall(tag)):
                geom = ET.SubElement(body, "geom", name=f"{name}_{tag}{i}")
                _place(geom, part.find("origin"))
                self.shape(geom, part.find("geometry"), name)
                if tag == "visual":
                    geom.set("contype", "0")
                    geom.set("conaffinity", "0")
                    self.color(geom, part.find("material"))

    def shape(self, geom: ET.Element, geometry, link: str) -> None:
        shape = next(iter(geometry), None) if geometry is not None else None
        if shape is None:
            raise UserError(f"URDF link {link}: a visual or collision without geometry", "give it a <geometry>")
        if shape.tag == "box":
            geom.set("type", "box")
            geom.set("size", _fmt(_floats(shape, "size", [0.1, 0.1, 0.1]) / 2))
        elif shape.tag == "cylinder":
            geom.set("type", "cylinder")
            geom.set("size", _fmt([float(shape.get("radius", 0.01)), float(shape.get("length", 0.01)) / 2]))
        elif shape.tag == "sphere":
            geom.set("type", "sphere")
            geom.set("size", _fmt(float(shape.get("radius", 0.01))))
        elif shape.tag == "mesh":
            path = _mesh_file(shape.get("filename", ""), self.base)
            scale = _fmt(_floats(shape, "scale", [1, 1, 1]))
            key = (str(path), scale)
            if key not in self.meshes:
                self.meshes[key] = f"{path.stem}_{len(self.meshes)}"
                ET.SubElement(self.asset, "mesh", name=self.meshes[key], file=str(path), scale=scale)
            geom.set("type", "mesh")
            geom.set("mesh", self.meshes[key])
        else:
            raise UserError(f"URDF link {link}: geometry <{shape.tag}> is not supported",
                            "use box, cylinder, sphere or mesh")

    def color(self, geom: ET.Element, material) -> None:
        if material is None:
            return
        color = material.find("color")
        if color is None:
            color = self.colors.get(material.get("name"))
        if color is not None and color.get("rgba"):
            geom.set("rgba", color.get("rgba"))


def to_mjcf(root: ET.Element, base: Path) -> ET.Element:
    """The MJCF tree (a <mujoco> element) of a URDF tree whose files lie under `base`."""
    links = {ln.get("name"): ln for ln in root.findall("link")}
    children: dict[str, list[ET.Element]] = {}
    for j in root.findall("joint"):
        parent, child = j.find("parent"), j.find("child")
        if parent is None or child is None or child.get("link") not in links:
            raise UserError(f"URDF joint {j.get('name')} lacks a parent or a child link", "fix the URDF")
        children.setdefault(parent.get("link"), []).append(j)
    has_parent = {j.find("child").get("link") for js in children.values() for j in js}
    roots = [name for name in links if name not in has_parent]
    if len(roots) != 1:
        raise UserError(f"the URDF has {len(roots)} root links ({', '.join(roots) or 'a cycle'})",
                        "give it one tree of links")
    out = ET.Element("mujoco", model=root.get("name", "urdf"))
    ET.SubElement(out, "compiler", angle="radian")
    writer = _Writer(root, base)
    out.append(writer.asset)
    world = ET.SubElement(out, "worldbody")

    def body(parent: ET.Element, name: str, joint: ET.Element | None) -> None:
        el = ET.SubElement(parent, "body", name=name)
        _place(el, None if joint is None else joint.find("origin"))
        kind = "fixed" if joint is None else joint.get("type", "fixed")
        if kind in ("prismatic", "revolute", "continuous"):
            j = ET.SubElement(el, "joint", name=joint.get("name", f"{name}_joint"),
                              type="slide" if kind == "prismatic" else "hinge",
                              axis=_fmt(_floats(joint.find("axis"), "xyz", [1, 0, 0])))
            limit = joint.find("limit")
            if kind != "continuous" and limit is not None:
                j.set("range", _fmt([float(limit.get("lower", 0)), float(limit.get("upper", 0))]))
        elif kind != "fixed":
            raise UserError(f"URDF joint {joint.get('name')} is {kind}", "cabinets have fixed, prismatic and "
                                                                          "revolute joints only")
        writer.geoms(el, links[name])
        for j in children.get(name, []):
            body(el, j.find("child").get("link"), j)

    body(world, roots[0], None)
    return out
