"""Robots as data: every robot file's rest pose puts the hand where the floating gripper starts, Fetch's base on
Fetch's own kinematics never slides sideways in the QP, the xArm7 graft keeps the Panda hand and drops the Panda
arm, a robot file naming a missing frame is one line (exit 2), and (sim) each robot follows the skill. A robot
from a ROS description package: its package:// meshes resolve as ROS tools resolve them, a missing one is one line
naming it, a file without a rest pose gets one from `decoup robots check` (and a pointer there from every other
command), and (sim) the package's arm grafted onto the mobile base passes the check."""

from __future__ import annotations

import json
import shutil
import xml.etree.ElementTree as ET

import numpy as np
import pytest
import yaml

from decoup import config, paths
from decoup.control.kinematics import RobotKinematics
from decoup.control.qp import WholeBodyController
from decoup.errors import UserError
from decoup.sim import robot_check, robots
from tests import ros_package_fixture as ros
from tests.conftest import assert_user_error, run_cli, run_main

NAMES = robots.names()


def test_the_robots_are_there_and_list():
    assert {"mobile_panda", "fetch", "xarm7_mobile"} <= set(NAMES)
    proc = run_main("robots", "list")
    assert proc.returncode == 0, proc.stderr
    for name in ("mobile_panda", "fetch", "xarm7_mobile", "diff_drive"):
        assert name in proc.stdout


@pytest.mark.parametrize("name", NAMES)
def test_rest_pose_puts_the_hand_at_the_floating_gripper_start(name):
    model = robots.model_of(config.load([f"robot={name}"]))
    cm, deg = robot_check.rest_error(RobotKinematics(model), model)
    assert cm < 0.5 and deg < 1.0, (name, cm, deg)


def test_the_runtime_robot_is_built_once_from_its_section():
    cfg = config.load(["robot=fetch", "robot.arm_vel_limit=2.0"])
    robot = robots.robot_of(cfg)
    assert robots.robot_of(config.load(["robot=fetch", "robot.arm_vel_limit=2.0"])) is robot
    assert robots.model_of(cfg) is robot.model
    assert robot.base == "diff_drive" and robot.camera_settings == robots.camera_settings(cfg)
    n_arm = len(robot.model.arm_joints)
    assert robot.limits.tolist() == list(cfg.robot.base_vel_limit) + [2.0] * n_arm
    np.testing.assert_array_equal(robot.caps, robot.limits * robots.VEL_CAP_MARGIN)  # the margin, applied once
    assert robots.robot_of(config.load(["robot=fetch"])) is not robot  # another section, another robot


def test_fetch_base_never_slides_sideways_on_its_own_kinematics():
    cfg = config.load(["robot=fetch"])
    assert cfg.robot.base == "diff_drive"  # a real Fetch's: the file's default
    robot = robots.robot_of(cfg)
    model = robot.model
    kin = RobotKinematics(model)
    rest = dict(model.rest)
    ctrl = WholeBodyController(robot.limits, "qp", base=robot.base, position_limits=(kin.lower, kin.upper))
    rng = np.random.default_rng(0)
    for _ in range(20):
        q = np.r_[rng.normal(0, 0.5, 2), rng.uniform(-np.pi, np.pi), [rest[j] for j in model.lift_and_arm]]
        J = kin.jacobian(q)
        for z in (True, False):
            res = ctrl.solve(J, 0.05 * rng.normal(size=6), z, q)
            assert abs(ctrl.sideways(q) @ res.qdot) < 1e-6  # the lateral velocity, to solver tolerance


def test_xarm7_graft_has_the_panda_hand_and_not_the_panda_arm():
    model = robots.model_of(config.load(["robot=xarm7_mobile"]))
    root = ET.parse(model.urdf_path()).getroot()
    links = {ln.get("name") for ln in root.findall("link")}
    joints = {j.get("name"): j for j in root.findall("joint")}
    assert {"link_base", "link7", "right_panda_hand", "right_panda_leftfinger", "mobile_base"} <= links
    assert not any(name.startswith("right_panda_link") for name in links)
    assert not any(name.startswith("right_panda_joint") for name in joints)
    assert joints["link7_to_right_panda_hand"].find("parent").get("link") == "link7"
    children = [j.find("child").get("link") for j in root.findall("joint")]
    assert len(children) == len(set(children)) == len(links) - 1  # one tree: every link but the root has a parent


