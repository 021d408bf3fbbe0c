"""Step-by-step trace of robot-s episodes: where the robot's hand and the floating hand are after each step, which
bodies touch in each world (summed contact impulse, N s), the fingers and the cabinet joints.

    .venv/bin/python benchmarks/trace_episode.py --policy <id> --split train|test SEED:EPISODE [...] [key=value ...]

SEED:EPISODE are an evaluation's seed and episode index (as in a results artifact's episodes.jsonl). Prints one
JSON line per step: t, err_cm (robot hand to floating hand), robot / floating hand positions, finger positions,
contacts in each world, cabinet joint positions, the skill's six hand commands, whether the QP's equality held and
each arm joint's distance to its nearer position limit (rad).
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from decoup import config
from decoup.stages import evaluate


def contacts(u) -> dict[str, float]:
    """Summed impulse per pair of touching bodies in one world's scene, after its last step."""
    out: dict[str, float] = {}
    for c in u.scene.sub_scenes[0].get_contacts():
        imp = float(np.linalg.norm(sum(p.impulse for p in c.points))) if c.points else 0.0
        if imp >= 1e-4:
            key = "|".join(sorted(b.entity.name for b in c.bodies))
            out[key] = round(out.get(key, 0.0) + imp, 3)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--policy", required=True)
    ap.add_argument("--split", default="train", choices=["train", "test"])
    ap.add_argument("episodes", nargs="+", help="SEED:EPISODE, then optional key=value overrides")
    a = ap.parse_args()
    eps = [e for e in a.episodes if "=" not in e]
    cfg = config.load(["eval.agent=robot", f"eval.policy={a.policy}", f"cabinets.split={a.split}",
                       *[e for e in a.episodes if "=" in e]])
    ev = evaluate.Evaluator(cfg, config.outputs_dir(cfg))
    tr = ev.tracker
    step, act = tr.step, tr.driver.act
    last = {}
    arm = slice(4, 11)  # the arm joints among the base + arm joints
    lower, upper = tr.kin.lower[arm], tr.kin.upper[arm]

    def acting(env, obs):  # keep the skill's command of this step for the trace
        last["action"] = act(env, obs)
        return last["action"]

    def traced():
        out = step()
        re, fe = tr.re, tr.fe
        pr, pf = re.hand_pose()[0][0].numpy(), fe.hand_pose()[0][0].numpy()
        q = re.agent.robot.get_qpos()[0, arm].numpy()
        r3 = lambda x: np.round(np.asarray(x, dtype=float), 4).tolist()  # noqa: E731
        print(json.dumps(dict(
            t=len(tr.log.feasible) - 1, err_cm=round(float(np.linalg.norm(pr - pf) * 100), 2), robot_hand=r3(pr),
            floating_hand=r3(pf), robot_fingers=r3(re.agent.robot.get_qpos()[0, -2:]),
            floating_fingers=r3(fe.agent.robot.get_qpos()[0, -2:]), robot_contacts=contacts(re),
            floating_contacts=contacts(fe), cabinet=r3(re.cabinet.get_qpos()[0]),
            hand_command=r3(last["action"][0, :6]), qp_feasible=tr.log.feasible[-1],
            arm_limit_margin=r3(np.minimum(q - lower, upper - q)))), flush=True)
        return out

    tr.driver.act, tr.step = acting, traced
    for e in eps:
        s, i = map(int, e.split(":"))
        rec, _ = ev.episode(s, i)
        print(json.dumps(dict(seed=s, episode=i, cabinet=rec["cabinet"], success=bool(rec["success"]),
                              length=rec["length"], ee_pos_err_cm=rec["ee_pos_err_cm"])), flush=True)
    ev.close()


if __name__ == "__main__":
    main()
