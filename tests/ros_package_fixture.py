"""A small ROS description package written by the tests, as a user's robot arrives: package.xml, urdf/<name>.urdf
naming its meshes by `package://`, meshes/visual and meshes/collision with STL files generated here.

The arm's kinematics (links, joints, limits, inertia) are ManiSkill's xArm7, so that it reaches the floating
gripper's start as the shipped xarm7_mobile does; its meshes are small boxes at each link's origin, inside the real
links' shells, so that they add no contact the real arm would not have. `robot_file` grafts it onto the mobile
Panda's base with the Panda hand on its flange, the way conf/robot/xarm7_mobile.yaml grafts the xArm7, and leaves
out the rest pose, as a new robot's file does.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import yaml

from decoup import paths
from decoup.sim import robots

PACKAGE = "ros_arm_description"
XARM7 = "robots/xarm7/xarm7.urdf"  # under mani_skill's assets
BOX = 0.04  # metres, each mesh's edge


def box_triangles(size: float) -> np.ndarray:
    """[12, 3, 3]: a cube of edge `size` centred on the origin, two triangles per face, wound outwards."""
    h = size / 2
    corners = np.array([[x, y, z] for x in (-h, h) for y in (-h, h) for z in (-h, h)])
    faces = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    return np.array([corners[list(t)] for a, b, c, d in faces for t in ((a, b, c), (a, c, d))])


def write_stl(path: Path, triangles: np.ndarray, binary: bool = True) -> Path:
    """An STL file: binary (an 80-byte header, a count, 50 bytes a triangle) or ASCII."""
    path.parent.mkdir(parents=True, exist_ok=True)
    normals = np.cross(triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    if binary:
        rec = np.zeros(len(triangles), dtype=[("n", "<f4", 3), ("v", "<f4", (3, 3)), ("attr", "<u2")])
        rec["n"], rec["v"] = normals, triangles
        path.write_bytes(b"decoup test mesh".ljust(80, b" ") + np.uint32(len(rec)).tobytes() + rec.tobytes())
    else:
        lines = ["solid box"]
        for n, tri in zip(normals, triangles):
            lines += [f"  facet normal {n[0]:e} {n[1]:e} {n[2]:e}", "    outer loop",
                      *(f"      vertex {v[0]:e} {v[1]:e} {v[2]:e}" for v in tri), "    endloop", "  endfacet"]
        path.write_text("\n".join([*lines, "endsolid box", ""]))
    return path


def write_package(root: Path, folder: str = PACKAGE, package: str = PACKAGE) -> Path:
    """The package in root/<folder> (its package.xml names it `package`); the path of its URDF. Each link has a
    visual mesh (ASCII STL) and a collision mesh (binary STL), named package://<package>/meshes/...."""
    pkg = root / folder
    (pkg / "urdf").mkdir(parents=True)
    (pkg / "package.xml").write_text(
        f'<?xml version="1.0"?>\n<package format="3">\n  <name>{package}</name>\n  <version>0.1.0</version>\n'
        '  <description>A test arm</description>\n  <maintainer email="test@example.com">test</maintainer>\n'
        '  <license>BSD</license>\n  <buildtool_depend>ament_cmake</buildtool_depend>\n</package>\n')
    tree = ET.parse(robots.assets_dir() / XARM7)
    box = box_triangles(BOX)
    for link in tree.getroot().findall("link"):
        for tag, binary in (("visual", False), ("collision", True)):
            for el in link.findall(tag):
                rel = f"meshes/{tag}/{link.get('name')}.stl"
                write_stl(pkg / rel, box, binary=binary)
                el.find("geometry/mesh").set("filename", f"package://{package}/{rel}")
    urdf = pkg / "urdf" / "ros_arm.urdf"
    tree.write(urdf, encoding="unicode")
    return urdf


def robot_file(conf: Path, name: str, arm_urdf: Path, **model) -> Path:
    """conf/robot/<name>.yaml: conf/robot/xarm7_mobile.yaml's robot with the arm of `arm_urdf` grafted instead of
    the xArm7, no rest pose, and the model keys given (e.g. package_dirs)."""
    data = yaml.safe_load((paths.PACKAGE_CONF / "robot" / "xarm7_mobile.yaml").read_text())
    data["name"] = name
    data["model"]["graft"]["arm"] = str(arm_urdf)
    del data["model"]["rest"]
    data["model"].update(model)
    out = conf / "robot" / f"{name}.yaml"
    out.write_text(yaml.safe_dump(data, sort_keys=False))
    return out


def add_rest(path: Path, rest: dict[str, float]) -> None:
    """The robot file with `rest` as its model.rest."""
    data = yaml.safe_load(path.read_text())
    data["model"]["rest"] = rest
    path.write_text(yaml.safe_dump(data, sort_keys=False))
