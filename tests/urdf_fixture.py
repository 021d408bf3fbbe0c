"""Writes the MJCF fixture's cabinet (tests/mjcf_fixture.py) as a URDF, so that the URDF source is held to the
same expectations: the body turned 90 degrees about z on a fixed joint, two drawers sliding along +y in the
file's frame, the bottom one's handle a link of its own named "handle" (a fixed child), the top one's an unnamed
vertical bar (a box turned by rpy), a visual mesh found through a `package://` path, and a hinged door.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tests.mjcf_fixture import BAR_HALF, TRAVEL, _box

__all__ = ["BAR_HALF", "TRAVEL", "write"]


def _origin(xyz=(0, 0, 0), rpy=(0, 0, 0)) -> str:
    return f'<origin xyz="{" ".join(map(str, xyz))}" rpy="{" ".join(map(str, rpy))}"/>'


def _collision(half, xyz=(0, 0, 0), rpy=(0, 0, 0)) -> str:
    size = " ".join(str(2 * h) for h in half)
    return f'<collision>{_origin(xyz, rpy)}<geometry><box size="{size}"/></geometry></collision>'


def _link(name: str, *parts: str) -> str:
    return f'<link name="{name}">{"".join(parts)}</link>'


def _joint(name: str, kind: str, parent: str, child: str, xyz, extra: str = "", rpy=(0, 0, 0)) -> str:
    return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
            f"{_origin(xyz, rpy)}{extra}</joint>")


def _drawer_parts() -> list[str]:
    return [_collision((0.22, 0.01, 0.13), (0, 0.01, 0)), _collision((0.22, 0.17, 0.005), (0, -0.17, -0.12)),
            _collision((0.22, 0.005, 0.08), (0, -0.34, -0.05))]


def urdf_text() -> str:
    slide = f'<axis xyz="0 1 0"/><limit lower="0" upper="{TRAVEL}" effort="100" velocity="1"/>'
    front_visual = ('<visual><origin xyz="0 0.01 0"/><geometry><mesh filename="package://fixture/meshes/front.obj"/>'
                    '</geometry><material name="wood"/></visual>')
    body = [_collision((0.25, 0.01, 0.3), (0, -0.19, 0.3)), _collision((0.01, 0.2, 0.3), (-0.24, 0, 0.3)),
            _collision((0.01, 0.2, 0.3), (0.24, 0, 0.3)), _collision((0.25, 0.2, 0.01), (0, 0, 0.01)),
            _collision((0.25, 0.2, 0.01), (0, 0, 0.3)), _collision((0.25, 0.2, 0.01), (0, 0, 0.59))]
    bottom_handle = [_collision(BAR_HALF), _collision((0.006, 0.01, 0.006), (-0.07, -0.02, 0)),
                     _collision((0.006, 0.01, 0.006), (0.07, -0.02, 0))]
    top = _drawer_parts() + [_collision(BAR_HALF, (0, 0.05, 0), (0, np.pi / 2, 0)),
                             _collision((0.006, 0.01, 0.006), (0, 0.03, 0.07)),
                             _collision((0.006, 0.01, 0.006), (0, 0.03, -0.07))]
    return "\n".join([
        '<robot name="fixture_urdf_cabinet">',
        '<material name="wood"><color rgba="0.6 0.5 0.4 1"/></material>',
        _link("base"),
        _link("cabinet", *body),
        _joint("base_to_cabinet", "fixed", "base", "cabinet", (0, 0, 0.05), rpy=(0, 0, np.pi / 2)),
        _link("bottom_drawer", *_drawer_parts(), front_visual),
        _joint("bottom_slide", "prismatic", "cabinet", "bottom_drawer", (0, 0.2, 0.155), slide),
        _link("bottom_handle", *bottom_handle),
        _joint("bottom_handle_fixed", "fixed", "bottom_drawer", "bottom_handle", (0, 0.05, 0)),
        _link("top_drawer", *top),
        _joint("top_slide", "prismatic", "cabinet", "top_drawer", (0, 0.2, 0.445), slide),
        _link("side_door", _collision((0.005, 0.2, 0.28), (0, -0.2, 0))),
        _joint("door_hinge", "revolute", "cabinet", "side_door", (0.26, 0.2, 0.3),
               '<axis xyz="0 0 1"/><limit lower="0" upper="1.5708" effort="10" velocity="1"/>'),
        "</robot>"])


def write(folder: Path) -> Path:
    """The fixture under folder (its mesh in a package folder beside it); returns the .urdf file."""
    (folder / "meshes").mkdir(parents=True, exist_ok=True)
    v, f = _box(np.array([0.22, 0.01, 0.13]))
    (folder / "meshes" / "front.obj").write_text(
        "".join(f"v {a} {b} {c}\n" for a, b, c in v) + "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in f))
    main = folder / "fixture_urdf_cabinet.urdf"
    main.write_text(urdf_text())
    return main
