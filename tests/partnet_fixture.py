"""Writes a tiny PartNet-Mobility folder in the dataset's exact layout: dataset/<id>/mobility.urdf with OBJ meshes
under textured_objs/, a fixed body and one prismatic drawer whose front carries a visual named handle.

The URDF uses PartNet's conventions: a 'base' root, links connected by joints with rotated origins (the dataset
is y-up), meshes referenced relative to the URDF.
"""

from __future__ import annotations

from pathlib import Path

import trimesh

URDF = """<?xml version="1.0" ?>
<robot name="partnet_{cid}">
  <link name="base"/>
  <link name="link_0">
    <visual name="body-1"><origin xyz="0 0 0"/><geometry><mesh filename="textured_objs/body.obj"/></geometry></visual>
    <collision><origin xyz="0 0 0"/><geometry><mesh filename="textured_objs/body.obj"/></geometry></collision>
  </link>
  <joint name="joint_0" type="fixed">
    <origin rpy="1.5707963 0 -1.5707963" xyz="0 0 0"/>
    <child link="link_0"/><parent link="base"/>
  </joint>
  <link name="link_1">
    <visual name="drawer_front-2"><origin xyz="0 0 0"/><geometry><mesh filename="textured_objs/front.obj"/>\
</geometry></visual>
    <visual name="handle-3"><origin xyz="0 0 0"/><geometry><mesh filename="textured_objs/handle.obj"/>\
</geometry></visual>
    <collision><origin xyz="0 0 0"/><geometry><mesh filename="textured_objs/front.obj"/></geometry></collision>
    <collision><origin xyz="0 0 0"/><geometry><mesh filename="textured_objs/handle.obj"/></geometry></collision>
  </link>
  <joint name="joint_1" type="prismatic">
    <origin rpy="0 0 0" xyz="0 0 0"/>
    <axis xyz="0 0 1"/>
    <child link="link_1"/><parent link="link_0"/>
    <limit lower="0" upper="{travel}"/>
  </joint>
</robot>
"""


def write_fixture(root: Path, ids: list[str], travel: float = 0.4) -> Path:
    """Meshes in PartNet's y-up link frame: the front faces +z there, which the base joint turns to world -x."""
    for cid in ids:
        d = root / "dataset" / cid
        (d / "textured_objs").mkdir(parents=True, exist_ok=True)
        # body: 0.8 wide (x), 0.8 tall (y), 0.5 deep (z, back at -z); a closed box for simplicity
        trimesh.creation.box(extents=[0.8, 0.8, 0.5], transform=trimesh.transformations.translation_matrix(
            [0, 0.4, -0.25])).export(d / "textured_objs" / "body.obj")
        trimesh.creation.box(extents=[0.7, 0.3, 0.02], transform=trimesh.transformations.translation_matrix(
            [0, 0.5, 0.01])).export(d / "textured_objs" / "front.obj")
        trimesh.creation.box(extents=[0.2, 0.015, 0.02], transform=trimesh.transformations.translation_matrix(
            [0, 0.5, 0.05])).export(d / "textured_objs" / "handle.obj")
        trimesh.creation.box(extents=[0.01, 0.01, 0.03], transform=trimesh.transformations.translation_matrix(
            [0.08, 0.5, 0.03])).export(d / "textured_objs" / "handle_post.obj")
        (d / "mobility.urdf").write_text(URDF.format(cid=cid, travel=travel))
    return root
