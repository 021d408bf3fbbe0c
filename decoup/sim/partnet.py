"""PartNet-Mobility cabinets, for users who have ManiSkill's `partnet_mobility` files (`cabinets.source=partnet
cabinets.root=PATH`): `PATH/dataset/<id>/mobility*.urdf` for the 25 ids of ManiSkill's
`assets/partnet_mobility/meta/info_cabinet_drawer_train.json` (scale from the same file).

Targets are the prismatic links with a visual whose name contains "handle" (ManiSkill1's rule); the grasp box is
the axis-aligned box of those visuals in the link frame. The handle is part of the drawer link here, so the
handle mask of a point cloud is the drawer's.
"""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from decoup.errors import UserError
from decoup.sim.cabinets import Target

INFO_JSON = "partnet_mobility/meta/info_cabinet_drawer_train.json"
N_TRAIN = 15


def info_path() -> Path:
    from mani_skill import PACKAGE_ASSET_DIR

    return Path(PACKAGE_ASSET_DIR) / INFO_JSON


def _origin(el) -> np.ndarray:
    """4x4 transform of a URDF <origin> child of el (identity when absent)."""
    from transforms3d.euler import euler2mat

    T = np.eye(4)
    o = el.find("origin") if el is not None else None
    if o is not None:
        T[:3, 3] = [float(x) for x in o.get("xyz", "0 0 0").split()]
        r, p, y = (float(x) for x in o.get("rpy", "0 0 0").split())
        T[:3, :3] = euler2mat(r, p, y, "sxyz")
    return T


def _mesh_vertices(urdf_dir: Path, visual) -> np.ndarray:
    import trimesh

    mesh_el = visual.find("geometry/mesh")
    if mesh_el is None:
        box = visual.find("geometry/box")
        if box is None:
            return np.zeros((0, 3))
        half = np.array([float(x) for x in box.get("size").split()]) / 2
        v = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half
    else:
        path = urdf_dir / mesh_el.get("filename")
        if not path.is_file():
            raise UserError(f"PartNet-Mobility mesh missing: {path}", "check the dataset folder is complete")
        loaded = trimesh.load(path, force="mesh", process=False)
        v = np.asarray(loaded.vertices) * np.array([float(x) for x in mesh_el.get("scale", "1 1 1").split()])
    T = _origin(visual)
    return v @ T[:3, :3].T + T[:3, 3]


@dataclass
class _Drawer:
    travel: float
    handle: object


@dataclass
class _Handle:
    family: str = "partnet"


@dataclass
class PartnetCabinet:
    id: str
    urdf: Path
    scale: float
    target_list: list[Target] = field(default_factory=list)
    z_offset: float = 0.0  # lifts the cabinet so that its lowest point touches the floor

    @property
    def drawers(self) -> list[_Drawer]:
        return [_Drawer(t.travel, _Handle()) for t in self.target_list]

    @property
    def handle_families(self) -> list[str]:
        return ["partnet"]

    def targets(self) -> list[Target]:
        return self.target_list

    def build(self, scene, name: str, scene_idxs=None):
        import sapien

        loader = scene.create_urdf_loader()
        loader.fix_root_link = True
        loader.scale = self.scale
        loader.load_multiple_collisions_from_file = True
        builder = loader.parse(str(self.urdf))["articulation_builders"][0]
        if scene_idxs is not None:
            builder.set_scene_idxs(scene_idxs)
        builder.initial_pose = sapien.Pose(p=[0, 0, self.z_offset])
        return builder.build(name=name)


