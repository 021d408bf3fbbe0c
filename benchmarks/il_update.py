"""What one train-il gradient step costs, BC against BCQ, at given batch sizes.
Synthetic batches of the real shapes (il.points points of 9 channels, the egocentric features, 13-D actions), the
default network sizes, the machine's torch threads; interleaved rounds, so the ratios hold on a busy machine.

    .venv/bin/python benchmarks/il_update.py [--rounds 3] [--steps 5] [--points 600]
"""

from __future__ import annotations

import argparse
import time

import torch

from decoup import config
from decoup.il import policy as il_policy
from decoup.il.models import ACT_DIM, FEATURE_DIM

CASES = [("bc", 64), ("bcq", 32), ("bcq", 64)]


def batch(b: int, n: int, bcq: bool) -> dict:
    d = dict(pts=torch.randn(b, n, 9), feat=torch.randn(b, FEATURE_DIM), action=torch.rand(b, ACT_DIM) * 2 - 1)
    if bcq:
        d |= dict(next_pts=torch.randn(b, n, 9), next_feat=torch.randn(b, FEATURE_DIM), reward=torch.rand(b),
                  terminated=torch.zeros(b))
    return d


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--steps", type=int, default=5)
    ap.add_argument("--points", type=int, default=600)
    a = ap.parse_args()
    torch.manual_seed(0)
    runs = []
    for algo, b in CASES:
        cfg = config.load([f"il.algo={algo}"])
        model = il_policy.build(il_policy.spec(cfg.il))
        runs.append((f"{algo} batch {b}", model, model.optimizers(cfg.il.lr), batch(b, a.points, algo == "bcq")))
    times: dict[str, list[float]] = {name: [] for name, *_ in runs}
    for name, model, optims, data in runs:  # warm-up
        model.update(data, optims)
    for _ in range(a.rounds):
        for name, model, optims, data in runs:
            t0 = time.perf_counter()
            for _ in range(a.steps):
                model.update(data, optims)
            times[name].append((time.perf_counter() - t0) / a.steps)
    base = min(times[runs[0][0]])
    print(f"{'case':<14} {'ms/step (best round)':>21} {'x ' + runs[0][0]:>14}")
    for name, t in times.items():
        print(f"{name:<14} {min(t) * 1e3:>21.0f} {min(t) / base:>14.2f}")


if __name__ == "__main__":
    main()
