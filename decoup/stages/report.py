"""`decoup report`: the paper's tables and figures as one Markdown report, gathered from the store's artifacts.

Reads every `results` artifact (of each measurement the newest wins: later runs supersede earlier ones; the skill's
training seed, recipe, training-set size and split come from the skill's own artifact, so re-evaluating one skill
never adds a training seed; oracle results get their own table) and the newest `policy` artifact of each agent,
and publishes a `report` artifact: report.md and the PNGs it links. A section whose inputs are missing says which
command produces them; every number is traced to its artifact.
"""

from __future__ import annotations

import csv
import json
import shutil
import tempfile
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

from decoup import cells, config
from decoup.artifacts import POLICY, PRODUCERS, REPORT, RESULTS, Artifact, ArtifactStore
from decoup.errors import UserError
from decoup.progress import rate_text
from decoup.sim.catalog import CABINET_SETS, DEFAULT_SET
from decoup.stats import mean_ci95, wilson
from decoup.variants import SAC_ROBOT_VARIANTS, TRACKED, VARIANTS
from decoup.variants import get as get_variant

KIND = REPORT
SCHEMA_VERSION = 1
CONTROLLERS = ["qp", "qp_uniform", "ik"]
SPLITS = ["train", "val", "test"]
SKILL_CURVE = "floating gripper (ours)"


def trainer(art: Artifact) -> str:
    """What a policy is, as Fig. 4 names its curve: the skill, or SAC-robot (which variant) on its robot."""
    agent = art.manifest.get("agent", "floating_gripper")
    if agent == "floating_gripper":
        return SKILL_CURVE
    return f"{agent} ({cells.sac_robot_variant(art.manifest.get('config', {})).name})"

# The paper's Table I, "Task success rates of different approaches": (success train, success test,
# episode length train, episode length test).
PAPER_TABLE_I = {
    "ee-s": (0.86, 0.63, 77, 101), "robot-s": (0.83, 0.61, 90, 114), "ee-v": (0.78, 0.55, 93, 119),
    "robot-v": (0.74, 0.51, 95, 129), "sac-robot": (0.08, 0.03, 189, 195), "bc-robot": (0.38, 0.13, 137, 178),
    "bcq-robot": (0.25, 0.11, 166, 184),
}
# The paper's Table II, "Task success rates with random training and test splits" (Set k-s, Set k-v of the
# disembodied manipulator), keyed by (split_id, variant). Splits are random draws: ours match theirs only in kind.
PAPER_TABLE_II = {
    (1, "ee-s"): (0.93, 0.59, 66, 124), (2, "ee-s"): (0.86, 0.63, 77, 101), (3, "ee-s"): (0.87, 0.60, 74, 115),
    (1, "ee-v"): (0.82, 0.54, 85, 118), (2, "ee-v"): (0.78, 0.55, 93, 119), (3, "ee-v"): (0.79, 0.52, 88, 125),
}
CONTROLLER_METRICS = [("ee_pos_err_cm", "EE err (cm)", "{:.2f}"), ("ee_rot_err_deg", "EE err (deg)", "{:.2f}"),
                      ("max_qdot", "max arm |q̇| (rad/s)", "{:.2f}"), ("share_at_vel_limit", "at limit", "{:.3f}"),
                      ("base_motion_share", "base share", "{:.2f}"), ("qp_solve_ms_p99", "QP p99 (ms)", "{:.2f}")]


@dataclass(frozen=True)
class Result:
    """One `results` artifact, reduced to what the report groups and prints. Where a learned skill made it, the
    training seed, recipe, training-set size and split come from that skill's own artifact, not the eval command."""

    id: str
    path: Path
    variant: str
    controller: str | None
    split: str
    train_size: int
    split_id: int
    locked: tuple[str, ...]
    agg: dict
    skill: str = "oracle"  # the policy or il-policy id, or "oracle" (the scripted opener)
    seed: int | None = None  # the skill's training seed (None for the oracle)
    recipe: str = ""  # the preset the skill was trained with (quick: ours, paper: the paper's)
    pooled: tuple[Result, ...] = ()  # a cell pooled over training seeds: its members
    # Settings off their defaults (e.g. controller.track=reached, a skill trained on stretched cabinets): an
    # experiment, kept out of the main tables and never grouped with the default runs.
    changed: tuple[tuple[str, object], ...] = ()
    cabinets: str = DEFAULT_SET  # the cabinets evaluated on: a key of CABINET_SETS, or another source's name
    robot: str = "mobile_panda"  # the robot of robot variants (robot.name); Table I's is the configuration default
    vision_robot: str | None = None  # the robot whose clouds trained the ensembles of a vision variant

    @property
    def learned(self) -> bool:
        return self.skill != "oracle"

    @property
    def group(self) -> tuple:
        """Results of one group are one measurement: the newest wins (two evaluations of a policy count once)."""
        return (self.variant, self.controller, self.split, self.train_size, self.split_id, self.locked, self.learned,
                self.recipe, self.seed, self.changed, self.cabinets, self.robot)

    @property
    def label(self) -> str:
        ctrl = f" ({self.controller})" if self.controller else ""
        locked = f", locked {','.join(self.locked)}" if self.locked else ""
        skill = "oracle" if not self.learned else f"{self.recipe} recipe, training seed {self.seed}"
        changed = "".join(f", {override_text(k, v)}" for k, v in self.changed)
        where = "" if self.cabinets == DEFAULT_SET else f" ({self.cabinets})"
        return (f"{self.variant}{ctrl}, {self.split}{where}, {self.train_size} cabinets, split {self.split_id}"
                f"{locked}, {skill}{changed}")

    @property
    def main(self) -> bool:
        """Counts for Tables I/II and Fig. 5: a learned skill, the full robot under the paper's QP controller."""
        default_robot = cells.defaults()["robot"]["name"]
        return self.learned and not self.locked and not self.changed and self.robot == default_robot \
            and (self.variant not in TRACKED or self.controller == "qp")

    @property
    def standard(self) -> bool:
        """On the default catalog's cabinets: what the tables other than Table I's unseen columns compare."""
        return self.cabinets == DEFAULT_SET

    @property
    def members(self) -> tuple[Result, ...]:
        return self.pooled or (self,)


