"""Robots as data: `conf/robot/<name>.yaml` (the robot section's `model`) plus a URDF, read here and nowhere else.

A robot file names the joints the whole-body QP moves (a base group: x, y, yaw, lift; an arm group), the two
fingers and their pads, joints held still (a head), the hand link and where the skill's hand frame sits on it,
the link the body cameras stand on, and the rest pose that puts the hand where the floating gripper starts.
Everything robot-specific the code needs comes from `RobotModel`; `decoup robots check robot=<name>` runs the
checks a new robot needs (the URDF loads in SAPIEN and placo, the frames exist, the rest pose reaches the start,
the cameras see the cabinet).

URDFs. Every file a URDF names (meshes, visual and collision) becomes an absolute path, resolved as ROS tools
resolve it: `package://<pkg>/<path>` inside the package's folder (the folder the URDF sits in named <pkg> or whose
package.xml says so, then `model.package_dirs`, then ROS_PACKAGE_PATH, then, as SAPIEN's own loader looks, a folder
<pkg> beside one the URDF sits in), other paths from the URDF's folder. A file that is not there is one line naming
it, before SAPIEN (which would end in a C++ traceback) reads the URDF. The shipped mobile Panda's `.dae` visuals,
which are not shipped, become the shipped `.glb` of the same name. The result is written once into the cache. A
`graft` puts another arm on a robot's body, its own hand moved onto that arm's flange (the xArm7 with the Panda hand
on the mobile Panda's base), generated from the shipped files the same way.

Action (normalized to [-1, 1]): velocity targets of the base group and the arm, then the two finger position
targets, the floating gripper's finger range mapped onto the robot's (`finger_range`).
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import re
import xml.etree.ElementTree as ET
from contextvars import ContextVar
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
from omegaconf import OmegaConf

from decoup.errors import UserError

ROBOT_COLLISION_BIT = 30  # shared with the ground only: the robot does not touch the floor, but does the cabinet
# PhysX enforces a joint's velocity cap closely, not exactly: the kick of an impact (the hand hitting a handle at
# speed) has passed it for one step by a few per cent. The caps (`Robot.caps`) sit 5% inside the configured limits,
# and the QP bounds its commands there too, so measured joint speeds stay under the limits.
VEL_CAP_MARGIN = 0.95
# Three cameras on the base (robot.camera.position), looking forward and down, yawed -40 / 0 / +40 degrees.
CAMERA_PITCH, CAMERA_YAWS = 0.45, (-0.7, 0.0, 0.7)
N_PAD_POINTS = 10  # per finger, ManiSkill1's count
# Inside `rest_optional()` a robot file may lack (part of) its rest pose: `decoup robots check` finds one by IK.
_REST_OPTIONAL: ContextVar[bool] = ContextVar("rest_optional", default=False)


@contextlib.contextmanager
def rest_optional():
    """Robot files read inside this block may leave out model.rest (`decoup robots check` computes it); everywhere
    else a missing rest pose is refused, since the robot cannot start without one."""
    token = _REST_OPTIONAL.set(True)
    try:
        yield
    finally:
        _REST_OPTIONAL.reset(token)


def conf_dir() -> Path:
    from decoup import paths

    return paths.CONF_DIR / "robot"


def names() -> list[str]:
    """The robots there are files for."""
    return sorted(p.stem for p in conf_dir().glob("*.yaml"))


@dataclass(frozen=True)
class RobotModel:
    name: str
    urdf: str
    graft: tuple[tuple[str, str], ...]
    package_dirs: tuple[str, ...]
    base_joints: tuple[str, ...]
    arm_joints: tuple[str, ...]
    finger_joints: tuple[str, ...]
    finger_links: tuple[str, ...]
    finger_pads: tuple[tuple[float, ...], ...]
    finger_range: tuple[float, float]
    held_joints: tuple[tuple[str, float], ...]
    hand_link: str
    hand_offset: tuple[float, ...]
    camera_mount: str
    rest: tuple[tuple[str, float], ...]

    @classmethod
    def from_config(cls, robot_cfg) -> RobotModel:
        m = robot_cfg.model
        model = cls(name=str(robot_cfg.name), urdf=str(m.urdf), graft=tuple(sorted(dict(m.graft).items())),
                    package_dirs=tuple(str(d) for d in m.package_dirs),
                    base_joints=tuple(m.base_joints), arm_joints=tuple(m.arm_joints),
                    finger_joints=tuple(m.finger_joints), finger_links=tuple(m.finger_links),
                    finger_pads=tuple(tuple(float(x) for x in p) for p in m.finger_pads),
                    finger_range=tuple(float(x) for x in m.finger_range),
                    held_joints=tuple((k, float(v)) for k, v in dict(m.held_joints).items()),
                    hand_link=str(m.hand_link), hand_offset=tuple(float(x) for x in m.hand_offset),
                    camera_mount=str(m.camera_mount), rest=tuple((k, float(v)) for k, v in dict(m.rest).items()))
        model.validate()
        model.check_urdf()
        return model

    def validate(self) -> None:
        """The file's shape (no simulator): what `decoup robots check` cannot do without it is checked there."""
        where = f"conf/robot/{self.name}.yaml"
        fix = f"fix {where} (see conf/robot/mobile_panda.yaml and README 'Adding a robot')"
        problems = []
        if not self.urdf:
            problems.append("no model.urdf")
        if len(self.base_joints) != 4:
            problems.append(f"model.base_joints has {len(self.base_joints)} joints (x, y, yaw, lift: 4)")
        if not self.arm_joints:
            problems.append("model.arm_joints is empty")
        for key in ("finger_joints", "finger_links", "finger_pads", "finger_range"):
            if len(getattr(self, key)) != 2:
                problems.append(f"model.{key} needs 2 entries")
        if any(len(p) != 6 for p in self.finger_pads):
            problems.append("model.finger_pads: each pad is a line, 6 numbers (start x y z, end x y z)")
        if not self.hand_link:
            problems.append("no model.hand_link")
        if len(self.hand_offset) != 7:
            problems.append("model.hand_offset needs 7 numbers (x y z qw qx qy qz)")
        if not self.camera_mount:
            problems.append("no model.camera_mount")
        if problems:
            raise UserError(f"robot '{self.name}': {problems[0]}", fix)
        if self.missing_rest and not _REST_OPTIONAL.get():
            what = f"{where} has no model.rest" if not self.rest else f"model.rest lacks {self.missing_rest[0]}"
            raise UserError(f"robot '{self.name}': {what}", f"run decoup robots check robot={self.name}: it finds a "
                            f"rest pose by IK and prints it to paste into {where}")

    # ---- derived ------------------------------------------------------------------------------------------
    @property
    def qp_joints(self) -> tuple[str, ...]:
        """The joints the whole-body controller moves: the base group, then the arm."""
        return self.base_joints + self.arm_joints

    @property
    def lift_and_arm(self) -> tuple[str, ...]:
        return self.base_joints[3:] + self.arm_joints

    @property
    def missing_rest(self) -> tuple[str, ...]:
        """The lift and arm joints the file's rest pose leaves out."""
        return tuple(j for j in self.lift_and_arm if j not in dict(self.rest))

    @property
    def dof(self) -> int:
        return len(self.qp_joints) + len(self.finger_joints) + len(self.held_joints)

    @property
    def uid(self) -> str:
        return f"decoup_{self.name}"

    def finger_position(self, skill_fingers):
        """The robot's finger joint position for the floating gripper's (0 closed, 0.04 open), linearly."""
        lo, hi = self.finger_range
        return lo + (hi - lo) * np.asarray(skill_fingers, dtype=float) / 0.04

    def skill_fingers(self, robot_fingers):
        """The floating gripper's finger position for the robot's (the inverse of finger_position)."""
        lo, hi = self.finger_range
        return (robot_fingers - lo) * (0.04 / (hi - lo))

    @property
    def hand_offset_matrix(self) -> np.ndarray:
        from transforms3d.quaternions import quat2mat

        T = np.eye(4)
        T[:3, :3] = quat2mat(self.hand_offset[3:])
        T[:3, 3] = self.hand_offset[:3]
        return T

    def pad_points(self) -> np.ndarray:
        """[2, N_PAD_POINTS, 3] sample points along each finger's pad, in its link's frame."""
        return np.stack([np.linspace(p[:3], p[3:], N_PAD_POINTS) for p in self.finger_pads])

    def urdf_path(self) -> Path:
        return robot_urdf(self.urdf, self.graft, self.package_dirs, robot=self.name)

    def check_urdf(self) -> None:
        """Every joint and link the file names exists in the URDF (an XML read, no simulator)."""
        joints, links = _joint_and_link_names(self.urdf_path())
        fix = f"fix conf/robot/{self.name}.yaml: use names from {self.urdf}"
        for key in ("base_joints", "arm_joints", "finger_joints"):
            for j in getattr(self, key):
                if j not in joints:
                    raise UserError(f"robot '{self.name}': model.{key} names {j}, not a joint of its URDF", fix)
        for j in dict(self.held_joints) | dict(self.rest):
            if j not in joints:
                raise UserError(f"robot '{self.name}': joint {j} (rest / held_joints) is not in its URDF", fix)
        for key in ("hand_link", "camera_mount"):
            if getattr(self, key) not in links:
                raise UserError(f"robot '{self.name}': model.{key} {getattr(self, key)} is not a link of its URDF",
                                fix)
        for link in self.finger_links:
            if link not in links:
                raise UserError(f"robot '{self.name}': finger link {link} is not a link of its URDF", fix)


