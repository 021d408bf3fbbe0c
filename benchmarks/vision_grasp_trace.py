"""Where does robot-v miss? Runs robot-v episodes (the `decoup eval` worlds and seeds) and logs, at every call
of the skill, the handle position the skill is given against the true one, the handle ensemble's own estimate
and spread, the number of handle points in the cloud and the fingers' distance to the handle; prints one row per
episode, over the calls where the fingers are within `--near` of the true handle (the grasp).

    .venv/bin/python benchmarks/vision_grasp_trace.py --policy ID --vision ID [--seed 0] [--episodes 10]
        [--workers 2] [--near 0.04] [--json PATH] [key=value ...]

Calls include the QP's look-ahead (k per step), so counts are calls, not steps; the shares and medians are what
to read. Errors are world-frame, cm.
"""

from __future__ import annotations

import json

import numpy as np
import robot_v_episodes

_EV = None


def _init(cfg_dict, root):
    global _EV
    import decoup.vision.estimator as estimator_mod
    from decoup.sim.state import LAYOUT
    from decoup.vision.pointnet import HANDLE

    _EV = robot_v_episodes.evaluator(cfg_dict, root)
    _EV.log, _EV.seen = [], dict(points=-1, raw=None, spread=float("nan"))
    est, predict = _EV.estimator, estimator_mod.predict_fields
    observe, substitute = est.observe, est.substitute
    hp, fp = LAYOUT.slices["handle_pose"], LAYOUT.slices["finger_pos"]

    def predict_logged(ensembles, groups, x):
        out = predict(ensembles, groups, x)
        if "handle" in groups and "handle_pose" in out:
            mean, spread, _ = out["handle_pose"]
            _EV.seen.update(raw=mean[0, :3].clone(), spread=float(spread[0, :3].norm()))
        return out

    def observe_logged(pc):
        _EV.seen["points"] = int((pc["mask"][0, :, HANDLE - 6] > 0).sum())
        return observe(pc)

    def substitute_logged(state):
        out = substitute(state)
        true = state[0, hp][:3]
        fingers = state[0, fp].reshape(2, 3)
        raw = _EV.seen["raw"]
        _EV.log.append(dict(err=(out[0, hp][:3] - true).tolist(), points=_EV.seen["points"],
                            raw=(raw - true).tolist() if raw is not None else [float("nan")] * 3,
                            spread=_EV.seen["spread"], dist=float((fingers.mean(0) - true).norm())))
        return out

    estimator_mod.predict_fields = predict_logged
    est.observe, est.substitute = observe_logged, substitute_logged


def _job(job):
    _EV.log = []
    rec, _ = _EV.episode(*job)
    return rec, _EV.log


def summary(rec: dict, log: list[dict], near: float) -> str:
    d = np.array([e["dist"] for e in log])
    sel = [e for e, x in zip(log, d) if x < near]
    head = f"| {rec['cabinet']} | {int(rec['success'])} | {rec['opening']:.2f} | {len(sel)} |"
    if not sel:
        return head + " - | - | - | - | - |"
    err = np.array([e["err"] for e in sel]) * 100
    raw = np.linalg.norm(np.array([e["raw"] for e in sel]), axis=1) * 100
    pts = np.array([e["points"] for e in sel])
    mean = "/".join(f"{v:+.1f}" for v in err.mean(0))
    return (f"{head} {np.median(np.linalg.norm(err, axis=1)):.1f} | {mean} | {np.nanmedian(raw):.1f} | "
            f"{np.median(pts):.0f} / {np.mean(pts == 0):.2f} | {np.median([e['spread'] for e in sel]) * 100:.1f} |")


def main() -> None:
    ap = robot_v_episodes.arg_parser(__doc__)
    ap.add_argument("--near", type=float, default=0.04, help="fingers-to-handle distance (m) that counts as near")
    ap.add_argument("--json", default="", help="also write the per-call logs here")
    a = ap.parse_args()
    cfg = robot_v_episodes.load_config(a)
    res = robot_v_episodes.run(cfg, a, _job, _init)
    if a.json:
        with open(a.json, "w") as f:
            json.dump([dict(record=r, log=log) for r, log in res], f)
    print(f"Calls with the fingers within {a.near * 100:.0f} cm of the true handle:\n"
          "| cabinet | success | final opening | calls near | handle error given (cm, median) | mean error x/y/z "
          "(cm) | handle ensemble alone (cm) | handle points median / share 0 | spread (cm) |\n"
          "|---|---:|---:|---:|---:|---|---:|---|---:|")
    for rec, log in res:
        print(summary(rec, log, a.near))


if __name__ == "__main__":
    main()
