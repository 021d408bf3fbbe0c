"""Procedural cabinets: a seeded generator maps a cabinet id to a JSON-serializable spec; `build_cabinet` turns a
spec into a ManiSkill articulation (boxes, prismatic drawers, a fixed handle link per drawer).

Frames. The cabinet frame has its origin at the body's floor centre, x pointing *into* the cabinet (the front
face is at x = -depth/2, towards the robot), z up. A drawer link's origin is the centre of its front face when
closed; its prismatic joint pulls it out along -x, q in [0, travel]. A handle is its own link, fixed to the
drawer at the front face, so that segmentation can tell handle pixels from drawer pixels; its "grasp box" (the
part the fingers close on) is stored in the handle link's frame.
"""

from __future__ import annotations

import hashlib
import re
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from decoup.errors import UserError

HANDLE_FAMILIES = ("bar", "ledge", "knob")
# A shape no training cabinet has: a thin vertical plate standing out of the front, pinched from the sides (no gap
# behind it to close the fingers around). Some out-of-distribution cabinets carry it on every drawer.
OOD_HANDLE_FAMILIES = ("fin",)
FIN_SHARE = 0.3  # of the out-of-distribution cabinets
MAX_GRASP_WIDTH = 0.075  # Panda fingers open to 0.08 m; keep a margin
FRONT_THICKNESS = 0.018
GAP = 0.004  # clearance between a drawer and its slot on each side
REACH_Z = (0.12, 1.25)  # handle heights the mobile Panda reaches (lift + arm)

BODY_COLORS = [(0.62, 0.45, 0.30), (0.85, 0.83, 0.78), (0.35, 0.36, 0.38), (0.55, 0.62, 0.55), (0.30, 0.22, 0.16),
               (0.70, 0.70, 0.72), (0.45, 0.55, 0.68), (0.78, 0.66, 0.48)]
HANDLE_COLORS = [(0.75, 0.75, 0.78), (0.12, 0.12, 0.12), (0.72, 0.58, 0.30), (0.45, 0.45, 0.48)]

ID_PATTERN = re.compile(r"^(?P<family>proc|ood)-(?:s(?P<seed>\d+)-)?(?P<index>\d{4,})$")


@dataclass(frozen=True)
class Ranges:
    """What the generator draws from: each entry one or more intervals (one drawn at random, then a value in it)."""

    width_one: tuple = ((0.42, 0.6),)  # body width (m), one column of drawers
    width_two: tuple = ((0.7, 1.1),)  # two columns
    row_height: tuple = ((0.32, 0.5),)  # body height per row of drawers
    depth: tuple = ((0.38, 0.6),)  # body depth
    tray: tuple = ((0.7, 0.92),)  # a drawer's tray depth, as a share of the body's inner depth
    travel: tuple = ((0.6, 0.85),)  # a drawer's travel, as a share of its tray
    bar_length: tuple = ((0.08, 0.32),)
    ledge_width: tuple = ((0.10, 0.35),)
    knob: tuple = ((0.022, 0.04),)  # knob width and height
    standoff: tuple = ((0.03, 0.045),)  # bar handles' gap to the front


TRAINING = Ranges()  # the train, val and test cabinets (ids proc-...)
# The out-of-distribution family (ids ood-...): every size drawn outside the training ranges, on either side where
# both are buildable and reachable: wider, shallower or deeper bodies, deeper trays opening further, shorter or
# longer bars, narrower or wider ledges, smaller or larger knobs, handles closer to or farther from the front.
OOD = Ranges(width_one=((0.34, 0.42), (0.6, 0.7)), width_two=((0.6, 0.7), (1.1, 1.3)),
             row_height=((0.26, 0.32), (0.5, 0.56)), depth=((0.3, 0.38), (0.6, 0.72)), tray=((0.92, 0.97),),
             travel=((0.85, 0.93),), bar_length=((0.05, 0.08), (0.32, 0.42)), ledge_width=((0.06, 0.1), (0.35, 0.45)),
             knob=((0.016, 0.022), (0.04, 0.05)), standoff=((0.02, 0.03), (0.045, 0.055)))


def _draw(rng: np.random.Generator, intervals: tuple, hi: float | None = None) -> float:
    """A value from one of the intervals (chosen at random when there are several), the top capped at hi."""
    lo, top = intervals[int(rng.integers(len(intervals)))] if len(intervals) > 1 else intervals[0]
    return float(rng.uniform(lo, max(lo, min(top, hi)) if hi is not None else top))


