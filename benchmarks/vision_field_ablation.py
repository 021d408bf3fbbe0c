"""Which estimated fields cost robot-v its success? Runs robot-v episodes (the `decoup eval` worlds and seeds)
with the vision estimate substituted for only some of s_o's fields, the rest ground truth, one condition after
the other, and prints success and final opening per condition.

    .venv/bin/python benchmarks/vision_field_ablation.py --policy ID --vision ID [--episodes 10] [--workers 2]
        [--conditions all,static,dynamic,cab_pose] [key=value ...]

A condition names the fields taken from vision: `all`, `static` (cab_pose, link_open_pose, handle_open_pose,
travel), `dynamic` (link_pose, handle_pose, opening), or a '+'-joined list of field names. Or it perturbs the
true handle position instead (no vision): `offset:DX/DY/DZ` (m, world frame, constant) or `noise:SIGMA` (m,
fresh Gaussian noise per step and axis). A suffix `@AX/AY/AZ` sets the estimator's `open_axis` (the fully-open
poses derived from the current ones, for artifacts that predate it; the procedural drawers open along -1/0/0),
and `@AX/AY/AZ~M` also a travel margin of M (m).
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import time

import numpy as np

from decoup import config
from decoup.sim.state import DYNAMIC, STATIC

_EV = None


def fields_of(cond: str) -> tuple[str, ...]:
    return {"all": STATIC + DYNAMIC, "static": STATIC, "dynamic": DYNAMIC}.get(cond, tuple(cond.split("+")))


def _init(cfg_dict, root, cond):
    global _EV
    from pathlib import Path

    import torch
    from omegaconf import OmegaConf

    from decoup.sim.state import LAYOUT
    from decoup.stages.evaluate import Evaluator

    _EV = Evaluator(OmegaConf.create(cfg_dict), Path(root))
    est, observe = _EV.estimator, _EV.estimator.observe
    if ":" in cond:  # the truth, its handle position perturbed
        kind, arg = cond.split(":")
        hp = LAYOUT.slices["handle_pose"]
        gen = torch.Generator().manual_seed(0)

        def perturbed(state):
            out = state.clone()
            if kind == "offset":
                out[:, hp.start:hp.start + 3] += torch.tensor([float(v) for v in arg.split("/")])
            else:
                out[:, hp.start:hp.start + 3] += float(arg) * torch.randn(out.shape[0], 3, generator=gen)
            return out
        est.observe, est.substitute = (lambda pc: None), perturbed
        return
    if "@" in cond:
        cond, axis = cond.split("@")
        axis, margin = axis.split("~") if "~" in axis else (axis, "0")
        est.open_axis, est.travel_margin = torch.tensor([float(v) for v in axis.split("/")]), float(margin)
    keep = fields_of(cond)

    def observe_some(pc):  # the estimate keeps only the fields under test; substitute() leaves the rest true
        est.last = {f: v for f, v in observe(pc).items() if f in keep}
        return est.last
    est.observe = observe_some


def _job(job):
    rec, _ = _EV.episode(*job)
    return rec


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--policy", required=True)
    ap.add_argument("--vision", required=True)
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--conditions", default="all,static,dynamic")
    ap.add_argument("overrides", nargs="*")
    a = ap.parse_args()
    cfg = config.load(["eval.agent=robot", "eval.state=vision", "cabinets.split=test", f"eval.policy={a.policy}",
                       f"eval.vision={a.vision}", *a.overrides])
    root = str(config.outputs_dir(cfg))
    jobs = [(a.seed, i) for i in range(a.episodes)]
    print("| fields from vision | success | mean final opening | episodes | wall (s) |\n|---|---:|---:|---:|---:|")
    for cond in a.conditions.split(","):
        t0 = time.time()
        with mp.get_context("spawn").Pool(a.workers, initializer=_init,
                                          initargs=(config.to_dict(cfg), root, cond)) as pool:
            recs = pool.map(_job, jobs)
        print(f"| {cond} | {np.mean([r['success'] for r in recs]):.2f} | "
              f"{np.mean([r['opening'] for r in recs]):.2f} | {len(recs)} | {time.time() - t0:.0f} |", flush=True)
        failed = [f"{r['cabinet']}: {r['opening']:.2f}" for r in recs if not r["success"]]
        print(f"<!-- {cond} failures (cabinet: final opening / travel): {', '.join(failed) or 'none'} -->", flush=True)


if __name__ == "__main__":
    main()