@lru_cache(maxsize=8)
def _joint_and_link_names(urdf: Path) -> tuple[frozenset[str], frozenset[str]]:
    """A URDF's joint and link names (every world a stage builds checks its robot file against them)."""
    root = ET.parse(urdf).getroot()
    names = lambda tag: frozenset(el.get("name") for el in root.findall(tag))  # noqa: E731
    return names("joint"), names("link")


@dataclass(frozen=True)
class Robot:
    """A robot as a world and the tracker use it, built once from the robot section (`robot_of`): its model, the
    velocity limits of the base group and the arm, how its base moves, and its body cameras."""
    model: RobotModel
    base_vel_limit: tuple[float, ...]  # x, y (m/s), yaw (rad/s), lift (m/s)
    arm_vel_limit: float  # rad/s, every arm joint
    base: str  # holonomic | diff_drive
    camera: tuple[tuple[str, object], ...]  # the cameras' settings (camera_settings), as items

    @property
    def limits(self) -> np.ndarray:
        """The configured velocity limit of each QP joint (base group, then arm)."""
        return np.r_[np.asarray(self.base_vel_limit, dtype=float),
                     np.full(len(self.model.arm_joints), float(self.arm_vel_limit))]

    @property
    def caps(self) -> np.ndarray:
        """The velocity each QP joint is held to: the physical caps of the robot's joints and the QP's bounds."""
        return self.limits * VEL_CAP_MARGIN

    @property
    def camera_settings(self) -> dict:
        return dict(self.camera)