def override_text(key: str, value) -> str:
    """An override as a user types it: key=value, lists in brackets."""
    shown = "[" + ",".join(str(v) for v in value) + "]" if isinstance(value, (list, tuple)) else value
    return f"{key}={shown}"



def _result(art: Artifact, store: ArtifactStore, recipe: dict | None = None) -> Result:
    """A results artifact as a Result, grouped by the cell its evaluation recorded (`decoup.cells.cell_key`); for a
    result that predates the record, the cell as today's defaults judge it. `recipe`: settings (dotted key -> value)
    the report was given off the defaults, part of the recipe it reports rather than experiments."""
    info = json.loads(art.file("eval_info.json").read_text())
    cfg = art.manifest.get("config", {})
    cell = info.get("cell") or cells.cell_key(cfg, store, info["variant"], art.manifest.get("parents", {}))
    variant = info["variant"]
    if variant in SAC_ROBOT_VARIANTS and cell["skill"] != "oracle":  # named by its policy's training
        variant = cells.policy_variant(store, cell["skill"]) or variant
    own = {f"skill {k}" for k, _ in get_variant(variant).training}  # the variant's settings, not an experiment's
    robot = cell["robot"]
    # Ensembles trained on another body's clouds are an experiment beside the robot's own, never pooled with it.
    other = (("eval.vision", cell["vision"]),) if cell.get("vision") and cell["vision_robot"] != robot else ()
    changed = tuple(tuple(cells.frozen(p)) for key in ("settings", "vision_settings", "skill_settings")
                    for p in cell.get(key, ()) if p[0] not in (recipe or {}) and p[0] not in own) + other
    for key, want in (recipe or {}).items():  # judged against the report's recipe instead of the defaults
        ran = cells.lookup(cfg, key, cells.PREDATES.get(key))
        if variant in cells.reading(key) and cells.frozen(ran) != cells.frozen(want):
            changed += ((key, cells.frozen(ran)),)
    learned = cell["skill"] != "oracle"
    return Result(id=art.id, path=art.path, variant=variant, controller=info.get("controller"),
                  split=info["split"], train_size=int(cell["train_size"] if learned else info["train_size"]),
                  split_id=int(cell["split_id"] if learned else info["split_id"]),
                  locked=tuple(info.get("locked_joints") or ()), agg=info["aggregated"], skill=info["skill"],
                  seed=cell.get("seed"), recipe=cell.get("recipe", ""), changed=changed, cabinets=cell["cabinets"],
                  robot=robot, vision_robot=cell.get("vision_robot"))


def recipe_of(cfg) -> dict:
    """The evaluation settings (`cells.SETTINGS`) of a report's configuration off the defaults: the recipe it
    reports. Results made with them are its cells; results made without them are experiments."""
    given = cells.leaves(config.to_dict(cfg))
    default = cells.leaves(cells.defaults(str(cfg.robot.name), preset=str(cfg.preset_name)))
    return {k: v for k, v in given.items() if cells.reading(k) and default.get(k) != v}


def load_results(store: ArtifactStore, only: set[str] | None = None,
                 recipe: dict | None = None) -> tuple[list[Result], list[str]]:
    """The newest result of each group (of the artifacts in `only`, where given; judged against `recipe`, see
    `_result`), and one note per artifact that could not be read."""
    newest: dict[tuple, Result] = {}
    skipped = []
    for art in store.list(RESULTS):  # oldest first, so a later run replaces an earlier one
        if only is not None and art.id not in only:
            continue
        try:
            r = _result(art, store, recipe)
        except (OSError, ValueError, KeyError, TypeError, UserError) as exc:
            skipped.append(f"`{art.id}` ({type(exc).__name__}: {exc})")
            continue
        newest[r.group] = r
    return list(newest.values()), skipped


