"""Learners and simulation with 1 or 2 torch threads, alone on the machine and beside one busy core.

Workloads, each as its stage runs it at the default configuration: the SAC update of train-rl (TorchRL SACLoss,
replay-buffer sampling, a chunk of updates), one PointNet training step of train-vision (a member, a batch of
`vision.batch_size` clouds of `vision.train_points` points), one BC update of train-il, and the state env step.
"Busy" starts a process that spins a core (a Python loop at `--busy-nice`) for those rounds. Rounds alternate
(idle, busy) x (1, 2 threads), so drifts of the machine hit every case alike; each figure is the median round.

    .venv/bin/python benchmarks/threads.py [--rounds 3] [--seconds 2] [--busy-nice 0] [--only sac,vision,il,sim]

Prints a Markdown table: rate per case, and each case's rate against the same workload's idle rate with the
machine's thread count (the learners' default before this measurement).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

import torch

from decoup import config


def sac_workload(cfg):
    from train_rl import fill  # benchmarks/train_rl.py, beside this script

    from decoup.sim import catalog
    from decoup.stages.train_rl import Trainer

    trainer = Trainer(cfg, catalog.select(cfg.cabinets), work=config.outputs_dir(cfg) / "bench-work")
    fill(trainer, 20_000)
    return (lambda: trainer.update(8)), 8, "updates", trainer.eval_env.close


def vision_workload(cfg):
    from decoup.vision.pointnet import IN_CHANNELS, PointNet

    v = cfg.vision
    net = PointNet(16, tuple(v.width))
    opt = torch.optim.Adam(net.parameters(), lr=v.lr)
    x, y = torch.randn(v.batch_size, v.train_points or 1200, IN_CHANNELS), torch.randn(v.batch_size, 16)

    def step():
        loss = ((net(x) - y) ** 2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()

    return step, v.batch_size, "clouds", None


def il_workload(cfg):
    from il_update import batch  # benchmarks/il_update.py

    from decoup.il import policy as il_policy

    model = il_policy.build(il_policy.spec(cfg.il))
    optims = model.optimizers(cfg.il.lr)
    data = batch(cfg.il.batch_size, cfg.il.points or 1200, False)
    return (lambda: model.update(data, optims)), 1, "updates", None


def sim_workload(cfg):
    from decoup.sim.env import make_env

    env = make_env(cfg)
    env.reset(seed=0)

    def step():
        _, _, term, trunc, _ = env.step(env.action_space.sample())
        if bool(term.any() or trunc.any()):
            env.reset()

    return step, 1, "env steps", env.close


WORKLOADS = dict(sac=sac_workload, vision=vision_workload, il=il_workload, sim=sim_workload)


def rate(step, per_call: int, seconds: float) -> float:
    step()  # warm-up
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        step()
        n += per_call
    return n / (time.perf_counter() - t0)


def busy(nice: int) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", f"import os; os.nice({nice})\nwhile True: pass"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--seconds", type=float, default=2.0, help="timed seconds per case and round")
    ap.add_argument("--busy-nice", type=int, default=0, help="niceness of the busy process (19: lowest priority)")
    ap.add_argument("--only", default=",".join(WORKLOADS))
    ap.add_argument("overrides", nargs="*")
    a = ap.parse_args()
    cfg = config.load(a.overrides)
    machine = os.cpu_count() or 1
    counts = sorted({1, machine})
    rows = []
    for name in a.only.split(","):
        step, per_call, unit, close = WORKLOADS[name](cfg)
        rates: dict[tuple[str, int], list[float]] = {}
        for _ in range(a.rounds):
            for load in ("idle", "busy"):
                spinner = busy(a.busy_nice) if load == "busy" else None
                try:
                    time.sleep(0.3 if spinner else 0)
                    for n in counts:
                        torch.set_num_threads(n)
                        rates.setdefault((load, n), []).append(rate(step, per_call, a.seconds))
                finally:
                    if spinner:
                        spinner.kill()
                        spinner.wait()
        if close:
            close()
        med = {k: sorted(v)[len(v) // 2] for k, v in rates.items()}
        ref = med[("idle", machine)]
        for (load, n), r in sorted(med.items()):
            rows.append((name, unit, load, n, r, r / ref))
            print(f"{name} {load} {n} threads: {r:.1f} {unit}/s ({r / ref:.2f}x)", file=sys.stderr, flush=True)
    print(f"\n{machine} cores, busy process at nice {a.busy_nice}, {a.rounds} rounds of {a.seconds:.0f} s\n")
    print(f"| workload | load | threads | rate | vs idle, {machine} threads |")
    print("|---|---|---:|---:|---:|")
    for name, unit, load, n, r, rel in rows:
        print(f"| {name} | {load} | {n} | {r:.1f} {unit}/s | {rel:.2f} |")


if __name__ == "__main__":
    main()