def camera_settings(cfg) -> dict:
    """The body cameras' settings (`robot.camera`): the robot's, and the floating gripper's rig that stands in for
    them (ee-v)."""
    cam = cfg.robot.camera
    return dict(width=int(cam.width), height=int(cam.height), fov_deg=float(cam.fov_deg), shader=str(cam.shader),
                position=tuple(float(v) for v in cam.position), draw_robot=str(cam.draw_robot))


def robot_of(cfg) -> Robot:
    """The configured robot, built once per process for each robot section (every world and the config's
    validation ask for it)."""
    from decoup import paths

    return _robot(OmegaConf.to_yaml(cfg.robot, resolve=True), str(paths.CONF_DIR), _REST_OPTIONAL.get())


@lru_cache(maxsize=8)
def _robot(robot_yaml: str, conf_dir: str, rest_optional: bool) -> Robot:
    del conf_dir, rest_optional  # part of the cache key: they change what the same text builds
    r = OmegaConf.create(robot_yaml)
    return Robot(model=RobotModel.from_config(r), base_vel_limit=tuple(float(v) for v in r.base_vel_limit),
                 arm_vel_limit=float(r.arm_vel_limit), base=str(r.base),
                 camera=tuple(camera_settings(OmegaConf.create({"robot": r})).items()))


