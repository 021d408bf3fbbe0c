"""What the robot-v benchmark scripts share: their command line, their configuration (the `decoup eval` worlds
and seeds of robot-v on the test cabinets) and a pool of worker processes, each with an Evaluator that the
script's initializer may instrument."""

from __future__ import annotations

import argparse
import multiprocessing as mp
from pathlib import Path

from decoup import config


def arg_parser(doc: str) -> argparse.ArgumentParser:
    """--policy, --vision, --seed, --episodes, --workers and hydra overrides; scripts add their own options."""
    ap = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--policy", required=True)
    ap.add_argument("--vision", required=True)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("overrides", nargs="*")
    return ap


def load_config(a: argparse.Namespace):
    return config.load(["eval.agent=robot", "eval.state=vision", "cabinets.split=test", f"eval.policy={a.policy}",
                        f"eval.vision={a.vision}", *a.overrides])


def evaluator(cfg_dict: dict, root: str):
    """The worker's Evaluator (called from a script's pool initializer)."""
    from omegaconf import OmegaConf

    from decoup.stages.evaluate import Evaluator

    return Evaluator(OmegaConf.create(cfg_dict), Path(root))


def run(cfg, a: argparse.Namespace, job, initializer, *initargs) -> list:
    """job((seed, episode)) for episodes 0..a.episodes-1 of seed a.seed, in a.workers processes set up by
    initializer(cfg_dict, outputs_root, *initargs)."""
    jobs = [(a.seed, i) for i in range(a.episodes)]
    with mp.get_context("spawn").Pool(a.workers, initializer=initializer,
                                      initargs=(config.to_dict(cfg), str(config.outputs_dir(cfg)), *initargs)) as pool:
        return pool.map(job, jobs)
