"""An experiment: a handle network that sees only the points nearest the anchor.

One PointNet (width [64, 128, 128]) is trained on the k points of each cloud nearest its anchor (the handle
points' centroid; `decoup.vision.pointnet.anchor`) to predict the handle position relative to the anchor.
It prints, per epoch, the median handle error on a held-out dataset (all frames, and frames with handle points),
next to the anchor alone. Inputs are train-vision's decoded dataset caches (<outputs_dir>/cache/vision-*.pt).

    .venv/bin/python benchmarks/vision_handle_crop.py TRAIN_CACHE HELD_OUT_CACHE [--points 256] [--epochs 6]
"""

from __future__ import annotations

import argparse
import time

import torch

from decoup.sim.state import DYNAMIC
from decoup.vision.estimator import field_slices
from decoup.vision.pointnet import HANDLE, PointNet, anchor


def crops(path: str, k: int):
    d = torch.load(path, weights_only=False)
    pts = d["pts"]
    a = anchor(pts)
    idx = (pts[..., :3] - a[:, None]).norm(dim=-1).topk(k, dim=1, largest=False).indices
    x = torch.gather(pts, 1, idx[..., None].expand(-1, -1, pts.shape[-1])).clone()
    x[..., :3] -= a[:, None]
    y = d["dynamic"][:, field_slices(DYNAMIC)["handle_pose"]][:, :3] - a
    return x, y, pts[..., HANDLE].sum(1) > 0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("train")
    ap.add_argument("held_out")
    ap.add_argument("--points", type=int, default=256)
    ap.add_argument("--epochs", type=int, default=6)
    ap.add_argument("--batch", type=int, default=64)
    a = ap.parse_args()
    torch.manual_seed(0)
    x, y, _ = crops(a.train, a.points)
    hx, hy, seen = crops(a.held_out, a.points)
    mean, std = y.mean(0), y.std(0)
    net = PointNet(3, (64, 128, 128))
    opt = torch.optim.Adam(net.parameters(), lr=1e-3)
    cm = lambda d: d.norm(dim=1) * 100  # noqa: E731
    print(f"anchor alone: median {cm(hy).median():.2f} cm (all), {cm(hy[seen]).median():.2f} cm (handle seen)")
    for epoch in range(a.epochs):
        t = time.perf_counter()
        net.train()
        perm = torch.randperm(len(x))
        for i in range(0, len(x) - 1, a.batch):
            b = perm[i:i + a.batch]
            loss = ((net(x[b]) - (y[b] - mean) / std) ** 2).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
        net.eval()
        with torch.no_grad():
            e = cm(net(hx) * std + mean - hy)
        print(f"epoch {epoch}: median {e.median():.2f} cm (all), {e[seen].median():.2f} cm (handle seen), "
              f"{time.perf_counter() - t:.1f} s")


if __name__ == "__main__":
    main()
