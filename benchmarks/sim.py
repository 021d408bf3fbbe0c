"""Env steps/s of DecoupDrawer-v1 on this machine, for {floating_gripper, mobile_panda} x {state, pointcloud},
plus physics alone (obs_mode=none, no reward), state with a rendered frame every step, and the robot following
the scripted oracle through the whole-body controller (two worlds, the k-step look-ahead, the QP: the step of
robot-s, and with the body cameras the step of collect and robot-v).

    .venv/bin/python benchmarks/sim.py [--steps 400] [--camera 64] [--episodes 3] [--cases tracked,...] [key=value ...]

Prints a Markdown table (paste into BENCHMARKS.md with the command). Random actions; episodes reset when they
end, and only steps are timed (a reset rebuilds the scene). The followed-oracle cases time whole episodes on val
cabinets, resets included.
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import torch

from decoup import config
from decoup.sim.env import make_env

CASES = [
    ("floating_gripper", "none", "physics only (no obs, no reward)"),
    ("floating_gripper", "state", "state obs + dense reward"),
    ("floating_gripper", "state+render", "state + one 384x384 render per step"),
    ("floating_gripper", "pointcloud", "n/a: the gripper has no cameras"),
    ("mobile_panda", "none", "physics only (no obs, no reward)"),
    ("mobile_panda", "state", "state obs + dense reward"),
    ("mobile_panda", "pointcloud", "3 body cameras -> 1200 points"),
    ("mobile_panda", "tracked", "following the oracle: two worlds, look-ahead, QP (robot-s)"),
    ("mobile_panda", "tracked+pointcloud", "the same with the body cameras (collect, robot-v)"),
]


def measure_tracked(overrides: list[str], mode: str, episodes: int) -> dict:
    from decoup.rollout import Rollout
    from decoup.sim import catalog

    cfg = config.load([*overrides, "cabinets.split=val"])
    specs = catalog.select(cfg.cabinets)
    rollout = Rollout(cfg, specs, None, "robot", obs_mode="pointcloud" if "pointcloud" in mode else "state")
    rollout.episode(100, dict(reconfigure=True, cabinet_index=0))  # warm-up
    steps, t0 = 0, time.perf_counter()
    for i in range(episodes):
        res, _ = rollout.episode(101 + i, dict(reconfigure=True, cabinet_index=(i + 1) % len(specs)))
        steps += int(res["length"])
    dt = time.perf_counter() - t0
    rollout.close()
    return dict(agent="mobile_panda", mode=mode, steps=steps, seconds=round(dt, 2), steps_per_s=round(steps / dt, 1),
                resets=episodes)



def measure(cfg, agent: str, mode: str, steps: int) -> dict:
    render = mode == "state+render"
    obs_mode = "state" if render else mode
    kwargs = dict(reward_mode="none") if mode == "none" else {}
    env = make_env(cfg, agent=agent, obs_mode=obs_mode, render_mode="rgb_array" if render else None, **kwargs)
    env.reset(seed=0)
    env.action_space.seed(0)
    for _ in range(10):
        env.step(env.action_space.sample())
    resets, dt = 0, 0.0
    for _ in range(steps):
        action = env.action_space.sample()
        t0 = time.perf_counter()
        _, _, term, trunc, _ = env.step(action)
        if render:
            env.render()
        dt += time.perf_counter() - t0
        if bool(term.any() or trunc.any()):  # a reset rebuilds the scene (a new cabinet): not a step, not timed
            env.reset()
            resets += 1
    env.close()
    return dict(agent=agent, mode=mode, steps=steps, seconds=round(dt, 2), steps_per_s=round(steps / dt, 1),
                resets=resets)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--camera", type=int, default=64, help="body camera width = height")
    ap.add_argument("--episodes", type=int, default=3, help="timed episodes of each followed-oracle case")
    ap.add_argument("--cases", default="", help="comma-separated observation modes to run (default: all), e.g. "
                    + ",".join(sorted({m for _, m, _ in CASES})))
    ap.add_argument("overrides", nargs="*")
    args = ap.parse_args()
    only = set(filter(None, args.cases.split(",")))
    overrides = [f"robot.camera.width={args.camera}", f"robot.camera.height={args.camera}", *args.overrides]
    cfg = config.load(overrides)
    rows = []
    for agent, mode, what in CASES:
        if agent == "floating_gripper" and mode == "pointcloud" or only and mode not in only:
            continue
        if mode.startswith("tracked"):
            r = measure_tracked(overrides, mode, args.episodes)
        else:
            r = measure(cfg, agent, mode, args.steps if mode != "pointcloud" else max(args.steps // 8, 20))
        r["what"] = what
        rows.append(r)
        print(json.dumps(r), flush=True)
    print(f"\nmachine: {platform.node()} {platform.processor() or platform.machine()}, torch threads "
          f"{torch.get_num_threads()}, camera {args.camera}x{args.camera} ({cfg.robot.camera.shader} shader)\n")
    print("| agent | observation | steps/s | ms/step | steps timed |")
    print("|---|---|---:|---:|---:|")
    for r in rows:
        print(f"| {r['agent']} | {r['what']} | {r['steps_per_s']} | {1000 / r['steps_per_s']:.1f} | {r['steps']} |")


if __name__ == "__main__":
    main()
