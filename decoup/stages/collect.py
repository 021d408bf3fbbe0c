"""`decoup collect`: the mobile Panda follows the floating gripper (a skill with exploration noise: the oracle or
a policy artifact) on cabinets of the split, from randomized start poses; every robot step is a frame pairing
the fused 1200-point cloud of its body cameras with the ground-truth object state s_o.

Episodes are grouped into MCAP shards (decoup/viz/mcap_io.py) under <outputs_dir>/collect/.work/<key>/. A shard
is written to a `.tmp` file and renamed when complete; `resume=true` keeps the complete shards of a killed run
and redoes the partial one. The finished set is published as a `dataset` artifact (shards, frame counts,
sha256 in the manifest).

`collect.demos=true` records demonstrations for BC-robot / BCQ-robot (`decoup train-il`): each frame is then the
observation *before* a step (cloud, object state, hand poses) with an `/action` message holding the 13-D action
the robot was sent, the reward and terminated/truncated that followed, and the robot's state vector
(ROBOT_LAYOUT); episodes carry their success in the metadata, and the manifest says `demos: true`.
"""

from __future__ import annotations

import json
import os
import shutil
import time
from pathlib import Path

import torch
from rich.console import Console

from decoup import config, seeds, threads
from decoup.artifacts import ArtifactStore
from decoup.errors import UserError
from decoup.processes import claim, die_with_parent
from decoup.progress import progress
from decoup.sim import catalog
from decoup.sim.state import DYNAMIC, LAYOUT, OBJECT_FIELDS, ROBOT_LAYOUT, STATIC

KIND = "dataset"
SCHEMA_VERSION = 1
STATE_FIELDS = tuple(name for name, _ in OBJECT_FIELDS)
COLLECT_KEYS = ("seed", "cabinets", "robot", "sim", "collect")


class NoisyDriver:
    """Adds seeded Gaussian noise to a skill's actions; the noise generator is part of the look-ahead state."""

    def __init__(self, driver, std: float, seed: int):
        self.driver, self.std = driver, std
        self.gen = torch.Generator().manual_seed(seed)

    def act(self, env, obs):
        a = self.driver.act(env, obs)
        if self.std > 0:
            a = (a + self.std * torch.randn(a.shape, generator=self.gen)).clamp(-1, 1)
        return a

    def reset(self):
        self.driver.reset()

    def get_state(self):
        return self.driver.get_state(), self.gen.get_state()

    def set_state(self, state):
        self.driver.set_state(state[0])
        self.gen.set_state(state[1])


def run_key(cfg) -> str:
    return config.digest(config.key_sections(cfg, COLLECT_KEYS, drop=("collect.workers",)))


def episode_reset(cfg, e: int, n_cabinets: int) -> tuple[int, dict]:
    """Episode e's reset seed and options (its cabinet), as collect runs it."""
    return seeds.collect(cfg.seed, e), dict(reconfigure=True, cabinet_index=e % n_cabinets)


def shard_plan(cfg) -> list[list[int]]:
    n, per = cfg.collect.episodes, cfg.collect.episodes_per_shard
    return [list(range(s, min(s + per, n))) for s in range(0, n, per)]


