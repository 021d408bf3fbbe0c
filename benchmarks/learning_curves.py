"""Learning curves of several train-rl runs in one figure: the in-training evaluation success (deterministic policy,
`rl.eval_episodes` episodes on the training cabinets) against env steps, one line per policy artifact, coloured by
agent (the floating-gripper skill, evaluated on the floating gripper; SAC-robot, on the robot).

    .venv/bin/python benchmarks/learning_curves.py <policy id> ... --out docs/figures/curves.png [--outputs outputs]
        [--labels "a|b|..."] [--title TEXT]
"""

from __future__ import annotations

import argparse
import csv

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from decoup.artifacts import ArtifactStore  # noqa: E402

COLORS = {"floating_gripper": "#1f77b4", "mobile_panda": "#d62728"}
NAMES = {"floating_gripper": "skill (floating gripper)", "mobile_panda": "SAC-robot"}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("policies", nargs="+")
    ap.add_argument("--out", required=True)
    ap.add_argument("--outputs", default="outputs")
    ap.add_argument("--labels", default="", help="one per policy, separated by | (default: agent and seed)")
    ap.add_argument("--title", default="the same SAC, with the same number of demonstrations")
    a = ap.parse_args()
    labels = a.labels.split("|") if a.labels else []
    store = ArtifactStore(a.outputs)
    fig, ax = plt.subplots(figsize=(6.5, 3.8))
    seen = set()
    styles = iter(["o-", "s--", "^:", "d-."])
    for i, ref in enumerate(a.policies):
        art = store.resolve("policy", ref)
        agent, seed = art.manifest["agent"], art.manifest["config"]["seed"]
        rows = list(csv.DictReader(open(art.file("metrics.csv"))))
        x = [int(r["env_steps"]) for r in rows]
        y = [float(r["eval_success"]) for r in rows]
        if labels:
            ax.plot(x, y, next(styles), label=labels[i], alpha=0.85)
        else:
            label = NAMES[agent] if agent not in seen else None
            seen.add(agent)
            ax.plot(x, y, "o-" if seed == 0 else "s--", color=COLORS[agent], label=label, alpha=0.85)
            ax.annotate(f"seed {seed}", (x[-1], y[-1]), fontsize=7, xytext=(4, 0), textcoords="offset points")
        print(agent, seed, art.id, " ".join(f"{s}:{v:.2f}" for s, v in zip(x, y)))
    ax.set_ylim(-0.03, 1.03)
    ax.set_xlabel("env steps (oracle demonstrations included)")
    ax.set_ylabel("eval success, training cabinets")
    ax.legend(fontsize=8, loc="lower right")
    ax.set_title(a.title, fontsize=10)
    fig.tight_layout()
    fig.savefig(a.out, dpi=110)
    print(a.out)


if __name__ == "__main__":
    main()
