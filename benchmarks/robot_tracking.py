"""Robot-s with a given skill (default: the oracle, until a trained policy exists) across controllers and
locked joints; prints a Markdown table from the `results` artifacts the runs write.

    .venv/bin/python benchmarks/robot_tracking.py [--episodes 10] [--policy oracle] [--split test]
        [--controllers qp,qp_uniform,ik] [--locked] [key=value ...]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

from decoup import config
from decoup.artifacts import ArtifactStore
from decoup.sim.robots import model_of


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--policy", default="oracle")
    ap.add_argument("--split", default="test")
    ap.add_argument("--controllers", default="qp,qp_uniform,ik")
    ap.add_argument("--locked", action="store_true", help="also lock each arm joint in turn (controller qp)")
    ap.add_argument("--outputs", default=None)
    ap.add_argument("overrides", nargs="*")
    args = ap.parse_args()
    out = Path(args.outputs or tempfile.mkdtemp(prefix="decoup-robot-"))
    runs = [(c, None) for c in args.controllers.split(",") if c]
    if args.locked:
        runs += [("qp", j) for j in model_of(config.load(args.overrides)).arm_joints]
    base = [sys.executable, "-m", "decoup.cli.main", "eval", "--agent", "robot", f"policy={args.policy}",
            f"split={args.split}", f"eval.episodes={args.episodes}", f"outputs_dir={out}", *args.overrides]
    rows = []
    for controller, locked in runs:
        cmd = base + [f"controller={controller}"] + ([f"robot.locked_joints=[{locked}]"] if locked else [])
        print("$", " ".join(cmd[2:]), flush=True)
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
        m = ArtifactStore(out).list("results")[-1].manifest["metrics"]
        rows.append((controller, locked or "-", m))
    print(f"\nskill={args.policy}, split={args.split}, {args.episodes} episodes each, artifacts in {out}\n")
    print("| controller | locked joint | success | length | EE err cm (p50) | EE err deg | max arm q̇ | at vel. limit |"
          " base share | min σ(J_arm) | QP ms p50 / p99 |")
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for c, lk, m in rows:
        print(f"| {c} | {lk} | {m['success_rate']:.2f} | {m['mean_length']:.1f} | {m['ee_pos_err_cm']:.2f} | "
              f"{m['ee_rot_err_deg']:.2f} | {m['max_qdot']:.2f} | {m['share_at_vel_limit']:.3f} | "
              f"{m['base_motion_share']:.2f} | {m['min_sigma_arm']:.3f} | {m['qp_solve_ms_p50']:.2f} / "
              f"{m['qp_solve_ms_p99']:.2f} |")


if __name__ == "__main__":
    main()