def find(results: list[Result], **want) -> list[Result]:
    return [r for r in results if all(getattr(r, k) == v for k, v in want.items())]


def _num(x) -> float:
    return float(x) if isinstance(x, int | float) else float("nan")


def fmt(mean, ci=None, digits: int = 2) -> str:
    """'0.86 ± 0.03', or '0.86' without a finite interval, or '—' without a value."""
    m, c = _num(mean), _num(ci)
    if not np.isfinite(m):
        return "—"
    return f"{m:.{digits}f}" + (f" ± {c:.{digits}f}" if np.isfinite(c) else "")


def success_interval(r: Result) -> tuple[float, float, float]:
    """(rate, low, high): across training seeds (t) where the cell pools several, else Wilson across episodes."""
    rates = [_num(m.agg.get("success_rate")) for m in r.members]
    if len(rates) > 1:
        mean, half = mean_ci95(rates)
        return mean, max(0.0, mean - half), min(1.0, mean + half)
    n = int(r.agg.get("episodes", 0))
    lo, hi = wilson(int(round(rates[0] * n)), n)
    return rates[0], lo, hi


def fmt_success(r: Result | None) -> str:
    """'0.93 [0.88, 0.96]', or '—' without a result."""
    if r is None:
        return "—"
    rate, lo, hi = success_interval(r)
    return "—" if not np.isfinite(rate) else f"{rate:.2f} [{lo:.2f}, {hi:.2f}]" if np.isfinite(lo) else f"{rate:.2f}"


def fmt_n(r: Result | None) -> str:
    """Policies x episodes behind a cell: '3 x 30'."""
    if r is None:
        return "—"
    eps = sorted({int(m.agg.get("episodes", 0)) for m in r.members})
    return f"{len(r.members)} x {eps[0] if len(eps) == 1 else f'{eps[0]}-{eps[-1]}'}"


def md_table(header: list[str], rows: list[list[str]]) -> list[str]:
    def line(cells):
        return "| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |"  # '|' in '|q̇|' would split a cell

    return [line(header), "|" + "---|" * len(header), *(line(r) for r in rows), ""]


class Provenance:
    """Which artifact each number of the report came from."""

    def __init__(self):
        self.cites: dict[str, list[str]] = {}
        self.parents: dict[str, str] = {}

    def cite(self, where: str, r: Result) -> None:
        for m in r.members:
            self.cites.setdefault(m.id, []).append(where)
            self.parents[f"results: {m.label}"] = m.id

    def cite_artifact(self, where: str, art_id: str, role: str) -> None:
        self.cites.setdefault(art_id, []).append(where)
        self.parents[role] = art_id

    def lines(self) -> list[str]:
        return [f"- `{art_id}`: {'; '.join(dict.fromkeys(wheres))}" for art_id, wheres in self.cites.items()]


def _split_cells(prov: Provenance, where: str, train: Result | None, test: Result | None) -> list[str]:
    """Train success, test success, train length, test length and n of one row, each cited."""
    for r in (train, test):
        if r is not None:
            prov.cite(f"{where}, {r.split}", r)
    agg = [r.agg if r else {} for r in (train, test)]
    return [fmt_success(train), fmt_success(test),
            *(fmt(a.get("mean_length"), a.get("mean_length_ci95"), 1) for a in agg),
            f"{fmt_n(train)} / {fmt_n(test)}"]


def _one(results: list[Result], **want) -> Result | None:
    """The result of one cell; results of several training seeds pooled: mean and 95% CI across those seeds."""
    found = sorted(find(results, **want), key=lambda r: (r.seed is None, r.seed))
    if len(found) <= 1:
        return found[0] if found else None
    succ, succ_ci = mean_ci95([_num(r.agg.get("success_rate")) for r in found])
    length, length_ci = mean_ci95([_num(r.agg.get("mean_length")) for r in found])
    agg = dict(success_rate=succ, success_ci95=succ_ci, mean_length=length, mean_length_ci95=length_ci,
               episodes=sum(int(r.agg.get("episodes", 0)) for r in found), training_seeds=[r.seed for r in found])
    # The pooled skills' controller figures: the worst maximum, else the mean.
    for key in [k for k, _, _ in CONTROLLER_METRICS] + ["qp_solve_ms_p50"]:
        values = [_num(r.agg[key]) for r in found if key in r.agg]
        if values:
            agg[key] = max(values) if key.startswith("max_") else float(np.mean(values))
    return replace(found[0], id=", ".join(r.id for r in found), agg=agg, seed=None, pooled=tuple(found))


def _paper_cells(ref: tuple | None) -> list[str]:
    return [f"{ref[0]:.2f} / {ref[1]:.2f}", f"{ref[2]} / {ref[3]}"] if ref else ["—", "—"]


# ---- sections --------------------------------------------------------------------------------------------
SPLIT_HEADER = ["train success", "test success", "train length", "test length"]
PAPER_HEADER = ["paper success (train / test)", "paper length (train / test)"]
UNSEEN = [(s, f"{s} success") for s in CABINET_SETS if s != DEFAULT_SET]  # Table I's further test columns


