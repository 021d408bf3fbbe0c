"""Is one variant's success rate clearly above another's? Pools the episodes of `decoup eval` results artifacts
(every seed), and prints a markdown row per artifact: successes / episodes, the rate with its Wilson 95% interval,
the per-seed rates, the mean length, the arm's top speed and the share of steps in which an arm joint moved faster
than its limit (robot variants; from traces.npz); then, per split, Fisher's exact test of each
artifact against the first one of that split (two-sided).

    .venv/bin/python benchmarks/success_gap.py <results id> <results id> ... [--outputs outputs]

An argument `id1+id2` pools several artifacts of one variant and split into one row (e.g. two training seeds'
policies); its per-seed column then lists every artifact's evaluation seeds in turn.

A gap is called clear when the two Wilson intervals do not overlap (which implies p < 0.05 here).
`--by-family` adds successes / episodes per handle family of the target drawer (bar, knob, ledge); `--by-cabinet`
per cabinet and per drawer (index of the target drawer).
`--vision` adds, for vision variants, the grasp rate and the medians over episodes of the estimate's per-episode
median errors (handle position, opening, travel estimate minus truth), for all, successful and failed episodes.
"""

from __future__ import annotations

import argparse
import json

import numpy as np
from scipy.stats import fisher_exact

from decoup.artifacts import ArtifactStore
from decoup.stats import wilson


def load(store: ArtifactStore, refs: str) -> dict:
    """One row: the episodes of the artifacts named in `refs` ("id" or "id1+id2+..."), pooled."""
    eps, per_seed, over, ids, infos = [], [], [], [], []
    for ref in refs.split("+"):
        art = store.resolve("results", ref)
        infos.append(json.loads(art.file("eval_info.json").read_text()))
        mine = [json.loads(line) for line in art.file("episodes.jsonl").read_text().splitlines() if line]
        for s in sorted({e["seed"] for e in mine}):
            per_seed.append(float(np.mean([bool(e["success"]) for e in mine if e["seed"] == s])))
        if art.file("traces.npz").exists():
            qdot = np.load(art.file("traces.npz"))["qdot"][:, -7:]  # the 7 arm joints follow the base's
            over.append(np.abs(qdot).max(axis=1) > float(art.manifest["config"]["robot"]["arm_vel_limit"]))
        eps += mine
        ids.append(art.id)
    if len({(i["variant"], i["split"]) for i in infos}) > 1:
        raise SystemExit(f"{refs}: pooled artifacts must share variant and split")
    from decoup.cells import cabinet_set

    where = cabinet_set(art.manifest["config"])
    split = infos[0]["split"] if where == "default" else f"{infos[0]['split']} ({where})"
    return dict(id="+".join(ids), variant=infos[0]["variant"], split=split, episodes=eps,
                k=sum(bool(e["success"]) for e in eps), n=len(eps), per_seed=per_seed,
                length=float(np.mean([e["length"] for e in eps])),
                max_qdot=max((e.get("max_qdot", float("nan")) for e in eps), default=float("nan")),
                over=float(np.concatenate(over).mean()) if over else float("nan"))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("results", nargs="+", help="results artifact ids (or paths)")
    ap.add_argument("--outputs", default="outputs")
    ap.add_argument("--by-family", action="store_true", help="successes per handle family of the target drawer")
    ap.add_argument("--by-cabinet", action="store_true", help="successes per cabinet and target drawer")
    ap.add_argument("--vision", action="store_true", help="the vision estimate's errors per variant")
    a = ap.parse_args()
    store = ArtifactStore(a.outputs)
    rows = [load(store, r) for r in a.results]
    print("| variant | split | results | successes | success [Wilson 95%] | per seed | length | max arm |q̇| "
          "| steps over the arm limit |")
    print("|---|---|---|---:|---|---|---:|---:|---:|")
    for r in rows:
        lo, hi = wilson(r["k"], r["n"])
        seeds = " / ".join(f"{p:.2f}" for p in r["per_seed"])
        print(f"| {r['variant']} | {r['split']} | `{r['id']}` | {r['k']} / {r['n']} | {r['k'] / r['n']:.3f} "
              f"[{lo:.3f}, {hi:.3f}] | {seeds} | {r['length']:.1f} | {r['max_qdot']:.2f} | {r['over']:.3f} |")
    print()
    for split in dict.fromkeys(r["split"] for r in rows):
        ref, *others = [r for r in rows if r["split"] == split]
        for r in others:
            _, p = fisher_exact([[ref["k"], ref["n"] - ref["k"]], [r["k"], r["n"] - r["k"]]])
            apart = wilson(ref["k"], ref["n"])[0] > wilson(r["k"], r["n"])[1] or \
                wilson(r["k"], r["n"])[0] > wilson(ref["k"], ref["n"])[1]
            print(f"{split}: {ref['variant']} {ref['k'] / ref['n']:.3f} vs {r['variant']} {r['k'] / r['n']:.3f}: "
                  f"difference {ref['k'] / ref['n'] - r['k'] / r['n']:+.3f}, Fisher p = {p:.2g}, "
                  f"intervals {'apart' if apart else 'overlap'}")
    if a.by_family:
        by_family(rows)
    if a.by_cabinet:
        by_cabinet(rows)
    if a.vision:
        vision_errors(rows)


