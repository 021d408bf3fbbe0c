"""`decoup train-rl`: TorchRL SAC teaches the floating gripper to open drawers from ground-truth state.

Loop shape of TorchRL's sota-implementations/sac/sac.py: collect `rl.frames_per_batch` env steps, add them to
the replay buffer, run the updates that bring the total to floor(utd * (env_steps - warmup)), evaluate and
checkpoint on their cadences. Because the update count is a function of the env-step count, a run resumed from
a checkpoint (`resume=true`) performs exactly the updates an uninterrupted run would: none twice, none lost.

Work in progress lives in <outputs_dir>/train-rl/.work/<config-key>/ (checkpoints, log); the finished run is
published as a `policy` artifact: policy.pt (actor weights and network config), metrics.csv,
learning_curve.png, and the state layout it was trained on.
"""

from __future__ import annotations

import csv
import functools
import random
import time
from pathlib import Path

import numpy as np
import torch
from rich.console import Console

from decoup import config, seeds
from decoup.artifacts import ArtifactStore, require_finite
from decoup.checkpoint import Checkpointer, finished
from decoup.cost import Cost
from decoup.processes import claim, raise_if_stopped
from decoup.progress import progress
from decoup.rl import demos, monitor, sac
from decoup.rl.policy import KIND, SCHEMA_VERSION
from decoup.sim import catalog
from decoup.sim.env import state_layout
from decoup.threads import LEARNER_THREADS, SIM_THREADS, torch_threads
from decoup.viz.plots import learning_curve

LOG_FIELDS = ["env_steps", "updates", "episodes", "wall_s", "train_success", "train_return", "eval_success",
              "eval_return", "eval_length", "alpha", "loss_actor", "loss_qvalue", "env_steps_per_s", "updates_per_s"]


UPDATE_CHUNK = 64  # updates whose batches are sampled in one call (~4 MB of batch at the default sizes)
TRAINING_KEYS = ("seed", "device", "cabinets", "robot", "sim", "rl")  # what changes the skill's training
# SAC-robot's demonstrations move the robot: the robot tracks the oracle as the controller section says.
ROBOT_TRAINING_KEYS = (*TRAINING_KEYS, "controller")
UNREAD = ("robot.camera",)  # in those sections but unread: training observes state and renders nothing


def training_keys(cfg) -> tuple[str, ...]:
    return TRAINING_KEYS if cfg.rl.agent == "floating_gripper" else ROBOT_TRAINING_KEYS


def run_key(cfg) -> str:
    """Runs whose training configuration matches share checkpoints, whatever their step budget, resume flag or
    the settings of other stages."""
    drop = ("rl.total_steps", "robot.locked_joints", *UNREAD)
    return config.digest(config.key_sections(cfg, training_keys(cfg), drop=drop))


def updates_due(cfg, env_steps: int, demo_steps: int = 0) -> int:
    """Updates owed after env_steps (demonstration steps included, which neither warm up nor earn updates)."""
    return int(cfg.rl.utd * max(0, env_steps - demo_steps - cfg.rl.warmup_steps))


def _tensorboard(path: Path):
    """A TensorBoard writer when tensorboard is installed (optional; the CSV log is always written)."""
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError:
        return None
    return SummaryWriter(str(path))


def crossed(before: int, now: int, every: int) -> bool:
    """Did the step count pass a multiple of `every`?"""
    return now // every > before // every


def _rng_state() -> dict:
    return dict(torch=torch.get_rng_state(), numpy=np.random.get_state(), python=random.getstate())


def _set_rng_state(s: dict) -> None:
    torch.set_rng_state(s["torch"])
    np.random.set_state(s["numpy"])
    random.setstate(s["python"])


