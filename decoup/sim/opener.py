"""A scripted drawer opener for the floating gripper, from privileged state: align to the handle's grasp frame,
approach from the front, close the fingers, pull along the joint axis, stop. Batched over environments.

It proves the task is solvable and that reward and success agree, and it seeds data collection and tests.
"""

from __future__ import annotations

import torch

from decoup.sim.floating_gripper import DecoupFloatingGripper as FG

TCP_OFFSET = 0.1034  # panda_hand -> panda_hand_tcp, along hand z
PRE_GRASP = 0.10  # m in front of the handle before the final approach
GRASP_DEPTH = 0.004  # push the TCP this far past the grasp-box centre
K_POS, K_ROT = 8.0, 5.0  # 1/s proportional gains
PHASES = ("align", "approach", "close", "pull", "hold")


def _rotvec(R: torch.Tensor) -> torch.Tensor:
    """Axis-angle vector of batched rotation matrices."""
    angle = torch.arccos(((R.diagonal(dim1=1, dim2=2).sum(-1) - 1) / 2).clamp(-1 + 1e-6, 1 - 1e-6))
    axis = torch.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], 1)
    return axis / (2 * torch.sin(angle)[:, None]).clamp(min=1e-6) * angle[:, None]


class Oracle:
    def __init__(self, env):
        self.env = env.unwrapped
        self.phase = torch.zeros(self.env.num_envs, dtype=torch.long)
        self.timer = torch.zeros(self.env.num_envs, dtype=torch.long)

    def reset(self):
        self.phase.zero_()
        self.timer.zero_()

    def act(self) -> torch.Tensor:
        """The action for the env's present state, read from its latest success test (`last_evaluation`): call it
        after a step, reset or observation of the env, as every driver does."""
        e = self.env
        info = e.last_evaluation
        hand_p, hand_R = info["hand_link_pos"], info["hand_link_rot"]  # the floating gripper's hand is its link
        handle_p, link_R = info["handle_pos"], info["handle_rot"]
        targets = link_R[:, None] @ e.grasp_rot  # two symmetric grasp frames
        ang = torch.stack([torch.arccos(((torch.einsum("bij,bij->b", hand_R, targets[:, k]) - 1) / 2).clamp(-1, 1))
                           for k in range(2)], 1)
        R_goal = torch.where((ang[:, 0] <= ang[:, 1])[:, None, None], targets[:, 0], targets[:, 1])
        approach = R_goal[:, :, 2]  # hand z at the goal: into the cabinet
        axis = info["joint_axis"]
        tcp = hand_p + hand_R[:, :, 2] * TCP_OFFSET

        grasp_p = handle_p + approach * GRASP_DEPTH
        pre_p = handle_p - approach * PRE_GRASP
        rot_err = _rotvec(R_goal @ hand_R.transpose(1, 2))
        ph = self.phase
        # Phase transitions.
        aligned = (rot_err.norm(dim=1) < 0.08) & ((tcp - pre_p).norm(dim=1) < 0.02)
        ph = torch.where((ph == 0) & aligned, 1, ph)
        at_handle = (tcp - grasp_p).norm(dim=1) < 0.008
        ph = torch.where((ph == 1) & at_handle, 2, ph)
        self.timer = torch.where(ph == 2, self.timer + 1, torch.zeros_like(self.timer))
        ph = torch.where((ph == 2) & (self.timer > 6), 3, ph)
        far_enough = info["opening"] >= (e.open_extent + 0.04) * e.travel
        ph = torch.where((ph == 3) & far_enough, 4, ph)
        self.phase = ph

        goal = torch.where((ph == 0)[:, None], pre_p, grasp_p)
        v = K_POS * (goal - tcp)
        # Pulling: move out along the joint axis, keep the TCP on the handle laterally.
        pull_v = axis * 0.25 + K_POS * ((grasp_p - tcp) - ((grasp_p - tcp) * axis).sum(1, keepdim=True) * axis)
        v = torch.where((ph == 3)[:, None], pull_v, v)
        v = torch.where((ph == 4)[:, None], torch.zeros_like(v), v)
        w = K_ROT * rot_err
        w = torch.where((ph == 4)[:, None], torch.zeros_like(w), w)
        # The joints move the hand origin: subtract the TCP's lever-arm velocity.
        v_hand = v - torch.cross(w, tcp - hand_p, dim=1)
        qpos = e.agent.robot.get_qpos()
        jv = FG.joint_velocity_for_twist(qpos, v_hand, w)
        finger = torch.where((ph >= 2)[:, None], torch.full_like(v[:, :1], -0.01), torch.full_like(v[:, :1], 0.04))
        return FG.normalize_action(jv, finger)