def table_i(results: list[Result], prov: Provenance) -> tuple[list[str], list[list[str]]]:
    """Header and rows of Table I: learned skills on the fixed split with all 15 training cabinets, a row per
    variant and recipe; beside the test split, the test columns of the other cabinet sets (ood, libero)."""
    pool = [r for r in results if r.main and r.train_size == 15 and r.split_id == 0 and r.split in ("train", "test")]
    rows = []
    for v in VARIANTS:
        for recipe in sorted({r.recipe for r in find(pool, variant=v)}):
            std = [r for r in pool if r.standard]
            train = _one(std, variant=v, recipe=recipe, split="train")
            test = _one(std, variant=v, recipe=recipe, split="test")
            others = [_one(pool, variant=v, recipe=recipe, split="test", cabinets=s) for s, _ in UNSEEN]
            for r, (s, _) in zip(others, UNSEEN):
                if r is not None:
                    prov.cite(f"Table I, {v}, {recipe}, {s}", r)
            cells = _split_cells(prov, f"Table I, {v}, {recipe}", train, test)
            rows.append([v, recipe, *cells[:2], *(fmt_success(r) for r in others), *cells[2:4],
                         " / ".join(fmt_n(r) for r in (train, test, *others)), *_paper_cells(PAPER_TABLE_I.get(v))])
    names = " / ".join(["train", "test", *(s for s, _ in UNSEEN)])
    return ["variant", "recipe", *SPLIT_HEADER[:2], *(h for _, h in UNSEEN), *SPLIT_HEADER[2:], f"n ({names})",
            *PAPER_HEADER], rows


def section_table_i(header: list[str], rows: list[list[str]]) -> list[str]:
    out = ["## Table I: success rate and episode length", ""]
    if not rows:
        return out + ["No results of a learned skill on the fixed split (split 0) with 15 training cabinets: run "
                      "`decoup eval --split train` and `decoup eval --split test` (add `--agent robot` for "
                      "robot-s).", ""]
    return out + ["Success with its 95% interval: across training seeds (t) where several skills were trained, else "
                  "Wilson across episodes; n: skills x episodes. Length: mean ± t-interval across training seeds, "
                  "else across evaluation seeds. Recipe: `quick` is ours (demonstrations, relative features), `paper` "
                  "the paper's pure SAC. Robot variants under the QP controller; the paper's numbers beside ours. "
                  "Results of the scripted oracle are in their own table.", ""] + md_table(header, rows)


def section_oracle(results: list[Result], prov: Provenance) -> list[str]:
    lines = ["## The scripted oracle", ""]
    pool = sorted((r for r in results if not r.learned),
                  key=lambda r: (r.variant, str(r.controller), r.cabinets, r.split, r.train_size, r.split_id, r.locked))
    if not pool:
        return lines + ["No results of the oracle skill: `decoup eval policy=oracle` makes one.", ""]
    rows = []
    for r in pool:
        prov.cite(f"oracle, {r.label}", r)
        split = r.split if r.standard else f"{r.split} ({r.cabinets})"
        rows.append([r.variant, r.controller or "—", ",".join(r.locked) or "—", split, fmt_success(r), fmt_n(r),
                     fmt(r.agg.get("mean_length"), r.agg.get("mean_length_ci95"), 1)])
    return lines + ["The privileged scripted opener as the skill (it reads the simulator): an upper reference, not "
                    "a learned result.", ""] + \
        md_table(["variant", "controller", "locked joints", "split", "success", "n", "length"], rows)


def section_learning_curves(policies: dict[str, Artifact], out: Path, prov: Provenance) -> list[str]:
    from decoup.viz.report_figures import learning_curves

    lines = ["## Learning curves (Fig. 4)", ""]
    curves, notes = {}, []
    if SKILL_CURVE not in policies:
        notes.append("No floating-gripper policy: run `decoup train-rl`.")
    if len(policies) == (SKILL_CURVE in policies):
        notes.append("No SAC-robot policy: run `decoup train-rl --agent mobile_panda`.")
    for name, art in sorted(policies.items(), key=lambda kv: kv[0] != SKILL_CURVE):
        try:
            curve = _curve(art)
        except (OSError, ValueError, KeyError) as exc:
            notes.append(f"Policy `{art.id}` has no readable metrics.csv ({exc}).")
            continue
        size = art.manifest.get("config", {}).get("cabinets", {}).get("train_size")
        curves[f"{name}, {size} cabinets"] = curve
        prov.cite_artifact(f"Fig. 4, {name}", art.id, f"policy: {name}")
    if curves:
        learning_curves(curves, out / "learning_curves.png")
        lines += ["Evaluation success and return of the newest policy of each kind against env steps.", "",
                  "![learning curves](learning_curves.png)", ""]
    return lines + [line for note in notes for line in (note, "")]