class Trainer:
    """Holds one SAC run: networks, optimizers, buffer, counters, log; knows how to save and restore itself."""

    def __init__(self, cfg, specs, work: Path):
        self.cfg = cfg
        self.device = sac.torch_device(cfg)
        self.specs = specs
        self.ckpt = Checkpointer(work / "checkpoints")
        self.eval_env = sac.make_eval_env(cfg, specs)
        self.obs_dim = self.eval_env.observation_spec["observation"].shape[-1]
        self.act_dim = self.eval_env.action_spec.shape[-1]
        feats = cfg.rl.relative_features
        self.actor = sac.make_actor(self.obs_dim, self.act_dim, cfg.rl.hidden, self.device, features=feats)
        qvalue = sac.make_qvalue(self.obs_dim, self.act_dim, cfg.rl.hidden, self.device, cfg.rl.critic_layer_norm,
                                 features=feats)
        self.loss, self.target = sac.make_loss(cfg, self.actor, qvalue, self.act_dim)
        self.optims = sac.make_optimizers(cfg, self.loss)
        self.buffer = sac.make_replay_buffer(cfg, scratch_dir=work / "buffer-scratch")
        self.demos = None  # oracle demonstrations (rl.demo_episodes > 0), recorded before the first update
        self.counters = dict(env_steps=0, updates=0, episodes=0, wall_s=0.0)
        self.rows: list[dict] = []
        self.last_loss = dict(loss_actor=float("nan"), loss_qvalue=float("nan"))
        self.recent_success: list[bool] = []
        self.recent_return: list[float] = []
        self.tb = _tensorboard(work / "tensorboard")
        self.cost = Cost()

    # ---- state ----------------------------------------------------------------------------------
    def save(self) -> None:
        save = lambda buffer: functools.partial(sac.save_buffer, buffer)  # noqa: E731
        folders = {"buffer": save(self.buffer)} if self.cfg.rl.checkpoint_buffer and len(self.buffer) else {}
        if self.demos is not None:
            folders["demos"] = save(self.demos)
        self.ckpt.save(self.counters["env_steps"], dict(
            loss=self.loss.state_dict(), optim={k: o.state_dict() for k, o in self.optims.items()},
            counters=dict(self.counters), rows=list(self.rows), rng=_rng_state(), key=run_key(self.cfg),
            cost=self.cost.state()), folders)

    def restore(self) -> Path:
        state, path = self.ckpt.load()
        self.loss.load_state_dict(state["loss"])
        for k, o in self.optims.items():
            o.load_state_dict(state["optim"][k])
        self.counters, self.rows = state["counters"], state["rows"]
        self.cost.carry(state.get("cost"))
        _set_rng_state(state["rng"])
        if (path / "buffer").exists():
            sac.load_buffer(self.buffer, path / "buffer")
        if (path / "demos").exists():
            self.demos = sac.make_demo_buffer(self.counters.get("demo_steps", 1))
            sac.load_buffer(self.demos, path / "demos")
        return path

    def record_demos(self) -> None:
        """Oracle episodes into the demo buffer; their env steps count toward the budget."""
        cfg, n = self.cfg, self.cfg.rl.demo_episodes
        # The demonstrations see the handle noise training sees; the evaluations after them the true state.
        with progress("episodes") as bar, torch_threads(SIM_THREADS), \
                self.eval_env.noisy_handles(sac.handle_noise(cfg)), self.cost.phase("demos", "env steps") as phase:
            if cfg.rl.agent == "floating_gripper":
                label, record = "oracle demos", demos.record
            else:  # SAC-robot: the same oracle, performed by the robot through the whole-body QP
                label, record = "oracle demos via QP", functools.partial(demos.record_robot, cabinets=self.specs)
            task = bar.add_task(label, total=n, status="")
            data = record(self.eval_env, episodes=n, seed=seeds.demonstrations(cfg.seed),
                          max_steps=cfg.sim.max_episode_steps, on_episode=lambda: bar.advance(task))
            phase.count += data.numel()
        self.demos = sac.make_demo_buffer(data.numel())
        self.demos.extend(data)
        self.counters["env_steps"] += data.numel()
        self.counters["demo_steps"] = data.numel()
        success = float(data["next", "success"].sum()) / n
        Console(stderr=True).print(f"oracle demos: {n} episodes, {data.numel()} transitions, success {success:.2f}")

    # ---- one collector batch ----------------------------------------------------------------------
    def track_episodes(self, data, ep_ret: torch.Tensor) -> None:
        n_envs = ep_ret.shape[0]
        reward = data["next", "reward"].reshape(n_envs, -1)
        done = data["next", "done"].reshape(n_envs, -1)
        success = data["next", "success"].reshape(n_envs, -1)
        for t in range(reward.shape[1]):
            ep_ret += reward[:, t]
            for i in done[:, t].nonzero().reshape(-1).tolist():
                self.recent_success.append(bool(success[i, t]))
                self.recent_return.append(float(ep_ret[i]))
                ep_ret[i] = 0
                self.counters["episodes"] += 1

    def update(self, n: int = 1) -> None:
        """n gradient updates, their batches drawn in chunks of up to UPDATE_CHUNK at once."""
        while n > 0:
            k = min(n, UPDATE_CHUNK)
            batches = demos.mixed_batch(self.buffer, self.demos, self.cfg.rl.batch_size, self.cfg.rl.demo_ratio, k)
            for batch in batches.to(self.device).unbind(0):
                self._step(batch)
            n -= k

    def _step(self, batch) -> None:
        out = self.loss(batch)
        # One backward over the three losses (SACLoss detaches what each must not move), then step them all.
        (out["loss_qvalue"] + out["loss_actor"] + out["loss_alpha"]).backward()
        for o in self.optims.values():
            o.step()
            o.zero_grad(set_to_none=True)
        self.target.step()
        self.counters["updates"] += 1
        self.last_loss = dict(loss_actor=float(out["loss_actor"].detach()),
                              loss_qvalue=float(out["loss_qvalue"].detach()))

    def evaluate(self, rates: dict) -> None:
        with torch_threads(SIM_THREADS), self.cost.phase("evaluate", "episodes") as phase:
            phase.count += self.cfg.rl.eval_episodes
            eps = monitor.run_episodes(self.eval_env, self.actor, self.cfg.rl.eval_episodes,
                                        seed=seeds.monitoring(self.cfg.seed), max_steps=self.cfg.sim.max_episode_steps)
        ev = monitor.summarize(eps)
        mean = lambda xs: float(np.mean(xs[-50:])) if xs else float("nan")  # noqa: E731
        c = self.counters
        self.rows.append(dict(
            env_steps=c["env_steps"], updates=c["updates"], episodes=c["episodes"], wall_s=round(c["wall_s"], 1),
            train_success=mean(self.recent_success), train_return=mean(self.recent_return),
            eval_success=ev["success_rate"], eval_return=ev["mean_return"], eval_length=ev["mean_length"],
            alpha=float(self.loss.log_alpha.detach().exp()), **self.last_loss, **rates))
        if self.tb is not None:
            for k, v in self.rows[-1].items():
                if k != "env_steps":
                    self.tb.add_scalar(f"train-rl/{k}", v, c["env_steps"])

    # ---- the loop ------------------------------------------------------------------------------
    def train(self) -> None:
        cfg, c = self.cfg, self.counters
        if cfg.rl.demo_episodes and self.demos is None:
            self.record_demos()
        remaining = cfg.rl.total_steps - c["env_steps"]
        if remaining <= 0:
            return
        train_env = sac.make_train_env(cfg, self.specs)
        n_envs = train_env.batch_size[0] if len(train_env.batch_size) else 1
        collector = sac.make_collector(cfg, train_env, self.actor, total_frames=remaining,
                                       random_frames=max(0, cfg.rl.warmup_steps - c["env_steps"] +
                                                         c.get("demo_steps", 0)))
        ep_ret = torch.zeros(n_envs)
        t0, steps0, updates0, wall0 = time.time(), c["env_steps"], c["updates"], c["wall_s"]
        try:
            with progress("steps") as bar:
                task = bar.add_task("train-rl", total=cfg.rl.total_steps, completed=c["env_steps"], status="")
                torch.set_num_threads(SIM_THREADS)  # the collector simulates; updates below use the learner's threads
                for data in self.timed(collector):
                    raise_if_stopped()
                    torch.set_num_threads(LEARNER_THREADS)
                    self.track_episodes(data, ep_ret)
                    flat = data.reshape(-1)
                    self.buffer.extend(flat.cpu())
                    prev = c["env_steps"]
                    c["env_steps"] += flat.numel()
                    with self.cost.phase("update", "updates") as phase:
                        n = updates_due(cfg, c["env_steps"], c.get("demo_steps", 0)) - c["updates"]
                        self.update(n)
                        phase.count += n
                    collector.update_policy_weights_()
                    elapsed = time.time() - t0
                    c["wall_s"] = wall0 + elapsed
                    finished = c["env_steps"] >= cfg.rl.total_steps
                    if crossed(prev, c["env_steps"], cfg.rl.eval_every) or finished:
                        self.evaluate(dict(env_steps_per_s=round((c["env_steps"] - steps0) / max(elapsed, 1e-6), 1),
                                           updates_per_s=round((c["updates"] - updates0) / max(elapsed, 1e-6), 1)))
                    if crossed(prev, c["env_steps"], cfg.rl.checkpoint_every) or finished:
                        with self.cost.phase("checkpoint", "checkpoints") as phase:
                            self.save()
                            phase.count += 1
                    status = f"upd {c['updates']}" + (f" | eval success {self.rows[-1]['eval_success']:.2f}"
                                                      if self.rows else "")
                    bar.update(task, completed=c["env_steps"], status=status)
                    if finished:
                        break
                    torch.set_num_threads(SIM_THREADS)
        finally:
            torch.set_num_threads(LEARNER_THREADS)
            collector.shutdown()  # also on errors: parallel env workers must not outlive the run

    def timed(self, collector):
        """The collector's batches, the time spent making each one counted as the phase 'collect'."""
        it = iter(collector)
        while True:
            with self.cost.phase("collect", "env steps") as phase:
                data = next(it, None)
                if data is not None:
                    phase.count += data.numel()
            if data is None:
                return
            yield data

    def publish(self, store: ArtifactStore, layout) -> str:
        cfg, c = self.cfg, self.counters
        final = self.rows[-1] if self.rows else {}
        require_finite("train-rl", {"actor": self.actor.state_dict()},
                       "lower rl.lr and train again without resume=true (the checkpoints hold the same weights)")
        with store.write(KIND, schema_version=SCHEMA_VERSION, config=config.to_dict(cfg)) as w:
            torch.save(dict(actor=self.actor.state_dict(), obs_dim=self.obs_dim, act_dim=self.act_dim,
                            hidden=list(cfg.rl.hidden), agent=cfg.rl.agent, state_layout=layout.version,
                            features=bool(cfg.rl.relative_features)),
                       w.dir / "policy.pt")
            with open(w.dir / "metrics.csv", "w", newline="") as f:
                writer = csv.DictWriter(f, fieldnames=LOG_FIELDS)
                writer.writeheader()
                writer.writerows(self.rows)
            learning_curve(self.rows, w.dir / "learning_curve.png",
                           title=f"SAC, {cfg.rl.agent}, {len(self.specs)} cabinets")
            w.metrics.update(env_steps=c["env_steps"], demo_steps=c.get("demo_steps", 0), updates=c["updates"],
                             episodes=c["episodes"],
                             wall_s=round(c["wall_s"], 1), cabinets=[s.id for s in self.specs],
                             eval_success=final.get("eval_success"), eval_return=final.get("eval_return"),
                             eval_length=final.get("eval_length"))
            w.extra.update(state_layout=layout.version, agent=cfg.rl.agent, run_key=run_key(cfg),
                           trained_on=[s.id for s in self.specs])
            w.cost = self.cost
        return w.run_id


