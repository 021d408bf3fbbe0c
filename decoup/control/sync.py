"""Two worlds, one skill: the floating gripper acts in its own simulation, the robot follows in another.

Clocks: both envs step at the same control rate (dt = 0.05 s); robot step t and floating step t are the same
instant. Frames: both worlds share one world frame (cabinet at the origin, robot root at the origin, its base a
set of joints), so poses pass between them unchanged. The floating world's virtual joints have the drive
of `sim.env.reference_drive` (by default the skill's training world's).

Each control step (`RobotTracker.step`):
1. mirror the robot into the floating world: cabinet joint positions/velocities, the gripper's virtual joints
   set so its hand is where the robot's hand is (and moving as it moves), the fingers;
2. `qp` only: roll the skill k steps ahead in the floating world from there and ask whether the arm alone
   (base fixed) reaches that pose (z), then restore the floating world; every `lookahead_every`-th step, the
   answer kept in between;
3. the skill acts once in the floating world; x_h,t+dt is the hand pose that step drives the hand to
   (`track=commanded`, the default) or the pose it reached (`track=reached`);
4. ẋ_ee,d = (x_h,t+dt - x_ee,t) / dt; the controller turns it into joint velocities; the robot steps with them
   and with the skill's finger targets.

Why `commanded`: where the floating hand presses on a handle, its drive stops it short of the commanded pose, and
the push is what holds and pulls the handle. A robot sent to the reached pose gets there without pushing, so the
contact the skill relied on is lost; sent to the commanded pose, its arm drives push as the floating hand's did. In
free space the two poses are the same (BENCHMARKS.md, "Defaults checked on val").
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch
from scipy.spatial.transform import Rotation

from decoup.control.kinematics import RobotKinematics
from decoup.control.qp import N_BASE, YAW, WholeBodyController, base_motion_share
from decoup.sim.floating_gripper import DecoupFloatingGripper as FG


class PolicyDriver:
    """A policy artifact as the skill: deterministic action from the floating world's state observation."""

    def __init__(self, policy):
        self.policy = policy

    def act(self, env, obs) -> torch.Tensor:
        return self.policy.act(obs["extra"]["state"] if isinstance(obs, dict) else obs)

    def reset(self) -> None:
        pass

    def get_state(self):
        return None

    def set_state(self, state) -> None:
        pass


class OracleDriver:
    """The scripted opener as the skill (privileged: it reads the floating world directly)."""

    def __init__(self, oracle):
        self.oracle = oracle

    def act(self, env, obs) -> torch.Tensor:
        return self.oracle.act()

    def reset(self) -> None:
        self.oracle.reset()

    def get_state(self):
        return self.oracle.phase.clone(), self.oracle.timer.clone()

    def set_state(self, state) -> None:
        self.oracle.phase, self.oracle.timer = state[0].clone(), state[1].clone()


class _SeededWrapper:
    """A driver around another with a noise generator of its own, seeded per episode (`reseed`); the generator is
    part of the look-ahead state, so the look-ahead sees the noise the step will get."""

    def __init__(self, driver):
        self.driver, self.gen = driver, torch.Generator()

    def reseed(self, seed: int) -> None:
        self.gen.manual_seed(seed)

    def reset(self):
        self.driver.reset()

    def get_state(self):
        return self.driver.get_state(), self.gen.get_state()

    def set_state(self, state):
        self.driver.set_state(state[0])
        self.gen.set_state(state[1])


class NoisyDriver(_SeededWrapper):
    """Gaussian noise on a skill's normalized actions (collect's exploration)."""

    def __init__(self, driver, std: float):
        super().__init__(driver)
        self.std = std

    def act(self, env, obs):
        a = self.driver.act(env, obs)
        return (a + self.std * torch.randn(a.shape, generator=self.gen)).clamp(-1, 1)


class HandlePerturbation(_SeededWrapper):
    """The skill given the true state with its handle position moved: a constant offset (m, world frame) plus fresh
    Gaussian noise per step and axis (`eval.handle_offset`, `eval.handle_noise`)."""

    def __init__(self, driver, offset, noise: float):
        from decoup.sim.state import LAYOUT

        super().__init__(driver)
        self.noise = noise
        self.offset = torch.as_tensor(list(offset) or [0.0, 0.0, 0.0], dtype=torch.float32)
        start = LAYOUT.slices["handle_pose"].start
        self.position = slice(start, start + 3)

    def act(self, env, obs):
        state = (obs["extra"]["state"] if isinstance(obs, dict) else obs).clone()
        moved = self.offset + self.noise * torch.randn(state.shape[0], 3, generator=self.gen)
        state[:, self.position] += moved.to(state.dtype)
        return self.driver.act(env, state)


