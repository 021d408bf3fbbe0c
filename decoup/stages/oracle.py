"""`decoup oracle`: the scripted opener on every selected cabinet, `oracle.episodes_per_cabinet` seeded episodes
each (target drawers taken in turn). Proves the task is solvable and that the dense reward rises with the stage.

Artifact `oracle`: episodes.jsonl (one record per episode, with reward and stage traces), summary in the
manifest's metrics, reward_by_stage.png.
"""

from __future__ import annotations

import json
import time
from collections import defaultdict

import numpy as np
from rich.console import Console
from rich.table import Table

from decoup import config, seeds
from decoup.artifacts import ORACLE, ArtifactStore
from decoup.cost import Cost
from decoup.progress import progress
from decoup.rollout import Hook, Rollout
from decoup.sim import catalog
from decoup.viz.plots import reward_by_stage

SCHEMA_VERSION = 1


def stage_rewards_rise(ep: dict) -> bool:
    """Mean reward in each stage reached is above the mean of the stage before."""
    r, s = np.asarray(ep["rewards"]), np.asarray(ep["stages"])
    means = [r[s == k].mean() for k in range(4) if (s == k).any()]
    return all(b > a for a, b in zip(means, means[1:]))


def summarize(episodes: list[dict]) -> dict:
    by_family = defaultdict(list)
    for ep in episodes:
        by_family[ep["handle"]].append(ep["success"])
    succ = [ep["success"] for ep in episodes]
    return {
        "episodes": len(episodes),
        "cabinets": len({ep["cabinet"] for ep in episodes}),
        "success_rate": float(np.mean(succ)),
        "mean_length": float(np.mean([ep["length"] for ep in episodes])),
        "mean_length_success": float(np.mean([ep["length"] for ep in episodes if ep["success"]]))
        if any(succ) else None,
        "reward_rises_by_stage": float(np.mean([stage_rewards_rise(ep) for ep in episodes if ep["success"]]))
        if any(succ) else None,
        "success_by_handle": {k: float(np.mean(v)) for k, v in sorted(by_family.items())},
    }


def check(cfg) -> None:
    """Everything that can fail before the simulation starts: the cabinets exist."""
    catalog.select(cfg.cabinets)


class StageTrace(Hook):
    """A rollout hook: the reward and the task's stage of every step."""

    def reset(self, rollout, obs) -> None:
        self.rewards, self.stages = [], []

    def after_step(self, rollout, t: int, out) -> None:
        self.rewards.append(float(out[1][0]))
        self.stages.append(int(out[4]["stage"][0]))

    def end(self, rollout, record: dict) -> None:
        record.update(rewards=self.rewards, stages=self.stages)


def run(cfg) -> int:
    specs = catalog.select(cfg.cabinets)
    n_per = cfg.oracle.episodes_per_cabinet
    rollout = Rollout(cfg, specs, None, "ee")
    episodes = []
    t0 = time.time()
    cost = Cost()
    try:
        with progress("episodes") as bar, cost.phase("episodes", unit="env steps") as phase:
            task = bar.add_task("oracle", total=len(specs) * n_per, status="")
            for ci, spec in enumerate(specs):
                for e in range(n_per):
                    k = e % len(spec.drawers)
                    seed = seeds.oracle(cfg.seed, ci, e)
                    res, _ = rollout.episode(seed, dict(reconfigure=True, cabinet_index=ci, target_drawer=k),
                                             hooks=[StageTrace()])
                    episodes.append(dict(cabinet=spec.id, seed=seed, drawer=k, handle=spec.drawers[k].handle.family,
                                         **res))
                    phase.count += res["length"]
                    rate = np.mean([ep["success"] for ep in episodes])
                    bar.update(task, advance=1, status=f"success {rate:.2f}")
    finally:
        rollout.close()
    summary = summarize(episodes) | {"wall_s": round(time.time() - t0, 1)}

    store = ArtifactStore(config.outputs_dir(cfg))
    with store.write(ORACLE, schema_version=SCHEMA_VERSION, config=config.to_dict(cfg)) as w:
        with open(w.dir / "episodes.jsonl", "w") as f:
            for ep in episodes:
                f.write(json.dumps(ep) + "\n")
        reward_by_stage(episodes, w.dir / "reward_by_stage.png")
        w.metrics.update(summary)
        w.cost = cost
    table = Table(title=f"oracle on {summary['cabinets']} cabinets ({cfg.cabinets.split}), {len(episodes)} episodes")
    for col in ("success", "mean length", "reward rises by stage", *summary["success_by_handle"]):
        table.add_column(col)
    table.add_row(f"{summary['success_rate']:.3f}", f"{summary['mean_length']:.1f}",
                  f"{summary['reward_rises_by_stage'] or 0:.2f}",
                  *[f"{v:.2f}" for v in summary["success_by_handle"].values()])
    console = Console()
    console.print(table)
    console.print(f"artifact: {store.root / 'oracle' / w.run_id}")
    return 0
