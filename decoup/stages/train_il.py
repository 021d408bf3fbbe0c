"""`decoup train-il`: the paper's BC-robot and BCQ-robot baselines, which control the whole mobile Panda from its
point cloud (and its joint positions and velocities), trained offline on demonstrations of the decoupled system
(`decoup collect --demos true`: the robot tracking the skill-driven floating gripper through the QP).

`il.algo=bc` regresses the demonstrated 13-D action (MSE); `il.algo=bcq` runs batch-constrained Q-learning on the
transitions (decoup/il/bcq.py). Batches are drawn uniformly with replacement from the global torch generator, so
a run resumed from a checkpoint (`resume=true`: weights, optimizers, step, log, RNG state) takes exactly the steps
an uninterrupted one would. The shards are decoded once into a cached tensor file (<outputs_dir>/cache/).

Work in progress lives in <outputs_dir>/train-il/.work/<config-key>/checkpoints/; the finished run is an
`il-policy` artifact: il_policy.pt (weights and what rebuilds the network), metrics.csv (mean losses per
logging interval), loss_curve.png, the robot state layout and point count its input has. Success is measured by
`decoup eval eval.il_policy=<run id>` (bc-robot / bcq-robot), not here: training never touches a simulator.
"""

from __future__ import annotations

import csv
import hashlib
import json
import time
from pathlib import Path

import numpy as np
import torch
from rich.console import Console

from decoup import config, threads
from decoup.artifacts import DATASET, ArtifactStore, cache_bytes, cached, require_finite
from decoup.checkpoint import Checkpointer, finished
from decoup.cost import Cost
from decoup.errors import UserError
from decoup.il import policy as il_policy
from decoup.il.models import OBSERVATION, observe, to_base_action
from decoup.processes import claim, raise_if_stopped
from decoup.progress import progress
from decoup.sim import catalog
from decoup.sim.pointcloud import N_POINTS
from decoup.sim.state import ROBOT_LAYOUT

TRAINING_KEYS = ("seed", "device", "il")  # with the dataset's id: what changes a training run


def dataset(store: ArtifactStore, ref: str):
    """A demonstration dataset artifact that this training can read."""
    from decoup.stages.collect import SCHEMA_VERSION as DATASET_SCHEMA

    art = store.resolve(DATASET, ref, schema_version=DATASET_SCHEMA)
    if not art.manifest.get("demos"):
        raise UserError(f"dataset {art.id} holds no actions (it was collected without collect.demos=true)",
                        "record demonstrations with 'decoup collect --demos true' and pass that one as il.dataset")
    if art.manifest.get("robot_state_layout") != ROBOT_LAYOUT.version:
        raise UserError(f"incompatible dataset {art.id}: robot_state_layout is "
                        f"{art.manifest.get('robot_state_layout')!r}, expected {ROBOT_LAYOUT.version!r}",
                        "rerun 'decoup collect --demos true' with this version of decoup")
    return art


def load_demos(store: ArtifactStore, ref: str) -> dict:
    """A demonstration dataset as tensors, as recorded (cached): pts [N, 1200, 9] (world frame), state
    [N, ROBOT_LAYOUT.dim], action [N, 13], reward [N], terminated [N], next [N] (index of the next frame of the
    episode; itself when terminated; -1 when the episode was cut there), episode [N]."""

    art = dataset(store, ref)
    key = hashlib.sha256(json.dumps(["v2", art.manifest["files"]], sort_keys=True).encode()).hexdigest()[:16]
    cache = store.root / "cache" / f"il-{key}.pt"
    return cached(cache, lambda: _decode(art)) | {"dataset": art.id}


def _decode(art) -> dict:
    from decoup.viz.mcap_io import read_frames

    info = json.loads(art.file("info.json").read_text())
    pts, state, action, reward, term, episode, step = [], [], [], [], [], [], []
    for shard in info["shards"]:
        for fr in read_frames(art.file(shard["file"])):
            a = fr["action"]
            pts.append(np.concatenate([fr["xyz"], fr["rgb"], fr["mask"].astype(np.float32)], 1))
            state.append(a["robot_state"])
            action.append(a["action"])
            reward.append(a["reward"])
            term.append(a["terminated"])
            episode.append(fr["episode"])
            step.append(fr["step"])
    ep, st = np.asarray(episode), np.asarray(step)
    n = len(ep)
    follows = np.r_[(ep[1:] == ep[:-1]) & (st[1:] == st[:-1] + 1), False]
    nxt = np.where(term, np.arange(n), np.where(follows, np.arange(n) + 1, -1))
    data = dict(pts=torch.as_tensor(np.stack(pts), dtype=torch.float32),
                state=torch.as_tensor(np.stack(state), dtype=torch.float32), action=torch.as_tensor(np.stack(action)),
                reward=torch.as_tensor(reward, dtype=torch.float32),
                terminated=torch.as_tensor(term, dtype=torch.float32),
                next=torch.as_tensor(nxt), episode=torch.as_tensor(ep))
    return data


