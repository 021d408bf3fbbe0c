"""`decoup pipeline`: the whole experiment on one configuration, each step skipped when it is up to date.

    train-rl (floating gripper) [+ train-rl (SAC-robot)] -> collect (train split) [+ collect (val split)]
        -> train-vision [-> collect demonstrations -> train-il bc|bcq]
        -> eval (each variant x split, and the test cabinets of pipeline.cabinet_sets) -> report

The IL baselines (bc-robot, bcq-robot) run only when pipeline.variants names them.

A step's key hashes the configuration sections it reads and the ids of the artifacts it consumes; the ledger
<outputs_dir>/pipeline/steps/<key>.json names the artifact a finished step produced. A step whose ledger entry
resolves to a complete artifact is skipped, so re-running the command after a kill, or after changing only the
evaluation settings, redoes only what changed. Interrupted training and collection continue from their
checkpoints and complete shards (the steps run with resume=true).
"""

from __future__ import annotations

import importlib
import json
from dataclasses import dataclass, field
from pathlib import Path

from omegaconf import OmegaConf
from rich.console import Console

from decoup import config
from decoup import variants as variant_registry
from decoup.artifacts import DATASET, IL_POLICY, POLICY, RESULTS, VISION, ArtifactStore, write_json_atomic
from decoup.errors import UserError
from decoup.sim import catalog
from decoup.stages import collect, train_rl
from decoup.stages.collect import COLLECT_KEYS
from decoup.stages.train_rl import ROBOT_TRAINING_KEYS, TRAINING_KEYS
from decoup.stages.train_rl import UNREAD as TRAIN_UNREAD


@dataclass
class Step:
    name: str  # shown in the log and the ledger
    module: str  # decoup.stages.<module>.run(cfg)
    kind: str  # the artifact kind it produces
    sections: tuple[str, ...]  # configuration sections it reads
    overrides: dict = field(default_factory=dict)  # dotted key -> value, on top of the pipeline's config
    parents: dict = field(default_factory=dict)  # artifact ids it consumes
    unread: tuple[str, ...] = ()  # dotted keys of those sections the stage never reads


def derive(cfg, overrides: dict):
    """The pipeline's configuration with one step's settings applied (and checked)."""
    out = OmegaConf.merge(cfg, OmegaConf.from_dotlist([f"{k}={v}" for k, v in overrides.items()]))
    config.validate(out)
    return out


def step_key(cfg, step: Step) -> str:
    # Episodes are seeded, so these process counts change nothing in the results; rl.workers stays in: SAC learns
    # from what its workers collect, so it changes the policy (and train-rl's run key has it too).
    workers = ("eval.workers", "collect.workers")
    sections = config.key_sections(derive(cfg, step.overrides), step.sections, drop=workers + step.unread)
    return config.digest(dict(step=step.module, config=sections, parents=step.parents), 16)


PENDING = "<pending: "  # a dry run's stand-in for the artifact a step not yet run would make


class Pipeline:
    """Runs steps, skipping those already done; `dry`: runs nothing, only tells which steps are done and which
    would run (a step after one that would run would run too)."""

    def __init__(self, cfg, dry: bool = False):
        self.cfg, self.dry = cfg, dry
        self.store = ArtifactStore(config.outputs_dir(cfg))
        self.ledger = self.store.root / "pipeline" / "steps"
        self.console = Console(stderr=True)
        self.ran, self.skipped = [], []

    def entry(self, step: Step) -> Path:
        return self.ledger / f"{step_key(self.cfg, step)}.json"

    def done(self, entry: Path, step: Step) -> str | None:
        if not entry.is_file():
            return None
        art_id = json.loads(entry.read_text())["artifact"]
        try:
            self.store.resolve(step.kind, art_id)
        except UserError:  # deleted or corrupted since: redo the step
            return None
        return art_id

    def run(self, step: Step) -> str:
        waits = [p for p in step.parents.values() if str(p).startswith(PENDING)]
        art_id = None if waits else self.done(self.entry(step), step)
        if art_id is not None:
            self.console.print(f"[pipeline] {step.name}: up to date ({step.kind}/{art_id})", markup=False)
            self.skipped.append(step.name)
            return art_id
        if self.dry:
            after = f" (after {', '.join(p[len(PENDING):-1] for p in waits)})" if waits else ""
            self.console.print(f"[pipeline] {step.name}: to run{after}", markup=False)
            self.ran.append(step.name)
            return f"{PENDING}{step.name}>"
        entry = self.entry(step)
        self.console.print(f"[pipeline] {step.name}: running", markup=False)
        before = {a.id for a in self.store.list(step.kind)}
        cfg = derive(self.cfg, step.overrides | {"resume": True})
        importlib.import_module(f"decoup.stages.{step.module}").run(cfg)
        new = [a for a in self.store.list(step.kind) if a.id not in before]
        if not new:
            raise UserError(f"pipeline step {step.name} wrote no {step.kind} artifact", "see the messages above")
        art_id = new[-1].id
        self.ledger.mkdir(parents=True, exist_ok=True)
        write_json_atomic(entry, dict(step=step.name, kind=step.kind, artifact=art_id, parents=step.parents))
        self.ran.append(step.name)
        return art_id


TRAIN = TRAINING_KEYS  # the sections each stage reads
COLLECT = COLLECT_KEYS
EVAL = ("seed", "cabinets", "robot", "controller", "sim", "eval")