class VisionDriver:
    """A skill that sees the object through the vision ensembles: before it acts, the object part of its state is
    replaced by the estimate from the latest point cloud (`observe`). During the QP's look-ahead the estimate stays
    the one of the current step: the look-ahead only decides the joint weighting."""

    def __init__(self, driver, estimator):
        self.driver, self.estimator = driver, estimator

    def observe(self, pointcloud: dict) -> None:
        self.estimator.observe(pointcloud)

    def act(self, env, obs) -> torch.Tensor:
        state = obs["extra"]["state"] if isinstance(obs, dict) else obs
        return self.driver.act(env, self.estimator.substitute(state))

    def reset(self) -> None:
        self.driver.reset()
        self.estimator.reset()

    def get_state(self):
        return self.driver.get_state()

    def set_state(self, state) -> None:
        self.driver.set_state(state)


def mirror(float_u, robot_u) -> None:
    """Put the floating world into the robot world's state (cabinet, hand pose and twist, fingers)."""
    float_u.cabinet.set_qpos(robot_u.cabinet.get_qpos())
    float_u.cabinet.set_qvel(robot_u.cabinet.get_qvel())
    p, R = robot_u.hand_pose()
    q6 = FG.qpos_for_pose(p, R)
    v_origin, w = robot_u.agent.hand_origin_velocity()  # the virtual joints move the hand frame's origin
    qd6 = FG.joint_velocity_for_twist(q6, v_origin, w)
    fq, fqd = robot_u.agent.skill_fingers()
    float_u.agent.robot.set_qpos(torch.cat([q6, fq], 1))
    float_u.agent.robot.set_qvel(torch.cat([qd6, fqd], 1))


def pose_error(p_a, R_a, p_b, R_b) -> tuple[float, float]:
    """Position (cm) and rotation (deg) between two poses."""
    rot = Rotation.from_matrix(R_b @ R_a.T).magnitude()
    return float(np.linalg.norm(p_b - p_a) * 100), float(np.degrees(rot))


@dataclass
class StepLog:
    pos_err_cm: list = field(default_factory=list)
    rot_err_deg: list = field(default_factory=list)
    qdot_abs_max: list = field(default_factory=list)
    at_limit: list = field(default_factory=list)
    sigma_min: list = field(default_factory=list)
    solve_s: list = field(default_factory=list)
    base_share: list = field(default_factory=list)
    sideways: list = field(default_factory=list)  # the base's measured velocity across its heading (m/s)
    feasible: list = field(default_factory=list)
    z: list = field(default_factory=list)

    def summary(self) -> dict:
        a = {k: np.asarray(v, dtype=float) for k, v in self.__dict__.items()}
        q = lambda x, p: float(np.percentile(x, p)) if len(x) else float("nan")  # noqa: E731
        return dict(ee_pos_err_cm=q(a["pos_err_cm"], 50), ee_pos_err_cm_p95=q(a["pos_err_cm"], 95),
                    ee_rot_err_deg=q(a["rot_err_deg"], 50), max_qdot=float(a["qdot_abs_max"].max(initial=0)),
                    share_at_vel_limit=float(a["at_limit"].mean()) if len(a["at_limit"]) else 0.0,
                    min_sigma_arm=float(a["sigma_min"].min(initial=np.inf)),
                    qp_solve_ms_p50=q(a["solve_s"], 50) * 1e3, qp_solve_ms_p99=q(a["solve_s"], 99) * 1e3,
                    base_motion_share=float(a["base_share"].mean()) if len(a["base_share"]) else 0.0,
                    max_base_sideways=float(np.abs(a["sideways"]).max(initial=0)),
                    qp_feasible=float(a["feasible"].mean()) if len(a["feasible"]) else 1.0,
                    lookahead_reachable=float(a["z"].mean()) if len(a["z"]) else float("nan"))


