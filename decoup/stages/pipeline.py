"""`decoup pipeline`: an experiment's cells, each step skipped when it is up to date.

An experiment (conf/experiment/<name>.yaml, the `pipeline` section) declares variants, columns (cabinet sets, each
with its episodes and eval seeds), training seeds, robots and a grid of further settings. Its steps, per grid point:

    train-rl (the skill, per training seed) [+ train-rl (SAC-robot, per seed and robot)]
        -> collect (train cabinets) [+ collect (val cabinets)] -> train-vision        (per robot)
        [-> collect (demonstrations) -> train-il bc|bcq, per IL seed]                  (per robot)
        -> eval: each variant x column x training [x robot], one cell each -> report

A step's key hashes the configuration sections it reads and the ids of the artifacts it consumes; the ledger
<outputs_dir>/pipeline/steps/<key>.json names the artifact a finished step produced. A step whose ledger entry
resolves to a complete artifact is skipped, so re-running the command after a kill, or after changing only the
evaluation settings, redoes only what changed. Interrupted training and collection continue from their
checkpoints and complete shards (the steps run with resume=true).

Steps whose inputs are ready run side by side on `pipeline.workers` slots, a step taking as many as it runs
processes (eval.workers, collect.workers), or the slots left free beside a running step (its episodes are seeded,
so the process count changes nothing in them). Of the ready steps, the one with the longest chain of steps after it
starts first (the collections before the trainings: the vision training and its evaluations wait on them, while the
trainings' evaluations fill the cores at the end). Each runs in a process of its own with its output in
<outputs_dir>/pipeline/logs/; with one slot they run in this process. `pipeline.launcher=slurm` submits each step
as a SLURM job instead (submitit), the same command line a local worker runs.
"""

from __future__ import annotations

import copy
import importlib
import itertools
import json
import os
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from omegaconf import OmegaConf
from rich.console import Console

from decoup import artifacts, config
from decoup import variants as variant_registry
from decoup.artifacts import DATASET, IL_POLICY, POLICY, RESULTS, VISION, ArtifactStore, write_json_atomic
from decoup.errors import UserError
from decoup.sim import catalog
from decoup.sources import source
from decoup.stages import collect, train_rl
from decoup.stages.collect import COLLECT_KEYS
from decoup.stages.train_rl import ROBOT_TRAINING_KEYS, TRAINING_KEYS
from decoup.stages.train_rl import UNREAD as TRAIN_UNREAD

TRAIN = TRAINING_KEYS  # the sections each stage reads
COLLECT = COLLECT_KEYS
EVAL = ("seed", "cabinets", "robot", "controller", "sim", "eval")


@dataclass(eq=False)
class Step:
    name: str  # shown in the log and the ledger
    module: str  # decoup.stages.<module>.run(cfg)
    kind: str  # the artifact kind it produces
    sections: tuple[str, ...]  # configuration sections it reads
    # dotted key -> value, on top of the pipeline's configuration; a Step as value: the artifact that step made
    overrides: dict = field(default_factory=dict)
    unread: tuple[str, ...] = ()  # dotted keys of those sections the stage never reads
    cell: dict | None = None  # an evaluation: the cell it fills (variant, column, training, robot, grid point)
    artifact: str | None = None  # once done
    state: str = "waiting"  # waiting | done | planned (a dry run) | running | failed
    width: int = 0  # the processes it was started with, where fewer slots were free than it asks for (0: as asked)

    @property
    def needs(self) -> list[Step]:
        return [v for v in self.overrides.values() if isinstance(v, Step)]

    def resolved(self) -> dict:
        """Its overrides with the artifacts of the steps it needs (all done)."""
        return {k: v.artifact if isinstance(v, Step) else v for k, v in self.overrides.items()}

    def parents(self) -> dict:
        return {k: v.artifact for k, v in self.overrides.items() if isinstance(v, Step)}

    @property
    def workers_key(self) -> str | None:
        """The key of its process count, for the stages that run several (their results do not depend on it)."""
        return {"evaluate": "eval.workers", "collect": "collect.workers"}.get(self.module)

    def slots(self, cfg) -> int:
        """The processes it runs: what it takes of pipeline.workers."""
        if self.width:
            return self.width
        key = self.workers_key
        return int(self.overrides.get(key, OmegaConf.select(cfg, key))) if key else 1


