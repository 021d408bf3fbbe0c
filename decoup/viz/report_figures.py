"""The report's figures (the paper's Fig. 4, 5 and 6), matplotlib with the Agg backend (no display needed)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402

ARM = slice(4, 11)  # traces' qdot columns: 4 base joints, then the 7 arm joints
COLORS = ["#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#7f7f7f"]


def learning_curves(curves: dict[str, list[dict]], path: Path) -> None:
    """Fig. 4: evaluation success and return against env steps, one line per policy."""
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(10, 3.8))
    for label, rows in curves.items():
        x = [r["env_steps"] for r in rows]
        ax.plot(x, [r["eval_success"] for r in rows], "o-", ms=3, label=label)
        bx.plot(x, [r["eval_return"] for r in rows], "o-", ms=3, label=label)
    ax.set_ylim(-0.02, 1.02)
    ax.set_title("evaluation success (deterministic policy)")
    ax.set_xlabel("env steps")
    ax.set_ylabel("success rate")
    ax.legend(fontsize=8)
    bx.set_title("evaluation return")
    bx.set_xlabel("env steps")
    bx.set_ylabel("episode return")
    fig.suptitle("SAC learning curves: floating gripper vs whole-body robot")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def train_size_curve(series: dict[str, list[tuple[int, float, float]]], path: Path) -> None:
    """Fig. 5: test success against the number of training cabinets, 95% CI across seeds as error bars."""
    fig, ax = plt.subplots(figsize=(5.5, 3.8))
    for k, (label, points) in enumerate(series.items()):
        sizes, means, cis = zip(*sorted(points))
        dodge = (k - (len(series) - 1) / 2) * 0.12  # keep overlapping error bars apart
        ax.errorbar(np.add(sizes, dodge), means, yerr=np.nan_to_num(cis), fmt="o-", capsize=4,
                    label=label)  # nan CI (one seed): no bar
    ax.set_xticks(sorted({s for points in series.values() for s, _, _ in points}))
    ax.set_ylim(-0.02, 1.02)
    ax.set_title("success on unseen cabinets vs training-set size")
    ax.set_xlabel("training cabinets")
    ax.set_ylabel("test success rate (95% CI)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def joint_velocities(traces: dict[str, dict[str, np.ndarray]], path: Path, vel_limit: float,
                     joint_names: list[str]) -> None:
    """Fig. 6: |q̇| per arm joint for each source (violins), and one example end-effector path per source seen
    from above, coloured by the fastest arm joint at each step."""
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(12, 4.2), gridspec_kw={"width_ratios": [3, 2]})
    n, width = len(traces), 0.8 / len(traces)
    speed_max = max(vel_limit, *(np.abs(t["qdot"][:, ARM]).max(initial=0.0) for t in traces.values()))
    for k, (label, t) in enumerate(traces.items()):
        speed = np.abs(t["qdot"][:, ARM])
        pos = np.arange(speed.shape[1]) + (k - (n - 1) / 2) * width
        parts = ax.violinplot(list(speed.T), positions=pos, widths=width * 0.9, showmedians=True)
        color = COLORS[k % len(COLORS)]
        for body in parts["bodies"]:
            body.set_facecolor(color)
            body.set_alpha(0.6)
        for key in ("cbars", "cmins", "cmaxes", "cmedians"):
            parts[key].set_color(color)
        first = t["episode"] == t["episode"][0]
        bx.plot(*t["ee_pos"][first, :2].T, color=COLORS[k % len(COLORS)], lw=0.8, label=label)
        sc = bx.scatter(*t["ee_pos"][first, :2].T, c=speed[first].max(axis=1), s=10, cmap="viridis",
                        vmin=0.0, vmax=speed_max, zorder=3)
    ax.axhline(vel_limit, color="k", ls="--", lw=0.8)
    ax.set_xticks(range(len(joint_names)), joint_names, rotation=20, ha="right", fontsize=8)
    ax.set_title(f"arm joint speeds (dashed: limit {vel_limit:.2f} rad/s)")
    ax.set_ylabel("|q̇| (rad/s)")
    ax.legend(handles=[Patch(color=COLORS[k % len(COLORS)], alpha=0.6, label=label)
                       for k, label in enumerate(traces)], fontsize=8)
    bx.set_title("example end-effector path (first episode, top view)")
    bx.set_xlabel("x (m)")
    bx.set_ylabel("y (m)")
    bx.set_aspect("equal", adjustable="datalim")
    bx.legend(fontsize=8)
    fig.colorbar(sc, ax=bx, label="max arm |q̇| (rad/s)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
