"""The configuration: a typed schema (unknown keys and wrong types fail), composed by hydra from conf/.

`load(overrides)` is the only entry point the CLI uses. Every failure is a `UserError` naming the key, raised
before any stage does work.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from omegaconf import DictConfig, ListConfig, OmegaConf

from decoup import paths, seeds
from decoup.errors import UserError
from decoup.sources import SOURCES
from decoup.variants import VARIANTS


def option(default=None, help: str = "", *, factory=None):
    """A configuration key with its one description: `--help` of the command that has a flag for it shows it."""
    if factory is not None:
        return field(default_factory=factory, metadata={"help": help})
    return field(default=default, metadata={"help": help})


PRESET_HELP = "smoke (seconds, tests) | quick (ours, the default) | paper (the paper's recipe and budgets)"


def describe(key: str) -> str:
    """The description of a dotted key (`option(help=...)`)."""
    import dataclasses

    if key == "preset":
        return PRESET_HELP
    node = Config
    *path, name = key.split(".")
    for part in path:
        node = next(f for f in dataclasses.fields(node) if f.name == part).default_factory
    return next(f for f in dataclasses.fields(node) if f.name == name).metadata.get("help", "")


@dataclass
class CabinetsConfig:
    source: str = option("procedural", "procedural (the embedded default) | libero (LIBERO's cabinets, the [libero] "
                                       "extra) | mjcf, urdf (MJCF or URDF files under cabinets.root) | partnet")
    catalog: str = "default"  # committed catalog decoup/data/cabinets/<catalog>.json (procedural source)
    root: str | None = option(None, "mjcf, urdf: a file or a folder of them; partnet: the folder holding "
                                    "dataset/<id>/mobility.urdf")
    scale: float | None = option(None, "scale of third-party cabinets (default: libero 2.5, mjcf and urdf 1.0, "
                                       "partnet its own)")
    randomize_scale: list[float] = option(None, "procedural cabinets' bodies stretched per episode along "
                                          "depth, width and height by factors drawn from [lo, hi] (handles keep "
                                          "their size); [1, 1]: off",
                                          factory=lambda: [1.0, 1.0])
    split: str = option("train", "cabinet split: train | val (tuning) | test (reporting only) | all")
    split_id: int = option(0, "0: the fixed split; 1-3: the paper's random splits (Table II)")
    train_size: int = option(15, "training cabinets used: 5 | 10 | 15")
    ids: list[str] = field(default_factory=list)  # explicit cabinet ids; overrides split when set
    n: int = 25  # size of a generated family (decoup cabinets list/preview with source=procedural)
    family_seed: int = 0  # seed of a generated family; catalog=generated uses n and family_seed


@dataclass
class CameraConfig:
    width: int = 64
    height: int = 64
    fov_deg: float = 60.0
    shader: str = "minimal"  # minimal | default | rt (rt is slow on CPU)
    # Where the three body cameras stand on the robot's camera mount (x forward, y left, z up, metres): behind the
    # base's centre, 1.5 m up. A robot whose head stands in their view moves them in its own file.
    position: list[float] = field(default_factory=lambda: [-0.1, 0.0, 1.5])
    # How every camera draws the robot (and the floating gripper): with its collision geometry, or its visual
    # meshes. Its points are masked out of the cloud, so only its silhouette (what it hides) matters; the visual
    # meshes are hundreds of thousands of triangles that a CPU rasterizer draws at 6x the cost of the whole rest of
    # the step (BENCHMARKS.md "Simulation speed"). `visual` for pictures that show the robot as it looks.
    draw_robot: str = "collision"


@dataclass
class RobotModelConfig:
    """A robot as data: its URDF and what the code needs to know of it. Each robot's values live in
    conf/robot/<name>.yaml (`decoup robots list`); decoup/sim/robots.py reads them, and nothing else names a joint."""

    urdf: str = ""  # a URDF under mani_skill's assets (e.g. robots/fetch/fetch.urdf), or an absolute path
    graft: dict[str, str] = field(default_factory=dict)  # another arm on the body, the hand on its flange (robots.py)
    package_dirs: list[str] = field(default_factory=list)  # folders holding ROS packages (package:// meshes)
    base_joints: list[str] = field(default_factory=list)  # x, y, yaw, lift: the QP's base group
    arm_joints: list[str] = field(default_factory=list)  # the QP's arm group
    finger_joints: list[str] = field(default_factory=list)  # two prismatic fingers
    finger_links: list[str] = field(default_factory=list)
    # Each finger's pad line (two points, its link frame): where the task looks for the handle between the fingers.
    finger_pads: list[list[float]] = field(default_factory=list)
    finger_range: list[float] = field(default_factory=list)  # finger joint positions where the skill's are 0, 0.04
    held_joints: dict[str, float] = field(default_factory=dict)  # joints outside the QP, held at a position
    hand_link: str = ""
    # The skill's hand frame (the floating gripper's panda_hand) in hand_link's frame: x, y, z, qw, qx, qy, qz.
    hand_offset: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    camera_mount: str = ""  # the link the body cameras stand on (moves with the base, not the lift)
    rest: dict[str, float] = field(default_factory=dict)  # lift and arm positions with the hand at the skill's start


@dataclass
class RobotConfig:
    name: str = "mobile_panda"
    arm_vel_limit: float = 3.141592653589793  # rad/s, the paper's joint velocity limit
    # x, y (m/s), yaw (rad/s), lift (m/s)
    base_vel_limit: list[float] = field(default_factory=lambda: [1.0, 1.0, 1.5, 0.5])
    camera: CameraConfig = field(default_factory=CameraConfig)
    locked_joints: list[str] = field(default_factory=list)  # QP joints (the robot file's names) held at zero velocity
    # The floating world the robot follows: its virtual joints' velocity drive (damping, force limit); empty = the
    # drive the skill trained with (rl.floating_drive).
    reference_drive: list[float] = field(default_factory=list)
    # holonomic: the base slides in any direction and turns (the paper's mobile Panda) | diff_drive: it moves along
    # its heading and turns, like a base on two wheels (a hard constraint in the whole-body QP)
    base: str = "holonomic"
    model: RobotModelConfig = field(default_factory=RobotModelConfig)


@dataclass
class ControllerConfig:
    """How the robot follows the floating gripper, wherever it does (eval, collect, SAC-robot's demonstrations):
    read by `decoup/rollout.py` only."""

    kind: str = option("qp", "qp (the paper) | qp_uniform | ik")
    lookahead_k: int = 10  # steps the skill is rolled ahead to decide the joint weighting
    # Roll ahead every n-th step and keep its answer (z) in between: the roll-out is k floating steps, most of a
    # robot step's cost. 1 = every step (the paper, preset=paper). 5 chosen on val: robot-s 33 / 36 either way, 3.9x
    # faster robot steps (BENCHMARKS.md, "The robot following the skill").
    lookahead_every: int = 5
    omega1: float = 20.0  # the weight of the joints that should not move (the base when the arm alone reaches)
    omega2: float = 0.1  # the weight of the joints that should
    # The hand pose the robot tracks each step: commanded (where the skill's step drives the floating hand) or
    # reached (where it got to: the paper's x_h,t+dt read literally). They differ where the floating hand presses
    # on something; tracking the reached pose loses that push (decoup/control/sync.py; BENCHMARKS.md, "Defaults
    # checked on val").
    track: str = "commanded"


@dataclass
class SimConfig:
    backend: str = "physx_cpu"  # physx_cpu | physx_cuda
    render_backend: str = "auto"  # auto (GPU if one, else lavapipe) | cpu | gpu
    num_envs: int = 1
    max_episode_steps: int = 200
    reward_mode: str = "normalized_dense"  # dense | normalized_dense | sparse
    open_extent: float = 0.9  # success: target joint at >= 90% of its travel, drawer static


@dataclass
class PreviewConfig:
    cols: int = 5
    size: int = 192  # pixels per tile
    shader: str = "default"


@dataclass
class OracleConfig:
    episodes_per_cabinet: int = 4


@dataclass
class RLConfig:
    """SAC on the floating gripper (agent=<the robot's name>: the SAC-robot baseline on that robot)."""

    agent: str = option("floating_gripper",
                        "floating_gripper (the paper's skill) | the robot's name, e.g. mobile_panda (SAC-robot)")
    total_steps: int = option(60_000, "env steps to train for")
    warmup_steps: int = 5_000  # uniformly random actions before learning starts
    frames_per_batch: int = 100  # env steps collected between update phases
    utd: float = 0.5  # gradient updates per env step
    batch_size: int = 256
    buffer_size: int = 1_000_000
    buffer_memmap: bool = False  # keep the replay buffer in memory-mapped files (large buffers)
    checkpoint_buffer: bool = True  # save the replay buffer with each checkpoint (exact resume)
    hidden: list[int] = field(default_factory=lambda: [256, 256, 256])
    lr: float = 3e-4
    gamma: float = 0.97
    tau: float = 0.005
    alpha_init: float = 0.2
    # added to the normalized dense reward: <= 0, so success ending an episode is never worse
    reward_shift: float = -1.0
    # Beyond the paper: scripted-oracle episodes kept in a second buffer; each batch draws demo_ratio from it
    # (RLPD's symmetric sampling). Their env steps count toward total_steps. 0 = the paper's pure SAC. For
    # SAC-robot (rl.agent=<robot>) the robot performs the oracle through the whole-body QP (decoup/rl/demos.py).
    demo_episodes: int = 100
    demo_ratio: float = 0.5
    critic_layer_norm: bool = True  # LayerNorm in the Q networks (RLPD: curbs over-estimation off the data)
    relative_features: bool = True  # append handle-to-finger vectors to the networks' input (decoup/rl/features.py)
    # Beyond the paper: noise on the handle positions the skill observes while it trains (and in its
    # demonstrations), m: an offset drawn per episode and fresh jitter per step, so that the skill expects the
    # errors of the vision estimate (decoup/rl/torchrl_env.py). Its evaluations see the true state. 0 = off.
    handle_offset_noise: float = 0.0
    handle_jitter_noise: float = 0.0
    # Beyond the paper: Gaussian noise (std, normalized action units) on the floating gripper's virtual-joint
    # commands while it trains, so that the skill copes with a hand a few mm from where it sent it, as the robot
    # following it will put it (decoup/rl/torchrl_env.py). Its evaluations run clean. 0 = off.
    execution_noise: float = 0.0
    # The floating gripper's virtual-joint velocity drive while the skill trains (damping N s/m, force limit N).
    # Stiff, like the arm-held hand it stands for: under a soft one ([1e3, 200]) the closing fingers push the hand a
    # few mm, which an arm-held hand does not allow.
    floating_drive: list[float] = field(default_factory=lambda: [1e4, 2000.0])
    workers: int = 1  # CPU simulation processes (on 2 cores one is faster: see BENCHMARKS.md)
    eval_every: int = 10_000
    eval_episodes: int = 10
    checkpoint_every: int = 5_000


@dataclass
class EvalConfig:
    """`decoup eval`: a skill (policy artifact or the oracle) on the floating gripper (ee) or the robot."""

    agent: str = option("robot", "ee (the floating gripper) | robot (the robot, robot=<name>, tracking it)")
    state: str = option("truth", "truth (ground-truth object state) | vision (s_o from the PointNet ensembles)")
    policy: str = option("latest", "policy artifact: run id, path, latest; or oracle")
    vision: str = option("latest", "vision artifact for --state vision: run id, path, latest")
    # state=vision: the estimated travel is raised to at least the estimated opening plus this (m). The travel is
    # hidden while the drawer is closed (the ensemble guesses near the training drawers' travel), and a skill that
    # thinks the drawer fully open stops pulling; the joint limit stops it instead. Chosen on val (BENCHMARKS.md).
    open_margin: float = 0.1
    # Ablations of how exactly the skill needs the handle (no vision): it is given the true state with the handle
    # position moved by a constant offset (m, world frame, [] = none) and/or fresh Gaussian noise per step and axis
    # (std, m). Results off these defaults are experiments in the report, never Table I.
    handle_offset: list[float] = field(default_factory=list)
    handle_noise: float = 0.0
    # an il-policy artifact (run id, path, latest): BC-robot / BCQ-robot drive the robot; policy unused
    il_policy: str = option("", "il-policy artifact (BC-robot / BCQ-robot): run id, path, latest")
    workers: int = option(2, "processes (seeded episodes: same records for any count)")
    record: int = option(0, "record the first N episodes as rerun .rrd + MCAP")
    seeds: list[int] = field(default_factory=lambda: [0])
    episodes: int = option(10, "episodes per seed")


@dataclass
class CollectConfig:
    """`decoup collect`: the robot follows the floating gripper; frames of point cloud + object state to MCAP."""

    skill: str = option("oracle", "oracle | a policy artifact (run id, path, latest)")
    noise: float = 0.1  # std of Gaussian exploration noise on the skill's normalized actions
    episodes: int = option(60, "episodes to record")
    episodes_per_shard: int = 5
    max_steps: int = 200  # frames per episode at most
    workers: int = option(2, "processes, one shard at a time each")
    demos: bool = option(False, "true: also record the robot's actions, rewards and dones (for train-il)")


@dataclass
class VisionConfig:
    """`decoup train-vision`: static and dynamic PointNet ensembles (and a handle ensemble on a crop)."""

    dataset: str = option("latest", "dataset artifact to train on (run id, path, latest)")
    # optional held-out dataset for the metrics (collected with --split val, or test to report)
    heldout_dataset: str = option("", "held-out dataset artifact for the metrics (val cabinets)")
    members: int = option(3, "PointNets per ensemble")
    # 8 rather than 15: the same held-out handle error and opening error within the members' spread at half the cost
    # (BENCHMARKS.md "Vision", the training budget, chosen on val)
    epochs: int = option(8, "training epochs per member (early stopping on validation loss)")
    batch_size: int = 64
    lr: float = 1e-3
    val_fraction: float = 0.2  # of episodes
    patience: int = 5
    # Per-point layer widths; 128 rather than 256 last: less inference time, the per-step cost in the loop
    # (benchmarks/vision.py).
    width: list[int] = field(default_factory=lambda: [64, 128, 128])
    # Points the static and dynamic ensembles see: a fresh random subset of the 1200 for every training batch
    # (augments the few training episodes), every k-th point at inference (half the per-step cost of all 1200).
    # 0 = all. The handle ensemble sees its crop of the full cloud.
    train_points: int = 600
    # Beyond the paper: a third ensemble sees only the cloud's N points nearest its anchor and predicts the handle
    # pose, replacing the dynamic ensemble's: local geometry generalizes to unseen handles, where the whole-cloud
    # network learns the training cabinets (held-out errors on val in BENCHMARKS.md, "Vision"). 0 = no handle
    # ensemble (the paper's two).
    handle_points: int = 128


@dataclass
class ILConfig:
    """`decoup train-il`: BC-robot and BCQ-robot, the robot's 13-D action from point cloud + proprioception."""

    algo: str = option("bc", "bc (behaviour cloning) | bcq (batch-constrained Q-learning)")
    dataset: str = option("latest", "demonstration dataset artifact (collect.demos=true): run id, path, latest")
    steps: int = option(2_000, "gradient steps")
    batch_size: int = 64
    lr: float = 3e-4
    hidden: list[int] = field(default_factory=lambda: [256, 256])  # MLP heads (policy, VAE, perturbation, Q)
    width: list[int] = field(default_factory=lambda: [64, 128, 256])  # PointNet per-point layers
    feature_dim: int = 128  # point-cloud feature size
    encoder: str = option("pointnet", "pointnet (PointNet + MLP) | pointnet_transformer (the paper's baselines': a "
                                      "token per part of the cloud, two Transformer layers)")
    points: int = 600  # of the 1200-point cloud: a random subset per training sample, every k-th point when acting
    gamma: float = 0.97  # bcq: discount
    tau: float = 0.005  # bcq: polyak rate of the target networks
    phi: float = 0.05  # bcq: the perturbation network's largest change to a generated action
    lmbda: float = 0.75  # bcq: weight of min over max of the twin target Qs
    samples: int = 10  # bcq: actions drawn from the VAE per next state for the critic's target
    act_samples: int = 100  # bcq: actions drawn per state when acting (the original's 100)
    reward_shift: float = -1.0  # bcq: added to every reward, as rl.reward_shift for SAC (finishing must pay)
    checkpoint_every: int = 500


@dataclass
class CabinetSetConfig:
    """A column of an experiment: the cabinets an evaluation runs on, and its episodes."""

    split: str = "test"
    cabinets: dict[str, Any] = field(default_factory=dict)  # further cabinets.* settings, e.g. {catalog: ood}
    episodes: int = 0  # per eval seed; 0: eval.episodes
    seeds: list[int] = field(default_factory=list)  # eval seeds; empty: eval.seeds


def _cabinet_sets() -> dict:
    return dict(train=CabinetSetConfig(split="train"), val=CabinetSetConfig(split="val"),
                test=CabinetSetConfig(), ood=CabinetSetConfig(cabinets=dict(catalog="ood")),
                # LIBERO's cabinets where the [libero] extra is installed; skipped with a note otherwise
                libero=CabinetSetConfig(cabinets=dict(source="libero")))


@dataclass
class SlurmConfig:
    """pipeline.launcher=slurm: the sbatch settings of every step's job (submitit's SlurmExecutor); a job asks for
    as many CPUs as the step runs processes."""

    partition: str = ""  # empty: the cluster's default
    time: int = 600  # minutes a job may run (a training longer than that resumes in the next pipeline run)
    mem: str = "16GB"
    account: str = ""
    qos: str = ""
    setup: list[str] = field(default_factory=list)  # shell lines before the step, e.g. ["source .venv/bin/activate"]


@dataclass
class PipelineConfig:
    """`decoup pipeline`: an experiment's cells (variants x columns x trainings [x robots]), each step skipped when
    it is up to date. The experiment files (conf/experiment/) set these keys."""

    variants: list[str] = field(default_factory=lambda: ["ee-s", "robot-s", "ee-v", "robot-v", "sac-robot+demos"])
    columns: list[str] = option(factory=lambda: ["train", "test", "ood", "libero"],
                                help="the cabinet sets each variant is evaluated on (names in pipeline.sets)")
    sets: dict[str, CabinetSetConfig] = field(default_factory=_cabinet_sets)
    trainings: list[int] = option(factory=lambda: [0], help="training seeds of the skill and of SAC-robot")
    il_trainings: list[int] = field(default_factory=lambda: [0])  # training seeds of BC-robot and BCQ-robot
    # The robots the on-robot variants run on (empty: robot.name), each by its file conf/robot/<name>.yaml; the skill
    # trains once, SAC-robot and the vision ensembles once per robot.
    robots: list[str] = field(default_factory=list)
    # Settings each given a copy of the whole experiment, one per combination of values (trainings included), e.g.
    # {cabinets.train_size: [5, 10, 15]} (Fig. 5) or {cabinets.split_id: [1, 2, 3]} (Table II).
    grid: dict[str, Any] = field(default_factory=dict)
    heldout_episodes: int = 10  # episodes collected on the val cabinets for the vision metrics (0: none)
    workers: int = option(0, "steps run at once, each counted by its own processes (0: one per CPU core)")
    launcher: str = option("local", "local (processes on this machine) | slurm (each step a job, submitit)")
    slurm: SlurmConfig = field(default_factory=SlurmConfig)
    report: bool = True  # end with `decoup report` (a sweep writes one report after its last job)


@dataclass
class Config:
    preset_name: str = "quick"
    experiment_name: str = "default"  # conf/experiment/<name>.yaml: what `decoup pipeline` runs
    outputs_dir: str = option("outputs", "where artifacts are written (default outputs/)")
    seed: int = option(0, "random seed")
    device: str = option("auto", "auto | cpu | cuda")
    cabinets: CabinetsConfig = field(default_factory=CabinetsConfig)
    robot: RobotConfig = field(default_factory=RobotConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    preview: PreviewConfig = field(default_factory=PreviewConfig)
    oracle: OracleConfig = field(default_factory=OracleConfig)
    rl: RLConfig = field(default_factory=RLConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    collect: CollectConfig = field(default_factory=CollectConfig)
    vision: VisionConfig = field(default_factory=VisionConfig)
    il: ILConfig = field(default_factory=ILConfig)
    pipeline: PipelineConfig = field(default_factory=PipelineConfig)
    resume: bool = option(False, "true: continue a killed run of this configuration (its checkpoints, or its "
                                 "finished shards)")


CHOICES = {
    "cabinets.source": tuple(SOURCES),
    "cabinets.split": ("train", "val", "test", "all"),
    "cabinets.split_id": (0, 1, 2, 3),
    "cabinets.train_size": (5, 10, 15),
    "robot.camera.shader": ("minimal", "default", "rt"),
    "robot.camera.draw_robot": ("collision", "visual"),
    "preview.shader": ("minimal", "default", "rt"),
    "sim.backend": ("physx_cpu", "physx_cuda"),
    "sim.render_backend": ("auto", "cpu", "gpu"),
    "sim.reward_mode": ("dense", "normalized_dense", "sparse"),
    "device": ("auto", "cpu", "cuda"),
    "eval.agent": ("ee", "robot"),
    "eval.state": ("truth", "vision"),
    "robot.base": ("holonomic", "diff_drive"),
    "controller.kind": ("qp", "qp_uniform", "ik"),
    "controller.track": ("commanded", "reached"),
    "il.algo": ("bc", "bcq"),
    "il.encoder": ("pointnet", "pointnet_transformer"),
}
@dataclass(frozen=True)
class Range:
    """The values a numeric key (or each number of a list key) may take: bounds, open or closed; integers; a list's
    length, non-empty, distinct values; None allowed (`optional`)."""

    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    length: int | None = None
    nonempty: bool = False
    distinct: bool = False
    optional: bool = False

    def number_ok(self, v) -> bool:
        return (self.lo is None or (v > self.lo if self.lo_open else v >= self.lo)) and \
            (self.hi is None or (v < self.hi if self.hi_open else v <= self.hi))

    def ok(self, value) -> bool:
        if value is None:
            return self.optional
        if isinstance(value, list | tuple):
            return (self.length is None or len(value) == self.length) and (value or not self.nonempty) and \
                (not self.distinct or len(set(value)) == len(value)) and all(self.number_ok(v) for v in value)
        return self.number_ok(value)

    def describe(self) -> str:
        lo = "" if self.lo is None else f"{'>' if self.lo_open else '>='} {self.lo:g}"
        hi = "" if self.hi is None else f"{'<' if self.hi_open else '<='} {self.hi:g}"
        bounds = " and ".join(filter(None, (lo, hi))) or "any number"
        if self.length is None and not self.nonempty and not self.distinct:
            return f"a value {bounds}"
        what = ", ".join(filter(None, (f"{self.length} numbers" if self.length else "a non-empty list" *
                                       self.nonempty or "a list", "distinct" * self.distinct)))
        return f"{what}, each {bounds}"


COUNT = Range(1)  # a positive integer (the schema types it int)
NONNEG = Range(0)  # >= 0: a count that may be none, a noise, a margin
POSITIVE = Range(0, lo_open=True)
FRACTION = Range(0, 1, lo_open=True, hi_open=True)  # in (0, 1)
SEEDS = Range(0, seeds.MAX_SEED, nonempty=True, distinct=True)
WIDTHS = Range(1, nonempty=True)  # layer widths
EPISODES = Range(1, seeds.EPISODES_PER_SEED)
ANY = Range()
# Every numeric key of the schema and the values that do not break a run (tests/test_config.py holds every key to
# one). Rules across keys are in `validate`.
RANGES = {
    "seed": Range(0, seeds.MAX_SEED), "cabinets.scale": Range(0.05, 20, optional=True),
    "cabinets.randomize_scale": Range(0.5, 2.0, length=2), "cabinets.split_id": Range(0, 3),
    "cabinets.train_size": COUNT, "cabinets.n": COUNT, "cabinets.family_seed": Range(0, seeds.MAX_SEED),
    "robot.arm_vel_limit": POSITIVE, "robot.base_vel_limit": Range(0, lo_open=True, length=4),
    "robot.camera.width": COUNT, "robot.camera.height": COUNT, "robot.camera.fov_deg": Range(0, 180, True, True),
    "robot.camera.position": Range(length=3), "robot.model.finger_range": Range(length=2),
    "robot.model.hand_offset": Range(length=7), "robot.reference_drive": Range(0, lo_open=True),
    "controller.lookahead_k": COUNT, "controller.lookahead_every": COUNT, "controller.omega1": POSITIVE,
    "controller.omega2": POSITIVE,
    "sim.num_envs": COUNT, "sim.max_episode_steps": COUNT, "sim.open_extent": Range(0, 1, lo_open=True),
    "preview.cols": COUNT, "preview.size": COUNT, "oracle.episodes_per_cabinet": COUNT,
    "rl.total_steps": COUNT, "rl.warmup_steps": NONNEG, "rl.frames_per_batch": COUNT, "rl.utd": POSITIVE,
    "rl.batch_size": COUNT, "rl.buffer_size": COUNT, "rl.hidden": WIDTHS, "rl.lr": POSITIVE, "rl.gamma": FRACTION,
    "rl.tau": Range(0, 1, lo_open=True), "rl.alpha_init": POSITIVE, "rl.reward_shift": ANY,
    "rl.demo_episodes": NONNEG, "rl.demo_ratio": Range(0, 1, hi_open=True), "rl.handle_offset_noise": NONNEG,
    "rl.handle_jitter_noise": NONNEG, "rl.execution_noise": NONNEG,
    "rl.floating_drive": Range(0, lo_open=True, length=2), "rl.workers": COUNT, "rl.eval_every": COUNT,
    "rl.eval_episodes": COUNT, "rl.checkpoint_every": COUNT,
    "eval.open_margin": NONNEG, "eval.handle_offset": ANY, "eval.handle_noise": NONNEG, "eval.workers": COUNT,
    "eval.record": NONNEG, "eval.seeds": SEEDS, "eval.episodes": EPISODES,
    "collect.noise": NONNEG, "collect.episodes": EPISODES, "collect.episodes_per_shard": COUNT,
    "collect.max_steps": COUNT, "collect.workers": COUNT,
    "vision.members": COUNT, "vision.epochs": COUNT, "vision.batch_size": Range(2), "vision.lr": POSITIVE,
    "vision.val_fraction": FRACTION, "vision.patience": COUNT, "vision.width": WIDTHS,
    "vision.train_points": NONNEG, "vision.handle_points": NONNEG,
    "il.steps": COUNT, "il.batch_size": Range(2), "il.lr": POSITIVE, "il.hidden": WIDTHS, "il.width": WIDTHS,
    "il.feature_dim": COUNT, "il.points": NONNEG, "il.gamma": FRACTION, "il.tau": Range(0, 1, lo_open=True),
    "il.phi": NONNEG, "il.lmbda": Range(0, 1), "il.samples": COUNT, "il.act_samples": COUNT,
    "il.reward_shift": ANY, "il.checkpoint_every": COUNT,
    "pipeline.trainings": SEEDS, "pipeline.il_trainings": SEEDS,
    "pipeline.heldout_episodes": Range(0, seeds.EPISODES_PER_SEED),
    "pipeline.workers": NONNEG, "pipeline.slurm.time": COUNT,
}
# Why a value is refused, where the range alone would not tell a user what to give.
RANGE_HINTS = {
    "robot.base_vel_limit": "x, y (m/s), yaw (rad/s), lift (m/s)", "robot.camera.position": "x, y, z in metres",
    "rl.floating_drive": "damping, force limit, e.g. [1e4,2000]", "robot.reference_drive": "[] or damping, force limit",
    "cabinets.randomize_scale": "[lo, hi] with lo <= hi, e.g. [0.8,1.25]",
    "vision.batch_size": "BatchNorm needs 2 clouds", "il.batch_size": "BatchNorm needs 2 clouds",
    "pipeline.workers": "0: one per CPU core",
}


def _register_schema() -> None:
    from hydra.core.config_store import ConfigStore

    ConfigStore.instance().store(name="schema", node=Config)


def _one_line(exc: BaseException) -> str:
    """Hydra/omegaconf errors span lines and hide the useful part in their causes: make one line that names the
    key, and where a config group's file set it (`In 'robot/mine'`), the file and the value it holds."""
    import re

    lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
    msg = lines[0] if lines else type(exc).__name__
    if "Available options" in str(exc):
        i = lines.index(next(ln for ln in lines if ln.startswith("Available options")))
        opts = [ln for ln in lines[i + 1:] if not ln.startswith(("Config search path", "provider="))]
        return msg + f" (available: {', '.join(opts)})"
    chain, e = [], exc
    while e is not None and len(chain) < 8:
        chain.append(e)
        e = e.__cause__ or e.__context__
    text = [ln.strip() for c in chain for ln in str(c).splitlines() if ln.strip()]
    key = next((ln[len("full_key:"):].strip() for ln in text if ln.startswith("full_key:")), "")
    deeper = [ln.strip() for c in chain[1:] for ln in str(c).splitlines() if ln.strip()]
    what = next((ln for ln in deeper + text if not ln.startswith(("In '", "full_key:", "reference_type",
                                                                    "object_type"))), msg)
    group = re.match(r"In '([\w-]+)/([\w.-]+)'", msg)
    where = paths.CONF_DIR / group[1] / f"{group[2]}.yaml" if group else None
    if where is not None and where.is_file() and not key:  # a list where the schema has a section, or the reverse
        key = _mistyped(OmegaConf.load(where), OmegaConf.structured(Config).get(group[1]), f"{group[1]}.") or ""
    if group and key.startswith(f"{group[1]}."):
        held = ""
        with contextlib.suppress(yaml.YAMLError, OSError):
            node = OmegaConf.select(OmegaConf.load(where), key[len(group[1]) + 1:], default="<absent>")
            value = repr(OmegaConf.to_container(node) if OmegaConf.is_config(node) else node)
            held = f" holds {value if len(value) <= 60 else value[:57] + '...'}:"
        return f"{where.relative_to(paths.CONF_DIR.parent)}: {key[len(group[1]) + 1:]}{held} {what}"
    return what + (f" (key '{key}')" if key else "") if len(chain) > 1 else msg


def _yaml_problem(exc) -> str:
    """`<file>, line N: <problem>` of a YAML error."""
    mark = getattr(exc, "problem_mark", None)
    where = f"{mark.name}, line {mark.line + 1}: " if mark is not None else ""
    return where + str(getattr(exc, "problem", None) or str(exc).splitlines()[0])


def _mistyped(node, schema, prefix: str) -> str | None:
    """The first key of a config file that holds a list where the schema has a section, or a section where it has
    a list (omegaconf's merge error names neither)."""
    if not isinstance(schema, DictConfig) or not isinstance(node, DictConfig):
        return None
    for k in node:
        if k not in schema:
            continue
        mine, theirs = node._get_node(k), schema._get_node(k)
        if isinstance(mine, ListConfig) != isinstance(theirs, ListConfig) and isinstance(
                mine, ListConfig | DictConfig) and isinstance(theirs, ListConfig | DictConfig):
            return f"{prefix}{k}"
        deeper = _mistyped(mine, theirs, f"{prefix}{k}.")
        if deeper:
            return deeper
    return None


def _unparsable(overrides) -> str | None:
    """The first override hydra's grammar cannot read (a lexer error names no key), or None."""
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.errors import OverrideParseException

    parser = OverridesParser.create()
    for o in overrides:
        try:
            parser.parse_overrides([o])
        except OverrideParseException:
            return o
    return None


def _validate_robot(cfg) -> None:
    """The robot is one of conf/robot/ (selected with robot=<name>), whole; the joints named exist."""
    from decoup.sim import robots

    name = cfg.robot.name
    if name not in robots.names():
        raise UserError(f"unknown robot '{name}'", f"use robot=<one of {', '.join(robots.names())}> "
                                                   "('decoup robots list' shows them)")
    own = OmegaConf.load(robots.conf_dir() / f"{name}.yaml").get("model", {}).get("urdf")
    if own != cfg.robot.model.urdf:
        raise UserError(f"robot.name={name} but the robot section holds another robot's model",
                        f"select the robot with robot={name}, not robot.name={name}")
    model = robots.model_of(cfg)
    bad = [j for j in cfg.robot.locked_joints if j not in model.qp_joints]
    if bad:
        raise UserError(f"bad value for 'robot.locked_joints': unknown joint '{bad[0]}'",
                        f"use names from {', '.join(model.qp_joints)}")
    if cfg.rl.agent not in ("floating_gripper", name):
        raise UserError(f"bad value for 'rl.agent': {cfg.rl.agent!r}",
                        f"use floating_gripper (the skill) or the robot, {name} (SAC-robot; robot=<name> picks it)")


def _unknown_keys(node, schema, prefix: str = "") -> list[str]:
    """Keys present in the composed config but absent from the schema (e.g. added with hydra's '+key=')."""
    out = []
    for key in node:
        path = f"{prefix}{key}"
        if key not in schema:
            out.append(path)
        elif isinstance(node[key], DictConfig) and isinstance(schema[key], DictConfig) \
                and OmegaConf.get_type(schema[key]) is not dict:  # a typed dict's keys are data, not schema keys
            out += _unknown_keys(node[key], schema[key], f"{path}.")
    return out


def load(overrides: list[str] | tuple[str, ...] = ()) -> DictConfig:
    """Compose conf/config.yaml with `overrides` (hydra syntax), check it against the schema and the choices."""
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    if not (paths.CONF_DIR / "config.yaml").is_file():
        raise UserError(f"no config.yaml in {paths.CONF_DIR} (DECOUP_CONF)",
                        "point DECOUP_CONF at a folder made by 'decoup config copy DIR', or unset it")
    _register_schema()
    GlobalHydra.instance().clear()
    try:
        with initialize_config_dir(config_dir=str(paths.CONF_DIR), version_base="1.3"):
            cfg = compose(config_name="config", overrides=list(overrides))
    except yaml.YAMLError as exc:  # a config file (a robot's, an experiment's) that is not YAML
        raise UserError(f"bad config file: {_yaml_problem(exc)}", "fix the YAML at that line") from None
    except (HydraException, OmegaConfBaseException, ValueError) as exc:
        bad = _unparsable(overrides)
        if bad is not None:
            raise UserError(f"cannot parse the override {bad!r}",
                            "write key=value: numbers as rl.lr=3e-4, lists as eval.seeds=[0,1,2], text with spaces "
                            "or brackets in quotes as key='a b'") from None
        msg = _one_line(exc)
        if msg.startswith("conf/"):  # a config group's file (a robot, an experiment) holds the wrong type
            raise UserError(f"bad config file {msg}", f"fix that key in {msg.split(':')[0]} ('decoup config show' "
                            "shows every key with a value of its type)") from None
        raise UserError(f"bad configuration override: {msg}",
                        "see 'decoup config show' for the keys and their values") from None
    finally:
        GlobalHydra.instance().clear()
    unknown = _unknown_keys(cfg, OmegaConf.structured(Config))
    if unknown:
        raise UserError(f"unknown configuration key '{unknown[0]}'",
                        "see 'decoup config show' for the keys and their values")
    validate(cfg)
    return cfg


def _numbers(node, prefix: str = ""):
    """(dotted key, value) of every number in a nested config dict or list."""
    items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
    for k, v in items:
        key = f"{prefix}.{k}" if prefix and isinstance(k, str) else f"{prefix}[{k}]" if prefix else str(k)
        if isinstance(v, float | int) and not isinstance(v, bool):
            yield key, v
        else:
            yield from _numbers(v, key)


def validate(cfg: DictConfig) -> None:
    for key, value in _numbers(to_dict(cfg)):  # comparisons below are all false for NaN: refuse it first
        if not math.isfinite(value):
            raise UserError(f"bad value for '{key}': {value}", "use a finite number")
    for key, allowed in CHOICES.items():
        value = OmegaConf.select(cfg, key)
        if value not in allowed:
            raise UserError(f"bad value for '{key}': {value!r}", f"use one of {', '.join(map(str, allowed))}")
    for key, allowed in RANGES.items():
        value = OmegaConf.select(cfg, key)
        value = list(value) if isinstance(value, ListConfig) else value
        if not allowed.ok(value):
            hint = f" ({RANGE_HINTS[key]})" if key in RANGE_HINTS else ""
            raise UserError(f"bad value for '{key}': {value!r}", f"use {allowed.describe()}{hint}")
    if not str(cfg.outputs_dir).strip():
        raise UserError("bad value for 'outputs_dir': empty", "give a folder, e.g. outputs_dir=outputs")
    if cfg.rl.warmup_steps >= cfg.rl.total_steps:
        raise UserError(f"bad value for 'rl.warmup_steps': {cfg.rl.warmup_steps} >= rl.total_steps "
                        f"({cfg.rl.total_steps}): the policy would never be trained",
                        "use fewer warm-up steps than total steps")
    if cfg.rl.buffer_size < cfg.rl.batch_size:
        raise UserError(f"bad value for 'rl.buffer_size': {cfg.rl.buffer_size} < rl.batch_size ({cfg.rl.batch_size})",
                        "use a replay buffer at least one batch large")
    needs_root = SOURCES[cfg.cabinets.source].root
    if needs_root and not cfg.cabinets.root:
        raise UserError(f"cabinets.source={cfg.cabinets.source} needs cabinets.root",
                        f"pass cabinets.root={needs_root}")
    stretch = list(cfg.cabinets.randomize_scale)
    if stretch[0] > stretch[1]:
        raise UserError(f"bad value for 'cabinets.randomize_scale': {stretch}",
                        "give [lo, hi] with 0.5 <= lo <= hi <= 2, e.g. cabinets.randomize_scale=[0.8,1.25]")
    if stretch != [1.0, 1.0] and cfg.cabinets.source != "procedural":
        raise UserError(f"cabinets.randomize_scale stretches procedural cabinets, not {cfg.cabinets.source}'s",
                        "drop cabinets.randomize_scale, or use cabinets.source=procedural")
    if len(cfg.eval.handle_offset) not in (0, 3):
        raise UserError(f"bad value for 'eval.handle_offset': {list(cfg.eval.handle_offset)}",
                        "give [] (none) or 3 numbers in metres, world frame, e.g. eval.handle_offset=[0.02,0,0]")
    _validate_robot(cfg)
    bad = [v for v in cfg.pipeline.variants if v not in VARIANTS]
    if bad or not cfg.pipeline.variants:
        raise UserError(f"bad value for 'pipeline.variants': {bad[0] if bad else 'empty'}",
                        f"use some of {', '.join(VARIANTS)}")
    _validate_pipeline(cfg.pipeline)
    if len(cfg.robot.reference_drive) not in (0, 2):
        raise UserError(f"bad value for 'robot.reference_drive': {list(cfg.robot.reference_drive)}",
                        "give [] (the skill's drive) or 2 positive numbers: damping, force limit, e.g. [1e4,2000]")


def _validate_pipeline(p) -> None:
    bad = [c for c in p.columns if c not in p.sets]
    if bad or not p.columns:
        raise UserError(f"bad value for 'pipeline.columns': {bad[0] if bad else 'empty'}",
                        f"use some of {', '.join(p.sets)} (the sets of pipeline.sets)")
    for name, s in p.sets.items():
        if s.split not in ("train", "val", "test"):
            raise UserError(f"bad value for 'pipeline.sets.{name}.split': {s.split}", "use train, val or test")
        if s.episodes < 0 or s.episodes > seeds.EPISODES_PER_SEED:
            raise UserError(f"bad value for 'pipeline.sets.{name}.episodes': {s.episodes}",
                            f"use 1 to {seeds.EPISODES_PER_SEED} episodes per seed (0: eval.episodes)")
        unknown = [k for k in s.cabinets if k not in CabinetsConfig.__dataclass_fields__]
        if unknown:
            raise UserError(f"unknown key 'pipeline.sets.{name}.cabinets.{unknown[0]}'",
                            "use keys of the cabinets section (decoup config show)")
    if p.launcher not in ("local", "slurm"):
        raise UserError(f"bad value for 'pipeline.launcher': {p.launcher}", "use local or slurm")
    if p.robots:
        from decoup.sim import robots

        bad = [r for r in p.robots if r not in robots.names()]
        if bad:
            raise UserError(f"unknown robot '{bad[0]}' in pipeline.robots",
                            f"use some of {', '.join(robots.names())} (the files in conf/robot/)")


def to_yaml(cfg: DictConfig) -> str:
    return OmegaConf.to_yaml(cfg, resolve=True)


def to_dict(cfg: DictConfig) -> dict:
    return OmegaConf.to_container(cfg, resolve=True)  # type: ignore[return-value]


def key_sections(cfg: DictConfig, sections, drop=()) -> dict:
    """The named sections of the configuration, less the dotted keys in `drop` (settings that change nothing the key
    identifies: process counts, step budgets, options other stages read): what a run or step key hashes."""
    full = to_dict(cfg)
    for dotted in drop:
        section, key = dotted.split(".")
        full.get(section, {}).pop(key, None)
    return {k: full[k] for k in sections}


def digest(obj, length: int = 12) -> str:
    """A short stable hash of a JSON-serializable object (keys sorted)."""
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()[:length]


def check_outputs_dir(cfg: DictConfig, need: int = 0, stage: str = "this stage") -> None:
    """outputs_dir is a writable folder, or one that can be made, with `need` bytes free (the stage's estimate of
    what it writes): else one line, before a stage starts."""
    path = outputs_dir(cfg)
    probe = path
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    if not probe.is_dir():
        raise UserError(f"outputs_dir {path} cannot be a folder: {probe} is a file",
                        "set outputs_dir= to a folder (it is made if missing)")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise UserError(f"outputs_dir {path} is not writable ({probe} is read-only for this user)",
                        "set outputs_dir= to a folder you can write")
    free = shutil.disk_usage(probe).free
    if free < need:
        raise UserError(f"outputs_dir {path} has {_size(free)} free; {stage} writes about {_size(need)}",
                        "free space, or set outputs_dir= to a disk with room")


def _size(n: float) -> str:
    """Bytes as a person reads them: 512 kB, 3.4 MB, 120 GB."""
    for unit, scale in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= scale:
            return f"{n / scale:.3g} {unit}"
    return f"{n:.0f} bytes"


def outputs_dir(cfg: DictConfig) -> Path:
    path = Path(cfg.outputs_dir)
    return path if path.is_absolute() else Path.cwd() / path