def _curve(art: Artifact) -> list[dict]:
    with open(art.file("metrics.csv"), newline="") as f:
        return [{k: float(row[k]) for k in ("env_steps", "eval_success", "eval_return")} for row in csv.DictReader(f)]


def section_train_size(results: list[Result], out: Path, prov: Provenance) -> list[str]:
    from decoup.viz.report_figures import train_size_curve

    lines = ["## Training-set size (Fig. 5)", ""]
    pool = [r for r in results if r.main and r.standard and r.split == "test" and r.split_id == 0]
    if len({r.train_size for r in pool}) < 2:
        return lines + ["Fewer than two training-set sizes evaluated on the test cabinets: train with "
                        "`decoup train-rl --train-size 5` (and 10) and run `decoup eval --split test --train-size 5 "
                        "--policy <id>`.", ""]
    sizes = sorted({r.train_size for r in pool})
    series, rows = {}, []
    for name, want in _rows(pool):
        by_size = {n: _one(pool, train_size=n, **want) for n in sizes if find(pool, train_size=n, **want)}
        series[name] = [(n, *_bar(r)) for n, r in by_size.items()]
        for r in by_size.values():
            prov.cite(f"Fig. 5, {name}, {r.train_size} cabinets", r)
        rows.append([name, *(f"{fmt_success(by_size[n])} ({fmt_n(by_size[n])})" if n in by_size else "—"
                             for n in sizes)])
    train_size_curve(series, out / "train_size.png")
    return lines + ["Success on the test cabinets against the number of training cabinets, with its 95% interval "
                    "(across training seeds where several, else Wilson across episodes) and n (skills x episodes).",
                    "", "![training-set size](train_size.png)", ""] + \
        md_table(["variant", *(f"{n} cabinets" for n in sizes)], rows)


def _rows(pool: list[Result]) -> list[tuple[str, dict]]:
    """(row name, filter) per variant and recipe in the pool; the recipe is named where the pool has several."""
    recipes = sorted({r.recipe for r in pool})
    return [(v if len(recipes) == 1 else f"{v} ({recipe})", dict(variant=v, recipe=recipe))
            for v in VARIANTS for recipe in recipes if find(pool, variant=v, recipe=recipe)]


def _bar(r: Result) -> tuple[float, float]:
    """(rate, half-width) of a cell's 95% interval, for error bars (the wider side of an asymmetric one)."""
    rate, lo, hi = success_interval(r)
    return rate, max(rate - lo, hi - rate)


def section_table_ii(results: list[Result], prov: Provenance) -> list[str]:
    lines = ["## Random splits (Table II)", ""]
    pool = [r for r in results if r.main and r.standard and r.train_size == 15 and r.split_id in (1, 2, 3)
            and r.split in ("train", "test")]
    rows = []
    for k in (1, 2, 3):
        for name, want in _rows(find(pool, split_id=k)):
            train, test = _one(pool, split="train", split_id=k, **want), _one(pool, split="test", split_id=k, **want)
            rows.append([str(k), name, *_split_cells(prov, f"Table II, split {k}, {name}", train, test),
                         *_paper_cells(PAPER_TABLE_II.get((k, want["variant"])))])
    if not rows:
        return lines + ["No results on the random splits: train and evaluate with `--split-id 1` (2, 3), e.g. "
                        "`decoup eval --split test --split-id 1 --policy <id>`.", ""]
    return lines + ["The paper's Set k beside our split k (both random draws of 15 training / 10 test cabinets).",
                    ""] + md_table(["split", "variant", *SPLIT_HEADER, "n (train / test)", *PAPER_HEADER], rows)


def _ablation_rows(results: list[Result], prov: Provenance, where: str, keys: list[tuple]) -> tuple[list, list]:
    """Rows (setting, split) with success, length and the controller metrics any of them has."""
    metrics = [m for m in CONTROLLER_METRICS if any(m[0] in r.agg for r in results)]
    rows = []
    for setting, rs in keys:
        for split in sorted({r.split for r in rs}, key=lambda s: SPLITS.index(s) if s in SPLITS else len(SPLITS)):
            r = _one(rs, split=split)
            prov.cite(f"{where}, {setting}, {r.split}", r)
            rows.append([setting, r.split, fmt_success(r), fmt_n(r),
                         fmt(r.agg.get("mean_length"), r.agg.get("mean_length_ci95"), 1),
                         *(fmt_m.format(r.agg[k]) if k in r.agg else "—" for k, _, fmt_m in metrics)])
    return ["split", "success", "n", "length", *(name for _, name, _ in metrics)], rows