def model_of(cfg) -> RobotModel:
    return robot_of(cfg).model


# ---- URDF files -----------------------------------------------------------------------------------------------
def cache_dir() -> Path:
    from decoup import cache

    root = cache.root() / "robots"
    root.mkdir(parents=True, exist_ok=True)
    return root


def cached_text_file(stem: str, suffix: str, text: str) -> Path:
    """`text` in the cache as <stem>.<content hash><suffix>, written once and atomically."""
    from decoup.artifacts import tmp_path

    out = cache_dir() / f"{stem}.{hashlib.sha256(text.encode()).hexdigest()[:12]}{suffix}"
    if not out.exists():
        tmp = tmp_path(out)
        tmp.write_text(text)
        os.replace(tmp, out)
    return out


def assets_dir() -> Path:
    """mani_skill's PACKAGE_ASSET_DIR, without importing mani_skill (seconds) when only a configuration is checked."""
    import importlib.util

    return Path(list(importlib.util.find_spec("mani_skill").submodule_search_locations)[0]) / "assets"


def source_urdf(ref: str) -> Path:
    """A URDF named relative to mani_skill's assets, or an absolute path."""
    path = Path(ref) if Path(ref).is_absolute() else assets_dir() / ref
    if not path.is_file():
        raise UserError(f"robot URDF {path} not found", "set model.urdf to a file under mani_skill's assets "
                                                        "(e.g. robots/fetch/fetch.urdf) or an absolute path")
    return path


# ---- files a URDF names ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class UrdfFile:
    """A file a URDF names: the tag naming it (mesh, texture), the name as written, the URDF, and where it
    resolves (None: a `package://` whose package was found nowhere)."""

    tag: str
    name: str
    urdf: Path
    path: Path | None


# a `filename="..."` attribute (of a mesh, a texture), either quote
_FILENAME = re.compile(r"""(\bfilename=)(["'])(.*?)\2""", re.S)


def search_dirs(package_dirs: tuple[str, ...] = (), robot: str = "") -> tuple[Path, ...]:
    """The folders searched for ROS packages after the URDF's own: the robot file's model.package_dirs (absolute,
    ~ and $VARS expanded, or under mani_skill's assets as model.urdf is), then ROS_PACKAGE_PATH's entries (those
    that exist, as rospack skips the others)."""
    out = []
    for entry in package_dirs:
        path = Path(os.path.expandvars(entry)).expanduser()
        path = path if path.is_absolute() else assets_dir() / path
        if not path.is_dir():
            who = f"robot '{robot}': " if robot else ""
            raise UserError(f"{who}model.package_dirs names {path}, not a folder",
                            "list folders holding ROS packages (or the packages' own folders), absolute or under "
                            "mani_skill's assets")
        out.append(path.resolve())
    for entry in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep):
        if entry and Path(entry).expanduser().is_dir():
            out.append(Path(entry).expanduser().resolve())
    return tuple(out)


@lru_cache(maxsize=256)
def _package_name(folder: Path) -> str | None:
    """The <name> of a folder's package.xml (None: no readable one)."""
    try:
        return (ET.parse(folder / "package.xml").getroot().findtext("name") or "").strip() or None
    except (OSError, ET.ParseError):
        return None


_IGNORE_MARKERS = ("CATKIN_IGNORE", "COLCON_IGNORE", "AMENT_IGNORE")


@lru_cache(maxsize=256)
def _package_in(entry: Path, package: str) -> Path | None:
    """Package `package` in a search folder: the folder itself, its sub-folder of that name, or any folder below
    whose package.xml names it (crawled as rospack crawls ROS_PACKAGE_PATH: not into a package, a hidden folder or
    one marked CATKIN_IGNORE / COLCON_IGNORE)."""
    if entry.name == package or _package_name(entry) == package:
        return entry
    if (entry / package).is_dir():
        return entry / package
    seen = set()
    for root, subdirs, files in os.walk(entry, followlinks=True):
        real = os.path.realpath(root)
        if real in seen:  # a link back up the tree
            subdirs.clear()
            continue
        seen.add(real)
        if "package.xml" in files:
            if _package_name(Path(root)) == package:
                return Path(root)
            subdirs.clear()
        elif any(m in files for m in _IGNORE_MARKERS):
            subdirs.clear()
        else:
            subdirs[:] = sorted(d for d in subdirs if not d.startswith("."))
    return None


