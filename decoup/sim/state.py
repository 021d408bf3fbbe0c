"""The paper's state vector s = [s_o, s_ee] as a named, versioned layout.

Policies and vision models record `LAYOUT.version` in their artifacts; a mismatch is refused on load. Change
the layout only together with its version string.

s_o (object, 37): what the vision ensembles estimate
    cab_pose          cabinet base pose (position, quaternion wxyz), world frame             7
    link_pose         target drawer link pose now                                             7
    link_open_pose    target drawer link pose when fully open                                 7
    handle_pose       handle grasp-box pose now                                               7
    handle_open_pose  handle grasp-box pose when fully open                                   7
    travel            full travel of the target drawer (m)                                    1
    opening           current opening (m)                                                     1
s_ee (agent, 24): the floating gripper's proprioception
    vq_pos, vq_vel    virtual joint positions and velocities (3 prismatic + 3 revolute)     6 + 6
    finger_pos        both fingers' world positions                                           6
    finger_vel        both fingers' world linear velocities                                   6
"""

from __future__ import annotations

from dataclasses import dataclass

import torch


@dataclass(frozen=True)
class StateLayout:
    version: str
    fields: tuple[tuple[str, int], ...]
    static: tuple[str, ...]  # s_o fields constant within an episode (the static ensemble's targets)
    dynamic: tuple[str, ...]  # s_o fields that change (the dynamic ensemble's targets)

    @property
    def dim(self) -> int:
        return sum(n for _, n in self.fields)

    @property
    def slices(self) -> dict[str, slice]:
        out, i = {}, 0
        for name, n in self.fields:
            out[name] = slice(i, i + n)
            i += n
        return out

    def pack(self, parts: dict[str, torch.Tensor]) -> torch.Tensor:
        missing = [n for n, _ in self.fields if n not in parts]
        if missing:
            raise KeyError(f"state fields missing: {missing}")
        vec = torch.cat([parts[n].reshape(parts[n].shape[0], -1).float() for n, _ in self.fields], dim=1)
        if vec.shape[1] != self.dim:
            raise ValueError(f"state has {vec.shape[1]} values, layout {self.version} has {self.dim}")
        return vec

    def unpack(self, vec: torch.Tensor) -> dict[str, torch.Tensor]:
        return {name: vec[..., s] for name, s in self.slices.items()}

    @property
    def object_dim(self) -> int:
        return sum(n for name, n in self.fields if name in self.static + self.dynamic)

    def describe(self) -> list[dict]:
        return [{"name": n, "start": s.start, "stop": s.stop} for n, s in self.slices.items()]


OBJECT_FIELDS = (("cab_pose", 7), ("link_pose", 7), ("link_open_pose", 7), ("handle_pose", 7),
                 ("handle_open_pose", 7), ("travel", 1), ("opening", 1))
STATIC = ("cab_pose", "link_open_pose", "handle_open_pose", "travel")
DYNAMIC = ("link_pose", "handle_pose", "opening")

LAYOUT = StateLayout(
    version="decoup-state-v1",
    fields=OBJECT_FIELDS + (("vq_pos", 6), ("vq_vel", 6), ("finger_pos", 6), ("finger_vel", 6)),
    static=STATIC, dynamic=DYNAMIC,
)



def robot_layout(dof: int) -> StateLayout:
    """A robot acting directly (SAC-robot, BC-robot, BCQ-robot): s_o, then the robot's joint positions and velocities
    (all its joints, in the simulator's order) instead of the virtual joints."""
    return StateLayout(
        version="decoup-robot-state-v1" if dof == 13 else f"decoup-robot-state-v1-dof{dof}",
        fields=OBJECT_FIELDS + (("robot_qpos", dof), ("robot_qvel", dof), ("finger_pos", 6), ("finger_vel", 6)),
        static=STATIC, dynamic=DYNAMIC,
    )


ROBOT_LAYOUT = robot_layout(13)  # the mobile Panda's: the robot of the IL baselines' demonstrations


def layout_of(dim: int) -> StateLayout:
    """The layout of a state vector of `dim` entries: the floating gripper's, or a robot's with that many joints
    (robot layouts have 2 x dof entries where the floating gripper has its 12 virtual-joint entries)."""
    if dim == LAYOUT.dim:
        return LAYOUT
    dof, odd = divmod(dim - (LAYOUT.dim - 12), 2)
    if odd or dof < 1:
        raise ValueError(f"no state layout has {dim} entries")
    return robot_layout(dof)
