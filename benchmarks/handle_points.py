"""How much of the handle do the robot's cameras show? Per dataset: frames, collect speed, and the number of target
handle points in the fused 1200-point clouds (all frames, and frames with a robot point within --near of the
handle).

    .venv/bin/python benchmarks/handle_points.py DATASET [DATASET ...] [--near 0.08] [--outputs-dir outputs]
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from decoup.artifacts import ArtifactStore
from decoup.viz.mcap_io import read_frames


def handle_stats(art) -> dict:
    counts, dists = [], []
    for shard in json.loads(art.file("info.json").read_text())["shards"]:
        for fr in read_frames(art.file(shard["file"])):
            counts.append(int((fr["mask"][:, 0] > 0).sum()))
            robot = fr["xyz"][fr["mask"][:, 2] > 0]
            handle = np.asarray(fr["state"]["handle_pose"])[:3]
            dists.append(float(np.linalg.norm(robot - handle, axis=1).min()) if len(robot) else np.inf)
    return dict(counts=np.array(counts), dists=np.array(dists))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("datasets", nargs="+")
    ap.add_argument("--near", type=float, default=0.08, help="robot-to-handle distance (m) that counts as near")
    ap.add_argument("--outputs-dir", default="outputs")
    a = ap.parse_args()
    store = ArtifactStore(a.outputs_dir)
    print(f"| dataset | camera | frames | frames/s | handle points, median | share >= 10 | share 0 | near (< {a.near * 100:.0f} "
          "cm): frames, median, share >= 10 |\n|---|---|---:|---:|---:|---:|---:|---|")
    for ref in a.datasets:
        art = store.resolve("dataset", ref)
        cam = art.manifest["config"]["robot"]["camera"]
        s = handle_stats(art)
        c, near = s["counts"], s["counts"][s["dists"] < a.near]
        near_cell = f"{len(near)}, {np.median(near):.0f}, {(near >= 10).mean():.2f}" if len(near) else "0"
        print(f"| `{art.id}` | {cam['width']}x{cam['height']} | {len(c)} | {art.manifest['metrics']['frames_per_s_wall']} | "
              f"{np.median(c):.0f} | {(c >= 10).mean():.2f} | {(c == 0).mean():.2f} | {near_cell} |")


if __name__ == "__main__":
    main()
