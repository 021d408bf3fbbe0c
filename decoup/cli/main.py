"""`decoup` command line: parse flags and hydra overrides, compose the config, call one function. Nothing else.

Every command takes hydra overrides (`key=value`, e.g. `cabinets.split=test preset=smoke`) and the flags it lists
in its --help, each flag a shorthand for one config key (`--split test` is `cabinets.split=test`).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path

from decoup import __version__
from decoup.cli.guard import _PROGRAM, guarded
from decoup.errors import UserError

ADDING_A_ROBOT = """\
adding a robot:
  1. Copy robot/fetch.yaml of the configuration folder (decoup/conf/ in a checkout; from an installed
     package, first 'decoup config copy DIR' and DECOUP_CONF=DIR), drop its rest. Set model.urdf (under
     mani_skill's assets, or an absolute path; a `graft` puts another arm on a body). Name the base
     group (x, y, yaw, lift), the arm joints, the
     two fingers, their links and pad lines, joints to hold still, and the camera mount (a base link;
     camera.position moves the body cameras on it, as Fetch's file does to see past its head).
  2. Set hand_link and hand_offset: where the skill's hand frame (approach along z, fingers along y,
     10.34 cm behind the fingertips) sits on that link. Set finger_range (the fingers' positions for
     the skill's closed and open), the velocity limits and base (holonomic or diff_drive).
  3. decoup robots check robot=<name>: the names exist in the URDF, placo and SAPIEN load it, the
     rest pose puts the hand where the floating gripper starts (if not, it prints an IK-found rest to
     paste), and the body cameras see the cabinet (a warning when the robot's own body fills most of
     their cloud). Then: decoup eval --agent robot robot=<name> policy=oracle
"""

EPILOG = """\
configuration: every command takes hydra overrides, key=value, after its flags, e.g.
  decoup config show preset=smoke cabinets.split=test outputs_dir=/tmp/runs
presets: preset=smoke (seconds, tests) | preset=quick (default) | preset=paper (the paper's budgets)
'decoup config show' prints every key with its value."""


class OneLineParser(argparse.ArgumentParser):
    """argparse, but a usage error is one line (cause and fix) and exit code 2."""

    def error(self, message: str):  # type: ignore[override]
        sys.stderr.write(f"{self.prog}: error: {message}; see '{self.prog} --help'\n")
        sys.exit(2)


# A command's flags: (flag, config key); the key's description (decoup/config.py) is the flag's help. The value is
# passed as the override `key=value`.
Flag = tuple[str, str]

CABINET_FLAGS: list[Flag] = [
    ("--split", "cabinets.split"),
    ("--train-size", "cabinets.train_size"),
    ("--split-id", "cabinets.split_id"),
    ("--source", "cabinets.source"),
    ("--root", "cabinets.root"),
]
COMMON_FLAGS: list[Flag] = [
    ("--preset", "preset"),
    ("--outputs-dir", "outputs_dir"),
    ("--seed", "seed"),
]


def _add_command(sub, name: str, help: str, description: str, flags: list[Flag],
                 run: Callable) -> argparse.ArgumentParser:
    p = sub.add_parser(name, help=help, description=description, epilog=EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    from decoup.config import describe

    for flag, key in flags:
        p.add_argument(flag, dest=f"flag:{key}", metavar="VALUE", help=f"{describe(key)} (= {key}=VALUE)")
    if getattr(run, "stage", None):
        p.add_argument("--check", action="store_true",
                       help="check the configuration, the input artifacts and outputs_dir (room included), then "
                            "exit without running: 0 when the command would start, 2 with the reason")
    p.add_argument("overrides", nargs="*", metavar="key=value", help="hydra overrides")
    p.set_defaults(run=run, flags=flags)
    return p


def _overrides(args: argparse.Namespace) -> list[str]:
    aliases = {flag.lstrip("-").replace("-", "_"): key for flag, key in getattr(args, "flags", [])}
    out = []
    for dest, value in vars(args).items():
        if dest.startswith("flag:") and value is not None:
            out.append(f"{dest[5:]}={value}")
    for item in args.overrides:
        if "=" not in item:
            raise UserError(f"'{item}' is not an override", "write overrides as key=value, e.g. cabinets.split=test")
        name, value = item.split("=", 1)
        # A command's flag names double as override keys: `decoup eval agent=robot split=test`.
        out.append(f"{aliases[name]}={value}" if name in aliases and name not in ("preset",) else item)
    return out


def _load(args: argparse.Namespace):
    from decoup import config

    return config.load(_overrides(args))


# ---- commands ------------------------------------------------------------------------------------------
def stage(name: str) -> Callable:
    """The command for a pipeline stage: compose the config, call decoup.stages.<name>.run(cfg)."""
    def run(args):
        import importlib

        from decoup import config

        cfg = _load(args)
        module = importlib.import_module(f"decoup.stages.{name}")
        # Before any work: a bad folder or a full disk would surface only when checkpointing or publishing.
        need = module.disk_needed(cfg) if hasattr(module, "disk_needed") else 0
        config.check_outputs_dir(cfg, need, f"decoup {args.command}")
        if args.check:
            module.check(cfg)
            if hasattr(module, "plan"):  # the pipeline: its steps, done or to run
                module.plan(cfg)
            command = " ".join(filter(None, (args.command, getattr(args, "subcommand", None))))
            print(f"decoup {command}: ready (configuration, inputs and outputs_dir checked; nothing was run)")
            return 0
        return module.run(cfg)

    run.stage = name
    return run

def cmd_sweep(args):
    from decoup import sweep

    return sweep.run(list(args.overrides))


def cmd_doctor(args):
    from decoup import doctor

    return doctor.run(_load(args))


def cmd_view(args):
    from decoup.viz import view

    return view.run(args.path)


def cmd_config_show(args):
    from decoup import config

    print(config.to_yaml(_load(args)), end="")
    return 0


def cmd_config_copy(args):
    import shutil

    from decoup import paths

    dest = Path(args.dir).expanduser()
    if dest.exists():
        raise UserError(f"{dest} exists already", "name a folder that does not exist yet")
    shutil.copytree(paths.CONF_DIR, dest)
    print(f"copied {paths.CONF_DIR} to {dest}; edit it (add robot/<name>.yaml, experiment/<name>.yaml) and use it "
          f"with DECOUP_CONF={dest.resolve()}")
    return 0


def cmd_robots_list(args):
    from decoup.sim import robot_check

    return robot_check.print_list(_load(args))


def cmd_robots_check(args):
    from decoup.sim import robot_check, robots

    with robots.rest_optional():  # a new robot's file may lack its rest pose: the check finds one
        cfg = _load(args)
    return robot_check.check(cfg)


def cmd_cabinets_list(args):
    from decoup.sim import catalog

    return catalog.print_list(_load(args))


TRAIN_RL_FLAGS: list[Flag] = [
    ("--total-steps", "rl.total_steps"),
    ("--agent", "rl.agent"),
    ("--device", "device"),
    ("--resume", "resume"),
]


EVAL_FLAGS: list[Flag] = [
    ("--agent", "eval.agent"),
    ("--state", "eval.state"),
    ("--vision", "eval.vision"),
    ("--workers", "eval.workers"),
    ("--record", "eval.record"),
    ("--policy", "eval.policy"),
    ("--il-policy", "eval.il_policy"),
    ("--controller", "controller.kind"),
    ("--episodes", "eval.episodes"),
]


COLLECT_FLAGS: list[Flag] = [
    ("--skill", "collect.skill"),
    ("--episodes", "collect.episodes"),
    ("--workers", "collect.workers"),
    ("--demos", "collect.demos"),
    ("--resume", "resume"),
]


VISION_FLAGS: list[Flag] = [
    ("--dataset", "vision.dataset"),
    ("--heldout-dataset", "vision.heldout_dataset"),
    ("--members", "vision.members"),
    ("--epochs", "vision.epochs"),
]


IL_FLAGS: list[Flag] = [
    ("--algo", "il.algo"),
    ("--dataset", "il.dataset"),
    ("--steps", "il.steps"),
    ("--device", "device"),
    ("--resume", "resume"),
]


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(
        prog="decoup",
        description="decoup: decoupled skill learning (floating-gripper RL) and whole-body control (QP) for "
                    "generalizable drawer opening, on ManiSkill 3.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"decoup {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="<command>", parser_class=OneLineParser)
    _add_command(sub, "doctor", "check the installation: packages, Vulkan device, physics+render, torch",
                 "Print versions of the key packages, the Vulkan device SAPIEN uses (GPU or lavapipe), run a "
                 "10-step physics + render check and report torch threads/device. Exit 2 with a remedy line "
                 "for each failure.", COMMON_FLAGS[:1], cmd_doctor)

    cfg = sub.add_parser("config", help="show the resolved configuration",
                         description="Configuration commands.", formatter_class=argparse.RawDescriptionHelpFormatter)
    cfg_sub = cfg.add_subparsers(dest="subcommand", metavar="<subcommand>", parser_class=OneLineParser, required=True)
    _add_command(cfg_sub, "show", "print the resolved configuration (with your overrides applied)",
                 "Print the configuration that a command with these overrides would run with.",
                 COMMON_FLAGS + CABINET_FLAGS, cmd_config_show)
    copy = cfg_sub.add_parser("copy", help="copy the configuration folder, to edit and use with DECOUP_CONF",
                              description="Copy the configuration folder in use (the one shipped inside the package, "
                                          "or DECOUP_CONF's) to DIR, a new folder: add a robot (robot/<name>.yaml) or "
                                          "an experiment (experiment/<name>.yaml) there and run with "
                                          "DECOUP_CONF=DIR.", epilog=EPILOG)
    copy.add_argument("dir", metavar="DIR", help="the new folder")
    copy.set_defaults(run=cmd_config_copy, flags=[])

    cab = sub.add_parser("cabinets", help="list or preview the cabinet catalog",
                         description="The cabinet catalog: 37 procedural cabinets by default (15 train, 12 val for "
                                     "tuning, 10 test for reporting).")
    cab_sub = cab.add_subparsers(dest="subcommand", metavar="<subcommand>", parser_class=OneLineParser, required=True)
    _add_command(cab_sub, "list", "list cabinets of the selected split with their drawers and handles",
                 "List the cabinets of the selected split: id, size, drawers, handle families.",
                 COMMON_FLAGS + CABINET_FLAGS, cmd_cabinets_list)
    _add_command(cab_sub, "preview", "render a PNG contact sheet of the selected cabinets (SAPIEN)",
                 "Render each selected cabinet with SAPIEN, target drawers half open, into one PNG contact sheet "
                 "(an artifact under <outputs_dir>/cabinet-preview/).", COMMON_FLAGS + CABINET_FLAGS,
                 stage("preview_cabinets"))
    rob = sub.add_parser("robots", help="list the robots, or check one",
                         description="Robots are files: conf/robot/<name>.yaml (joints, hand, cameras, rest pose) "
                                     "plus a URDF. Pick one with robot=<name> on any command.",
                         epilog=ADDING_A_ROBOT, formatter_class=argparse.RawDescriptionHelpFormatter)
    rob_sub = rob.add_subparsers(dest="subcommand", metavar="<subcommand>", parser_class=OneLineParser, required=True)
    _add_command(rob_sub, "list", "list the robots there are files for",
                 "List the robots of conf/robot/: URDF, the QP's joints, fingers, hand link, base kind, arm speed "
                 "limit.", COMMON_FLAGS, cmd_robots_list)
    _add_command(rob_sub, "check", "check a robot file: URDF in placo and SAPIEN, rest pose, cameras",
                 "Check the robot of robot=<name>: its file's joints and links exist in its URDF, placo and SAPIEN "
                 "load it, its rest pose puts the hand where the floating gripper starts (else an IK-found rest "
                 "pose is suggested), and its body cameras see the cabinet. Exit 2 with one line at the first "
                 "failure.", COMMON_FLAGS, cmd_robots_check)
    _add_command(sub, "oracle", "run the scripted opener on every cabinet of a split (task sanity check)",
                 "Drive the floating gripper with the privileged scripted opener (reach the handle, close, pull "
                 "along the joint axis) for oracle.episodes_per_cabinet seeded episodes per cabinet; report "
                 "success rate, episode length and the reward per stage. Writes an 'oracle' artifact.",
                 COMMON_FLAGS + CABINET_FLAGS, stage("oracle"))
    _add_command(sub, "train-rl", "train the floating gripper with SAC (TorchRL) from ground-truth state",
                 "Soft actor-critic (TorchRL: SACLoss, SoftUpdate, replay buffer, collector) on DecoupDrawer-v1 "
                 "over the training cabinets. Evaluates the deterministic policy every rl.eval_every steps, "
                 "checkpoints every rl.checkpoint_every steps (resume=true continues a killed run), and publishes "
                 "a 'policy' artifact with weights, metrics.csv and learning_curve.png.",
                 COMMON_FLAGS + CABINET_FLAGS[:3] + TRAIN_RL_FLAGS, stage("train_rl"))
    _add_command(sub, "eval", "evaluate a skill on the floating gripper (ee) or the robot (robot) on a split",
                 "Run a policy artifact (or the oracle) for eval.episodes episodes per seed in eval.seeds on the "
                 "cabinets of the split. With --agent robot the robot (robot=<name>) tracks the floating gripper "
                 "through the whole-body QP (--controller); with --state vision the policy's object state comes "
                 "from the PointNet ensembles (ee-v, robot-v). Per-episode records, aggregates with 95% confidence "
                 "intervals across seeds, joint-velocity traces and --record recordings go to a 'results' artifact.",
                 COMMON_FLAGS + CABINET_FLAGS[:3] + EVAL_FLAGS, stage("evaluate"))
    _add_command(sub, "collect", "record point-cloud / object-state frames of the robot following the skill (MCAP)",
                 "The robot (robot=<name>) follows the floating gripper (the skill plus collect.noise exploration "
                 "noise) on cabinets of the split from randomized start poses. Each step pairs the fused 1200-point "
                 "cloud of its body cameras (xyz, rgb, masks) with the ground-truth object state; frames go to MCAP "
                 "shards (foxglove.PointCloud, foxglove.FrameTransform, state JSON) in a 'dataset' artifact.",
                 COMMON_FLAGS + CABINET_FLAGS[:3] + COLLECT_FLAGS, stage("collect"))
    _add_command(sub, "train-vision", "train the static and dynamic PointNet ensembles on a collected dataset",
                 "Two ensembles of PointNets on a 'dataset' artifact: static object state (cabinet pose, fully-open "
                 "poses, travel) and dynamic state (link and handle poses, opening). Validation split by episode, "
                 "early stopping; handle position / opening / orientation errors per member and for the ensemble "
                 "mean, and the ensemble spread; a 'vision' artifact.",
                 COMMON_FLAGS + VISION_FLAGS, stage("train_vision"))
    _add_command(sub, "train-il", "train BC-robot or BCQ-robot on demonstrations (point cloud -> robot action)",
                 "The paper's baselines that control the whole robot from point clouds: a PointNet over the 1200-point "
                 "cloud plus the robot's joint positions and velocities, trained on a demonstration dataset "
                 "(decoup collect --demos true) to output the 13-D robot action, by behaviour cloning (MSE) or "
                 "batch-constrained Q-learning (VAE, perturbation network, twin Q). Checkpoints every "
                 "il.checkpoint_every steps (resume=true continues); an 'il-policy' artifact with weights, "
                 "metrics.csv and loss_curve.png; evaluate it with decoup eval eval.il_policy=latest.",
                 COMMON_FLAGS + IL_FLAGS, stage("train_il"))
    _add_command(sub, "report",
                 "gather results and policies into a Markdown report with the paper's tables and figures",
                 "Collect the newest 'results' artifact of each configuration and the newest policy of each agent "
                 "into report.md: Table I (beside the paper's numbers), learning curves (Fig. 4), training-set size "
                 "(Fig. 5), random splits (Table II), controller and locked-joint ablations, joint velocities "
                 "(Fig. 6), and the artifact id behind every number; a 'report' artifact. experiment=<name>: only the "
                 "results that experiment's pipeline filled its cells with.", COMMON_FLAGS,
                 stage("report"))
    _add_command(sub, "pipeline", "an experiment's cells: train-rl, collect, train-vision, eval, report (resumable)",
                 "Run an experiment (experiment=<name>: conf/experiment/<name>.yaml; default: the main job): its "
                 "trainings (the skill, SAC-robot, BC/BCQ), collections, vision ensembles and one evaluation per cell "
                 "(variant x column x training seed [x robot] [x grid point]), then report. Steps whose inputs are "
                 "ready run side by side (pipeline.workers slots; 0: one per core), or as SLURM jobs "
                 "(pipeline.launcher=slurm). A step whose configuration and inputs are unchanged since it last "
                 "finished is skipped; a killed run re-run with the same command continues where it stopped. "
                 "--check lists the cells and steps, done or to run. Experiments: default, table_i, table_ii, fig5, "
                 "robots.", COMMON_FLAGS + CABINET_FLAGS[1:3], stage("pipeline"))
    sweep = sub.add_parser("sweep", help="the pipeline over a grid of settings (hydra's sweep syntax), one report",
                           description="Run `decoup pipeline` over every combination of comma-separated override "
                                       "values: each swept key becomes one of pipeline.grid's, a swept seed the "
                                       "training seeds (pipeline.trainings); variants [ee-s] unless "
                                       "pipeline.variants is given. Steps run on pipeline.workers slots, or as "
                                       "SLURM jobs with pipeline.launcher=slurm; one report at the end.",
                           epilog="e.g. decoup sweep cabinets.train_size=5,10,15 seed=0,1,2  (Fig. 5; or "
                                  "decoup pipeline experiment=fig5)\n"
                                  "     decoup sweep cabinets.split_id=1,2,3 seed=0,1,2  (Table II)",
                           formatter_class=argparse.RawDescriptionHelpFormatter)
    sweep.add_argument("overrides", nargs="*", metavar="key=v1,v2", help="hydra overrides; commas sweep")
    sweep.set_defaults(run=cmd_sweep)
    # No configuration: view reads a file, so it takes a path and no overrides.
    view = sub.add_parser("view", help="open an episode recording: .rrd in the rerun viewer, .mcap in Foxglove",
                          description="Open an episode recording: an .rrd in the rerun viewer (or, without a display, "
                                      "say how to view it elsewhere), an .mcap in Foxglove with a summary of its "
                                      "channels; a folder lists the recordings under it.")
    view.add_argument("path", metavar="PATH", help=".rrd or .mcap file, or a folder holding recordings")
    view.set_defaults(run=cmd_view)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    # Overrides may sit between flags (`decoup oracle preset=smoke --split test seed=3`): argparse hands the later
    # ones back as unknown; keep those that look like key=value, refuse the rest.
    args, extra = parser.parse_known_args(argv)
    unknown = [x for x in extra if x.startswith("-") or "=" not in x]
    if unknown:
        parser.error(f"unrecognized arguments: {' '.join(unknown)}")
    if extra:
        args.overrides = [*getattr(args, "overrides", []), *extra]
    if not getattr(args, "run", None):
        parser.print_help()
        return 0 if args.command is None else 2
    _PROGRAM[:] = [argv is None]
    sys.exit(guarded(args.command, lambda: args.run(args)))


if __name__ == "__main__":
    main()