def derive(cfg, overrides: dict):
    """The pipeline's configuration with one step's settings applied (and checked)."""
    out = copy.deepcopy(cfg)
    for key, value in overrides.items():
        OmegaConf.update(out, key, value, merge=False)
    config.validate(out)
    return out


def step_key(cfg, step: Step) -> str:
    # Episodes are seeded, so these process counts change nothing in the results; rl.workers stays in: SAC learns
    # from what its workers collect, so it changes the policy (and train-rl's run key has it too).
    workers = ("eval.workers", "collect.workers")
    sections = config.key_sections(derive(cfg, step.resolved()), step.sections, drop=workers + step.unread)
    return config.digest(dict(step=step.module, config=sections, parents=step.parents()), 16)


# ---- the experiment as steps ---------------------------------------------------------------------------------
def grid(cfg) -> dict[str, list]:
    """pipeline.grid by dotted key: {cabinets.train_size: [5, 10]} in a file, or nested as the command line's
    +pipeline.grid.cabinets.train_size=[5,10] makes it."""
    def flat(node, prefix=""):
        for k, v in node.items():
            yield from flat(v, f"{prefix}{k}.") if isinstance(v, dict) else [(f"{prefix}{k}", v)]

    out = dict(flat(OmegaConf.to_container(cfg.pipeline.grid)))
    bad = next((k for k, v in out.items() if not isinstance(v, list) or not v), None)
    if bad:
        raise UserError(f"bad value for 'pipeline.grid.{bad}': {out[bad]}", "give a list of values, e.g. [1,2]")
    return out


def grid_points(cfg) -> list[dict]:
    """One dict of settings per combination of pipeline.grid's values ([{}] without a grid)."""
    grid_ = grid(cfg)
    keys = list(grid_)
    return [dict(zip(keys, values)) for values in itertools.product(*(grid_[k] for k in keys))]


def columns(cfg, console: Console | None = None) -> list[tuple[str, dict]]:
    """(name, overrides) of each column: its split, cabinets and episodes. A set whose source reads an optional
    extra that is not installed (LIBERO's) is left out, with a note; any other set that cannot be loaded is an
    error (raised by `check`)."""
    out = []
    for name in cfg.pipeline.columns:
        s = cfg.pipeline.sets[name]
        over = {"cabinets.split": s.split, **{f"cabinets.{k}": v for k, v in s.cabinets.items()}}
        if s.episodes:
            over["eval.episodes"] = s.episodes
        if s.seeds:
            over["eval.seeds"] = list(s.seeds)
        if "cabinets.source" in over:
            try:
                source(over["cabinets.source"]).require_installed()
            except UserError as exc:
                if console is not None:
                    console.print(f"[pipeline] {name}: skipped ({exc.cause}; {exc.fix})", markup=False)
                continue
        out.append((name, over))
    return out


def robot_overrides(cfg, robot: str) -> dict:
    """The settings that put the experiment on `robot`: its file's section (none for the configured robot)."""
    if robot == cfg.robot.name:
        return {}
    return {"robot": config.load([f"robot={robot}"]).robot}


def _named(head: str, *parts) -> str:
    """A step's name: `head` and what tells it from its siblings, e.g. "train-rl (SAC-robot, seed 1, fetch)"."""
    shown = [p for p in parts if p]
    return f"{head} ({', '.join(shown)})" if shown else head