class ShardMaker:
    """Builds the two worlds once and writes shards of episodes."""

    def __init__(self, cfg, store_root: Path):
        from decoup.control.sync import OracleDriver, PolicyDriver, RobotTracker
        from decoup.rl import policy as policy_mod
        from decoup.sim.env import make_env, reference_drive
        from decoup.sim.joints import ARM_JOINTS, BASE_JOINTS
        from decoup.sim.oracle import Oracle

        threads.for_simulation()
        self.cfg = cfg
        self.specs = catalog.select(cfg.cabinets)
        skill = None if cfg.collect.skill == "oracle" else policy_mod.load(
            ArtifactStore(store_root), cfg.collect.skill, layout=LAYOUT.version)
        self.fe = make_env(cfg, cabinets=self.specs, floating_drive=reference_drive(cfg, getattr(skill, "drive", None)))
        self.re = make_env(cfg, agent="mobile_panda", obs_mode="pointcloud", cabinets=self.specs)
        base = OracleDriver(Oracle(self.fe)) if skill is None else PolicyDriver(skill)
        self.driver = NoisyDriver(base, cfg.collect.noise, cfg.seed)
        joints = BASE_JOINTS + ARM_JOINTS
        self.tracker = RobotTracker(self.fe, self.re, self.driver, cfg.collect.controller,
                                    locked=[joints.index(j) for j in cfg.robot.locked_joints], track=cfg.robot.track)

    def write(self, path: Path, episodes: list[int], on_frame=None) -> dict:
        from decoup.viz.mcap_io import ShardWriter

        cfg, dt_ns = self.cfg, int(1e9 / self.re.unwrapped.control_freq)
        info = dict(file=path.name, episodes=len(episodes), frames=0)
        demos = cfg.collect.demos
        with ShardWriter(path, LAYOUT, STATE_FIELDS, robot_layout=ROBOT_LAYOUT if demos else None) as w:
            for e in episodes:
                seed, options = episode_reset(cfg, e, len(self.specs))
                ci = options["cabinet_index"]
                self.driver.gen.manual_seed(seed)
                obs, _ = self.tracker.reset(seed, options)
                frames, success = 0, False
                for t in range(cfg.collect.max_steps):
                    seen = self._seen(obs) if demos else None  # (o_t, a_t, r_t): the frame before the step
                    obs, r, term, trunc, step_info = self.tracker.step()
                    t_ns = (e * 1000 + t) * dt_ns
                    if demos:
                        ended = bool(term[0]) or bool(trunc[0]) or t == cfg.collect.max_steps - 1
                        w.write_frame(t_ns, e, t, *seen[:-1], action=dict(
                            action=self.tracker.last_action[0].numpy(), reward=float(r[0]), terminated=bool(term[0]),
                            truncated=ended and not bool(term[0]), robot_state=seen[-1]))
                    else:
                        w.write_frame(t_ns, e, t, *self._seen(obs)[:-1])
                    frames += 1
                    success |= bool(step_info["success"][0])
                    if on_frame:
                        on_frame()
                    if bool(term[0]) or bool(trunc[0]):
                        break
                u = self.re.unwrapped
                w.add_episode(e, dict(cabinet=self.specs[ci].id, seed=seed, split=cfg.cabinets.split,
                                      drawer=u.target_index[0], frames=frames, success=success,
                                      skill=cfg.collect.skill))
                info["frames"] += frames
        return info

    def _seen(self, obs) -> tuple:
        """A frame's arguments of ShardWriter.write_frame (copies: they may be kept across a step), then the
        robot's state vector."""
        pc = obs["pointcloud"]
        vec = obs["extra"]["state"][0]
        state = ROBOT_LAYOUT.unpack(vec)
        p_r, _ = self.re.unwrapped.hand_pose()
        p_f, _ = self.fe.unwrapped.hand_pose()
        q_r = self.re.unwrapped.agent.hand.pose.q[0]
        q_f = self.fe.unwrapped.agent.hand.pose.q[0]
        c = lambda x: x.numpy().copy()  # noqa: E731
        return (c(pc["xyz"][0]), c(pc["rgb"][0]), c(pc["mask"][0]), {k: c(state[k]) for k in STATE_FIELDS},
                (c(p_r[0]), c(q_r)), (c(p_f[0]), c(q_f)), c(vec))

    def close(self):
        self.fe.close()
        self.re.close()


def _worker(args):
    cfg_dict, root, path, episodes = args
    from omegaconf import OmegaConf

    maker = ShardMaker(OmegaConf.create(cfg_dict), Path(root))
    try:
        return maker.write(Path(path), episodes)
    finally:
        maker.close()


def run(cfg) -> int:
    if cfg.cabinets.split == "all":
        raise UserError("collect needs cabinets.split=train (training data), val (held-out data for tuning) or "
                        "test (evaluation-only data)", "pass --split train, --split val or --split test")
    console = Console(stderr=True)
    store = ArtifactStore(config.outputs_dir(cfg))
    if cfg.collect.skill != "oracle":  # fail before any work when the skill is missing or incompatible
        from decoup.rl import policy as policy_mod

        policy_mod.load(store, cfg.collect.skill, layout=LAYOUT.version)
    work = store.root / "collect" / ".work" / run_key(cfg)
    with claim(work, "collect"):
        return _collect(cfg, store, work, console)