def section_ablations(results: list[Result], prov: Provenance) -> list[str]:
    lines = ["## Controllers and the constrained robot", ""]
    pool = [r for r in results if r.learned and r.standard and not r.changed and r.variant == "robot-s"
            and r.robot == cells.defaults()["robot"]["name"] and r.train_size == 15 and r.split_id == 0]
    free = [r for r in pool if not r.locked]
    order = {c: i for i, c in enumerate(CONTROLLERS)}
    controllers = sorted({r.controller for r in free}, key=lambda c: (order.get(c, len(order)), str(c)))
    lines += ["### robot-s by controller", ""]
    if not free:
        lines += ["No robot-s results: run `decoup eval --agent robot --controller qp` (and qp_uniform, ik).", ""]
    else:
        header, rows = _ablation_rows(free, prov, "controllers",
                                      [(str(c), find(free, controller=c)) for c in controllers])
        lines += md_table(["controller", *header], rows)
        if len(controllers) < 2:
            lines += ["Only one controller evaluated: add `decoup eval --agent robot --controller qp_uniform` "
                      "(or ik).", ""]
    locked = sorted({r.locked for r in pool if r.locked})
    lines += ["### robot-s with locked joints", ""]
    if not locked:
        return lines + ["No results with locked joints: run `decoup eval --agent robot "
                        "robot.locked_joints=[<an arm joint of the robot file>]`.", ""]
    keys = [("none (qp)", find(free, controller="qp"))] + \
        [(f"{','.join(lj)} ({r.controller})", [r]) for lj in locked for r in find(pool, locked=lj)]
    header, rows = _ablation_rows([r for _, rs in keys for r in rs], prov, "locked joints", keys)
    return lines + md_table(["locked joints", *header], rows)


def section_robots(results: list[Result], prov: Provenance) -> list[str]:
    """The same skills executed by each robot on the test cabinets (robot-s, robot-v), beside ee-s."""
    lines = ["## One skill, many robots", ""]
    pool = [r for r in results if r.learned and r.standard and r.split == "test" and r.train_size == 15
            and r.split_id == 0 and not r.locked and all(k in ("robot.base", "eval.vision") for k, _ in r.changed)
            and (r.variant in ("robot-s", "robot-v") and r.controller == "qp" or r.variant in SAC_ROBOT_VARIANTS)]
    if len({r.robot for r in pool}) < 2:
        return lines + ["Fewer than two robots evaluated: run `decoup eval --agent robot --split test robot=fetch` "
                        "(`decoup robots list` shows the robots).", ""]
    rows = []
    for recipe in sorted({r.recipe for r in pool}):
        ee = _one([r for r in results if r.main and r.standard and r.split == "test" and r.train_size == 15
                   and r.split_id == 0], variant="ee-s", recipe=recipe)
        if ee is not None:
            prov.cite(f"robots, ee-s, {recipe}", ee)
        rows_of = sorted({(r.variant, r.robot, r.changed) for r in pool if r.recipe == recipe},
                         key=lambda c: (c[0], c[1] != cells.defaults()["robot"]["name"], c[1], c[2]))
        for variant, robot, changed in rows_of:
            r = _one(pool, variant=variant, robot=robot, changed=changed, recipe=recipe)
            base = dict(changed).get("robot.base", cells.defaults(robot)["robot"]["base"])
            prov.cite(f"robots, {variant}, {robot}, {base}, {recipe}", r)
            ratio = (f"{_num(r.agg.get('success_rate')) / _num(ee.agg['success_rate']):.2f}"
                     if ee is not None and variant == "robot-s" and _num(ee.agg.get("success_rate")) > 0 else "—")
            a = r.agg
            rows.append([robot, base, variant, r.vision_robot or "—", recipe, fmt_success(r), fmt_n(r), ratio,
                         *(f"{a[k]:.2f}" if k in a else "—" for k in ("ee_pos_err_cm", "max_qdot", "qp_solve_ms_p50"))])
    return lines + ["The skills of Table I, unchanged, executed by each robot through the whole-body QP on the test "
                    "cabinets, beside SAC-robot trained on that robot; robot-s / ee-s is the share of the floating "
                    f"gripper's success the robot keeps (ee-s: {fmt_success(ee) if ee else '—'}). Robots are files: "
                    "`decoup robots list`.", ""] + \
        md_table(["robot", "base", "variant", "ensembles' clouds", "recipe", "success", "n", "robot-s / ee-s",
                  "EE err (cm)", "max arm |q̇| (rad/s)", "QP p50 (ms)"], rows)


def section_experiments(results: list[Result], prov: Provenance) -> list[str]:
    """Learned skills evaluated with settings off their defaults, beside the default run of the same cell."""
    lines = ["## Settings off their defaults", ""]
    changed = [r for r in results if r.learned and r.changed]
    if not changed:
        return lines + ["None: every result used the default evaluation settings.", ""]
    rows = []
    keys = sorted({(r.variant, r.split, r.recipe, r.train_size, r.split_id, r.cabinets) for r in changed})
    for v, split, recipe, size, sid, cabs in keys:
        cell = dict(variant=v, split=split, recipe=recipe, train_size=size, split_id=sid, locked=(), cabinets=cabs)
        for setting, rs in [("defaults", [r for r in find(results, **cell) if r.learned and not r.changed])] + \
                sorted(((", ".join(override_text(k, x) for k, x in c), find(changed, changed=c, **cell))
                        for c in {r.changed for r in find(changed, **cell)}), key=lambda t: t[0]):
            r = _one([m for m in rs if m.variant not in TRACKED or m.controller == "qp"])
            if r is None:
                continue
            prov.cite(f"settings, {v}, {split}, {setting}", r)
            where = split if cabs == DEFAULT_SET else f"{split} ({cabs})"
            rows.append([v, where, setting, fmt_success(r), fmt_n(r), fmt(r.agg.get("mean_length"), None, 1)])
    return lines + ["Each experiment (an evaluation setting off its default, or a skill trained with one: `skill ...`) "
                    "beside the default skills' run of the same variant and cabinets.", ""] + \
        md_table(["variant", "split", "settings", "success", "n", "length"], rows)