def variants_of(cfg, console: Console | None = None) -> list:
    """The experiment's variants. A SAC-robot variant whose training under this recipe is another's runs as that one,
    with a note (sac-robot+demos under a recipe without demonstrations, preset=paper's or smoke's, is sac-robot)."""
    out = []
    for name in cfg.pipeline.variants:
        v = variant_registry.get(name)
        if v.policy == variant_registry.SAC_ROBOT:
            trained = derive(cfg, dict(v.training)).rl
            made = variant_registry.identify("robot", "truth", v.policy,
                                             training=variant_registry.training_of(trained))
            if made is not v and console is not None:
                console.print(f"[pipeline] {name}: this recipe's SAC-robot has rl.demo_episodes="
                              f"{trained.demo_episodes}, so it is {made.name}", markup=False)
            v = made
        if v not in out:
            out.append(v)
    return out


def graph(cfg, console: Console | None = None) -> list[Step]:
    """Every step of the experiment, each after the steps it needs."""
    p = cfg.pipeline
    variants = variants_of(cfg, console)
    robots = list(p.robots) or [cfg.robot.name]
    cols = columns(cfg, console)
    many = dict(seed=len(p.trainings) > 1, il=len(p.il_trainings) > 1, robot=len(robots) > 1)
    steps: list[Step] = []

    def add(step: Step) -> Step:
        steps.append(step)
        return step

    for point in grid_points(cfg):
        where = ", ".join(f"{k.split('.')[-1]}={v}" for k, v in point.items())
        train = point | {"cabinets.split": "train"}
        skills = {s: add(Step(_named("train-rl", f"seed {s}" * many["seed"], where), "train_rl", POLICY, TRAIN,
                              train | {"rl.agent": "floating_gripper", "seed": s}, unread=TRAIN_UNREAD))
                  for s in p.trainings}
        first = skills[p.trainings[0]]
        data_skill = first if cfg.collect.skill != "oracle" else "oracle"
        for robot in robots:
            on = robot_overrides(cfg, robot)
            rname = robot * many["robot"]
            # SAC on the robot: the skill's SAC with each SAC-robot variant's own training settings (sac-robot+demos:
            # the recipe's demonstrations, which the robot performs through the QP; sac-robot: none).
            sac = {(v.name, s): add(Step(_named("train-rl", v.name, f"seed {s}" * many["seed"], rname, where),
                                         "train_rl", POLICY, ROBOT_TRAINING_KEYS,
                                         train | on | {"rl.agent": robot, "seed": s} | dict(v.training),
                                         unread=TRAIN_UNREAD))
                   for v in variants if v.policy == variant_registry.SAC_ROBOT for s in p.trainings}
            vision = None
            if any(v.vision for v in variants):
                data = point | on | {"seed": p.trainings[0], "collect.skill": data_skill}
                dataset = add(Step(_named("collect", rname, where), "collect", DATASET, COLLECT,
                                   data | {"cabinets.split": "train"}))
                heldout = ""
                if p.heldout_episodes:  # the vision metrics on unseen cabinets: val, never test
                    heldout = add(Step(_named("collect", "val cabinets", rname, where), "collect", DATASET, COLLECT,
                                       data | {"cabinets.split": "val", "collect.episodes": p.heldout_episodes}))
                vision = add(Step(_named("train-vision", rname, where), "train_vision", VISION, ("seed", "vision"),
                                  point | {"seed": p.trainings[0], "vision.dataset": dataset,
                                           "vision.heldout_dataset": heldout}))
            il = {}  # BC-robot / BCQ-robot: demonstrations of the decoupled system, then offline training
            algos = [v.algo for v in variants if v.policy == variant_registry.IL]
            if algos:
                demos = add(Step(_named("collect", "demonstrations", rname, where), "collect", DATASET, COLLECT,
                                 train | on | {"seed": p.trainings[0], "collect.skill": data_skill,
                                               "collect.demos": True}))
                for algo in algos:
                    for s in p.il_trainings:
                        il[algo, s] = add(Step(_named(f"train-il {algo}", f"seed {s}" * many["il"], rname, where),
                                               "train_il", IL_POLICY, ("seed", "il"),
                                               point | {"seed": s, "il.algo": algo, "il.dataset": demos}))
            for variant in variants:
                if not variant.on_robot and robot != robots[0]:
                    continue  # the floating gripper is the same whatever robot follows it
                trainings = p.il_trainings if variant.policy == variant_registry.IL else p.trainings
                for s in trainings:
                    for col, cabinets in cols:
                        over = point | (on if variant.on_robot else {}) | variant.eval_overrides() | cabinets
                        if variant.policy == variant_registry.IL:
                            over["eval.il_policy"] = il[variant.algo, s]
                        else:
                            over["eval.policy"] = sac[variant.name, s] if variant.policy == variant_registry.SAC_ROBOT \
                                else skills[s]
                        if variant.vision:
                            over["eval.vision"] = vision
                        shown = (f"seed {s}" * (many["il"] if variant.policy == variant_registry.IL else many["seed"]),
                                 rname * variant.on_robot, where)
                        cell = dict(variant=variant.name, column=col, training=s,
                                    robot=robot if variant.on_robot else None, **point)
                        add(Step(_named(f"eval {variant.name} {col}", *shown), "evaluate", RESULTS, EVAL, over,
                                 cell=cell))
    return steps


