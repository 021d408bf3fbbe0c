"""Bytes of a train-rl checkpoint's replay buffer: what checkpoints write (the filled part, `sac.save_buffer`)
against the whole lazy storage (`buffer.dumps`, its 1e6 capacity), for N transitions of the skill's own layout
(one real collector batch of the floating gripper, repeated).

    .venv/bin/python benchmarks/checkpoint_bytes.py [--transitions 300 60000]
"""

from __future__ import annotations

import argparse
import math
import tempfile
from pathlib import Path

import torch

from decoup import config
from decoup.rl import sac
from decoup.sim import catalog


def du(path: Path) -> int:
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--transitions", type=int, nargs="+", default=[300, 60_000])
    a = ap.parse_args()
    cfg = config.load(["preset=smoke", "rl.workers=1", "rl.frames_per_batch=50"])
    env = sac.make_train_env(cfg, catalog.select(cfg.cabinets))
    actor = sac.make_actor(env.observation_spec["observation"].shape[-1], env.action_spec.shape[-1], [32], "cpu")
    collector = sac.make_collector(cfg, env, actor, total_frames=50, random_frames=50)
    batch = next(iter(collector)).reshape(-1).cpu()
    collector.shutdown()
    print("| transitions | buffer capacity | whole storage (MB) | filled part (MB) | ratio |\n"
          "|---:|---:|---:|---:|---:|")
    for n in a.transitions:
        buffer = sac.make_replay_buffer(config.load(["rl.buffer_size=1000000"]))
        buffer.extend(torch.cat([batch] * math.ceil(n / len(batch)))[:n])
        with tempfile.TemporaryDirectory() as d:
            whole, part = Path(d) / "whole", Path(d) / "part"
            buffer.dumps(whole)
            sac.save_buffer(buffer, part)
            w, p = du(whole), du(part)
        print(f"| {n} | {buffer.storage.max_size} | {w / 1e6:.1f} | {p / 1e6:.2f} | {w / p:.0f} |", flush=True)


if __name__ == "__main__":
    main()
