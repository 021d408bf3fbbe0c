"""The rollout layer: the worlds of a variant, one episode loop with hooks, and one serial-or-parallel runner.

Every stage that runs episodes goes through here: `eval`, `collect`, `oracle`, SAC-robot's demonstrations and the
benchmarks. So every one of them moves the robot the same way, by the `controller` section of the configuration
(kind, look-ahead k, omega1, omega2, track) and `robot.locked_joints`, read here and nowhere else.

Bodies (`Rollout(body=...)`):

    ee      the skill acts on the floating gripper itself (ee-s, ee-v, the oracle stage)
    robot   the robot (robot.name) follows the floating gripper through the whole-body controller (robot-s, robot-v,
            collect, SAC-robot's demonstrations); two worlds, `decoup/control/sync.py`
    direct  a policy drives the robot's joints itself (SAC-robot, BC-robot, BCQ-robot)

An episode is `reset`, then `step` until the episode ends or `max_steps`; hooks see each step (recordings, shard
frames, demonstrations, diagnostics) without the loop knowing what they do.
"""

from __future__ import annotations

import multiprocessing as mp
import time
from collections.abc import Callable, Iterable, Iterator
from typing import Any

import numpy as np

from decoup import threads
from decoup.processes import raise_if_stopped
from decoup.sim.episode import EpisodeTally

BODIES = ("ee", "robot", "direct")


class Hook:
    """Per-episode callbacks of `Rollout.episode`; override what you need."""

    def reset(self, rollout: Rollout, obs) -> None:
        """After both worlds reset; `obs` is the acting world's first observation."""

    def before_step(self, rollout: Rollout, t: int, obs) -> None:
        """Before step t, with the observation the step acts on."""

    def after_step(self, rollout: Rollout, t: int, out: tuple) -> None:
        """After step t, with its (obs, reward, terminated, truncated, info)."""

    def end(self, rollout: Rollout, record: dict) -> None:
        """After the last step; may add fields to the episode's record."""


def tracker(cfg, float_env, robot_env, driver):
    """The robot following `driver` in `float_env` (a `RobotTracker`), moved as the `controller` section says."""
    from decoup.control.sync import RobotTracker

    c, joints = cfg.controller, robot_env.unwrapped.robot.model.qp_joints
    return RobotTracker(float_env, robot_env, driver, c.kind, c.lookahead_k, c.omega1, c.omega2,
                        locked=[joints.index(j) for j in cfg.robot.locked_joints], track=c.track,
                        lookahead_every=c.lookahead_every)