# ---- running the steps ---------------------------------------------------------------------------------------
def execute(job: dict) -> str:
    """Run one step's stage on its configuration and record it in the ledger; returns the artifact's id. The same
    in this process, in a worker process (`python -m decoup.stages.pipeline JOB`) and in a SLURM job."""
    cfg = OmegaConf.merge(OmegaConf.structured(config.Config), job["config"])
    before = len(artifacts.PUBLISHED)
    importlib.import_module(f"decoup.stages.{job['module']}").run(cfg)
    new = [art_id for kind, art_id in artifacts.PUBLISHED[before:] if kind == job["kind"]]
    if not new:
        raise UserError(f"pipeline step {job['name']} wrote no {job['kind']} artifact", "see the messages above")
    entry = Path(job["entry"])
    entry.parent.mkdir(parents=True, exist_ok=True)
    write_json_atomic(entry, dict(step=job["name"], kind=job["kind"], artifact=new[-1], parents=job["parents"]))
    return new[-1]


HEARTBEAT_S = 120  # how often a parallel pipeline shows where its running steps are


def _last_line(path: Path) -> str:
    """The last progress line a step's output has (progress bars end their updates with a carriage return)."""
    try:
        with open(path, "rb") as f:
            f.seek(max(0, f.seek(0, 2) - 4096))
            tail = f.read().decode(errors="replace")
    except OSError:
        return "starting"
    lines = [ln.strip() for ln in tail.replace("\r", "\n").splitlines() if ln.strip()]
    return lines[-1][:160] if lines else "starting"


def _minutes(seconds: float) -> str:
    return f"{seconds / 60:.0f} min" if seconds >= 90 else f"{seconds:.0f} s"


def by_chain(steps: list[Step]) -> list[Step]:
    """The steps, those with the longest chain of steps waiting on them first (graph order among equals); every step
    still comes after the steps it needs."""
    chain = {id(s): 1 for s in steps}
    for step in reversed(steps):  # graph order: a step's dependents come after it
        for need in step.needs:
            chain[id(need)] = max(chain[id(need)], chain[id(step)] + 1)
    return sorted(steps, key=lambda s: -chain[id(s)])