def _traces(r: Result) -> dict[str, np.ndarray] | None:
    path = r.path / "traces.npz"
    if not path.is_file():
        return None
    with np.load(path) as z:
        t = {k: np.asarray(z[k]) for k in ("qdot", "ee_pos", "episode")}
    return t if len(t["qdot"]) and t["qdot"].shape[1] == 11 else None


def section_joint_velocities(results: list[Result], out: Path, prov: Provenance, vel_limit: float) -> list[str]:
    from decoup.viz.report_figures import ARM, joint_velocities

    lines = ["## Joint velocities (Fig. 6)", ""]
    traces = {}
    for v in ("robot-s", *SAC_ROBOT_VARIANTS):
        pool = [r for r in results if r.variant == v and r.main and r.standard and r.train_size == 15
                and r.split_id == 0]
        for r in sorted(pool, key=lambda r: r.split != "test"):  # the unseen cabinets first
            t = _traces(r)
            if t is not None:
                traces[f"{v} ({r.split})"] = t
                prov.cite(f"Fig. 6, {v}", r)
                break
    if not traces:
        return lines + ["No joint-velocity traces (traces.npz) in robot-s (qp) or SAC-robot results: rerun `decoup "
                        "eval --agent robot` with traces recorded.", ""]
    joint_velocities(traces, out / "joint_velocities.png", vel_limit,
                     [f"joint {i + 1}" for i in range(ARM.stop - ARM.start)])
    rows = []
    for label, t in traces.items():
        speed = np.abs(t["qdot"][:, ARM])
        peak = speed.max(axis=1)
        rows.append([label, str(len(speed)), f"{np.median(speed):.3f}", f"{np.percentile(speed, 99):.3f}",
                     f"{speed.max():.3f}", f"{np.mean(peak >= 0.95 * vel_limit):.3f}"])
    return lines + [f"|q̇| of the 7 arm joints over all recorded steps, and the first recorded episode's end-effector "
                    f"path coloured by its fastest arm joint (limit {vel_limit:.2f} rad/s).", "",
                    "![joint velocities](joint_velocities.png)", ""] + \
        md_table(["source", "steps", "median |q̇|", "p99 |q̇|", "max |q̇|", "steps ≥ 95% of limit"], rows)


def _print(header: list[str], rows: list[list[str]], path: Path) -> None:
    console = Console()
    if rows:
        table = Table(title="Table I: success rate and episode length (paper beside ours)")
        for h in header:
            table.add_column(h)
        for row in rows:
            table.add_row(*row)
        console.print(table)
    else:
        console.print("Table I: no results on split 0 with 15 training cabinets")
    console.print(f"report: {path}")


def _lineage(store: ArtifactStore, ids) -> list[Artifact]:
    """The artifacts with these ids and every artifact they were made from, oldest first."""
    seen: dict[str, Artifact] = {}
    todo = list(ids)
    while todo:
        art_id = todo.pop()
        if art_id in seen:
            continue
        kind = next((k for k in PRODUCERS if (store.root / k / art_id).is_dir()), None)
        if kind is None:
            continue
        try:
            art = store.resolve(kind, art_id, verify=False)
        except UserError:
            continue
        seen[art_id] = art
        todo += list(art.manifest.get("parents", {}).values())
    return sorted(seen.values(), key=lambda a: a.manifest.get("created", ""))


def _minutes(seconds: float) -> str:
    return f"{seconds / 60:.1f} min" if seconds >= 60 else f"{seconds:.0f} s"