def evaluations(cfg, console: Console | None = None) -> list[tuple[str, dict]]:
    """(name, overrides) of the cabinets each variant is evaluated on: the configured splits of the default
    catalog, then the test split of each further cabinet set. LIBERO is left out, with a note, when its extra is
    not installed; any other set that cannot be loaded is an error."""
    out = [(split, {"cabinets.split": split}) for split in cfg.pipeline.splits]
    for name in cfg.pipeline.cabinet_sets:
        if name not in catalog.CABINET_SETS or name == catalog.DEFAULT_SET:
            raise UserError(f"unknown cabinet set '{name}' in pipeline.cabinet_sets",
                            f"use a list of {', '.join(s for s in catalog.CABINET_SETS if s != catalog.DEFAULT_SET)}")
        over = {**catalog.CABINET_SETS[name], "cabinets.split": "test"}
        if name == "libero":
            from decoup.sim import libero

            try:
                libero.asset_dir()
            except UserError as exc:
                if console is not None:
                    console.print(f"[pipeline] libero: skipped ({exc.cause}; {exc.fix})", markup=False)
                continue
        out.append((f"test ({name})", over))
    return out


def check(cfg) -> None:
    """Everything that can fail before the first step: the skill's training cabinets, the cabinets to evaluate."""
    train_rl.check(derive(cfg, {"cabinets.split": "train"}))
    for _, over in evaluations(cfg):
        catalog.select(derive(cfg, over).cabinets)


def disk_needed(cfg) -> int:
    """The skill's training and the two collections; SAC-robot's training when it is a variant."""
    agents = 2 if any(variant_registry.get(v).policy == variant_registry.SAC_ROBOT
                      for v in cfg.pipeline.variants) else 1
    heldout = derive(cfg, {"collect.episodes": cfg.pipeline.heldout_episodes})
    return agents * train_rl.disk_needed(cfg) + collect.disk_needed(cfg) + collect.disk_needed(heldout)


def plan(cfg) -> int:
    """`decoup pipeline --check`: each step, whether it is up to date or would run; nothing is run or written."""
    return run(cfg, dry=True)


def run(cfg, dry: bool = False) -> int:
    check(cfg)
    p = Pipeline(cfg, dry)
    variants = [variant_registry.get(v) for v in cfg.pipeline.variants]
    acting = {v.policy for v in variants}
    train = dict(**{"cabinets.split": "train"})
    policy = p.run(Step("train-rl", "train_rl", POLICY, TRAIN, train | {"rl.agent": "floating_gripper"},
                         unread=TRAIN_UNREAD))
    sac_robot = None
    if variant_registry.SAC_ROBOT in acting:
        # The same SAC as the skill's, demonstrations included (the robot performs them through the QP).
        sac_robot = p.run(Step("train-rl (SAC-robot)", "train_rl", POLICY, ROBOT_TRAINING_KEYS,
                               train | {"rl.agent": cfg.robot.name}, unread=TRAIN_UNREAD))
    vision = None
    if any(v.vision for v in variants):
        skill = policy if cfg.collect.skill != "oracle" else "oracle"
        parents = {} if skill == "oracle" else {POLICY: policy}
        dataset = p.run(Step("collect", "collect", DATASET, COLLECT, train | {"collect.skill": skill}, parents))
        heldout = ""
        if cfg.pipeline.heldout_episodes:  # the vision metrics on unseen cabinets: val, never test
            heldout = p.run(Step("collect (val cabinets)", "collect", DATASET, COLLECT,
                                 {"cabinets.split": "val", "collect.skill": skill,
                                  "collect.episodes": cfg.pipeline.heldout_episodes}, parents))
        vision = p.run(Step("train-vision", "train_vision", VISION, ("seed", "vision"),
                            {"vision.dataset": dataset, "vision.heldout_dataset": heldout},
                            dict(dataset=dataset, heldout_dataset=heldout)))
    il = {}  # BC-robot / BCQ-robot: demonstrations of the decoupled system, then offline training
    il_algos = [v.algo for v in variants if v.policy == variant_registry.IL]
    if il_algos:
        skill = policy if cfg.collect.skill != "oracle" else "oracle"
        parents = {} if skill == "oracle" else {POLICY: policy}
        demos = p.run(Step("collect (demonstrations)", "collect", DATASET, COLLECT,
                           train | {"collect.skill": skill, "collect.demos": True}, parents))
        for algo in il_algos:
            il[algo] = p.run(Step(f"train-il {algo}", "train_il", IL_POLICY, ("seed", "il"),
                                  {"il.algo": algo, "il.dataset": demos}, dict(dataset=demos)))
    for variant in variants:
        for where, cabinets in evaluations(cfg, p.console if variant == variants[0] else None):
            over = variant.eval_overrides() | cabinets
            if variant.policy == variant_registry.IL:
                art = il[variant.algo]
                over["eval.il_policy"], parents = art, {IL_POLICY: art}
            else:
                skill = sac_robot if variant.policy == variant_registry.SAC_ROBOT else policy
                over["eval.policy"], parents = skill, {POLICY: skill}
            if variant.vision:
                over["eval.vision"] = vision
                parents[VISION] = vision
            p.run(Step(f"eval {variant.name} {where}", "evaluate", RESULTS, EVAL, over, parents))
    if dry:
        Console().print(f"pipeline: {len(p.ran)} steps to run, {len(p.skipped)} up to date (nothing was run)")
        return 0
    if cfg.pipeline.report:
        importlib.import_module("decoup.stages.report").run(cfg)
    Console().print(f"pipeline: {len(p.ran)} steps run, {len(p.skipped)} up to date")
    return 0
