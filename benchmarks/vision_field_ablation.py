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
and `@AX/AY/AZ~M` also an `eval.open_margin` of M (m).
"""

from __future__ import annotations

import time

import numpy as np
import robot_v_episodes

from decoup.sim.state import DYNAMIC, STATIC

_EV = None


def fields_of(cond: str) -> tuple[str, ...]:
    return {"all": STATIC + DYNAMIC, "static": STATIC, "dynamic": DYNAMIC}.get(cond, tuple(cond.split("+")))


def _init(cfg_dict, root, cond):
    global _EV
    import torch

    from decoup.sim.state import LAYOUT

    _EV = robot_v_episodes.evaluator(cfg_dict, root)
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
        est.open_axis, est.open_margin = torch.tensor([float(v) for v in axis.split("/")]), float(margin)
    keep = fields_of(cond)

    def observe_some(pc):  # the estimate keeps only the fields under test; substitute() leaves the rest true
        est.last = {f: v for f, v in observe(pc).items() if f in keep}
        return est.last
    est.observe = observe_some


def _job(job):
    rec, _ = _EV.episode(*job)
    return rec


def main() -> None:
    ap = robot_v_episodes.arg_parser(__doc__)
    ap.add_argument("--conditions", default="all,static,dynamic")
    a = ap.parse_args()
    cfg = robot_v_episodes.load_config(a)
    print("| fields from vision | success | mean final opening | episodes | wall (s) |\n|---|---:|---:|---:|---:|")
    for cond in a.conditions.split(","):
        t0 = time.time()
        recs = robot_v_episodes.run(cfg, a, _job, _init, cond)
        print(f"| {cond} | {np.mean([r['success'] for r in recs]):.2f} | "
              f"{np.mean([r['opening'] for r in recs]):.2f} | {len(recs)} | {time.time() - t0:.0f} |", flush=True)
        failed = [f"{r['cabinet']}: {r['opening']:.2f}" for r in recs if not r["success"]]
        print(f"<!-- {cond} failures (cabinet: final opening / travel): {', '.join(failed) or 'none'} -->", flush=True)


if __name__ == "__main__":
    main()
