"""What choosing one action costs, at batch 1 as the robot's look-ahead asks for it: the scripted oracle's action
(reading the env's latest success test), the pose reads and second success test it would take to compute them
afresh, and a skill's deterministic action with and without TorchRL's TensorDict round trip (an untrained actor of
the default size: the cost does not depend on the weights).

    .venv/bin/python benchmarks/act_cost.py [--rounds 3] [--calls 300]
"""

from __future__ import annotations

import argparse
import time

import torch
from tensordict import TensorDict
from torchrl.envs.utils import ExplorationType, set_exploration_type

from decoup import config
from decoup.rl.policy import Policy
from decoup.rl.sac import make_actor
from decoup.sim.env import make_env
from decoup.sim.opener import Oracle
from decoup.sim.state import LAYOUT


def ms(f, calls: int) -> float:
    f()
    t0 = time.perf_counter()
    for _ in range(calls):
        f()
    return (time.perf_counter() - t0) / calls * 1e3


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--calls", type=int, default=300)
    a = ap.parse_args()
    torch.set_num_threads(1)
    cfg = config.load([])
    env = make_env(cfg)
    env.reset(seed=0)
    u, oracle = env.unwrapped, Oracle(env)
    for _ in range(5):
        env.step(oracle.act())
    afresh = lambda: (u.hand_pose(), u.handle_pose(), u.joint_axis(), u.evaluate())  # noqa: E731
    actor = make_actor(LAYOUT.dim, 8, list(cfg.rl.hidden), "cpu", features=cfg.rl.relative_features)
    pol = Policy(dict(actor=actor.state_dict(), obs_dim=LAYOUT.dim, act_dim=8, hidden=list(cfg.rl.hidden),
                      features=cfg.rl.relative_features), (1.0, 1.0))
    obs = torch.randn(1, LAYOUT.dim)

    def through_tensordict():
        with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
            return pol.actor(TensorDict(observation=obs, batch_size=[1]))["action"]

    print("| round | oracle action (ms) | its poses and success test afresh (ms) | policy action (ms) "
          "| through the TensorDict (ms) |")
    print("|---|---:|---:|---:|---:|")
    for r in range(a.rounds):
        row = [ms(f, a.calls) for f in (oracle.act, afresh, lambda: pol.act(obs), through_tensordict)]
        print(f"| {r} | " + " | ".join(f"{x:.2f}" for x in row) + " |", flush=True)
    env.close()


if __name__ == "__main__":
    main()