def test_a_robot_file_naming_a_missing_frame_is_one_line(tmp_path, monkeypatch):
    assert_user_error(run_main("robots", "check", "robot=fetch", "robot.model.hand_link=no_such_link"),
                      "hand_link", "no_such_link")
    # a robot file of its own, in a copy of the configuration folder
    conf = tmp_path / "conf"
    shutil.copytree(paths.PACKAGE_CONF, conf)
    text = (conf / "robot" / "fetch.yaml").read_text().replace("name: fetch", "name: fetch_broken")
    (conf / "robot" / "fetch_broken.yaml").write_text(text.replace("hand_link: gripper_link", "hand_link: hand"))
    monkeypatch.setattr(paths, "CONF_DIR", conf)
    assert_user_error(run_main("eval", "robot=fetch_broken", "--check"), "fetch_broken", "hand_link hand")
    assert_user_error(run_main("eval", "robot.name=fetch", "--check"), "robot=fetch")
    # the list shows the broken robot as unusable, and every other robot as it is
    listed = run_main("robots", "list")
    assert listed.returncode == 0, listed.stderr
    assert "unusable" in listed.stdout and "fetch_broken" in listed.stdout and "xarm7_mobile" in listed.stdout


@pytest.mark.parametrize("old,new,key,value", [
    ("finger_range: [0.0, 0.04]", "finger_range: 0.04", "model.finger_range", "0.04"),
    ("hand_offset: [-0.0824,", "hand_offset: [a,", "model.hand_offset[0]", "'a'"),
    ("finger_joints: [", "finger_joints: {a: 1}\n  unused: [", "model.finger_joints", "{'a': 1}"),
], ids=["number-for-list", "text-for-number", "section-for-list"])
def test_a_wrongly_typed_robot_file_names_its_file_key_and_value(tmp_path, monkeypatch, old, new, key, value):
    conf = tmp_path / "conf"
    shutil.copytree(paths.PACKAGE_CONF, conf)
    text = (conf / "robot" / "fetch.yaml").read_text().replace("name: fetch", "name: fetch_typo")
    assert old in text
    (conf / "robot" / "fetch_typo.yaml").write_text(text.replace(old, new, 1))
    monkeypatch.setattr(paths, "CONF_DIR", conf)
    assert_user_error(run_main("robots", "check", "robot=fetch_typo"), "conf/robot/fetch_typo.yaml", key,
                      f"holds {value}")


def test_a_robot_file_that_is_not_yaml_is_one_line_naming_its_line(tmp_path, monkeypatch):
    conf = tmp_path / "conf"
    shutil.copytree(paths.PACKAGE_CONF, conf)
    (conf / "robot" / "twice.yaml").write_text("name: twice\nname: again\n")
    monkeypatch.setattr(paths, "CONF_DIR", conf)
    assert_user_error(run_main("robots", "check", "robot=twice"), "twice.yaml, line 2", "duplicate key")


@pytest.mark.sim
@pytest.mark.parametrize("name", ["fetch", "xarm7_mobile"])
def test_each_robot_follows_the_oracle_and_its_cameras_see_the_cabinet(name, tmp_path):
    check = run_cli("robots", "check", f"robot={name}")
    assert check.returncode == 0 and f"robot {name}: ready" in check.stdout, check.stderr[-2000:]
    assert "hides the cabinet" not in " ".join(check.stdout.split()), check.stdout
    if name == "fetch":  # its head and torso stand in front of the cameras where the mobile Panda carries them
        check = run_cli("robots", "check", f"robot={name}", "robot.camera.position=[-0.1,0.0,1.5]")
        assert "hides the cabinet" in " ".join(check.stdout.split()), check.stdout
    proc = run_cli("eval", "--agent", "robot", f"robot={name}", "policy=oracle", "--split", "train",
                   "eval.episodes=2", "eval.seeds=[0]", "eval.workers=1", f"outputs_dir={tmp_path}")
    assert proc.returncode == 0, proc.stderr[-2000:]
    info = json.loads(next(tmp_path.glob("results/*/eval_info.json")).read_text())["aggregated"]
    assert info["success_rate"] == 1.0 and info["ee_pos_err_cm"] < 2.0, info
    if name == "fetch":
        assert info["max_base_sideways"] < 0.05, info  # its wheels: no sliding in the simulator either