class Pipeline:
    """Runs steps in dependency order, skipping those already done; `dry`: runs nothing, only tells which steps are
    done and which would run (a step after one that would run would run too)."""

    def __init__(self, cfg, dry: bool = False):
        self.cfg, self.dry = cfg, dry
        self.store = ArtifactStore(config.outputs_dir(cfg))
        self.ledger = self.store.root / "pipeline" / "steps"
        self.logs = self.store.root / "pipeline" / "logs"
        self.console = Console(stderr=True, soft_wrap=True)
        self.ran, self.skipped = [], []
        self.slots = cfg.pipeline.workers or os.cpu_count() or 1
        self.inline = self.slots == 1 and cfg.pipeline.launcher == "local"
        self.took: dict[str, list[float]] = {}  # stage module -> wall-clock of its steps run here

    def say(self, text: str) -> None:
        self.console.print(f"[pipeline] {text}", markup=False)

    def entry(self, step: Step) -> Path:
        return self.ledger / f"{step_key(self.cfg, step)}.json"

    def done(self, step: Step) -> str | None:
        entry = self.entry(step)
        if not entry.is_file():
            return None
        art_id = json.loads(entry.read_text())["artifact"]
        try:
            self.store.resolve(step.kind, art_id)
        except UserError:  # deleted or corrupted since: redo the step
            return None
        return art_id

    def job(self, step: Step) -> dict:
        width = {step.workers_key: step.width} if step.width else {}
        cfg = derive(self.cfg, step.resolved() | {"resume": True} | width)
        return dict(name=step.name, module=step.module, kind=step.kind, entry=str(self.entry(step)),
                    parents=step.parents(), config=config.to_dict(cfg))

    def run(self, steps: list[Step]) -> None:
        cells = [s for s in steps if s.cell is not None]
        steps = by_chain(steps)
        running: dict = {}  # step -> (handle, started)
        failed: list[tuple[Step, str]] = []
        try:
            while True:
                for step in steps:
                    if step.state != "waiting" or any(n.state in ("waiting", "running", "failed") for n in step.needs):
                        continue
                    waits = [n.name for n in step.needs if n.state == "planned"]
                    art_id = None if waits else self.done(step)
                    if art_id is not None:
                        step.state, step.artifact = "done", art_id
                        self.skipped.append(step.name)
                        self.say(f"{step.name}: up to date ({step.kind}/{art_id})")
                    elif self.dry:
                        step.state = "planned"
                        self.ran.append(step.name)
                        after = f" (after {', '.join(waits)})" if waits else ""
                        self.say(f"{step.name}: to run{after}")
                    elif not failed and (not running or self.busy(running) < self.slots):
                        if running and step.workers_key:  # a core left idle would wait for a long step to end
                            step.width = min(step.slots(self.cfg), self.slots - self.busy(running))
                        elif running and self.busy(running) + step.slots(self.cfg) > self.slots:
                            continue
                        started = time.time()
                        running[step] = (self.start(step), started)
                        step.state = "running"
                if not running:
                    break
                step, rc = self.wait(running)
                took = time.time() - running.pop(step)[1]
                if rc != 0:
                    step.state = "failed"
                    failed.append((step, self.log(step)))
                    self.say(f"{step.name}: failed (exit {rc}; log {self.log(step)})")
                    continue
                step.state, step.artifact = "done", self.done(step)
                self.ran.append(step.name)
                self.took.setdefault(step.module, []).append(took)
                left = [s for s in steps if s.state in ("waiting", "running")]
                filled = sum(s.state == "done" for s in cells)
                self.say(f"{step.name}: done in {_minutes(took)} ({step.kind}/{step.artifact}); cells {filled} / "
                         f"{len(cells)}, {len(left)} steps to go{self.eta(left)}")
        finally:
            self.stop(running)
        stuck = [s for s in steps if s.state == "waiting"]
        if stuck and not failed:  # never a silent exit 0 with cells unfilled
            raise UserError(f"pipeline: {len(stuck)} steps never started ({stuck[0].name} first)",
                            "run the same command again; if they stay, report it with the command")
        if failed:
            step, log = failed[0]
            raise UserError(f"pipeline step '{step.name}' failed{f' (and {len(failed) - 1} more)' * (len(failed) > 1)}"
                            f"; its output: {log}", "fix the cause and run the same command: finished steps are kept")

    def busy(self, running: dict) -> int:
        return sum(s.slots(self.cfg) for s in running)

    def eta(self, left: list[Step]) -> str:
        every = [t for ts in self.took.values() for t in ts]
        if not every or not left:
            return ""
        guess = sum(sum(ts) / len(ts) if (ts := self.took.get(s.module)) else sum(every) / len(every) for s in left)
        return f", about {_minutes(guess / self.slots)} left"

    def log(self, step: Step) -> Path:
        return self.logs / f"{self.entry(step).stem}.log"

    def start(self, step: Step):
        """Start a step: here (one slot), in a worker process, or as a SLURM job. Returns a handle for `wait`."""
        job = self.job(step)
        self.say(f"{step.name}: running" + ("" if self.inline else f" (output: {self.log(step)})"))
        if self.inline:
            return execute(job)  # done already: its errors are this process's
        path = self.store.root / "pipeline" / "jobs" / f"{self.entry(step).stem}.json"
        path.parent.mkdir(parents=True, exist_ok=True)
        write_json_atomic(path, job)
        self.logs.mkdir(parents=True, exist_ok=True)
        if self.cfg.pipeline.launcher == "slurm":
            return slurm_executor(self.cfg, step, self.logs).submit(slurm_command(path))
        with open(self.log(step), "w") as out:
            return subprocess.Popen([sys.executable, "-m", "decoup.stages.pipeline", str(path)], stdout=out,
                                    stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)

    def wait(self, running: dict) -> tuple[Step, int]:
        """The next step to end, and its exit status; meanwhile, every HEARTBEAT_S, each running step's latest
        progress line from its output."""
        shown = time.time()
        while True:
            if time.time() - shown > HEARTBEAT_S:
                shown = time.time()
                for step, (_, started) in running.items():
                    self.say(f"{step.name} ({_minutes(shown - started)}): {_last_line(self.log(step))}")
            for step, (handle, _) in running.items():
                if isinstance(handle, str):  # ran here
                    return step, 0
                if isinstance(handle, subprocess.Popen):
                    if handle.poll() is not None:
                        return step, handle.returncode
                elif handle.done():  # a submitit job
                    try:
                        handle.result()
                        return step, 0
                    except Exception as exc:  # the job's failure, as submitit reports it
                        self.log(step).write_text(f"{type(exc).__name__}: {exc}\n")
                        return step, 1
            time.sleep(0.5)

    def stop(self, running: dict) -> None:
        """Interrupted: end the steps still running (they keep their checkpoints and finished shards)."""
        for handle, _ in running.values():
            if isinstance(handle, subprocess.Popen) and handle.poll() is None:
                handle.terminate()
            elif hasattr(handle, "cancel"):
                handle.cancel(check=False)
        for handle, _ in running.values():
            if isinstance(handle, subprocess.Popen):
                try:
                    handle.wait(timeout=60)
                except subprocess.TimeoutExpired:
                    handle.kill()