def check(cfg) -> None:
    """Everything that can fail before the simulation starts: the cabinets exist and are training cabinets."""
    catalog.require_train(cfg.cabinets, [s.id for s in catalog.select(cfg.cabinets)], "train-rl",
                          "train on --split train (val is for choosing settings, test for reporting)")


def run(cfg) -> int:
    check(cfg)
    console = Console(stderr=True)
    torch.manual_seed(cfg.seed)
    np.random.seed(cfg.seed)
    random.seed(cfg.seed)
    store = ArtifactStore(config.outputs_dir(cfg))
    work = work_dir(cfg)
    if finished(store, KIND, cfg, console.print, work=work / "checkpoints"):
        return 0
    with claim(work, "train-rl"):
        return _train(cfg, store, work, console)


def _train(cfg, store, work, console) -> int:
    ckpt = Checkpointer(work / "checkpoints")
    start = ckpt.start(cfg.resume, work, console.print)
    if start is not None:
        ckpt.verify(start)  # a damaged checkpoint is one line, before any world is built
    trainer = Trainer(cfg, catalog.select(cfg.cabinets), work)
    if start is not None:
        path = trainer.restore()
        console.print(f"resumed from {path.name}: {trainer.counters['env_steps']} env steps, "
                      f"{trainer.counters['updates']} updates")
    try:
        trainer.train()
    finally:
        trainer.eval_env.close()
    run_id = trainer.publish(store, state_layout(cfg, cfg.rl.agent))
    final = trainer.rows[-1] if trainer.rows else {}
    Console().print(f"policy: {store.root / KIND / run_id}  (env steps {trainer.counters['env_steps']}, updates "
                    f"{trainer.counters['updates']}, eval success {final.get('eval_success', float('nan')):.2f})")
    return 0


# A replay-buffer transition on disk: 612 B for the floating gripper's state (BENCHMARKS.md, checkpoints), with
# room for SAC-robot's longer observation.
TRANSITION_BYTES = 1024


def disk_needed(cfg) -> int:
    """A checkpoint at the end of the run holds every transition, and the previous one lives until it is written."""
    return 2 * cfg.rl.total_steps * TRANSITION_BYTES + 20_000_000


def work_dir(cfg) -> Path:
    """Where a run of this training configuration keeps its checkpoints until it publishes its policy."""
    return config.outputs_dir(cfg) / "train-rl" / ".work" / run_key(cfg)


def checkpoint_dir(cfg) -> Path:
    return work_dir(cfg) / "checkpoints"