class RobotTracker:
    """Drives the robot env from a skill acting in the floating env (both single-env, CPU)."""

    def __init__(self, float_env, robot_env, driver, controller: str = "qp", k: int = 10, omega1: float = 20.0,
                 omega2: float = 0.1, locked: list[int] | tuple[int, ...] = (), track: str = "commanded",
                 lookahead_every: int = 1):
        self.fe, self.re = float_env.unwrapped, robot_env.unwrapped
        self.robot_env = robot_env
        self.driver, self.k, self.kind, self.track = driver, k, controller, track
        self.every = lookahead_every
        robot = self.re.robot
        self.kin = RobotKinematics(robot.model)
        self.limit = robot.limits
        self.dt = 1.0 / self.re.control_freq
        self.ctrl = WholeBodyController(robot.caps, controller, omega1, omega2, locked=locked,
                                        position_limits=(self.kin.lower, self.kin.upper), dt=self.dt, base=robot.base)

    def reset(self, seed: int, options: dict):
        obs_r, info = self.robot_env.reset(seed=seed, options=options)
        self.fe.reset(seed=seed, options=options)
        self.driver.reset()
        self.log = StepLog()
        self.t, self.z = 0, None
        self._observe(obs_r)
        return obs_r, info

    def _observe(self, obs_r) -> None:
        """Vision skills see the robot's point cloud (robot-v)."""
        if hasattr(self.driver, "observe"):
            self.driver.observe(obs_r["pointcloud"])

    def _float_obs(self):
        return self.fe.get_obs()

    def look_ahead(self, q: np.ndarray) -> bool:
        """Roll the skill k steps in the floating world; can the fixed-base arm reach the pose it ends at?"""
        saved, dstate = self.fe.get_state_dict(), self.driver.get_state()
        obs = self._float_obs()
        with self.fe.rewardless():
            for _ in range(self.k):
                obs, *_ = self.fe.step(self.driver.act(self.fe, obs))
        p, R = self.fe.hand_pose()
        self.fe.set_state_dict(saved)
        self.driver.set_state(dstate)
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R[0].numpy(), p[0].numpy()
        return self.kin.fixed_base_ik(q, T)[0]

    def step(self):
        re, fe = self.re, self.fe
        mirror(fe, re)
        q6 = fe.agent.robot.get_qpos()[0, :6].numpy().astype(float)  # the floating hand where the robot's is
        q = re.agent.qp_qpos()[0].numpy().astype(float)
        if self.kind == "qp" and self.t % self.every == 0:
            self.z = self.look_ahead(q)
        z, self.t = self.z, self.t + 1
        action_f = self.driver.act(fe, self._float_obs())
        fe.step(action_f)
        p_h, R_h = (x[0].numpy().astype(float) for x in fe.hand_pose())  # reached
        p_t, R_t = (p_h, R_h) if self.track == "reached" else FG.commanded_pose(q6, action_f[0].numpy(), self.dt)
        T_ee = self.kin.hand_pose(q)
        v = (p_t - T_ee[:3, 3]) / self.dt
        w = Rotation.from_matrix(R_t @ T_ee[:3, :3].T).as_rotvec() / self.dt
        J = self.kin.jacobian()
        res = self.ctrl.solve(J, np.r_[v, w], z, q)
        self.last_problem = (J, np.r_[v, w], z, q)  # what the controller solved this step (benchmarks/qp.py)
        action = torch.cat([torch.as_tensor(res.qdot / np.maximum(self.limit, 1e-9), dtype=torch.float32).clamp(-1, 1),
                            action_f[0, -2:].float()])[None]
        self.last_action = action  # the robot's normalized action (base, arm, fingers): what demonstrations record
        out = self.robot_env.step(action)
        # Metrics of this step.
        p_r, R_r = (x[0].numpy().astype(float) for x in re.hand_pose())
        pe, rerr = pose_error(p_h, R_h, p_r, R_r)  # against the pose the floating hand reached: its motion
        qd = re.agent.qp_qvel()[0].numpy()
        self._observe(out[0])
        log = self.log
        log.pos_err_cm.append(pe)
        log.rot_err_deg.append(rerr)
        log.qdot_abs_max.append(float(np.abs(qd[N_BASE:]).max()))
        free = self.ctrl.limit > 0  # locked joints sit at their (zero) bound by construction: not counted
        log.at_limit.append(bool(np.any(np.abs(res.qdot[free]) >= 0.99 * self.ctrl.limit[free])))
        log.sigma_min.append(float(np.linalg.svd(J[:, N_BASE:], compute_uv=False).min()))
        log.solve_s.append(res.solve_s)
        log.base_share.append(base_motion_share(J, res.qdot))
        yaw = float(re.agent.qp_qpos()[0, YAW])
        log.sideways.append(float(-np.sin(yaw) * qd[0] + np.cos(yaw) * qd[1]))
        log.feasible.append(res.feasible)
        if z is not None:
            log.z.append(z)
        return out
