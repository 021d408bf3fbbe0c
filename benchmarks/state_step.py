"""The state step against physics alone, in one process: for each agent, a world with no observation and no reward
and a world with the state observation and the dense reward, stepped in alternating blocks of random actions (no
reset inside a block), so that the machine's drifts hit both alike. Prints each one's median ms per step and the
state step's rate as a share of the physics-only rate, by wall clock and by the process's CPU time (on a shared
virtual machine the wall clock also counts the time the host gave to others; the CPU time does not).

"Physics only" is ManiSkill's step with obs_mode=none and reward_mode=none: it still runs the task's success test
(`evaluate`, which ManiSkill calls every step for termination), so the share measures the observation and reward.

    .venv/bin/python benchmarks/state_step.py [--rounds 12] [--steps 60] [key=value ...]
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch

from decoup import config
from decoup.sim.env import make_env


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rounds", type=int, default=12)
    ap.add_argument("--steps", type=int, default=60, help="steps per block (an episode has 200)")
    ap.add_argument("overrides", nargs="*")
    a = ap.parse_args()
    torch.set_num_threads(1)
    cfg = config.load(a.overrides)
    print("| agent | physics only (ms/step) | state + dense reward (ms/step) | state rate / physics rate "
          "| the same by CPU time |")
    print("|---|---:|---:|---:|---:|")
    for agent in ("floating_gripper", cfg.robot.name):
        envs = dict(physics=make_env(cfg, agent=agent, obs_mode="none", reward_mode="none"),
                    state=make_env(cfg, agent=agent))
        times: dict[str, list[float]] = {k: [] for k in envs}
        cpu: dict[str, list[float]] = {k: [] for k in envs}
        for e in envs.values():
            e.action_space.seed(0)
        for r in range(a.rounds):
            for name, env in envs.items():
                env.reset(seed=r)
                actions = [env.action_space.sample() for _ in range(a.steps)]
                t0, c0 = time.perf_counter(), time.process_time()
                for action in actions:
                    env.step(action)
                times[name].append((time.perf_counter() - t0) / a.steps * 1000)
                cpu[name].append((time.process_time() - c0) / a.steps * 1000)
        p, s = statistics.median(times["physics"]), statistics.median(times["state"])
        pc, sc = statistics.median(cpu["physics"]), statistics.median(cpu["state"])
        print(f"| {agent} | {p:.2f} | {s:.2f} | {p / s:.2f} | {pc / sc:.2f} |", flush=True)
        for env in envs.values():
            env.close()


if __name__ == "__main__":
    main()