def _collect(cfg, store, work, console) -> int:
    if work.exists() and not cfg.resume:
        shutil.rmtree(work)
    work.mkdir(parents=True, exist_ok=True)
    for stale in work.glob("*.tmp"):  # a killed run's partial shard
        stale.unlink()
    from decoup.viz.mcap_io import readable, shard_metadata

    for kept in sorted(work.glob("shard-*.mcap")):  # a complete name on a damaged file: redo it, never trust it
        if not readable(kept) or "shard" not in shard_metadata(kept):
            console.print(f"shard {kept.name} is damaged (truncated or unreadable): collecting it again")
            kept.unlink()
    plan = shard_plan(cfg)
    paths = [work / f"shard-{i:04d}.mcap" for i in range(len(plan))]
    todo = [i for i, p in enumerate(paths) if not p.exists()]
    if len(todo) < len(plan):
        console.print(f"resuming: {len(plan) - len(todo)} of {len(plan)} shards complete in {work}")
    t0 = time.time()
    budget = sum(len(plan[i]) for i in todo) * cfg.collect.max_steps
    with progress("frames") as bar:
        task = bar.add_task("collect", total=budget, status=f"{len(todo)} shards to write")
        if cfg.collect.workers <= 1:
            maker = ShardMaker(cfg, store.root)
            try:
                for n, i in enumerate(todo):
                    maker.write(paths[i], plan[i], on_frame=lambda: bar.advance(task))
                    bar.update(task, status=f"shard {n + 1}/{len(todo)}")
            finally:
                maker.close()
        else:
            import multiprocessing as mp

            jobs = [(config.to_dict(cfg), str(store.root), str(paths[i]), plan[i]) for i in todo]
            with mp.get_context("spawn").Pool(cfg.collect.workers, initializer=die_with_parent) as pool:
                for n, info in enumerate(pool.imap_unordered(_worker, jobs)):
                    bar.update(task, advance=info["frames"], status=f"shard {n + 1}/{len(todo)}")
    return _publish(cfg, store, paths, plan, time.time() - t0, work)


def _link_or_copy(src: Path, dst: Path) -> None:
    try:
        os.link(src, dst)
    except OSError:  # another filesystem, or one without hard links
        shutil.copy2(src, dst)


def _publish(cfg, store, paths, plan, wall, work) -> int:
    from decoup.viz.mcap_io import shard_metadata

    shards, frames, successes = [], 0, 0
    for path, eps in zip(paths, plan):
        meta = shard_metadata(path)
        n = int(meta["shard"]["frames"])
        shards.append(dict(file=path.name, episodes=eps, frames=n))
        frames += n
        successes += sum(m.get("success") == "True" for k, m in meta.items() if k.startswith("episode-"))
    parents = {}
    if cfg.collect.skill != "oracle":
        parents["policy"] = store.resolve("policy", cfg.collect.skill, verify=False).id
    with store.write(KIND, schema_version=SCHEMA_VERSION, config=config.to_dict(cfg), parents=parents) as w:
        for path in paths:  # linked, not moved: a publish that fails (disk full, a kill) leaves the shards in place
            _link_or_copy(path, w.dir / path.name)
        (w.dir / "info.json").write_text(json.dumps(dict(
            shards=shards, frames=frames, episodes=cfg.collect.episodes, split=cfg.cabinets.split,
            state_fields=list(STATE_FIELDS), static=list(STATIC), dynamic=list(DYNAMIC), points=1200,
            demos=cfg.collect.demos), indent=1))
        w.metrics.update(frames=frames, episodes=cfg.collect.episodes, success_rate=successes / cfg.collect.episodes,
                         wall_s=round(wall, 1), frames_per_s_wall=round(frames / max(wall, 1e-6), 2))
        w.extra.update(state_layout=LAYOUT.version, split=cfg.cabinets.split, frames=frames, demos=cfg.collect.demos,
                       cabinets=[s.id for s in catalog.select(cfg.cabinets)])
        if cfg.collect.demos:
            w.extra.update(robot_state_layout=ROBOT_LAYOUT.version)
    shutil.rmtree(work, ignore_errors=True)
    Console().print(f"dataset: {store.root / KIND / w.run_id}  ({frames} frames, {cfg.collect.episodes} episodes, "
                    f"{len(shards)} shards, skill success {successes / cfg.collect.episodes:.2f})")
    return 0