class Rollout:
    """One variant's worlds, built once per process, and its episode loop.

    skill: None (the scripted oracle), a policy (`decoup.rl.policy.Policy`) or an il-policy (`body="direct"`).
    estimator: a `decoup.vision.estimator` whose estimate replaces the skill's object state (ee-v, robot-v).
    noise: std of seeded Gaussian noise on the skill's actions (collect's exploration), reseeded per episode.
    handle: (offset, noise) by which the handle position the skill is given is moved (ablations; true state only).
    robot_env: the robot world to follow the skill in, when the caller has built it (SAC-robot's TorchRL env).
    """

    def __init__(self, cfg, specs, skill, body: str, *, obs_mode: str = "state", estimator=None, noise: float = 0.0,
                 handle: tuple = ((), 0.0), robot_env=None):
        from decoup.control.sync import (
            HandlePerturbation,
            NoisyDriver,
            OracleDriver,
            PolicyDriver,
            VisionDriver,
        )
        from decoup.sim.env import make_env, reference_drive
        from decoup.sim.opener import Oracle

        if body not in BODIES:
            raise ValueError(f"body {body!r} is not one of {BODIES}")
        threads.for_simulation()
        self.cfg, self.specs, self.body, self.estimator = cfg, specs, body, estimator
        drive = getattr(skill, "drive", None)  # a skill acts in a world with the drive it trained with
        self.float_env = self.env = self.tracker = None
        self._own = []
        one = dict(cabinets=specs, num_envs=1)  # the episode loop and the tracker drive single envs
        if body == "direct":
            self.env = self._make(make_env(cfg, agent=cfg.robot.name, obs_mode=obs_mode, **one))
        elif body == "robot":
            self.float_env = self._make(make_env(cfg, floating_drive=reference_drive(cfg, drive), **one))
            self.env = robot_env if robot_env is not None else self._make(
                make_env(cfg, agent=cfg.robot.name, obs_mode=obs_mode, **one))
        else:
            self.float_env = self.env = self._make(make_env(cfg, obs_mode=obs_mode, floating_drive=drive, **one))
        if body == "direct":
            from decoup.il.policy import ILDriver

            driver = ILDriver(skill) if hasattr(skill, "algo") else PolicyDriver(skill)
        else:
            driver = OracleDriver(Oracle(self.float_env)) if skill is None else PolicyDriver(skill)
        self.reseeded = []  # drivers with noise: seeded by the episode's reset seed
        if list(handle[0]) or handle[1] > 0:
            driver = HandlePerturbation(driver, *handle)
            self.reseeded.append(driver)
        if noise > 0:
            driver = NoisyDriver(driver, noise)
            self.reseeded.append(driver)
        if estimator is not None:
            driver = VisionDriver(driver, estimator)
        self.driver = driver
        if body == "robot":
            self.tracker = tracker(cfg, self.float_env, self.env, driver)
        self.on_robot = body != "ee"

    def _make(self, env):
        self._own.append(env)
        return env

    @property
    def acting(self):
        """The world whose agent the episode's observations and rewards are of (the robot's, when there is one)."""
        return self.env.unwrapped

    @property
    def floating(self):
        """The floating gripper's world (None for direct control)."""
        return self.float_env.unwrapped if self.float_env is not None else None

    def reset(self, seed: int, options: dict):
        for d in self.reseeded:  # an episode's noise is the same whatever ran before it
            d.reseed(seed)
        if self.tracker is not None:
            return self.tracker.reset(seed, options)
        out = self.env.reset(seed=seed, options=options)
        self.driver.reset()
        return out

    def step(self, obs) -> tuple:
        """One control step from observation `obs`: (obs, reward, terminated, truncated, info)."""
        if self.tracker is not None:
            return self.tracker.step()
        if hasattr(self.driver, "observe"):
            self.driver.observe(obs["pointcloud"])
        return self.env.step(self.driver.act(self.env.unwrapped, obs))

    def last_action(self):
        """The robot's 13-D normalized action of the last step, as demonstrations record it (robot body)."""
        return self.tracker.last_action if self.tracker is not None else None

    def episode(self, seed: int, options: dict, max_steps: int | None = None,
                hooks: Iterable[Hook] = ()) -> tuple[dict, dict]:
        """(record, trace) of one episode. record: success, length, return, opening, reach, grasp, wall time, and
        on the robot its tracking and joint-velocity figures; trace: per-step joint velocities and hand positions
        (robot bodies)."""
        hooks = list(hooks)
        t0 = time.perf_counter()
        obs, _ = self.reset(seed, options)
        for h in hooks:
            h.reset(self, obs)
        tally, trace = EpisodeTally(), dict(qdot=[], ee_pos=[])
        for t in range(max_steps or self.cfg.sim.max_episode_steps):
            raise_if_stopped()
            for h in hooks:
                h.before_step(self, t, obs)
            out = self.step(obs)
            obs, r, term, trunc, info = out
            tally.add(r, info)
            if self.on_robot:
                u = self.acting
                trace["qdot"].append(u.agent.qp_qvel()[0].numpy().astype(np.float32))
                trace["ee_pos"].append(u.hand_pose()[0][0].numpy().astype(np.float32))
            for h in hooks:
                h.after_step(self, t, out)
            if bool(term[0]) or bool(trunc[0]):
                break
        record = dict(**tally.record(), wall_s=time.perf_counter() - t0)
        trace = {k: np.asarray(v, dtype=np.float32) for k, v in trace.items()}
        if self.tracker is not None:
            record |= self.tracker.log.summary()
        elif self.on_robot:
            n_base = len(self.acting.robot.model.base_joints)
            record["max_qdot"] = float(np.abs(trace["qdot"][:, n_base:]).max(initial=0.0))
        if self.estimator is not None:
            record |= self.estimator.episode_errors()
        for h in hooks:
            h.end(self, record)
        return record, trace

    def close(self) -> None:
        for env in self._own:
            env.close()


# ---- serial or parallel ------------------------------------------------------------------------------------
_STATE: Any = None


def _init(factory: Callable, args: tuple) -> None:
    from decoup.processes import die_with_parent

    global _STATE
    die_with_parent()
    _STATE = factory(*args)


def _call(job):
    return job, _STATE(job)


def run_jobs(factory: Callable, args: tuple, jobs: list, workers: int = 1, ordered: bool = True,
             local: dict | None = None) -> Iterator[tuple[Any, Any]]:
    """(job, result) for every job: `factory(*args)` builds a worker (callable on a job, with `close()`) once per
    process, in this process when workers <= 1, else in each of `workers` spawned processes (the factory and
    args must pickle: a module-level function and plain data). `local`: extra keyword arguments for the worker
    built in this process (progress callbacks). `ordered=False` yields results as they finish."""
    if not jobs:
        return
    if workers <= 1:
        worker = factory(*args, **(local or {}))
        try:
            for job in jobs:
                yield job, worker(job)
        finally:
            worker.close()
        return
    with mp.get_context("spawn").Pool(min(workers, len(jobs)), initializer=_init, initargs=(factory, args)) as pool:
        yield from (pool.imap if ordered else pool.imap_unordered)(_call, jobs)