@dataclass
class HandleSpec:
    family: str  # bar | ledge | knob
    y: float  # attachment centre on the drawer front, drawer frame (m)
    z: float
    grasp_half: list[float]  # half sizes (x, y, z) of the part the fingers close on
    standoff: float  # gap between the front face and the grasp part (0 for a ledge)
    grasp_axis: str  # the axis the fingers close along: "z" (horizontal handle) or "y" (vertical)

    @property
    def grasp_center(self) -> list[float]:
        """Centre of the grasp box in the handle link frame (origin on the front face, -x points out)."""
        return [-(self.standoff + self.grasp_half[0]), 0.0, 0.0]


@dataclass
class DrawerSpec:
    row: int
    col: int
    y: float  # front-face centre in the cabinet frame
    z: float
    width: float  # front panel
    height: float
    depth: float  # tray depth behind the front face
    travel: float  # joint upper limit (m)
    handle: HandleSpec


@dataclass
class Target:
    """What the task needs to know about one openable drawer, whatever the cabinet's source."""

    link: str  # the drawer link's name
    handle_link: str | None  # a separate handle link (segmentation); None when the handle is part of the drawer
    grasp_center: list[float]  # grasp box in the drawer link's frame
    grasp_half: list[float]
    fwd: list[float]  # approach direction (into the cabinet), drawer link frame
    flat: list[float]  # the axis the fingers close along, drawer link frame
    q_lower: float  # closed
    travel: float  # full travel (m)
    family: str


@dataclass
class CabinetSpec:
    id: str
    width: float  # along y
    depth: float  # along x
    height: float
    wall: float
    rows: int
    cols: int
    drawers: list[DrawerSpec] = field(default_factory=list)
    body_color: list[float] = field(default_factory=list)
    front_color: list[float] = field(default_factory=list)
    handle_color: list[float] = field(default_factory=list)
    roughness: float = 0.6
    metallic: float = 0.0

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> CabinetSpec:
        d = dict(d)
        d["drawers"] = [DrawerSpec(**{**dr, "handle": HandleSpec(**dr["handle"])}) for dr in d["drawers"]]
        return cls(**d)

    @property
    def handle_families(self) -> list[str]:
        return sorted({d.handle.family for d in self.drawers})

    def targets(self) -> list[Target]:
        out = []
        for i, d in enumerate(self.drawers):
            h = d.handle
            # The handle link is fixed to the drawer at (-front thickness, y, z) with the same orientation.
            out.append(Target(link=f"drawer_{i}", handle_link=f"handle_{i}",
                              grasp_center=[-FRONT_THICKNESS + h.grasp_center[0], h.y, h.z], grasp_half=h.grasp_half,
                              fwd=[1.0, 0.0, 0.0], flat=[0.0, 0.0, 1.0] if h.grasp_axis == "z" else [0.0, 1.0, 0.0],
                              q_lower=0.0, travel=d.travel, family=h.family))
        return out

    def build(self, scene, name: str, scene_idxs=None):
        return build_cabinet(scene, self, name, scene_idxs)

    def scaled(self, depth: float, width: float, height: float) -> CabinetSpec:
        """The same cabinet with its body stretched along x (depth), y (width) and z (height): slots, drawer
        fronts, trays and travels follow the body as the generator lays them out; walls and handles keep their
        sizes (a larger cabinet has the same hands reaching for the same handles), handle offsets on their
        fronts scale with the fronts."""
        W, D, H, t = self.width * width, self.depth * depth, self.height * height, self.wall
        slot_w = (W - 2 * t - (self.cols - 1) * t) / self.cols
        slot_h = (H - 2 * t - (self.rows - 1) * t) / self.rows
        inner = (D - t - 0.01) / (self.depth - t - 0.01)
        drawers = []
        for d in self.drawers:
            panel_w, panel_h = slot_w - 2 * GAP, slot_h - 2 * GAP
            h = replace(d.handle, y=d.handle.y * panel_w / d.width, z=d.handle.z * panel_h / d.height)
            drawers.append(replace(d, y=-W / 2 + t + slot_w / 2 + d.col * (slot_w + t),
                                   z=t + slot_h / 2 + d.row * (slot_h + t), width=panel_w, height=panel_h,
                                   depth=d.depth * inner, travel=d.travel * inner, handle=h))
        return replace(self, width=W, depth=D, height=H, drawers=drawers)

    def stretched(self, factors) -> CabinetSpec:
        """`scaled(*factors)`, or where that cabinet is not valid (a handle out of reach, a bar longer than its
        narrowed front), the factors halved towards 1 until it is (at worst the cabinet itself)."""
        f = np.asarray(factors, dtype=float)
        for _ in range(4):
            spec = self.scaled(*f)
            if not problems(spec):
                return spec
            f = 1.0 + (f - 1.0) / 2
        return self


