"""The dense reward's stage bonus: the lookup by stage equals ManiSkill1's sum of stage masks for every stage."""

from types import SimpleNamespace

import torch

from decoup.sim import drawer_env as de


def test_stage_bonus_lookup_is_maniskill1_sum_of_masks():
    close = torch.tensor([False, True, True, True])
    open_enough = torch.tensor([False, False, True, True])
    static = torch.tensor([True, True, False, True])
    stage = close.long() + (close & open_enough).long() + (close & open_enough & static).long()
    masks = (-(5.0 + de.VEL_COEF + de.DIST_COEF) + 0.5 * close + (de.VEL_COEF + 2.0) * (close & open_enough)
             + 1.0 * (close & open_enough & static))
    b = len(stage)
    eye = torch.eye(3).expand(b, 3, 3)
    info = dict(hand_link_rot=eye, handle_rot=eye, ee_close_to_handle=close, open_enough=open_enough,
                stage=stage, dist_ee_to_handle=torch.zeros(b, 2), dist_ee_mid_to_handle=torch.zeros(b),
                qvel=torch.zeros(b), opening=torch.zeros(b), link_speed=torch.zeros(b), link_turn=torch.zeros(b))
    env = SimpleNamespace(grasp_rot=torch.eye(3).expand(b, 2, 3, 3), travel=torch.ones(b), open_extent=0.9,
                          _stage_reward=torch.tensor(de.STAGE_REWARD))
    with_lookup = de.DecoupDrawerEnv.compute_dense_reward(env, None, None, info)
    env._stage_reward = torch.zeros(4)
    assert torch.equal(with_lookup, de.DecoupDrawerEnv.compute_dense_reward(env, None, None, info) + masks)
    assert torch.equal(torch.tensor(de.STAGE_REWARD)[stage], masks)