def vision_errors(rows: list[dict]) -> None:
    keys = ("vision_handle_err_cm", "vision_opening_err_cm", "vision_travel_err_cm")
    print("\n| variant | split | results | grasped | handle err (cm): all / ok / failed | opening err (cm) | "
          "travel est. − true (cm) |\n|---|---|---|---:|---|---|---|")
    for r in rows:
        eps = [e for e in r["episodes"] if keys[0] in e]
        if not eps:
            continue
        cells = []
        for k in keys:
            parts = [np.nanmedian([e[k] for e in sel]) if sel else float("nan")
                     for sel in (eps, [e for e in eps if e["success"]], [e for e in eps if not e["success"]])]
            cells.append(" / ".join(f"{x:.1f}" for x in parts))
        grasp = np.mean([bool(e.get("grasped")) for e in eps])
        print(f"| {r['variant']} | {r['split']} | `{r['id']}` | {grasp:.2f} | " + " | ".join(cells) + " |")


def by_family(rows: list[dict]) -> None:
    from decoup.sim import catalog

    specs = {**catalog.load_catalog("default").specs, **catalog.load_catalog("ood").specs}  # PartNet's: no family

    def family(e: dict) -> str:
        return specs[e["cabinet"]].targets()[e["drawer"]].family if e["cabinet"] in specs else "other"

    families = sorted({family(e) for r in rows for e in r["episodes"]})
    print()
    print("| variant | split | results | " + " | ".join(families) + " |")
    print("|---|---|---|" + "---:|" * len(families))
    for r in rows:
        cells = []
        for fam in families:
            mine = [bool(e["success"]) for e in r["episodes"] if family(e) == fam]
            cells.append(f"{sum(mine)} / {len(mine)}")
        print(f"| {r['variant']} | {r['split']} | `{r['id']}` | " + " | ".join(cells) + " |")


def by_cabinet(rows: list[dict]) -> None:
    """Successes / episodes per cabinet, and per target drawer within it ("d0 2/3 d1 1/1")."""
    cabinets = sorted({e["cabinet"] for r in rows for e in r["episodes"]})
    print("\n| cabinet | " + " | ".join(f"{r['variant']} ({r['split']})" for r in rows) + " |")
    print("|---|" + "---|" * len(rows))
    for cid in cabinets:
        cells = []
        for r in rows:
            mine = [e for e in r["episodes"] if e["cabinet"] == cid]
            drawers = sorted({e["drawer"] for e in mine})
            per = " ".join(f"d{d} {sum(bool(e['success']) for e in mine if e['drawer'] == d)}/"
                           f"{sum(e['drawer'] == d for e in mine)}" for d in drawers)
            cells.append(f"{sum(bool(e['success']) for e in mine)} / {len(mine)} ({per})" if mine else "-")
        print(f"| {cid} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