def slurm_command(job: Path) -> list[str]:
    return [sys.executable, "-m", "decoup.stages.pipeline", str(job)]


def slurm_parameters(cfg, step: Step) -> dict:
    """sbatch settings of a step's job: pipeline.slurm's, a job name, the step's processes as its CPUs."""
    given = {k: v for k, v in OmegaConf.to_container(cfg.pipeline.slurm).items() if v not in ("", [])}
    return dict(job_name=f"decoup-{step.module}", cpus_per_task=step.slots(cfg), **given)


def slurm_executor(cfg, step: Step, folder: Path):
    try:
        import submitit
    except ImportError:
        raise UserError("pipeline.launcher=slurm needs submitit", "pip install 'decoup[slurm]'") from None
    try:
        executor = submitit.SlurmExecutor(folder=folder / "slurm")
    except RuntimeError as exc:  # no srun on this machine
        raise UserError(f"pipeline.launcher=slurm: {exc}", "run on the cluster's login node, or use "
                                                            "pipeline.launcher=local") from None
    executor.update_parameters(**slurm_parameters(cfg, step))
    return _Submitter(executor)


@dataclass
class _Submitter:
    executor: object

    def submit(self, command: list[str]):
        import submitit

        return self.executor.submit(submitit.helpers.CommandFunction(command))