# ---- the generator ---------------------------------------------------------------------------------------
def cabinet_id(index: int, family_seed: int = 0, family: str = "proc") -> str:
    return f"{family}-{index:04d}" if family_seed == 0 else f"{family}-s{family_seed}-{index:04d}"


def parse_id(cid: str) -> tuple[int, int]:
    m = ID_PATTERN.match(cid)
    if not m:
        raise UserError(f"unknown cabinet id '{cid}'", "procedural ids look like proc-0007, proc-s3-0120 or "
                                                        "ood-0004; 'decoup cabinets list' shows them")
    return int(m["index"]), int(m["seed"] or 0)


def _rng_for(cid: str) -> np.random.Generator:
    digest = hashlib.sha256(cid.encode()).digest()
    return np.random.default_rng(int.from_bytes(digest[:8], "little"))


def _handle(rng: np.random.Generator, family: str, panel_w: float, panel_h: float,
            ranges: Ranges = TRAINING) -> HandleSpec:
    if family == "bar":
        vertical = panel_h > 0.3 and rng.random() < 0.3
        length = _draw(rng, ranges.bar_length, 0.75 * (panel_h if vertical else panel_w))
        thick = rng.uniform(0.012, 0.022)
        half = [rng.uniform(0.006, 0.011), thick / 2, length / 2] if vertical else [rng.uniform(0.006, 0.011),
                                                                                    length / 2, thick / 2]
        standoff, axis = _draw(rng, ranges.standoff), ("y" if vertical else "z")
    elif family == "ledge":
        width = _draw(rng, ranges.ledge_width, 0.8 * panel_w)
        half = [rng.uniform(0.013, 0.02), width / 2, rng.uniform(0.007, 0.012)]
        standoff, axis = 0.0, "z"
    elif family == "knob":
        d = _draw(rng, ranges.knob)
        half = [rng.uniform(0.008, 0.013), d / 2, d / 2]
        standoff, axis = rng.uniform(0.025, 0.04), "z"
    elif family == "fin":
        half = [rng.uniform(0.035, 0.05) / 2, rng.uniform(0.012, 0.02) / 2,
                min(rng.uniform(0.06, 0.14), 0.7 * panel_h) / 2]
        standoff, axis = 0.0, "y"
    else:
        raise ValueError(family)
    # Placement on the front panel: centred, or near the top edge for shallow-reach pulls.
    margin_z = panel_h / 2 - half[2] - 0.015
    z = 0.0 if rng.random() < 0.6 else float(rng.uniform(0.3, 0.8) * margin_z)
    margin_y = panel_w / 2 - half[1] - 0.015
    y = 0.0 if rng.random() < 0.8 else float(rng.uniform(-0.5, 0.5) * margin_y)
    return HandleSpec(family=family, y=round(y, 4), z=round(z, 4), grasp_half=[round(h, 4) for h in half],
                      standoff=round(standoff, 4), grasp_axis=axis)


def generate(cid: str) -> CabinetSpec:
    """The spec of a procedural cabinet: a pure function of its id (ood-... ids draw from the OOD ranges)."""
    ranges = OOD if ID_PATTERN.match(cid) and ID_PATTERN.match(cid)["family"] == "ood" else TRAINING
    parse_id(cid)
    rng = _rng_for(cid)
    rows = int(rng.integers(1, 4))
    cols = int(rng.integers(1, 3)) if rows < 3 else int(rng.integers(1, 3))
    width = _draw(rng, ranges.width_one if cols == 1 else ranges.width_two)
    height = _draw(rng, ranges.row_height) * rows + rng.uniform(0.0, 0.15)
    height = float(min(height, REACH_Z[1] + 0.05))
    depth = _draw(rng, ranges.depth)
    wall = rng.uniform(0.015, 0.025)
    family_weights = rng.dirichlet(np.ones(len(HANDLE_FAMILIES)))
    family_main = HANDLE_FAMILIES[int(rng.choice(len(HANDLE_FAMILIES), p=family_weights))]
    slot_w = (width - 2 * wall - (cols - 1) * wall) / cols
    slot_h = (height - 2 * wall - (rows - 1) * wall) / rows
    drawers = []
    for r in range(rows):
        for c in range(cols):
            family = family_main if rng.random() < 0.8 else HANDLE_FAMILIES[int(rng.integers(len(HANDLE_FAMILIES)))]
            tray = _draw(rng, ranges.tray) * (depth - wall - 0.01)
            panel_w, panel_h = slot_w - 2 * GAP, slot_h - 2 * GAP
            drawers.append(DrawerSpec(
                row=r, col=c,
                y=round(-width / 2 + wall + slot_w / 2 + c * (slot_w + wall), 4),
                z=round(wall + slot_h / 2 + r * (slot_h + wall), 4),
                width=round(panel_w, 4), height=round(panel_h, 4), depth=round(tray, 4),
                travel=round(_draw(rng, ranges.travel) * tray, 4),
                handle=_handle(rng, family, panel_w, panel_h, ranges)))
    if ranges is OOD:
        # Drawn from a stream of its own, so that the other draws (and the cabinets without fins) stay as they were.
        fin_rng = _rng_for(cid + "/fin")
        if fin_rng.random() < FIN_SHARE:
            for d in drawers:
                d.handle = _handle(fin_rng, "fin", d.width, d.height, ranges)
    body = BODY_COLORS[int(rng.integers(len(BODY_COLORS)))]
    front = BODY_COLORS[int(rng.integers(len(BODY_COLORS)))] if rng.random() < 0.4 else body
    return CabinetSpec(
        id=cid, width=round(width, 4), depth=round(depth, 4), height=round(height, 4), wall=round(wall, 4),
        rows=rows, cols=cols, drawers=drawers, body_color=list(body), front_color=list(front),
        handle_color=list(HANDLE_COLORS[int(rng.integers(len(HANDLE_COLORS)))]),
        roughness=round(float(rng.uniform(0.3, 0.9)), 3), metallic=round(float(rng.uniform(0.0, 0.2)), 3))