def parse(cid: str, urdf: Path, scale: float) -> PartnetCabinet:
    """Read the URDF: forward kinematics at zero joints, handle boxes, prismatic targets."""
    root = ET.parse(urdf).getroot()
    links = {ln.get("name"): ln for ln in root.findall("link")}
    joints = root.findall("joint")
    parent_of = {j.find("child").get("link"): j for j in joints}
    world: dict[str, np.ndarray] = {}

    def pose(link: str) -> np.ndarray:
        if link not in world:
            j = parent_of.get(link)
            world[link] = np.eye(4) if j is None else pose(j.find("parent").get("link")) @ _origin(j)
        return world[link]

    z_min = np.inf
    for name, ln in links.items():
        for vis in ln.findall("visual"):
            v = _mesh_vertices(urdf.parent, vis)
            if len(v):
                z_min = min(z_min, float((v @ pose(name)[:3, :3].T + pose(name)[:3, 3])[:, 2].min()) * scale)
    targets = []
    for j in joints:
        if j.get("type") != "prismatic":
            continue
        child = j.find("child").get("link")
        handles = [vis for vis in links[child].findall("visual") if "handle" in (vis.get("name") or "")]
        if not handles:
            continue
        v = np.concatenate([_mesh_vertices(urdf.parent, vis) for vis in handles]) * scale
        lo, hi = v.min(0), v.max(0)
        limit = j.find("limit")
        q_lo, q_hi = float(limit.get("lower", 0)) * scale, float(limit.get("upper", 0)) * scale
        R = pose(child)[:3, :3]
        axis_el = j.find("axis")  # in the joint frame, which is the child link's frame
        axis_link = np.array([float(x) for x in (axis_el.get("xyz") if axis_el is not None else "1 0 0").split()])
        axis_world = R @ axis_link
        # Approach against the opening direction; fingers close across the handle's thin world dimension.
        ext_world = np.abs(R @ (hi - lo))
        flat_world = np.array([0.0, 0.0, 1.0]) if ext_world[1] > ext_world[2] else np.array([0.0, 1.0, 0.0])
        sign = 1.0 if q_hi > q_lo else -1.0
        targets.append(Target(link=child, handle_link=None, grasp_center=((lo + hi) / 2).tolist(),
                              grasp_half=((hi - lo) / 2).tolist(), fwd=(R.T @ (-sign * axis_world)).tolist(),
                              flat=(R.T @ flat_world).tolist(), q_lower=q_lo, travel=abs(q_hi - q_lo),
                              family="partnet"))
    if not targets:
        raise UserError(f"PartNet-Mobility cabinet {cid} has no prismatic link with a 'handle' visual ({urdf})",
                        "pick another id with cabinets.ids=[...]")
    return PartnetCabinet(id=cid, urdf=urdf, scale=scale, target_list=targets,
                          z_offset=0.0 if not np.isfinite(z_min) else -z_min)


def find_urdf(root: Path, cid: str) -> Path:
    folder = root / "dataset" / cid
    found = sorted(folder.glob("mobility*.urdf"))
    if not found:
        raise UserError(f"PartNet-Mobility cabinet {cid} not found: no {folder}/mobility*.urdf",
                        "set cabinets.root to the folder that holds dataset/<id>/ (ManiSkill's partnet_mobility)")
    return found[0]


def sides(cab_cfg) -> dict[str, str]:
    """Cabinet id -> train | test: a seeded permutation of the 25 ids per split id (15 train, 10 test)."""
    ids = list(json.loads(info_path().read_text()))
    perm = [ids[i] for i in np.random.default_rng(1000 + cab_cfg.split_id).permutation(len(ids))]
    return {cid: "train" if k < N_TRAIN else "test" for k, cid in enumerate(perm)}


def select(cab_cfg) -> list[PartnetCabinet]:
    root = Path(cab_cfg.root).expanduser()
    if not root.is_dir():
        raise UserError(f"cabinets.root={root} is not a folder",
                        "point it at ManiSkill's partnet_mobility folder (it holds dataset/<id>/mobility.urdf)")
    info = json.loads(info_path().read_text())
    ids = list(cab_cfg.ids) if cab_cfg.ids else list(info)
    unknown = [i for i in ids if i not in info]
    if unknown:
        raise UserError(f"unknown PartNet-Mobility cabinet id '{unknown[0]}'",
                        f"use ids from {INFO_JSON} (e.g. {', '.join(list(info)[:3])})")
    if not cab_cfg.ids:
        if cab_cfg.split == "val":
            raise UserError("the PartNet-Mobility cabinets have no val split (15 train, 10 test)",
                            "tune on the procedural val split (cabinets=procedural --split val)")
        side = sides(cab_cfg)
        ids = [i for i in side if cab_cfg.split == "all" or side[i] == cab_cfg.split]
        if cab_cfg.split == "train":
            ids = ids[: cab_cfg.train_size]
    return [parse(i, find_urdf(root, i), float(info[i]["scale"])) for i in ids]
