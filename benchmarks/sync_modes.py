"""Where robot-s loses against ee-s: the same skill and episodes with the two worlds synchronized differently.

    .venv/bin/python benchmarks/sync_modes.py --policy <id> --mode open [--split train] [--seed 0] [--episodes 30]
        [--speed 1.0] [key=value ...]      # e.g. robot.reference_drive=[1e4,2000]: a stiffer floating world for the robot

Modes (`closed` is the paper's and `decoup eval --agent robot`'s):
- closed: every step the floating world takes the robot's cabinet state, hand pose and twist, and fingers;
- open: the floating world takes the robot's state once, at the start, then runs its own episode; the robot
  tracks the floating hand without feeding anything back. The robot's success then says whether its hand, held by
  the arm, can reproduce the floating gripper's motion and contacts; the floating world's success is the skill's
  own on the floating gripper from the robot's start pose;
- own_twist: as closed, but the floating hand keeps the twist of its own last step instead of the robot's.

`--speed s` scales the skill's six hand velocity commands (not the fingers) in the floating world the robot
follows, look-ahead included: a slower skill for the robot to track.

Prints one JSON line per episode (robot and floating-world success, grasp) and a summary.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from decoup import config
from decoup.control import sync
from decoup.stages.evaluate import Evaluator

PAPER_MIRROR = sync.mirror


def patched_mirror(mode: str):
    state = dict(t=0)

    def mirror(float_u, robot_u):
        if mode == "closed" or state["t"] == 0:
            PAPER_MIRROR(float_u, robot_u)
        elif mode == "own_twist":
            qvel = float_u.agent.robot.get_qvel().clone()
            PAPER_MIRROR(float_u, robot_u)
            q = float_u.agent.robot.get_qvel()
            q[:, :6] = qvel[:, :6]
            float_u.agent.robot.set_qvel(q)
        state["t"] += 1

    return mirror, state


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--policy", required=True)
    ap.add_argument("--mode", choices=["closed", "open", "own_twist"], default="open")
    ap.add_argument("--split", default="train")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--episodes", type=int, default=30)
    ap.add_argument("--speed", type=float, default=1.0)
    ap.add_argument("overrides", nargs="*")
    args = ap.parse_args()
    cfg = config.load(["eval.agent=robot", f"cabinets.split={args.split}", f"eval.policy={args.policy}", *args.overrides])
    mirror, state = patched_mirror(args.mode)
    sync.mirror = mirror
    ev = Evaluator(cfg, config.outputs_dir(cfg))
    fe = ev.float_env.unwrapped
    if args.speed != 1.0:
        act = ev.driver.act  # the tracker's driver: its steps and its look-ahead

        def slowed(env, obs):
            a = act(env, obs).clone()
            a[:, :6] *= args.speed
            return a

        ev.driver.act = slowed
    rows = []
    for i in range(args.episodes):
        state["t"] = 0
        record, _ = ev.episode(args.seed, i)
        info = fe.evaluate()  # the floating world at the episode's end (in `open` mode its own episode)
        row = dict(episode=i, cabinet=record["cabinet"], robot_success=bool(record["success"]),
                   robot_grasped=bool(record["grasped"]), float_opening=float(info["opening_frac"][0]),
                   robot_opening=record["opening"], length=record["length"])
        rows.append(row)
        print(json.dumps(row), flush=True)
    ev.close()
    rs = np.mean([r["robot_success"] for r in rows])
    fo = np.mean([r["float_opening"] >= 0.9 for r in rows])
    print(json.dumps(dict(mode=args.mode, speed=args.speed, policy=args.policy, split=args.split, seed=args.seed,
                          episodes=len(rows), robot_success=float(rs), float_opened=float(fo))), file=sys.stderr)


if __name__ == "__main__":
    main()
