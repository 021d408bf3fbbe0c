"""Writes a small MJCF cabinet that exercises every conversion `decoup/sim/articulated.py` makes.

- no `<compiler>` tag, so angles are MuJoCo's default degrees (a hinge range of 90, an euler of 90);
- `<include>` at the top (the assets) and inside a body (a door);
- default classes, one of them set as `childclass` on a wrapper body that holds only the cabinet body;
- a `.obj` visual mesh (a drawer front) and a MuJoCo binary `.msh` visual (the cabinet's back);
- visuals with `contype="0" conaffinity="0"`, and a handle with `contype="0" conaffinity="1"` (it collides);
- two drawers opening along +y in the file's frame (the cabinet is turned 90 degrees about z, so they open
  towards -x in the world): the bottom one with a geom named "handle" (a horizontal bar), the top one with an
  unnamed vertical bar standing in front of its panel; and a hinged door, which is not a drawer.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

TRAVEL = 0.16  # each drawer's slide range in the file
BAR_HALF = (0.08, 0.01, 0.008)  # the handles' half sizes before rotation

MAIN = """<mujoco model="fixture_cabinet">
  <include file="parts/assets.xml"/>
  <default>
    <geom density="400"/>
    <default class="panel"><geom type="box" rgba="0.6 0.5 0.4 1"/></default>
    <default class="visual"><geom contype="0" conaffinity="0" group="2"/></default>
  </default>
  <worldbody>
    <body name="wrapper" childclass="panel">
      <body name="cabinet" pos="0 0 0.05" euler="0 0 90">
        <geom size="0.25 0.01 0.3" pos="0 -0.19 0.3"/>
        <geom class="visual" type="mesh" mesh="back" pos="0 -0.19 0.3"/>
        <geom size="0.01 0.2 0.3" pos="-0.24 0 0.3"/>
        <geom size="0.01 0.2 0.3" pos="0.24 0 0.3"/>
        <geom size="0.25 0.2 0.01" pos="0 0 0.01"/>
        <geom size="0.25 0.2 0.01" pos="0 0 0.3"/>
        <geom size="0.25 0.2 0.01" pos="0 0 0.59"/>
        <body name="bottom_drawer" pos="0 0.2 0.155">
          <joint name="bottom_slide" type="slide" axis="0 1 0" range="0 0.16"/>
          <geom size="0.22 0.01 0.13" pos="0 0.01 0"/>
          <geom class="visual" type="mesh" mesh="front" pos="0 0.01 0"/>
          <geom size="0.22 0.17 0.005" pos="0 -0.17 -0.12"/>
          <geom size="0.22 0.005 0.08" pos="0 -0.34 -0.05"/>
          <geom name="bottom_handle" size="0.08 0.01 0.008" pos="0 0.05 0"/>
          <geom size="0.006 0.01 0.006" pos="-0.07 0.03 0"/>
          <geom size="0.006 0.01 0.006" pos="0.07 0.03 0"/>
        </body>
        <body name="top_drawer" pos="0 0.2 0.445">
          <joint name="top_slide" type="slide" axis="0 1 0" range="0 0.16"/>
          <geom size="0.22 0.01 0.13" pos="0 0.01 0"/>
          <geom size="0.22 0.17 0.005" pos="0 -0.17 -0.12"/>
          <geom size="0.22 0.005 0.08" pos="0 -0.34 -0.05"/>
          <geom size="0.08 0.01 0.008" pos="0 0.05 0" euler="0 90 0" contype="0" conaffinity="1"/>
          <geom size="0.006 0.01 0.006" pos="0 0.03 0.07"/>
          <geom size="0.006 0.01 0.006" pos="0 0.03 -0.07"/>
        </body>
        <include file="parts/door.xml"/>
      </body>
    </body>
  </worldbody>
</mujoco>
"""

ASSETS = """<mujoco>
  <asset>
    <mesh name="front" file="meshes/front.obj"/>
    <mesh name="back" file="meshes/back.msh"/>
  </asset>
</mujoco>
"""

DOOR = """<mujoco>
  <body name="side_door" pos="0.26 0.2 0.3">
    <joint name="door_hinge" type="hinge" axis="0 0 1" range="0 90"/>
    <geom size="0.005 0.2 0.28" pos="0 -0.2 0"/>
  </body>
</mujoco>
"""


def _box(half) -> tuple[np.ndarray, np.ndarray]:
    v = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=np.float32) * half
    f = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1], [2, 3, 7], [2, 7, 6],
                  [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]], dtype=np.int32)
    return v, f


def write_msh(path: Path, half) -> None:
    """MuJoCo's legacy binary mesh: counts (nv, nn, nt, nf), then vertices, normals, texcoords, faces."""
    v, f = _box(np.asarray(half, dtype=np.float32))
    n = v / np.linalg.norm(v, axis=1, keepdims=True)
    t = np.zeros((len(v), 2), dtype=np.float32)
    path.write_bytes(np.array([len(v), len(n), len(t), len(f)], dtype=np.int32).tobytes() + v.tobytes()
                     + n.astype(np.float32).tobytes() + t.tobytes() + f.tobytes())


def write(folder: Path) -> Path:
    """The fixture under folder; returns the main file."""
    (folder / "meshes").mkdir(parents=True, exist_ok=True)
    v, f = _box(np.array([0.22, 0.01, 0.13]))
    (folder / "meshes" / "front.obj").write_text(
        "".join(f"v {a} {b} {c}\n" for a, b, c in v) + "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in f))
    write_msh(folder / "meshes" / "back.msh", (0.25, 0.01, 0.3))
    (folder / "parts").mkdir(exist_ok=True)
    (folder / "parts" / "assets.xml").write_text(ASSETS)
    (folder / "parts" / "door.xml").write_text(DOOR)
    main = folder / "fixture_cabinet.xml"
    main.write_text(MAIN)
    return main
