"""Figures for people: matplotlib with the Agg backend (no display needed)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

STAGE_COLORS = ["#9e9e9e", "#1f77b4", "#ff7f0e", "#2ca02c"]
STAGE_NAMES = ["reach", "handle between fingers", "open >= 90%", "open and static"]


def reward_by_stage(episodes: list[dict], path: Path, max_lines: int = 12) -> None:
    """Reward along oracle paths, coloured by task stage, and the per-stage reward distribution."""
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4), gridspec_kw={"width_ratios": [2, 1]})
    for ep in episodes[:max_lines]:
        r, s = np.asarray(ep["rewards"]), np.asarray(ep["stages"])
        ax.plot(r, color="0.85", lw=0.8, zorder=1)
        for k in range(4):
            m = s == k
            ax.scatter(np.nonzero(m)[0], r[m], s=5, color=STAGE_COLORS[k], zorder=2)
    ax.set_xlabel("step")
    ax.set_ylabel("reward")
    ax.set_title(f"reward along {min(len(episodes), max_lines)} oracle episodes")
    data = [[r for ep in episodes for r, s in zip(ep["rewards"], ep["stages"]) if s == k] for k in range(4)]
    keep = [k for k in range(4) if data[k]]
    bx.boxplot([data[k] for k in keep], showfliers=False)
    bx.set_xticks(range(1, len(keep) + 1), [STAGE_NAMES[k] for k in keep], rotation=20, ha="right", fontsize=8)
    bx.set_title("reward per stage (all episodes)")
    for k, name in enumerate(STAGE_NAMES):
        ax.scatter([], [], color=STAGE_COLORS[k], label=name)
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def learning_curve(rows: list[dict], path: Path, title: str = "") -> None:
    """Evaluation success and return, and training success, against env steps."""
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(10, 3.8))
    if rows:
        x = [r["env_steps"] for r in rows]
        ax.plot(x, [r["eval_success"] for r in rows], "o-", label="eval (deterministic)")
        ax.plot(x, [r["train_success"] for r in rows], "s--", alpha=0.7, label="training episodes (last 50)")
        bx.plot(x, [r["eval_return"] for r in rows], "o-", label="eval return")
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlabel("env steps")
    ax.set_ylabel("success rate")
    ax.legend(fontsize=8)
    bx.set_xlabel("env steps")
    bx.set_ylabel("return")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def loss_curves(rows: list[dict], path: Path) -> None:
    """Train (dashed) and validation (solid) L2 loss per epoch, per ensemble member."""
    names = list(dict.fromkeys(r["ensemble"] for r in rows)) or ["static", "dynamic"]
    fig, axes = plt.subplots(1, len(names), figsize=(5 * len(names), 3.6), sharey=True, squeeze=False)
    axes = axes[0]
    for ax, name in zip(axes, names):
        for m in sorted({r["member"] for r in rows if r["ensemble"] == name}):
            rr = [r for r in rows if r["ensemble"] == name and r["member"] == m]
            line, = ax.plot([r["epoch"] for r in rr], [r["val"] for r in rr], label=f"member {m} val")
            ax.plot([r["epoch"] for r in rr], [r["train"] for r in rr], "--", color=line.get_color(), alpha=0.6)
        ax.set_title(f"{name} ensemble")
        ax.set_xlabel("epoch")
        ax.set_yscale("log")
        ax.legend(fontsize=7)
    axes[0].set_ylabel("L2 loss (normalized targets)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def training_losses(rows: list[dict], path: Path, title: str = "") -> None:
    """Each loss of a gradient-step log (rows of step + loss_* / loss columns) in its own panel against steps."""
    keys = [k for k in (rows[0] if rows else {}) if k.startswith("loss")]
    fig, axes = plt.subplots(1, max(1, len(keys)), figsize=(3.6 * max(1, len(keys)), 3.4), squeeze=False)
    for ax, key in zip(axes[0], keys):
        y = [r[key] for r in rows]
        ax.plot([r["step"] for r in rows], y, "-")
        if min(y) > 0:
            ax.set_yscale("log")
        ax.set_title(key)
        ax.set_xlabel("gradient steps")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