def egocentric(data: dict, chunk: int = 1024) -> dict:
    """The demonstrations as the policy sees and acts (decoup/il/models.py): anchored base-frame clouds, features,
    base-frame actions. The clouds are overwritten in place, a chunk at a time: the paper preset's 1,000 episodes
    are gigabytes of points, and a second copy would double that."""
    pts, feat = data["pts"], []
    for s in range(0, len(pts), chunk):
        p, f = observe(pts[s:s + chunk], data["state"][s:s + chunk])
        pts[s:s + chunk] = p
        feat.append(f)
    return {k: v for k, v in data.items() if k != "state"} | dict(
        pts=pts, feat=torch.cat(feat), action=to_base_action(data["action"], data["state"]))


def run_key(cfg, dataset_id: str) -> str:
    """Runs of the same training configuration on the same dataset share checkpoints, whatever their step budget
    or checkpoint interval (which also sets the loss log's: a resumed run's log may change pace, not its weights)."""
    d = config.key_sections(cfg, TRAINING_KEYS, drop=("il.steps", "il.checkpoint_every"))
    d["il"]["dataset"] = dataset_id
    return config.digest(d)


def work_dir(cfg, dataset_id: str) -> Path:
    return config.outputs_dir(cfg) / "train-il" / ".work" / run_key(cfg, dataset_id)


