"""One PointNet training step (train-vision's: a member, `vision.batch_size` clouds of `vision.train_points`
points, Adam) with the per-point layers as decoup runs them (the points as rows: one matrix product a layer)
against the same parameters run as Conv1d on [b, channels, n], alternating in one process, one torch thread.

    .venv/bin/python benchmarks/pointnet_step.py [--rounds 5] [--steps 20]

Prints the outputs' largest difference (the same function) and each round's clouds/s for both.
"""

from __future__ import annotations

import argparse
import time

import torch

from decoup.config import VisionConfig
from decoup.vision.pointnet import PointNet


def as_conv1d(net: PointNet, pts: torch.Tensor) -> torch.Tensor:
    return net.head(net.point_mlp(pts.transpose(1, 2)).max(dim=2).values)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--steps", type=int, default=20)
    args = ap.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    v = VisionConfig()
    net = PointNet(15, tuple(v.width))
    x, y = torch.randn(v.batch_size, v.train_points, 9), torch.randn(v.batch_size, 15)
    net.eval()
    with torch.no_grad():
        print(f"largest difference of the outputs: {float((net(x) - as_conv1d(net, x)).abs().max()):.1e}")
    net.train()
    opt = torch.optim.Adam(net.parameters(), lr=v.lr)
    ways = {"rows (decoup)": lambda p: net(p), "Conv1d": lambda p: as_conv1d(net, p)}

    def step(f) -> None:
        loss = ((f(x) - y) ** 2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()

    print("| round | " + " | ".join(ways) + " | ratio |\n|---|" + "---:|" * (len(ways) + 1))
    for r in range(args.rounds):
        rates = []
        for f in ways.values():
            for _ in range(3):
                step(f)
            t = time.perf_counter()
            for _ in range(args.steps):
                step(f)
            rates.append(args.steps * v.batch_size / (time.perf_counter() - t))
        print(f"| {r} | " + " | ".join(f"{q:.0f} clouds/s" for q in rates) + f" | {rates[0] / rates[1]:.2f} |")


if __name__ == "__main__":
    main()