def slurm_script(cfg, step: Step, folder: Path) -> str:
    """The sbatch script submitit writes for the step's job (to check it; needs `srun` on PATH, as submitit does)."""
    executor = slurm_executor(cfg, step, folder).executor
    return executor._make_submission_file_text(executor._submitit_command_str, "check")


# ---- the command ---------------------------------------------------------------------------------------------
def check(cfg) -> None:
    """Everything that can fail before the first step: the grid's keys, the skill's training cabinets, the cabinets
    to evaluate."""
    for key in grid(cfg):
        if key.split(".")[0] in ("pipeline", "seed", "outputs_dir", "resume") or OmegaConf.select(cfg, key) is None \
                and key not in ("cabinets.randomize_scale", "cabinets.scale", "cabinets.root"):
            raise UserError(f"bad key '{key}' in pipeline.grid",
                            "use configuration keys (decoup config show) other than seed and pipeline.*; "
                            "training seeds are pipeline.trainings")
    for point in grid_points(cfg):
        train_rl.check(derive(cfg, point | {"cabinets.split": "train"}))
        for _, over in columns(cfg):
            catalog.select(derive(cfg, point | over).cabinets)


def disk_needed(cfg) -> int:
    """The trainings and the collections (two per robot with vision)."""
    p = cfg.pipeline
    points, robots = len(grid_points(cfg)), len(p.robots) or 1
    sac = sum(v.policy == variant_registry.SAC_ROBOT for v in variants_of(cfg))
    agents = len(p.trainings) * (1 + sac * robots)
    heldout = derive(cfg, {"collect.episodes": p.heldout_episodes})
    return points * (agents * train_rl.disk_needed(cfg) +
                     robots * (collect.disk_needed(cfg) + collect.disk_needed(heldout)))


def plan(cfg) -> int:
    """`decoup pipeline --check`: the cells, and each step, whether it is up to date or would run; nothing is run."""
    return run(cfg, dry=True)


def record(cfg, steps: list[Step], root: Path) -> Path:
    """<outputs_dir>/pipeline/experiments/<name>.json: each cell of the experiment and the result that fills it
    (`decoup report experiment=<name>` reports these)."""
    path = root / "pipeline" / "experiments" / f"{cfg.experiment_name}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    write_json_atomic(path, dict(experiment=cfg.experiment_name, cells=[
        dict(step=s.name, **s.cell, result=s.artifact if s.state == "done" else None) for s in steps if s.cell]))
    return path


def run(cfg, dry: bool = False) -> int:
    check(cfg)
    p = Pipeline(cfg, dry)
    steps = graph(cfg, p.console)
    cells = [s for s in steps if s.cell]
    pl = cfg.pipeline
    shape = [f"{len(pl.variants)} variants", f"{len(columns(cfg))} columns", f"{len(pl.trainings)} trainings",
             *([f"{len(pl.robots)} robots"] if pl.robots else []),
             *([f"{len(grid_points(cfg))} grid points"] if pl.grid else [])]
    p.say(f"experiment {cfg.experiment_name}: {len(cells)} cells ({' x '.join(shape)}, less what does not apply), "
          f"{len(steps)} steps, {p.slots} slots{' (SLURM jobs)' * (pl.launcher == 'slurm')}")
    try:
        p.run(steps)
    finally:
        if not dry:
            record(cfg, steps, p.store.root)
    if dry:
        Console().print(f"pipeline: {len(p.ran)} steps to run, {len(p.skipped)} up to date (nothing was run)")
        return 0
    if cfg.pipeline.report:
        importlib.import_module("decoup.stages.report").run(cfg)
    Console().print(f"pipeline: {len(p.ran)} steps run, {len(p.skipped)} up to date")
    return 0


if __name__ == "__main__":  # one step in a worker process or a SLURM job: `python -m decoup.stages.pipeline JOB`
    from decoup.cli.guard import guarded

    payload = json.loads(Path(sys.argv[1]).read_text())
    sys.exit(guarded(payload["name"], lambda: execute(payload) and 0))