def section_cost(store: ArtifactStore, prov: Provenance) -> list[str]:
    """Where the time went: each artifact behind the report (and those it was made from) with its stage's
    wall-clock, share, CPU and the rate of its longest phase, from the manifests' `cost`."""
    arts = [a for a in _lineage(store, prov.cites) if "cost" in a.manifest]
    lines = ["## Where the time went", ""]
    if not arts:
        return lines + ["No artifact behind this report records its cost (made before stages recorded it).", ""]
    total = sum(a.manifest["cost"]["wall_s"] for a in arts)
    by_stage: dict[str, float] = {}
    rows = []
    for a in arts:
        c = a.manifest["cost"]
        by_stage[a.kind] = by_stage.get(a.kind, 0.0) + c["wall_s"]
        phases = sorted(c["phases"].items(), key=lambda kv: -kv[1]["wall_s"])
        main = next(((n, p) for n, p in phases if "per_s" in p), None)
        rate = f"{main[0]}: {rate_text(main[1]['per_s'], main[1]['unit']).strip()}" if main else "-"
        split = ", ".join(f"{n} {p['share']:.0%}" for n, p in phases[:3])
        rows.append([PRODUCERS[a.kind].removeprefix("decoup "), f"`{a.id}`", _minutes(c["wall_s"]),
                     f"{c['wall_s'] / max(total, 1e-9):.1%}", f"{c['cpu_s'] / max(c['wall_s'], 1e-9):.2f}", rate,
                     split])
    lines += [f"{len(arts)} artifacts, {_minutes(total)} of wall-clock in all (each stage alone; stages that ran "
              "side by side overlap). CPU / wall above 1: work ran in parallel processes.", ""]
    lines += md_table(["stage", "wall", "share"],
                      [[PRODUCERS[k].removeprefix("decoup "), _minutes(v), f"{v / max(total, 1e-9):.1%}"]
                       for k, v in sorted(by_stage.items(), key=lambda kv: -kv[1])])
    lines += [""]
    lines += md_table(["stage", "artifact", "wall", "share", "CPU / wall", "rate of its longest phase",
                       "phases (share of its wall)"], rows)
    return lines + [""]


def build(results: list[Result], policies: dict[str, Artifact], skipped: list[str], root: Path, out: Path,
          vel_limit: float, experiment: str = "default") -> tuple[str, list[str], list[list[str]], Provenance]:
    """report.md's text (figures written to `out`), Table I's header and rows, and where each number came from."""
    prov = Provenance()
    header, rows = table_i(results, prov)
    which = f" (the cells of experiment {experiment})" if experiment != "default" else ""
    lines = ["# Decoupling skill learning from robotic control: reproduction report", "",
             f"{len(results)} measurements from `{root}`{which}: of each (variant, controller, split, skill), the "
             "newest results artifact; two evaluations of one skill count once.", ""]
    lines += section_table_i(header, rows)
    lines += section_oracle(results, prov)
    lines += section_learning_curves(policies, out, prov)
    lines += section_train_size(results, out, prov)
    lines += section_table_ii(results, prov)
    lines += section_ablations(results, prov)
    lines += section_robots(results, prov)
    lines += section_experiments(results, prov)
    lines += section_joint_velocities(results, out, prov, vel_limit)
    lines += section_cost(ArtifactStore(root), prov)
    lines += ["## Provenance", "", "Artifacts behind each number:", "", *prov.lines(), ""]
    if skipped:
        lines += ["Unreadable results artifacts (left out; rerun `decoup eval`): " + ", ".join(skipped) + ".", ""]
    lines += ["Regenerate this report with:", "", "```", f"decoup report outputs_dir={root}"
              f"{f' experiment={experiment}' if experiment != 'default' else ''}", "```", ""]
    return "\n".join(lines), header, rows, prov


def experiment_results(cfg, store: ArtifactStore) -> set[str] | None:
    """The results an experiment's pipeline filled its cells with (`experiment=<name>`); None for the default
    experiment: every result under outputs_dir."""
    if cfg.experiment_name == "default":
        return None
    path = store.root / "pipeline" / "experiments" / f"{cfg.experiment_name}.json"
    if not path.is_file():
        raise UserError(f"experiment {cfg.experiment_name} has not run under {store.root}",
                        f"run decoup pipeline experiment={cfg.experiment_name} first")
    return {c["result"] for c in json.loads(path.read_text())["cells"] if c["result"]}


def check(cfg) -> None:
    """There are results to report."""
    store = ArtifactStore(config.outputs_dir(cfg))
    if not store.list(RESULTS):
        raise UserError(f"no results artifacts under {store.root / 'results'}", "run decoup eval first")
    if experiment_results(cfg, store) == set():
        raise UserError(f"experiment {cfg.experiment_name} has no finished cell yet",
                        f"run decoup pipeline experiment={cfg.experiment_name} (it resumes)")


def run(cfg) -> int:
    check(cfg)
    store = ArtifactStore(config.outputs_dir(cfg))
    results, skipped = load_results(store, experiment_results(cfg, store), recipe_of(cfg))
    policies = {trainer(a): a for a in store.list(POLICY)}  # the newest of each kind
    # Figures go to a scratch folder first: the artifact's parents must be known when it is opened.
    with tempfile.TemporaryDirectory() as scratch:
        text, header, rows, prov = build(results, policies, skipped, store.root, Path(scratch),
                                         float(cfg.robot.arm_vel_limit), cfg.experiment_name)
        with store.write(KIND, schema_version=SCHEMA_VERSION, config=config.to_dict(cfg), parents=prov.parents) as w:
            for png in Path(scratch).glob("*.png"):
                shutil.copy(png, w.dir)
            (w.dir / "report.md").write_text(text)
            w.metrics.update(results=len(results), figures=sorted(p.name for p in Path(scratch).glob("*.png")))
    _print(header, rows, store.root / KIND / w.run_id / "report.md")
    return 0
