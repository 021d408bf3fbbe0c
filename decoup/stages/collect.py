"""`decoup collect`: the mobile Panda follows the floating gripper (a skill with exploration noise: the oracle or
a policy artifact) on cabinets of the split, from randomized start poses; every robot step is a frame pairing
the fused 1200-point cloud of its body cameras with the ground-truth object state s_o.

Episodes are grouped into MCAP shards (decoup/viz/mcap_io.py) under <outputs_dir>/collect/.work/<key>/. A shard
is written to a `.tmp` file and renamed when complete; `resume=true` keeps the complete shards of a killed run
and redoes the partial one. The finished set is published as a `dataset` artifact (shards, frame counts,
sha256 in the manifest).

`collect.demos=true` records demonstrations for BC-robot / BCQ-robot (`decoup train-il`): each frame is then the
observation *before* a step (cloud, object state, hand poses) with an `/action` message holding the 13-D action
the robot was sent, the reward and terminated/truncated that followed, and the robot's state vector (its layout:
`decoup.sim.state.robot_layout`); episodes carry their success in the metadata, and the manifest says `demos: true`.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

from rich.console import Console

from decoup import config, seeds
from decoup.artifacts import DATASET, POLICY, ArtifactStore
from decoup.checkpoint import finished
from decoup.cost import Cost
from decoup.errors import UserError
from decoup.processes import claim
from decoup.progress import progress
from decoup.rollout import Hook, run_jobs
from decoup.sim import catalog
from decoup.sim.env import state_layout
from decoup.sim.state import DYNAMIC, LAYOUT, OBJECT_FIELDS, STATIC

KIND = DATASET
SCHEMA_VERSION = 1
STATE_FIELDS = tuple(name for name, _ in OBJECT_FIELDS)
COLLECT_KEYS = ("seed", "cabinets", "robot", "controller", "sim", "collect")


def run_key(cfg) -> str:
    return config.digest(config.key_sections(cfg, COLLECT_KEYS, drop=("collect.workers",)))


def episode_reset(cfg, e: int, n_cabinets: int) -> tuple[int, dict]:
    """Episode e's reset seed and options (its cabinet), as collect runs it."""
    return seeds.collect(cfg.seed, e), dict(reconfigure=True, cabinet_index=e % n_cabinets)


def shard_plan(cfg) -> list[list[int]]:
    n, per = cfg.collect.episodes, cfg.collect.episodes_per_shard
    return [list(range(s, min(s + per, n))) for s in range(0, n, per)]


class ShardMaker:
    """The two worlds, built once per process (`decoup.rollout`); writes shards of episodes."""

    def __init__(self, cfg, store_root: Path | str, on_frame=None):
        from decoup.rl import policy as policy_mod
        from decoup.rollout import Rollout

        self.cfg, self.on_frame = cfg, on_frame
        self.specs = catalog.select(cfg.cabinets)
        skill = None if cfg.collect.skill == "oracle" else policy_mod.load(
            ArtifactStore(store_root), cfg.collect.skill, layout=LAYOUT.version)
        self.rollout = Rollout(cfg, self.specs, skill, "robot", obs_mode="pointcloud", noise=cfg.collect.noise)

    def __call__(self, job: tuple[str, list[int]]) -> dict:
        return self.write(Path(job[0]), job[1])

    def write(self, path: Path, episodes: list[int]) -> dict:
        from decoup.viz.mcap_io import ShardWriter

        cfg = self.cfg
        info = dict(file=path.name, episodes=len(episodes), frames=0)
        robot_layout = self.rollout.acting.state_layout if cfg.collect.demos else None
        with ShardWriter(path, LAYOUT, STATE_FIELDS, robot_layout=robot_layout) as w:
            for e in episodes:
                seed, options = episode_reset(cfg, e, len(self.specs))
                record, _ = self.rollout.episode(seed, options, cfg.collect.max_steps, hooks=[Frames(self, w, e)])
                w.add_episode(e, dict(cabinet=self.specs[options["cabinet_index"]].id, seed=seed,
                                      split=cfg.cabinets.split, drawer=self.rollout.acting.target_index[0],
                                      frames=record["length"], success=record["success"], skill=cfg.collect.skill))
                info["frames"] += record["length"]
        return info

    def seen(self, obs) -> tuple:
        """A frame's arguments of ShardWriter.write_frame (copies: they may be kept across a step), then the
        robot's state vector."""
        pc = obs["pointcloud"]
        vec = obs["extra"]["state"][0]
        state = self.rollout.acting.state_layout.unpack(vec)
        robot, floating = self.rollout.acting, self.rollout.floating
        c = lambda x: x.numpy().copy()  # noqa: E731
        return (c(pc["xyz"][0]), c(pc["rgb"][0]), c(pc["mask"][0]), {k: c(state[k]) for k in STATE_FIELDS},
                (c(robot.hand_pose()[0][0]), c(robot.agent.hand.pose.q[0])),
                (c(floating.hand_pose()[0][0]), c(floating.agent.hand.pose.q[0])), c(vec))

    def close(self):
        self.rollout.close()