def find_package(package: str, urdf: Path, search: tuple[Path, ...] = ()) -> Path | None:
    """The folder of ROS package `package` for a URDF that names it: the folder the URDF sits in (at any depth)
    if it is named `package` or its package.xml says so; else the first of `search` (search_dirs) holding it;
    else a folder `package` beside one the URDF sits in (where SAPIEN's own URDF loader looks, walking up from
    the URDF: URDFs that load in SAPIEN as they are load here too). None: nowhere."""
    above = [urdf.parent.resolve(), *urdf.parent.resolve().parents]
    for folder in above:
        if folder.name == package or _package_name(folder) == package:
            return folder
    for entry in search:
        found = _package_in(entry, package)
        if found is not None:
            return found
    return next((folder / package for folder in above if (folder / package).is_dir()), None)


def resolve_urdf_file(name: str, urdf: Path, search: tuple[Path, ...] = ()) -> Path | None:
    """Where a file a URDF names is: `package://<pkg>/<path>` in that package's folder (find_package),
    `file://<path>` and absolute paths as they are, relative ones from the URDF's folder. A `.dae` with a `.glb` of
    the same name beside it is the `.glb`. None: a package found nowhere."""
    if name.startswith("package://"):
        package, _, rest = name.removeprefix("package://").partition("/")
        root = find_package(package, urdf, search)
        if root is None:
            return None
        path = root / rest
    else:
        path = urdf.parent / name.removeprefix("file://")
    if path.suffix == ".dae" and path.with_suffix(".glb").exists():
        path = path.with_suffix(".glb")
    return path


def urdf_files(text: str, urdf: Path, search: tuple[Path, ...] = ()) -> list[UrdfFile]:
    """Every file the URDF text (read from `urdf`) names, resolved; parsed as XML, so that a mesh inside a comment
    (ManiSkill's Koch URDF keeps one whose file it does not ship) is not one."""
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise UserError(f"robot URDF {urdf} is not valid XML: {exc}", "fix the file at that line") from None
    return [UrdfFile(el.tag, el.get("filename"), urdf, resolve_urdf_file(el.get("filename"), urdf, search))
            for el in root.iter() if el.get("filename")]


def check_files(files, robot: str = "") -> None:
    """Every file there, or one line naming the first that is not, its URDF and the fix: SAPIEN itself would end
    in a C++ traceback ("cannot make canonical path") on a missing mesh, and would draw nothing for a missing
    texture."""
    who, where = (f"robot '{robot}': ", f"conf/robot/{robot}.yaml") if robot else ("", "the robot's file")
    for f in files:
        package = f.name.removeprefix("package://").partition("/")[0] if f.name.startswith("package://") else ""
        if f.path is None:
            raise UserError(f"{who}{f.tag} {f.name} of {f.urdf}: no package '{package}' above the URDF, in "
                            "model.package_dirs or in ROS_PACKAGE_PATH",
                            f"add the folder holding package '{package}' to model.package_dirs in {where} (or to "
                            "ROS_PACKAGE_PATH)")
        if not f.path.is_file():
            elsewhere = f"; if package '{package}' is elsewhere, add its folder to model.package_dirs in {where}" \
                if package else ""
            raise UserError(f"{who}{f.tag} file {f.path} not found ({f.urdf} names it {f.name})",
                            f"restore the file, or correct or remove that {f.tag} in the URDF{elsewhere}")


def corrected_urdf_text(text: str, urdf: Path, search: tuple[Path, ...] = ()) -> str:
    """The URDF text (read from `urdf`) with every file it names as an absolute path (resolve_urdf_file); a name
    that resolves nowhere stays as it is (check_files reports it)."""
    def fix(m: re.Match) -> str:
        path = resolve_urdf_file(m.group(3), urdf, search)
        return f"{m.group(1)}{m.group(2)}{path if path is not None else m.group(3)}{m.group(2)}"

    return _FILENAME.sub(fix, text)


