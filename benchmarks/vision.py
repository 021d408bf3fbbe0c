"""Vision speed on this CPU: PointNet ensemble inference per control step (one 1200-point cloud; the default
networks (the global ensembles on every other point), on all 1200 points, without the handle ensemble, and the
earlier wider ones; the dynamic and handle ensembles each step, the static one once per episode) and MCAP read
throughput (frames/s through decoup.viz.mcap_io.read_frames).

    .venv/bin/python benchmarks/vision.py [--members 3] [--frames 400] [--repeat 200]

Collection speed is a property of a real `decoup collect` run: its dataset artifact records frames_per_s_wall.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from decoup.config import VisionConfig
from decoup.sim.state import DYNAMIC, LAYOUT, STATIC
from decoup.vision.estimator import StateEstimator
from decoup.vision.pointnet import Ensemble

SIZES = dict(LAYOUT.fields)


def inference_ms(members: int, width: tuple[int, ...], handle_points: int, points: int, repeat: int,
                 threads: int) -> tuple[float, float]:
    torch.set_num_threads(threads)
    torch.manual_seed(0)
    ensembles = {"static": Ensemble(members, sum(SIZES[f] for f in STATIC), width, fields=STATIC, points=points),
                 "dynamic": Ensemble(members, sum(SIZES[f] for f in DYNAMIC), width, fields=DYNAMIC, points=points)}
    if handle_points:
        ensembles["handle"] = Ensemble(members, 7, width, positions=(0,), fields=("handle_pose",), crop=handle_points)
    # as train-vision records it: handle carried, open poses derived
    est = StateEstimator(ensembles, open_axis=[-1.0, 0.0, 0.0])
    cloud = dict(xyz=torch.rand(1, 1200, 3), rgb=torch.rand(1, 1200, 3), mask=torch.rand(1, 1200, 3) > 0.7)
    for _ in range(10):
        est.observe(cloud)
    est.infer_s.clear()
    for _ in range(repeat):  # one episode: the static ensemble ran on its first cloud
        est.observe(cloud)
    t = np.asarray(est.infer_s) * 1e3
    return float(np.median(t)), float(np.percentile(t, 99))


def mcap_read_fps(frames: int) -> tuple[float, float]:
    from decoup.viz.mcap_io import ShardWriter, read_frames

    rng = np.random.default_rng(0)
    fields = STATIC + DYNAMIC
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "shard.mcap"
        pose = (np.zeros(3), np.array([1.0, 0, 0, 0]))
        with ShardWriter(path, LAYOUT, fields) as w:
            for t in range(frames):
                w.write_frame(t * 50_000_000, 0, t, rng.random((1200, 3), dtype=np.float32),
                              rng.random((1200, 3), dtype=np.float32), rng.random((1200, 3)) > 0.7,
                              {f: rng.random(SIZES[f]) for f in fields}, pose, pose)
        t0 = time.perf_counter()
        n = sum(1 for _ in read_frames(path))
        wall = time.perf_counter() - t0
        return n / wall, path.stat().st_size / frames / 1024


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--members", type=int, default=3)
    ap.add_argument("--frames", type=int, default=400)
    ap.add_argument("--repeat", type=int, default=200)
    a = ap.parse_args()
    print("| ensembles | torch threads | ms/step p50 | ms/step p99 |")
    print("|---|---|---|---|")
    v = VisionConfig()
    default, crop, pts = tuple(v.width), v.handle_points, v.train_points
    for members, width, k, n in ((a.members, default, crop, pts), (a.members, default, crop, 0),
                                 (a.members, default, 0, 0), (a.members, (64, 128, 256), 0, 0),
                                 (5, default, crop, pts)):
        for threads in (1, 2):
            p50, p99 = inference_ms(members, width, k, n, a.repeat, threads)
            handle = f", handle crop {k}" if k else ", no handle ensemble"
            seen = f", global ensembles on every k-th point ({n})" if n else ", global ensembles on all 1200 points"
            print(f"| {members} members, width {list(width)}{handle}{seen} | {threads} | {p50:.2f} | {p99:.2f} |")
    fps, kib = mcap_read_fps(a.frames)
    print(f"\nMCAP read: {fps:.0f} frames/s ({kib:.0f} KiB per frame, {a.frames} frames, JSON + base64 points)")


if __name__ == "__main__":
    main()