def problems(spec: CabinetSpec) -> list[str]:
    """Why a spec is not physically valid (empty when it is). Checked for every generated cabinet."""
    out = []
    if not 1 <= len(spec.drawers) <= 6:
        out.append(f"{len(spec.drawers)} drawers (1-6 allowed)")
    for i, d in enumerate(spec.drawers):
        h = d.handle
        if d.depth + spec.wall + 0.005 > spec.depth:
            out.append(f"drawer {i}: tray {d.depth:.3f} does not fit the body depth {spec.depth:.3f}")
        if not 0.1 <= d.travel < d.depth:
            out.append(f"drawer {i}: travel {d.travel:.3f} outside [0.1, tray depth)")
        lo_y, hi_y = d.y - d.width / 2, d.y + d.width / 2
        lo_z, hi_z = d.z - d.height / 2, d.z + d.height / 2
        if lo_y < -spec.width / 2 + spec.wall - 1e-6 or hi_y > spec.width / 2 - spec.wall + 1e-6:
            out.append(f"drawer {i}: front leaves the body sideways")
        if lo_z < spec.wall - 1e-6 or hi_z > spec.height - spec.wall + 1e-6:
            out.append(f"drawer {i}: front leaves the body vertically")
        for j, e in enumerate(spec.drawers[:i]):
            overlap_y = min(hi_y, e.y + e.width / 2) - max(lo_y, e.y - e.width / 2)
            overlap_z = min(hi_z, e.z + e.height / 2) - max(lo_z, e.z - e.height / 2)
            if overlap_y > 0 and overlap_z > 0:
                out.append(f"drawers {j} and {i} overlap")
        grasp = 2 * (h.grasp_half[2] if h.grasp_axis == "z" else h.grasp_half[1])
        if not 0.008 <= grasp <= MAX_GRASP_WIDTH:
            out.append(f"drawer {i}: handle is {grasp * 100:.1f} cm where the fingers close (0.8-7.5 cm)")
        if abs(h.y) + h.grasp_half[1] > d.width / 2 or abs(h.z) + h.grasp_half[2] > d.height / 2:
            out.append(f"drawer {i}: handle overhangs its front panel")
        hz = d.z + h.z
        if not REACH_Z[0] <= hz <= REACH_Z[1]:
            out.append(f"drawer {i}: handle height {hz:.2f} m outside the robot's reach {REACH_Z}")
        if h.family not in HANDLE_FAMILIES + OOD_HANDLE_FAMILIES:
            out.append(f"drawer {i}: unknown handle family {h.family}")
    return out


# ---- building --------------------------------------------------------------------------------------------
def _material(color, roughness: float, metallic: float):
    import sapien

    return sapien.render.RenderMaterial(base_color=[*color, 1.0], roughness=roughness, metallic=metallic)


def _box(link, center, half, material, name: str = ""):
    import sapien

    pose = sapien.Pose(p=[float(c) for c in center])
    half = [float(h) for h in half]
    link.add_box_collision(pose=pose, half_size=half)
    link.add_box_visual(pose=pose, half_size=half, material=material, name=name)