class Frames(Hook):
    """A rollout hook: every robot step of episode e as a frame of the shard. Plain datasets pair the observation
    after a step with its object state; demonstrations (`collect.demos`) the observation before a step with the
    action taken from it, the reward and the done flags that followed."""

    def __init__(self, maker: ShardMaker, writer, e: int):
        self.maker, self.w, self.e = maker, writer, e
        self.dt_ns = int(1e9 / maker.rollout.acting.control_freq)

    def before_step(self, rollout, t: int, obs) -> None:
        if self.maker.cfg.collect.demos:
            self.before = self.maker.seen(obs)

    def after_step(self, rollout, t: int, out) -> None:
        obs, r, term, trunc, _ = out
        t_ns = (self.e * 1000 + t) * self.dt_ns
        if self.maker.cfg.collect.demos:
            ended = bool(term[0]) or bool(trunc[0]) or t == self.maker.cfg.collect.max_steps - 1
            self.w.write_frame(t_ns, self.e, t, *self.before[:-1], action=dict(
                action=rollout.last_action()[0].numpy(), reward=float(r[0]), terminated=bool(term[0]),
                truncated=ended and not bool(term[0]), robot_state=self.before[-1]))
        else:
            self.w.write_frame(t_ns, self.e, t, *self.maker.seen(obs)[:-1])
        if self.maker.on_frame:
            self.maker.on_frame()


def _shard_maker(cfg_dict: dict, root: str, on_frame=None) -> ShardMaker:
    """A ShardMaker in a worker process (the configuration travels as plain data)."""
    from omegaconf import OmegaConf

    return ShardMaker(OmegaConf.create(cfg_dict), root, on_frame)


FRAME_BYTES = 20_000  # a frame in an MCAP shard: 1200 points (xyz, rgb, masks), state, transforms (15 KB measured)


def disk_needed(cfg) -> int:
    """Every episode at its longest; publishing hard-links the shards, so they are not written twice."""
    return cfg.collect.episodes * cfg.collect.max_steps * FRAME_BYTES


def check(cfg) -> None:
    """Everything that can fail before the simulation starts: the split, the cabinets, the skill."""
    if cfg.cabinets.split == "all":
        raise UserError("collect needs cabinets.split=train (training data), val (held-out data for tuning) or "
                        "test (evaluation-only data)", "pass --split train, --split val or --split test")
    catalog.select(cfg.cabinets)
    if cfg.collect.skill != "oracle":
        from decoup.rl import policy as policy_mod

        policy_mod.load(ArtifactStore(config.outputs_dir(cfg)), cfg.collect.skill, layout=LAYOUT.version)


