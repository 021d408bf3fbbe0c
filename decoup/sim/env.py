"""Make the drawer task from a decoup config (the one place that maps config keys to env arguments)."""

from __future__ import annotations

import gymnasium as gym

from decoup.sim.vulkan_probe import render_device_for

FLOATING = "floating_gripper"  # the skill's body; any other agent is the configured robot (robot.name)


def register() -> None:
    """Import the modules whose decorators register the floating gripper and the task (robots are built per world
    from their files: decoup/sim/robots.py)."""
    import decoup.sim.drawer_env  # noqa: F401
    import decoup.sim.floating_gripper  # noqa: F401


def state_layout(cfg, agent: str):
    """The state layout an agent's observations have: the floating gripper's, or the configured robot's."""
    from decoup.sim.robots import model_of
    from decoup.sim.state import LAYOUT, robot_layout

    return LAYOUT if agent == FLOATING else robot_layout(model_of(cfg).dof)


def make_env(cfg, *, agent: str = FLOATING, obs_mode: str = "state", cabinets=None, render_mode=None,
             num_envs: int | None = None, floating_drive=None, **kwargs):
    """`floating_drive` (damping, force limit): the floating gripper's virtual-joint drive; by default
    `rl.floating_drive`, the world a skill trains in. Worlds built for a given skill pass its own (`Policy.drive`)."""
    from decoup.sim import catalog
    from decoup.sim.drawer_env import ENV_ID
    from decoup.sim.floating_gripper import DecoupFloatingGripper
    from decoup.sim.robots import camera_settings, robot_of

    register()
    specs = cabinets if cabinets is not None else catalog.select(cfg.cabinets)
    robot = None if agent == FLOATING else robot_of(cfg)
    if robot is not None and agent != robot.model.name:
        raise ValueError(f"agent {agent!r} is not the configured robot {robot.model.name!r}")
    args = dict(
        cabinets=specs, robot_uids=DecoupFloatingGripper.uid if robot is None else robot.model.uid, robot=robot,
        obs_mode=obs_mode, reward_mode=cfg.sim.reward_mode,
        control_mode="pd_joint_vel", render_mode=render_mode, num_envs=num_envs or cfg.sim.num_envs,
        sim_backend=cfg.sim.backend, render_backend=render_device_for(cfg.sim.render_backend),
        open_extent=cfg.sim.open_extent, max_episode_steps=cfg.sim.max_episode_steps,
        camera=camera_settings(cfg) if robot is None else robot.camera_settings,
        floating_drive=tuple(floating_drive or cfg.rl.floating_drive),
        scale_range=tuple(cfg.cabinets.randomize_scale))
    return gym.make(ENV_ID, **(args | kwargs))


def reference_drive(cfg, skill_drive=None) -> tuple[float, float]:
    """The drive of the floating world a robot follows (robot variants, collect, SAC-robot's demonstrations):
    `robot.reference_drive` when given, else the skill's own training drive (the oracle's: `rl.floating_drive`)."""
    return tuple(cfg.robot.reference_drive or skill_drive or cfg.rl.floating_drive)