def build_cabinet(scene, spec: CabinetSpec, name: str, scene_idxs=None):
    """Build `spec` as an articulation with a fixed root: links body, drawer_<i>, handle_<i>.

    Returns the articulation. Handle grasp boxes come from the spec (`HandleSpec.grasp_center/grasp_half`).
    """
    import sapien

    builder = scene.create_articulation_builder()
    if scene_idxs is not None:
        builder.set_scene_idxs(scene_idxs)
    builder.initial_pose = sapien.Pose()
    W, D, H, t = spec.width, spec.depth, spec.height, spec.wall
    body_mat = _material(spec.body_color, spec.roughness, spec.metallic)
    front_mat = _material(spec.front_color, spec.roughness, spec.metallic)
    handle_mat = _material(spec.handle_color, 0.3, 0.8)

    body = builder.create_link_builder()
    body.set_name("body")
    # Separate panels, so the drawer cavities are open.
    _box(body, [D / 2 - t / 2, 0, H / 2], [t / 2, W / 2, H / 2], body_mat)  # back
    for s in (-1, 1):
        _box(body, [0, s * (W / 2 - t / 2), H / 2], [D / 2, t / 2, H / 2], body_mat)  # sides
    _box(body, [0, 0, H - t / 2], [D / 2, W / 2, t / 2], body_mat)  # top
    _box(body, [0, 0, t / 2], [D / 2, W / 2, t / 2], body_mat)  # bottom
    slot_h = (H - 2 * t - (spec.rows - 1) * t) / spec.rows
    slot_w = (W - 2 * t - (spec.cols - 1) * t) / spec.cols
    for r in range(1, spec.rows):
        z = t + r * slot_h + (r - 0.5) * t
        _box(body, [0, 0, z], [D / 2, W / 2 - t, t / 2], body_mat)
    for c in range(1, spec.cols):
        y = -W / 2 + t + c * slot_w + (c - 0.5) * t
        _box(body, [0, y, H / 2], [D / 2, t / 2, H / 2 - t], body_mat)

    flip = sapien.Pose(q=[0, 0, 0, 1])  # joint x axis along -x: q > 0 pulls the drawer out
    for i, d in enumerate(spec.drawers):
        drawer = builder.create_link_builder(body)
        drawer.set_name(f"drawer_{i}")
        drawer.set_joint_name(f"drawer_{i}_joint")
        drawer.set_joint_properties(type="prismatic", limits=[[0.0, d.travel]],
                                    pose_in_parent=sapien.Pose(p=[-D / 2, d.y, d.z], q=[0, 0, 0, 1]),
                                    pose_in_child=flip, friction=0.1, damping=10.0)
        ft, w, h, dep = FRONT_THICKNESS, d.width, d.height, d.depth
        tray_h = 0.75 * h
        wall = 0.01
        _box(drawer, [-ft / 2, 0, 0], [ft / 2, w / 2, h / 2], front_mat)  # front panel, proud of the body face
        zb = -h / 2 + wall / 2
        _box(drawer, [dep / 2, 0, zb], [dep / 2, w / 2 - 0.002, wall / 2], body_mat)  # bottom
        for s in (-1, 1):
            _box(drawer, [dep / 2, s * (w / 2 - 0.002 - wall / 2), zb + tray_h / 2],
                 [dep / 2, wall / 2, tray_h / 2], body_mat)
        _box(drawer, [dep - wall / 2, 0, zb + tray_h / 2], [wall / 2, w / 2 - 0.002, tray_h / 2], body_mat)

        hs = d.handle
        handle = builder.create_link_builder(drawer)
        handle.set_name(f"handle_{i}")
        handle.set_joint_name(f"handle_{i}_joint")
        handle.set_joint_properties(type="fixed", limits=[], pose_in_parent=sapien.Pose(p=[-ft, hs.y, hs.z]),
                                    pose_in_child=sapien.Pose())
        gx, gy, gz = hs.grasp_half
        _box(handle, hs.grasp_center, hs.grasp_half, handle_mat, name="handle")
        if hs.family == "bar":
            long_axis = 2 if hs.grasp_axis == "y" else 1
            for s in (-1, 1):
                p = [-hs.standoff / 2, 0.0, 0.0]
                p[long_axis] = s * (hs.grasp_half[long_axis] - 0.01)
                _box(handle, p, [hs.standoff / 2, 0.006, 0.006], handle_mat, name="handle_standoff")
        elif hs.family == "knob":
            _box(handle, [-hs.standoff / 2, 0, 0], [hs.standoff / 2, min(gy, 0.007), min(gz, 0.007)], handle_mat,
                 name="handle_stem")
    return builder.build(name=name, fix_root_link=True)