def run(cfg) -> int:
    check(cfg)
    console = Console(stderr=True)
    store = ArtifactStore(config.outputs_dir(cfg))
    work = store.root / "collect" / ".work" / run_key(cfg)
    if finished(store, KIND, cfg, console.print, _parents(cfg, store), work):
        return 0
    with claim(work, "collect"):
        return _collect(cfg, store, work, console)


def _collect(cfg, store, work, console) -> int:
    if work.exists() and not cfg.resume:
        shutil.rmtree(work)
    work.mkdir(parents=True, exist_ok=True)
    for stale in work.glob("*.tmp"):  # a killed run's partial shard
        stale.unlink()
    from decoup.viz.mcap_io import intact

    for kept in sorted(work.glob("shard-*.mcap")):  # a complete name on a changed file: redo it, never trust it
        if not intact(kept):
            console.print(f"shard {kept.name} is damaged (its sha256 is not the one recorded when it was "
                          "written): collecting it again")
            kept.unlink()
    plan = shard_plan(cfg)
    paths = [work / f"shard-{i:04d}.mcap" for i in range(len(plan))]
    todo = [i for i, p in enumerate(paths) if not p.exists()]
    if len(todo) < len(plan):
        console.print(f"resuming: {len(plan) - len(todo)} of {len(plan)} shards complete in {work}")
    cost = Cost()
    budget = sum(len(plan[i]) for i in todo) * cfg.collect.max_steps
    with progress("frames") as bar, cost.phase("episodes", unit="frames") as phase:
        task = bar.add_task("collect", total=budget, status=f"{len(todo)} shards to write")
        serial = cfg.collect.workers <= 1  # then progress per frame, else per shard
        jobs = [(str(paths[i]), plan[i]) for i in todo]
        done = run_jobs(_shard_maker, (config.to_dict(cfg), str(store.root)), jobs, cfg.collect.workers,
                        ordered=False, local=dict(on_frame=lambda: bar.advance(task)))
        for n, (_, info) in enumerate(done):
            phase.count += info["frames"]
            bar.update(task, advance=0 if serial else info["frames"], status=f"shard {n + 1}/{len(todo)}")
    return _publish(cfg, store, paths, plan, work, cost)


def _parents(cfg, store) -> dict[str, str]:
    return {} if cfg.collect.skill == "oracle" else {POLICY: store.resolve(POLICY, cfg.collect.skill, verify=False).id}


def _link_or_copy(src: Path, dst: Path) -> None:
    try:
        os.link(src, dst)
    except OSError:  # another filesystem, or one without hard links
        shutil.copy2(src, dst)


def _publish(cfg, store, paths, plan, work, cost) -> int:
    from decoup.viz.mcap_io import DamagedShard, intact, shard_metadata

    shards, frames, successes = [], 0, 0
    for path, eps in zip(paths, plan):
        if not intact(path):  # changed while the others were collected: never published under a fresh sha256
            raise DamagedShard(path, "its sha256 is not the one recorded when it was written; resume=true "
                               "collects it again")
        meta = shard_metadata(path)
        n = int(meta["shard"]["frames"])
        shards.append(dict(file=path.name, episodes=eps, frames=n))
        frames += n
        successes += sum(m.get("success") == "True" for k, m in meta.items() if k.startswith("episode-"))
    wall = cost.phases["episodes"].wall_s  # this invocation's collection, as the metrics always gave it
    with store.write(KIND, schema_version=SCHEMA_VERSION, config=config.to_dict(cfg),
                     parents=_parents(cfg, store)) as w:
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
        w.cost = cost
        if cfg.collect.demos:
            w.extra.update(robot_state_layout=state_layout(cfg, cfg.robot.name).version)
    shutil.rmtree(work, ignore_errors=True)
    Console().print(f"dataset: {store.root / KIND / w.run_id}  ({frames} frames, {cfg.collect.episodes} episodes, "
                    f"{len(shards)} shards, skill success {successes / cfg.collect.episodes:.2f})")
    return 0