def test_a_robot_drawn_with_its_collision_geometry_keeps_every_shape_that_hides_the_scene():
    from decoup.sim.robots import collision_drawn_text

    urdf = """<robot name="r">
      <link name="a"><visual><geometry><mesh filename="/m/a.glb"/></geometry></visual>
        <collision><origin xyz="0 0 0.1"/><geometry><box size="1 1 1"/></geometry></collision></link>
      <link name="b"><visual><geometry><mesh filename="/m/b.glb"/></geometry></visual></link>
      <link name="c"/></robot>"""
    root = ET.fromstring(collision_drawn_text(urdf))
    links = {ln.get("name"): ln for ln in root.findall("link")}
    (a_visual,) = links["a"].findall("visual")
    assert a_visual.find("geometry/box").get("size") == "1 1 1" and a_visual.find("origin").get("xyz") == "0 0 0.1"
    assert len(links["a"].findall("collision")) == 1
    # No collision geometry: its meshes stay, so it still hides what it hides.
    assert links["b"].find("visual/geometry/mesh").get("filename") == "/m/b.glb"
    assert not links["c"].findall("visual")


def _conf(tmp_path, monkeypatch):
    """A copy of the configuration folder, the one this process reads."""
    conf = tmp_path / "conf"
    shutil.copytree(paths.PACKAGE_CONF, conf)
    monkeypatch.setattr(paths, "CONF_DIR", conf)
    return conf


def _mesh_files(urdf) -> list[str]:
    return [el.get("filename") for el in ET.parse(urdf).getroot().iter("mesh")]


def _printed_rest(stdout: str) -> dict:
    """The `rest:` line `decoup robots check` prints for a file without one, read as YAML."""
    (line,) = [ln for ln in stdout.splitlines() if ln.strip().startswith("rest:")]
    return yaml.safe_load(line.strip())["rest"]


def test_package_meshes_resolve_the_way_ros_tools_do(tmp_path, monkeypatch):
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    # The package the URDF sits in: found walking up, by its folder's name or by its package.xml's <name>.
    for root, folder in ((tmp_path / "ws" / "src", ros.PACKAGE), (tmp_path / "clone", "arm-main")):
        urdf = ros.write_package(root, folder=folder)
        meshes = _mesh_files(robots.robot_urdf(str(urdf)))
        assert len(meshes) == 16 and all(m.startswith(str((root / folder / "meshes").resolve())) for m in meshes)
    # A URDF outside its package: found through model.package_dirs (a folder holding packages, crawled for the
    # package.xml naming it, as rospack crawls), or ROS_PACKAGE_PATH; nowhere is one line naming the package.
    loose = tmp_path / "loose" / "arm.urdf"
    loose.parent.mkdir()
    shutil.copy(tmp_path / "clone" / "arm-main" / "urdf" / "ros_arm.urdf", loose)
    with pytest.raises(UserError, match=f"no package '{ros.PACKAGE}'.*model.package_dirs in conf/robot/mine.yaml"):
        robots.robot_urdf(str(loose), robot="mine")
    found = _mesh_files(robots.robot_urdf(str(loose), package_dirs=(str(tmp_path / "clone"),)))
    assert all(m.startswith(str((tmp_path / "clone" / "arm-main").resolve())) for m in found)
    monkeypatch.setenv("ROS_PACKAGE_PATH", f"{tmp_path / 'not_there'}:{tmp_path / 'ws' / 'src'}")
    found = _mesh_files(robots.robot_urdf(str(loose)))
    assert all(m.startswith(str((tmp_path / "ws" / "src" / ros.PACKAGE).resolve())) for m in found)
    with pytest.raises(UserError, match="model.package_dirs names .*not_there, not a folder"):
        robots.robot_urdf(str(loose), package_dirs=(str(tmp_path / "not_there"),))
    # Relative, file:// and absolute names: from the URDF's folder, as they are.
    box = ros.write_stl(tmp_path / "loose" / "box.stl", ros.box_triangles(0.1))
    for name in ("box.stl", f"file://{box}", str(box)):
        assert robots.resolve_urdf_file(name, loose) == box
    # SAPIEN's own search, kept: a folder named as the package beside one the URDF sits in.
    assert robots.find_package("loose", tmp_path / "ws" / "src" / "x.urdf") == (tmp_path / "loose").resolve()