def _subtree(root: ET.Element, first: str) -> tuple[list, list]:
    """(links, joints) of the tree below link `first` (itself included; the joint into it excluded)."""
    links = {ln.get("name"): ln for ln in root.findall("link")}
    children: dict[str, list] = {}
    for j in root.findall("joint"):
        children.setdefault(j.find("parent").get("link"), []).append(j)
    out_links, out_joints, stack = [], [], [first]
    while stack:
        name = stack.pop()
        out_links.append(links[name])
        for j in children.get(name, []):
            out_joints.append(j)
            stack.append(j.find("child").get("link"))
    return out_links, out_joints


def _fixed(name: str, parent: str, child: str, xyz: str, rpy: str) -> ET.Element:
    joint = ET.Element("joint", {"name": name, "type": "fixed"})
    ET.SubElement(joint, "origin", {"xyz": xyz, "rpy": rpy})
    ET.SubElement(joint, "parent", {"link": parent})
    ET.SubElement(joint, "child", {"link": child})
    return joint


def grafted_urdf_text(base_urdf: Path, graft: dict[str, str], search: tuple[Path, ...] = ()) -> str:
    """Another arm on the base URDF's body, with the base URDF's own hand on that arm's flange. graft keys:
    `arm` (a URDF), `arm_root` (its first link), `replace` (the base URDF's first arm link: that arm is removed),
    `mount` (the base link the new arm stands on) with `mount_xyz`/`mount_rpy`, `hand` (the base URDF's hand link,
    kept with its fingers), `flange` (the new arm's last link) with `hand_xyz`/`hand_rpy`. Each URDF's files are
    resolved from its own folder (corrected_urdf_text)."""
    base = ET.fromstring(corrected_urdf_text(base_urdf.read_text(), base_urdf, search))
    arm_path = source_urdf(graft["arm"])
    arm = ET.fromstring(corrected_urdf_text(arm_path.read_text(), arm_path, search))
    names = {ln.get("name") for ln in base.findall("link")}
    for key, where, tree in (("replace", base_urdf, names), ("hand", base_urdf, names), ("mount", base_urdf, names),
                             ("arm_root", arm_path, {ln.get("name") for ln in arm.findall("link")}),
                             ("flange", arm_path, {ln.get("name") for ln in arm.findall("link")})):
        if graft.get(key) not in tree:
            raise UserError(f"graft: {key} {graft.get(key)} is not a link of {where}", f"fix model.graft.{key}")
    hand_links, hand_joints = _subtree(base, graft["hand"])
    old_links, old_joints = _subtree(base, graft["replace"])
    keep = {id(el) for el in hand_links + hand_joints}
    into = [j for j in base.findall("joint") if j.find("child").get("link") in (graft["replace"], graft["hand"])]
    for el in old_links + old_joints + into:
        if id(el) not in keep and el in list(base):
            base.remove(el)
    arm_links, arm_joints = _subtree(arm, graft["arm_root"])
    for el in arm_links + arm_joints:
        base.append(el)
    base.append(_fixed(f"{graft['mount']}_to_{graft['arm_root']}", graft["mount"], graft["arm_root"],
                       graft.get("mount_xyz", "0 0 0"), graft.get("mount_rpy", "0 0 0")))
    base.append(_fixed(f"{graft['flange']}_to_{graft['hand']}", graft["flange"], graft["hand"],
                       graft.get("hand_xyz", "0 0 0"), graft.get("hand_rpy", "0 0 0")))
    return ET.tostring(base, encoding="unicode")


def robot_urdf(ref: str, graft: tuple[tuple[str, str], ...] = (), package_dirs: tuple[str, ...] = (),
               robot: str = "") -> Path:
    """The URDF the simulator loads: corrected (and grafted) from the source files, in the cache. Every file the
    source URDFs name is checked on each call (a stat each), not only when the text is first made: a mesh deleted
    since is still one line naming it, not a traceback out of SAPIEN."""
    search = search_dirs(tuple(package_dirs), robot)
    stem, text, files = _robot_urdf_text(ref, tuple(graft), search)
    check_files(files, robot)
    return cached_text_file(stem, ".urdf", text)


