"""`decoup robots list` and `decoup robots check`: the robots there are files for, and the checks a new one needs."""

from __future__ import annotations

import numpy as np

from decoup.errors import UserError
from decoup.sim import robots

REST_TOL_CM, REST_TOL_DEG = 1.0, 2.0
# A rig that sees more robot than this share of the fused cloud leaves the vision ensembles little of the cabinet
# (the mobile Panda's body fills 38% of it from the start pose).
OCCLUDED_SHARE = 0.75


def print_list(cfg) -> int:
    from rich.console import Console
    from rich.table import Table

    from decoup import config

    default = config.load([]).robot.name
    table = Table(title=f"{len(robots.names())} robots (conf/robot/; pick one with robot=<name>)")
    for col in ("name", "URDF", "QP joints (base + arm)", "fingers", "hand link", "base", "arm limit (rad/s)"):
        table.add_column(col)
    from decoup.errors import UserError

    for name in robots.names():
        try:  # one broken robot file is its own row, not the end of the list
            c = config.load([f"robot={name}"])
            m = robots.model_of(c)
        except UserError as exc:
            table.add_row(name, f"[red]unusable: {exc.cause}[/red]", "", "", "", "", "")
            continue
        urdf = m.urdf if not m.graft else f"{m.urdf}, arm from {dict(m.graft)['arm']}"
        table.add_row(name + (" (default)" if name == default else ""), urdf, f"{len(m.base_joints)} + "
                      f"{len(m.arm_joints)}", ", ".join(m.finger_joints), m.hand_link, str(c.robot.base),
                      f"{c.robot.arm_vel_limit:.3g}")
    Console(width=max(120, Console().width)).print(table)
    return 0


def rest_error(kin, model) -> tuple[float, float]:
    """(cm, deg) between the hand at the rest pose and the floating gripper's start, in the base frame (placo)."""
    from decoup.sim.floating_gripper import HAND_REST_IN_BASE, ROOT_ROT

    rest = dict(model.rest)
    T = kin.hand_pose(np.r_[0.0, 0.0, 0.0, [rest[j] for j in model.lift_and_arm]])
    cm = float(np.linalg.norm(T[:3, 3] - np.asarray(HAND_REST_IN_BASE)) * 100)
    deg = float(np.degrees(np.arccos(np.clip((np.trace(ROOT_ROT.T @ T[:3, :3]) - 1) / 2, -1, 1))))
    return cm, deg


def check(cfg) -> int:
    """The URDF loads in placo and SAPIEN, its frames exist, the rest pose puts the hand at the floating gripper's
    start, and the body cameras see the cabinet. One line per check; exit 2 with the first failure's fix. A file
    without a rest pose (a new robot's) gets one found by IK, printed as the line to paste into it.

    `cfg` is composed inside `robots.rest_optional()` (the command line does), so that a robot file lacking its rest
    pose reaches this check rather than the refusal every other command gives it."""
    import torch
    from rich.console import Console

    from decoup.control.kinematics import RobotKinematics
    from decoup.sim.env import make_env

    console = Console()
    with robots.rest_optional():
        model = robots.model_of(cfg)  # the file's shape, its names and its meshes in the URDF
    console.print(f"robot {model.name}: {model.urdf_path()} (file, names and meshes: ok)")
    kin = RobotKinematics(model)
    console.print(f"placo: loads, {len(kin.joints)} QP joints")
    if model.missing_rest:
        print_ik_rest(kin, model)
    cm, deg = rest_error(kin, model)
    if cm > REST_TOL_CM or deg > REST_TOL_DEG:
        raise UserError(f"robot '{model.name}': its rest pose puts the hand {cm:.1f} cm / {deg:.1f} deg from the "
                        "floating gripper's start", f"set model.rest to {suggest_rest(kin, model)}")
    console.print(f"rest pose (placo): the hand {cm:.2f} cm / {deg:.2f} deg from the floating gripper's start")
    env = make_env(cfg, agent=model.name, obs_mode="pointcloud", num_envs=1)
    try:
        obs, _ = env.reset(seed=0)
        u = env.unwrapped
        p, R = (x[0].numpy() for x in u.hand_pose())
        yaw = float(u.base_yaw[0])
        Rz = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
        from decoup.sim.floating_gripper import HAND_REST_IN_BASE

        want = np.r_[u.base_xy[0].numpy(), 0.0] + Rz @ np.asarray(HAND_REST_IN_BASE)
        sim_cm = float(np.linalg.norm(p - want) * 100)
        if sim_cm > REST_TOL_CM:
            raise UserError(f"robot '{model.name}': in SAPIEN the rest hand is {sim_cm:.1f} cm from the start "
                            "(placo agrees with the file)", "check model.hand_link and model.hand_offset")
        console.print(f"SAPIEN: loads, {u.agent.robot.dof[0]} joints, rest hand {sim_cm:.2f} cm from the start")
        mask = obs["pointcloud"]["mask"][0]
        seen = {k: int(mask[:, i].sum()) for i, k in enumerate(("handle", "drawer", "robot"))}
        if seen["drawer"] + seen["handle"] == 0:
            raise UserError(f"robot '{model.name}': the body cameras see no drawer from the start pose",
                            "set model.camera_mount to a link of the base, or move the cameras (camera.position)")
        console.print(f"cameras: {seen['handle']} handle, {seen['drawer']} drawer and {seen['robot']} robot points "
                      "of 1200")
        if seen["robot"] > OCCLUDED_SHARE * len(mask):
            console.print(f"cameras: warning: the robot's own body fills {seen['robot']} of the {len(mask)} points "
                          "and hides the cabinet from the body-camera rig; vision variants (robot-v) will see "
                          "little of the drawer (move the cameras in the robot's file: camera.position)")
        for _ in range(5):
            env.step(torch.zeros(1, u.single_action_space.shape[0]))
    finally:
        env.close()
    console.print(f"robot {model.name}: ready")
    return 0


