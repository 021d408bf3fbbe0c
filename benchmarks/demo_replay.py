"""A check of the demonstrations: replay a demonstration dataset's recorded 13-D robot actions open-loop in a fresh robot env
(same reset seed and cabinet as `decoup collect` used) and report whether each episode still succeeds. If it does,
recorded and applied actions agree, and a baseline's failure is the learner's, not the data path's.

    .venv/bin/python benchmarks/demo_replay.py outputs/cache/il-<key>.pt [--episodes 4] [key=value ...]

The input is train-il's decoded dataset cache; the overrides must match the collect run's (seed, cabinets).
"""

from __future__ import annotations

import argparse

import torch

from decoup import config, threads
from decoup.sim import catalog
from decoup.sim.env import make_env
from decoup.stages.collect import episode_reset


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("cache")
    ap.add_argument("--episodes", type=int, default=4)
    ap.add_argument("overrides", nargs="*")
    a = ap.parse_args()
    threads.for_simulation()
    cfg = config.load(a.overrides)
    specs = catalog.select(cfg.cabinets)
    d = torch.load(a.cache, weights_only=False)
    env = make_env(cfg, agent="mobile_panda", obs_mode="state", cabinets=specs)
    for e in range(a.episodes):
        acts = d["action"][d["episode"] == e]
        seed, options = episode_reset(cfg, e, len(specs))
        env.reset(seed=seed, options=options)
        success, t = False, -1
        for t, act in enumerate(acts):
            _, _, term, trunc, info = env.step(act[None])
            success |= bool(info["success"][0])
            if bool(term[0]) or bool(trunc[0]):
                break
        print(f"episode {e}: {len(acts)} recorded actions, {t + 1} replayed, success {success}, "
              f"final opening {float(info['opening_frac'][0]):.3f} of the travel")
    env.close()


if __name__ == "__main__":
    main()
