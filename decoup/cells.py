"""What makes a result's cell: the settings of an evaluation, of the skill behind it and of its vision artifact
that differ from their recipe's values. Two results pool (as trainings of one cell, or as a newer measurement of
it) only where all of these agree; one with any of them is an experiment, never a Table I cell. `decoup eval`
records the cell it measured (`cell_key`) under the defaults of its day; the report reads it back."""

from __future__ import annotations

import functools

from decoup import config
from decoup.artifacts import DATASET, IL_POLICY, POLICY, VISION, ArtifactStore
from decoup.sim.catalog import CABINET_SETS
from decoup.variants import (
    IL_VARIANTS,
    ON_ROBOT,
    SAC_ROBOT,
    TRACKED,
    TRUE_STATE_SKILL,
    VARIANTS,
    VISION_VARIANTS,
    identify,
    training_of,
)


# The configuration a trained artifact's training read: the sections of train-rl (SAC-robot's with the controller,
# which moves its demonstrations) and of train-il. Every key of them off its recipe's value makes another skill: its
# results are an experiment, shown beside the recipe's trainings, never pooled with them. The exceptions leave the
# skill as it is or are columns of their own (tests/test_report.py checks that every key is one or the other).
def training_sections(kind: str) -> tuple[str, ...]:
    """kind: "skill", "sac-robot" or IL_POLICY."""
    from decoup.stages.train_rl import ROBOT_TRAINING_KEYS, TRAINING_KEYS

    return {"skill": TRAINING_KEYS, "sac-robot": ROBOT_TRAINING_KEYS, IL_POLICY: ("seed", "il")}[kind]


TRAINING_NEUTRAL = {
    "seed": "the training seed: trainings of one recipe are pooled over it",
    "device": "where the same computation runs",
    "cabinets.split": "a skill trains on the train split only (train-rl refuses others)",
    "cabinets.split_id": "a column of its own", "cabinets.train_size": "a column of its own",
    "robot.camera": "training renders nothing", "robot.locked_joints": "read by evaluations only",
    "sim.render_backend": "training renders nothing",
    "rl.agent": "the variant: the floating gripper's skill or SAC-robot on robot.name (a column)",
    "rl.eval_every": "progress evaluations", "rl.eval_episodes": "progress evaluations",
    "rl.checkpoint_every": "how a run is saved", "rl.checkpoint_buffer": "how a run is saved",
    "rl.buffer_memmap": "where the replay buffer lives, not what it holds",
    "il.dataset": "an artifact id: its cabinets are the columns", "il.checkpoint_every": "how a run is saved",
}


def frozen(v):
    """A setting's value as part of a group key: lists (nested too) as tuples."""
    return tuple(frozen(x) for x in v) if isinstance(v, list | tuple) else v