class Trainer:
    """One BC or BCQ run: network, optimizers, step count, loss log; saves and restores itself."""

    def __init__(self, cfg, data: dict, work: Path, cost: Cost):
        self.cost = cost
        data = egocentric(data)  # rewrites the caller's clouds in place (see there)
        self.cfg, self.data = cfg, data
        self.device = torch.device(("cuda" if torch.cuda.is_available() else "cpu") if cfg.device == "auto"
                                   else cfg.device)
        self.model = il_policy.build(il_policy.spec(cfg.il)).to(self.device)
        for enc in self.model.encoders():
            enc.mean.copy_(data["feat"].mean(0))
            enc.std.copy_(data["feat"].std(0).nan_to_num(1.0).clamp(min=1e-3))
        self.optims = self.model.optimizers(cfg.il.lr)
        self.ckpt = Checkpointer(work / "checkpoints")
        # BCQ learns from transitions: frames whose successor is known (or that end the episode by success).
        valid = data["next"] >= 0 if cfg.il.algo == "bcq" else torch.ones(len(data["next"]), dtype=torch.bool)
        self.index = valid.nonzero()[:, 0]
        if not len(self.index):
            raise UserError(f"dataset {data['dataset']} has no transitions to learn from",
                            "collect more or longer episodes (collect.episodes, collect.max_steps)")
        self.step, self.rows = 0, []
        self.wall_s = 0.0  # training time so far, over every process that resumed the run
        self.acc: dict[str, float] = {}  # loss sums since the last log row, and their count under "n"
        self.log_every = max(1, cfg.il.checkpoint_every // 10)

    def save(self) -> None:
        self.ckpt.save(self.step, dict(model=self.model.state_dict(),
                                       optim={k: o.state_dict() for k, o in self.optims.items()},
                                       step=self.step, rows=list(self.rows), acc=dict(self.acc), wall_s=self.wall_s,
                                       cost=self.cost.state(), rng=torch.get_rng_state(),
                                       cuda_rng=torch.cuda.get_rng_state_all() if torch.cuda.is_available() else None))

    def restore(self) -> Path:
        state, path = self.ckpt.load()
        self.model.load_state_dict(state["model"])
        for k, o in self.optims.items():
            o.load_state_dict(state["optim"][k])
        self.step, self.rows, self.acc = state["step"], state["rows"], state["acc"]
        self.wall_s = state["wall_s"]
        self.cost.carry(state.get("cost"))
        torch.set_rng_state(state["rng"])
        if state["cuda_rng"] is not None:
            torch.cuda.set_rng_state_all(state["cuda_rng"])
        return path

    def batch(self) -> dict:
        d = self.data
        i = self.index[torch.randint(len(self.index), (self.cfg.il.batch_size,))]
        b = dict(pts=self.points(d["pts"][i]), feat=d["feat"][i], action=d["action"][i])
        if self.cfg.il.algo == "bcq":
            j = d["next"][i]
            b |= dict(next_pts=self.points(d["pts"][j]), next_feat=d["feat"][j], reward=d["reward"][i],
                      terminated=d["terminated"][i])
        return {k: v.to(self.device) for k, v in b.items()}

    def points(self, pts: torch.Tensor) -> torch.Tensor:
        """A random subset of il.points points per cloud (all where il.points is 0 or >= the cloud's)."""
        k = self.cfg.il.points
        if not 0 < k < pts.shape[1]:
            return pts
        idx = torch.rand(pts.shape[:2]).argsort(1)[:, :k]
        return torch.gather(pts, 1, idx[..., None].expand(-1, -1, pts.shape[-1]))

    def log(self) -> None:
        n = self.acc.pop("n")
        self.rows.append(dict(step=self.step, **{k: v / n for k, v in self.acc.items()}))
        self.acc = {}

    def train(self) -> None:
        il = self.cfg.il
        self.model.train()
        with progress("steps") as bar, self.cost.phase("train", unit="updates") as phase:
            task = bar.add_task(f"train-il {il.algo}", total=il.steps, completed=self.step, status="")
            last = time.perf_counter()
            while self.step < il.steps:
                raise_if_stopped()
                losses = self.model.update(self.batch(), self.optims)
                self.step += 1
                phase.count += 1
                now = time.perf_counter()
                self.wall_s, last = self.wall_s + now - last, now
                for k, v in losses.items():
                    self.acc[k] = self.acc.get(k, 0.0) + v
                self.acc["n"] = self.acc.get("n", 0) + 1
                finished = self.step >= il.steps
                if self.step % self.log_every == 0 or finished:
                    self.log()
                if self.step % il.checkpoint_every == 0 or finished:
                    self.save()
                bar.update(task, completed=self.step,
                           status=" ".join(f"{k} {v:.4f}" for k, v in (self.rows[-1] if self.rows else {}).items()
                                           if k != "step"))
        self.model.eval()

    def publish(self, store: ArtifactStore) -> str:
        cfg = self.cfg
        spec = il_policy.spec(cfg.il)
        require_finite(f"train-il ({cfg.il.algo})", {"model": self.model.state_dict()},
                       "lower il.lr, then train again")
        with store.write(il_policy.KIND, schema_version=il_policy.SCHEMA_VERSION, config=config.to_dict(cfg),
                         parents={DATASET: self.data["dataset"]}) as w:
            torch.save(dict(spec=spec, state_dict={k: v.cpu() for k, v in self.model.state_dict().items()}),
                       w.dir / il_policy.FILE)
            with open(w.dir / "metrics.csv", "w", newline="") as f:
                writer = csv.DictWriter(f, fieldnames=list(self.rows[0]) if self.rows else ["step"])
                writer.writeheader()
                writer.writerows(self.rows)
            from decoup.viz.plots import training_losses

            training_losses(self.rows, w.dir / "loss_curve.png",
                            title=f"{cfg.il.algo.upper()}-robot, {len(self.data['action'])} demonstration frames")
            w.metrics.update(steps=self.step, frames=len(self.data["action"]),
                             episodes=int(torch.unique(self.data["episode"]).numel()), wall_s=round(self.wall_s, 3),
                             **{k: v for k, v in (self.rows[-1] if self.rows else {}).items() if k != "step"})
            w.extra.update(algo=cfg.il.algo, state_layout=ROBOT_LAYOUT.version, points=N_POINTS,
                           observation=OBSERVATION, reward_mode=cfg.sim.reward_mode,
                           run_key=run_key(cfg, self.data["dataset"]), trained_on=self.data["trained_on"])
            w.cost = self.cost
        return w.run_id


def disk_needed(cfg) -> int:
    """The tensor caches of its datasets, and room for its models."""
    store = ArtifactStore(config.outputs_dir(cfg))
    need = 20_000_000
    for ref in (cfg.il.dataset,):
        try:
            need += cache_bytes(store.resolve(DATASET, ref, verify=False)) if ref else 0
        except UserError:  # named by check
            pass
    return need


def check(cfg) -> list[str]:
    """Everything that can fail before training: the dataset exists, is intact, holds demonstrations of training
    cabinets only. The cabinet ids it trains on."""

    store = ArtifactStore(config.outputs_dir(cfg))
    # Held-out cabinets first: that is the mistake to name, whatever else is wrong with the dataset.
    trained_on = catalog.training_data(store.resolve(DATASET, cfg.il.dataset, verify=False), "train-il",
                                       "il.dataset")
    dataset(store, cfg.il.dataset)
    return trained_on


def run(cfg) -> int:
    trained_on = check(cfg)
    threads.for_learning()
    console = Console(stderr=True)
    torch.manual_seed(cfg.seed)
    store = ArtifactStore(config.outputs_dir(cfg))
    dataset_id = store.resolve(DATASET, cfg.il.dataset, verify=False).id
    if finished(store, il_policy.KIND, cfg, console.print, {DATASET: dataset_id},
                work_dir(cfg, dataset_id) / "checkpoints"):
        return 0
    cost = Cost()
    with cost.phase("load", unit="frames") as phase:
        data = load_demos(store, cfg.il.dataset) | {"trained_on": trained_on}
        phase.count += len(data["action"])
    work = work_dir(cfg, data["dataset"])
    with claim(work, "train-il"):
        return _train(cfg, store, data, work, console, cost)


def _train(cfg, store, data, work, console, cost) -> int:
    trainer = Trainer(cfg, data, work, cost)
    if trainer.ckpt.start(cfg.resume, work, console.print) is not None:
        path = trainer.restore()
        console.print(f"resumed from {path.name}: {trainer.step} steps")
    trainer.train()
    run_id = trainer.publish(store)
    final = ", ".join(f"{k} {v:.4f}" for k, v in (trainer.rows[-1] if trainer.rows else {}).items() if k != "step")
    Console().print(f"il-policy: {store.root / il_policy.KIND / run_id}  ({cfg.il.algo}, {trainer.step} steps, "
                    f"{len(data['action'])} frames; {final})")
    return 0