def test_a_missing_mesh_is_one_line_naming_it_its_urdf_and_the_fix(tmp_path, monkeypatch):
    conf = _conf(tmp_path, monkeypatch)
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    urdf = ros.write_package(tmp_path / "ws" / "src")
    ros.robot_file(conf, "ros_arm", urdf)
    mesh = urdf.parent.parent / "meshes" / "collision" / "link3.stl"
    mesh.unlink()
    assert_user_error(run_main("robots", "check", "robot=ros_arm"), "robot 'ros_arm'", f"mesh file {mesh}",
                      f"{urdf} names it package://{ros.PACKAGE}/meshes/collision/link3.stl", "restore the file")
    # The URDF away from its package: the line names the package and the key that finds it.
    loose = tmp_path / "loose" / "arm.urdf"
    loose.parent.mkdir()
    shutil.copy(urdf, loose)
    ros.robot_file(conf, "ros_loose", loose)
    assert_user_error(run_main("robots", "check", "robot=ros_loose"), f"no package '{ros.PACKAGE}'",
                      "model.package_dirs in conf/robot/ros_loose.yaml")


def test_a_robot_file_without_rest_gets_an_ik_one_from_the_check_and_a_pointer_there_elsewhere(tmp_path,
                                                                                                  monkeypatch):
    conf = _conf(tmp_path, monkeypatch)
    data = yaml.safe_load((conf / "robot" / "xarm7_mobile.yaml").read_text())
    data["name"] = "xarm7_new"
    del data["model"]["rest"]
    path = conf / "robot" / "xarm7_new.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    for command in (("eval", "--agent", "robot"), ("train-rl",), ("collect",)):
        assert_user_error(run_main(*command, "robot=xarm7_new", "--check"),
                          "robot 'xarm7_new': conf/robot/xarm7_new.yaml has no model.rest",
                          "run decoup robots check robot=xarm7_new")
    proc = run_main("robots", "check", "robot=xarm7_new")
    assert_user_error(proc, "conf/robot/xarm7_new.yaml has no model.rest", "paste the rest: line")
    rest = _printed_rest(proc.stdout)
    lift_and_arm = ["linear_actuator_height", *data["model"]["arm_joints"]]
    assert list(rest) == lift_and_arm and all(isinstance(v, float) for v in rest.values())
    # Pasted into the file, the robot loads and its rest pose puts the hand at the floating gripper's start.
    ros.add_rest(path, rest)
    model = robots.model_of(config.load(["robot=xarm7_new"]))
    cm, deg = robot_check.rest_error(RobotKinematics(model), model)
    assert cm < 0.5 and deg < 1.0, (cm, deg)
    # A rest pose lacking a joint: the same, naming the joint.
    ros.add_rest(path, {k: v for k, v in rest.items() if k != "joint4"})
    assert_user_error(run_main("eval", "--agent", "robot", "robot=xarm7_new", "--check"), "model.rest lacks joint4",
                      "decoup robots check robot=xarm7_new")


@pytest.mark.sim
def test_an_arm_from_a_ros_package_grafted_onto_the_mobile_base_passes_the_check(tmp_path, monkeypatch):
    conf = _conf(tmp_path, monkeypatch)
    monkeypatch.setenv("DECOUP_CONF", str(conf))  # the same configuration for the check's own process
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    urdf = ros.write_package(tmp_path / "ws" / "src")
    path = ros.robot_file(conf, "ros_arm_mobile", urdf)
    # A new robot's file: the check finds its rest pose, the file takes it, the check passes.
    first = run_main("robots", "check", "robot=ros_arm_mobile")
    assert_user_error(first, "has no model.rest")
    ros.add_rest(path, _printed_rest(first.stdout))
    check = run_cli("robots", "check", "robot=ros_arm_mobile")
    assert check.returncode == 0 and "robot ros_arm_mobile: ready" in check.stdout, check.stderr[-2000:]
    # One of its meshes gone (a visual one: the cameras draw collision geometry, and still it is checked).
    mesh = urdf.parent.parent / "meshes" / "visual" / "link5.stl"
    mesh.unlink()
    assert_user_error(run_main("robots", "check", "robot=ros_arm_mobile"), f"mesh file {mesh}", str(urdf))