@lru_cache(maxsize=8)
def _robot_urdf_text(ref: str, graft: tuple[tuple[str, str], ...], search: tuple[Path, ...]):
    """(file stem, corrected URDF text, the files its sources name) for robot_urdf."""
    src = source_urdf(ref)
    text = src.read_text()
    files = urdf_files(text, src, search)
    if graft:
        arm = source_urdf(dict(graft).get("arm", ""))
        files += urdf_files(arm.read_text(), arm, search)
        text = grafted_urdf_text(src, dict(graft), search)
    else:
        text = corrected_urdf_text(text, src, search)
    return src.stem, text, tuple(files)


def collision_drawn_text(text: str) -> str:
    """The same robot drawn with its collision geometry: each link's <visual> elements replaced by copies of its
    <collision> ones (same origin, same geometry). A link without collision geometry keeps its visuals, so that
    everything that hides the scene from the cameras still does."""
    root = ET.fromstring(text)
    for link in root.findall("link"):
        collisions = link.findall("collision")
        if not collisions:
            continue
        for el in link.findall("visual"):
            link.remove(el)
        for el in collisions:
            visual = ET.SubElement(link, "visual")
            for child in el:
                visual.append(child)
    return ET.tostring(root, encoding="unicode")


def drawn_urdf(urdf: Path, draw: str) -> Path:
    """The URDF a world loads for a robot drawn as `robot.camera.draw_robot` says (`collision` or `visual`)."""
    if draw == "visual":
        return urdf
    return cached_text_file(f"{urdf.stem.split('.')[0]}_collision_drawn", ".urdf",
                            collision_drawn_text(urdf.read_text()))


def kinematics_urdf_text(text: str) -> str:
    """placo (pinocchio + urdfdom) wants no mesh geometry and effort/velocity on every <limit>; continuous joints
    become revolute ones with wide limits, so that positions and velocities have the same size."""
    root = ET.fromstring(text)
    for link in root.findall("link"):
        for tag in ("visual", "collision"):
            for el in link.findall(tag):
                link.remove(el)
    for joint in root.findall("joint"):
        if joint.get("type") == "continuous":
            joint.set("type", "revolute")
            lim = joint.find("limit")
            if lim is None:
                lim = ET.SubElement(joint, "limit")
            lim.set("lower", "-1000")
            lim.set("upper", "1000")
        lim = joint.find("limit")
        if lim is not None:
            lim.set("effort", lim.get("effort", "1000"))
            lim.set("velocity", lim.get("velocity", "10"))
    return ET.tostring(root, encoding="unicode")


def kinematics_urdf(model: RobotModel) -> Path:
    path = model.urdf_path()
    return cached_text_file(f"{path.stem.split('.')[0]}_kinematics", ".urdf", kinematics_urdf_text(path.read_text()))


# ---- the agent --------------------------------------------------------------------------------------------------
def body_camera_configs(camera: dict, mount) -> list:
    """The three body cameras, on the robot's camera mount (or, for the floating gripper's vision variant, on a
    kinematic rig standing where that base would be)."""
    import sapien
    from mani_skill.sensors.camera import CameraConfig

    cams = []
    at = [float(x) for x in camera["position"]]
    for i, yaw in enumerate(CAMERA_YAWS):
        q = (sapien.Pose(q=_quat_z(yaw)) * sapien.Pose(q=_quat_y(CAMERA_PITCH))).q
        cams.append(CameraConfig(
            uid=f"body_camera_{i}", pose=sapien.Pose(p=at, q=q), width=camera["width"],
            height=camera["height"], fov=np.deg2rad(camera["fov_deg"]), near=0.05, far=5.0, mount=mount,
            shader_pack=camera["shader"]))
    return cams


def _quat_z(a: float) -> list[float]:
    return [float(np.cos(a / 2)), 0.0, 0.0, float(np.sin(a / 2))]


def _quat_y(a: float) -> list[float]:
    return [float(np.cos(a / 2)), 0.0, float(np.sin(a / 2)), 0.0]