def print_ik_rest(kin, model) -> None:
    """A robot file without (all of) its rest pose: the IK one, printed as the YAML line to paste under the file's
    `model:`, then exit 2 (the other commands refuse the file until it has one)."""
    where = f"conf/robot/{model.name}.yaml"
    rest = ik_rest(kin, model)
    if rest is None:
        raise UserError(f"robot '{model.name}': {where} has no complete model.rest, and IK finds no pose putting the "
                        "hand at the floating gripper's start", "check model.hand_link, model.hand_offset and the "
                        "arm's reach (the start is decoup/sim/floating_gripper.py's HAND_REST_IN_BASE)")
    # Plain print, not the console: a rest line wider than the terminal must stay one line to paste.
    print(f"rest pose: {where} has {'an incomplete one' if model.rest else 'none'}; IK on its URDF puts the hand at "
          "the floating gripper's start with this line, to paste under the file's model: section", flush=True)
    print(f"  rest: {rest_yaml(rest)}", flush=True)
    missing = "no model.rest" if not model.rest else f"no rest position for {model.missing_rest[0]}"
    raise UserError(f"robot '{model.name}': {where} has {missing}",
                    "paste the rest: line printed above under its model: section, then run decoup robots check "
                    f"robot={model.name} again")


def rest_yaml(rest: dict[str, float]) -> str:
    """A rest pose as the robot files write it: a YAML flow mapping, 4 decimals."""
    return "{" + ", ".join(f"{j}: {v:.4f}" for j, v in rest.items()) + "}"


def suggest_rest(kin, model, tries: int = 300) -> str:
    """The IK rest pose (ik_rest) written as the robot file's `rest`, or why there is none."""
    rest = ik_rest(kin, model, tries)
    if rest is None:
        return "(no IK solution found: the start pose may be out of this robot's reach)"
    return rest_yaml(rest)


def ik_rest(kin, model, tries: int = 300) -> dict[str, float] | None:
    """Lift and arm positions that put the hand at the floating gripper's start (IK from random starts, the one
    farthest from its joint limits); None when no start converges."""
    from decoup.sim.floating_gripper import HAND_REST_IN_BASE, ROOT_ROT

    T = np.eye(4)
    T[:3, :3], T[:3, 3] = ROOT_ROT, HAND_REST_IN_BASE
    lo, hi = kin.lower.copy(), kin.upper.copy()
    wide = (hi - lo) >= 2 * np.pi - 1e-6
    wide[:3] = False
    rng = np.random.default_rng(0)
    best = None
    for _ in range(tries):
        q = np.r_[0.0, 0.0, 0.0, rng.uniform(np.maximum(lo[3:], -np.pi), np.minimum(hi[3:], np.pi))]
        ok, qq = kin.fixed_base_ik(q, T, iters=200, pos_tol=1e-4, rot_tol=1e-3, movable=slice(3, len(q)))
        if not ok:
            continue
        qq[wide] = (qq[wide] + np.pi) % (2 * np.pi) - np.pi  # the same pose, angles in [-pi, pi]
        rel = np.minimum(qq[3:] - lo[3:], hi[3:] - qq[3:]) / (hi[3:] - lo[3:])
        margin = float(np.min(np.where(wide[3:], 0.5 - np.abs(qq[3:]) / (2 * np.pi), rel)))
        if best is None or margin > best[0]:
            best = (margin, qq)
    if best is None:
        return None
    return {j: float(v) for j, v in zip(model.lift_and_arm, best[1][3:])}