def leaves(node: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in node.items():
        key = f"{prefix}{k}"
        out.update(leaves(v, f"{key}.") if isinstance(v, dict) else {key: v})
    return out


def training_off(cfg: dict, default: dict, sections) -> tuple[tuple[str, object], ...]:
    """The keys of a training configuration's `sections` whose value differs from the recipe's `default`, less the
    neutral ones; a key the artifact predates takes its PREDATES value, else the default's."""
    want = leaves({s: default[s] for s in sections if s in default})
    got = leaves({s: cfg[s] for s in sections if s in cfg})
    return tuple((f"skill {k}", frozen(v)) for k, d in want.items()
                 if (v := got.get(k, PREDATES.get(k, d))) != d and not training_neutral(k))


def training_neutral(key: str) -> bool:
    return any(key == n or key.startswith(f"{n}.") for n in TRAINING_NEUTRAL)


def _parent(art, kind: str):
    """An artifact's parent of `kind`, from the outputs folder the artifact itself is in (which may be another than
    the one of the stage asking: a policy or vision artifact given by path)."""
    return ArtifactStore(art.path.parent.parent).resolve(kind, art.manifest["parents"][kind], verify=False)


# Memoized: many results share one skill and one vision artifact, and an artifact never changes once published.
@functools.lru_cache(maxsize=4096)
def vision_settings(store: ArtifactStore, ref: str) -> tuple[tuple[str, object], ...]:
    """What makes a vision artifact another estimator: its vision settings and those of the collection it learnt
    from, off their recipe's values (artifact ids and process counts aside). `ref`: an id in `store` or a path."""
    art = store.resolve(VISION, ref, verify=False)
    data = _parent(art, DATASET).manifest["config"]
    out = []
    for cfg, section, neutral in ((art.manifest["config"], "vision", ("dataset", "heldout_dataset")),
                                  (data, "collect", ("workers", "episodes_per_shard"))):
        default = defaults(preset=str(cfg.get("preset_name", "")) or None)[section]
        out += [(f"vision {section}.{k}", frozen(v))
                for k, d in default.items() if k not in neutral and (v := cfg.get(section, {}).get(k, d)) != d]
    return tuple(out)


@functools.lru_cache(maxsize=4096)
def trained(store: ArtifactStore, kind: str, ref: str) -> tuple[int, str, int, int, tuple]:
    """(training seed, recipe, train_size, split_id, training settings off their recipe's) of a skill artifact; an
    il-policy's cabinets are its dataset's."""
    art = store.resolve(kind, ref, verify=False)
    cfg = art.manifest["config"]
    cabinets = cfg["cabinets"]
    recipe = str(cfg.get("preset_name", ""))
    if kind == IL_POLICY:
        cabinets = _parent(art, DATASET).manifest["config"]["cabinets"]
        sections, robot, sac_robot = training_sections(IL_POLICY), None, False
    else:
        sac_robot = art.manifest.get("agent", "floating_gripper") != "floating_gripper"
        sections = training_sections("sac-robot" if sac_robot else "skill")
        robot = cfg.get("robot", {}).get("name") if sac_robot else None
    default = defaults(robot, preset=recipe or None)
    if sac_robot:  # the variant's own training settings are its recipe (sac-robot: no demonstrations)
        default = with_settings(default, dict(sac_robot_variant(cfg).training))
    off = training_off(cfg, default, sections)
    return int(cfg["seed"]), recipe, int(cabinets["train_size"]), int(cabinets["split_id"]), off


def sac_robot_variant(policy_cfg: dict):
    """Which SAC-robot variant a SAC-robot policy is, by the configuration it trained with."""
    return identify("robot", "truth", SAC_ROBOT, training=training_of(policy_cfg.get("rl", {})))


@functools.lru_cache(maxsize=4096)
def policy_variant(store: ArtifactStore, ref: str) -> str | None:
    """The SAC-robot variant of a policy artifact (None: a skill, or not in `store`): what a result recorded before
    the two SAC-robot variants were told apart is."""
    try:
        art = store.resolve(POLICY, ref, verify=False)
    except Exception:  # noqa: BLE001 - a policy elsewhere (given by path): keep the record's name
        return None
    if art.manifest.get("agent", "floating_gripper") == "floating_gripper":
        return None
    return sac_robot_variant(art.manifest["config"]).name


def with_settings(cfg: dict, settings: dict) -> dict:
    """A copy of a nested configuration with dotted keys set."""
    import copy

    out = copy.deepcopy(cfg)
    for key, value in settings.items():
        node = out
        *head, last = key.split(".")
        for part in head:
            node = node.setdefault(part, {})
        node[last] = value
    return out


# Evaluation settings that define an experiment when off their default, and the variants that read them. Every key
# of the sections an evaluation reads is here or in NEUTRAL (tests/test_report.py checks it).
SEEING = VISION_VARIANTS + IL_VARIANTS  # the variants that act on the robot's point clouds
SETTINGS = {"cabinets.scale": VARIANTS, "cabinets.ids": VARIANTS, "cabinets.randomize_scale": VARIANTS,
            "sim.backend": VARIANTS, "sim.max_episode_steps": VARIANTS, "sim.open_extent": VARIANTS,
            "controller.lookahead_k": TRACKED, "controller.lookahead_every": TRACKED,
            "controller.omega1": TRACKED, "controller.omega2": TRACKED,
            "controller.track": TRACKED, "robot.reference_drive": TRACKED, "robot.base": TRACKED,
            "robot.arm_vel_limit": ON_ROBOT, "robot.base_vel_limit": ON_ROBOT,
            "robot.model": ON_ROBOT, **{f"robot.camera.{k}": SEEING for k in
                                        ("width", "height", "fov_deg", "shader", "position", "draw_robot")},
            "eval.open_margin": VISION_VARIANTS, "eval.handle_offset": TRUE_STATE_SKILL,
            "eval.handle_noise": TRUE_STATE_SKILL}
# Keys a result records as its own columns (variant, skill, seeds, controller, robot, locked joints, cabinets,
# split) or that leave its episodes as they are (process counts, recordings, the reward's scale): never an
# experiment.
NEUTRAL = ("eval.agent", "eval.state", "eval.policy", "eval.vision", "eval.il_policy", "eval.workers",
           "eval.record", "eval.seeds", "eval.episodes", "controller.kind", "robot.name",
           "robot.locked_joints", "cabinets.source", "cabinets.catalog", "cabinets.root", "cabinets.split",
           "cabinets.split_id", "cabinets.train_size", "cabinets.n", "cabinets.family_seed", "sim.render_backend",
           "sim.num_envs", "sim.reward_mode")


def reading(key: str) -> tuple[str, ...]:
    """The variants an evaluation setting (a dotted key, or one inside a section of SETTINGS) matters to."""
    return next((v for k, v in SETTINGS.items() if key == k or key.startswith(f"{k}.")), ())


@functools.lru_cache(maxsize=8)
def defaults(robot: str | None = None, preset: str | None = None) -> dict:
    """The default configuration; with a robot, that robot's (its file sets its own limits and base); with a preset,
    that recipe's."""
    return config.to_dict(config.load([f"robot={robot}"] * bool(robot) + [f"preset={preset}"] * bool(preset)))


def lookup(cfg: dict, key: str, default=None):
    node = cfg
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            return default
        node = node[part]
    return node


def cabinet_set(cfg: dict) -> str:
    """Which cabinets an evaluation ran on: the procedural catalog's name, or the source (libero, mjcf, partnet)."""
    c = cfg.get("cabinets", {})
    source = c.get("source", "procedural")
    return c.get("catalog", "default") if source == "procedural" else source


# What a setting was in artifacts made before its key existed (their configurations lack it): the robot was drawn
# with its meshes, the look-ahead ran every step, BCQ learnt from the unshifted reward and acted on the best of its
# 10 target samples. A key missing from this table took its default's value before it existed.
PREDATES = {"robot.camera.draw_robot": "visual", "controller.lookahead_every": 1, "il.reward_shift": 0.0,
            "il.act_samples": 10, "il.encoder": "pointnet"}


def settings_off(cfg: dict, variant: str) -> tuple[tuple[str, object], ...]:
    """The evaluation settings of `cfg` that `variant` reads and that differ from the defaults (of its robot)."""
    from decoup.sim import robots

    robot = lookup(cfg, "robot.name")
    default = defaults(robot if robot in robots.names() else None)
    out = []
    if cabinet_set(cfg) not in CABINET_SETS:  # e.g. a generated family or a user's MJCF files: an experiment
        c = cfg.get("cabinets", {})
        out.append(("cabinets.source" if c.get("source", "procedural") != "procedural" else "cabinets.catalog",
                    cabinet_set(cfg)))
    for key, variants in SETTINGS.items():
        want = lookup(default, key)
        value = lookup(cfg, key, PREDATES.get(key, want))
        if variant not in variants or value == want:
            continue
        # A section (robot.model) counts by its keys; values are part of a group key: hashable.
        pairs = [(f"{key}.{k}", lookup(value, k, PREDATES.get(f"{key}.{k}", lookup(want, k))))
                 for k in {**leaves(want), **leaves(value)}] \
            if isinstance(want, dict) else [(key, value)]
        out += [(k, frozen(v)) for k, v in pairs if v != lookup(default, k)]
    return tuple(out)


def cell_key(cfg: dict, store: ArtifactStore, variant: str, parents: dict, refs: dict | None = None) -> dict:
    """The cell an evaluation measures, judged by the defaults of the decoup that ran it: its variant, cabinets,
    split and robot; the skill (or IL policy) with its training seed, recipe, training cabinets and training settings
    off that recipe; the vision artifact with the robot whose clouds it learnt from and its settings; and the
    evaluation's own settings off their defaults. `decoup eval` records it; the report groups by it. `parents`: the
    artifact ids by kind; `refs`: where to find them when not in `store` (paths), by kind."""
    refs = parents | (refs or {})
    skill = parents.get(IL_POLICY) or parents.get(POLICY)
    key = dict(variant=variant, cabinets=cabinet_set(cfg), split=cfg["cabinets"]["split"],
               robot=cfg["robot"]["name"], skill=skill or "oracle", settings=settings_off(cfg, variant))
    if skill:
        kind = IL_POLICY if IL_POLICY in parents else POLICY
        seed, recipe, train_size, split_id, off = trained(store, kind, refs[kind])
        key.update(seed=seed, recipe=recipe, train_size=train_size, split_id=split_id, skill_settings=off)
    if VISION in parents:
        key.update(vision=parents[VISION], vision_robot=_trained_robot(store, refs[VISION]),
                   vision_settings=vision_settings(store, refs[VISION]))
    return key


@functools.lru_cache(maxsize=4096)
def _trained_robot(store: ArtifactStore, ref: str) -> str:
    """The robot whose point clouds trained a vision artifact's ensembles (its dataset's robot.name)."""
    return _parent(store.resolve(VISION, ref, verify=False), DATASET).manifest["config"]["robot"]["name"]
