"""`decoup eval`: a skill on the cabinets of a split, n seeds x m episodes, deterministic for given seeds.

Variants (the paper's Table I): `ee-s` (`eval.agent=ee`: the floating gripper itself), `robot-s`
(`eval.agent=robot`: the mobile Panda tracking it through the whole-body controller), `ee-v` / `robot-v`
(`eval.state=vision`: the object part of the state comes from the PointNet ensembles, seeing through the robot's
body cameras), `sac-robot` / `sac-robot+demos` (a policy trained on the robot itself, without or with oracle
demonstrations: told apart by its training), and `bc-robot` / `bcq-robot` (`eval.il_policy`:
an il-policy artifact of `decoup train-il` drives the robot from its point cloud and proprioception). The skill is
a policy artifact or the oracle.

Episode i of seed s uses reset seed `seeds.evaluation(s, i)` and cabinet i mod n of the split (target drawer drawn from
the seed), so `eval.workers` processes give the same records as one. Artifact `results`: episodes.jsonl (one
record per episode: seed, cabinet, success, length, return, final opening, the fingers' closest approach to the
handle and whether they grasped it, controller metrics), eval_info.json (aggregates;
success and length with 95% confidence intervals across seeds, per-seed figures), traces.npz (robot variants:
joint velocities and hand positions per step) and, with `eval.record=N`, recordings/ (rerun .rrd + MCAP).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

from decoup import cells, config, seeds, threads, variants
from decoup.artifacts import IL_POLICY, POLICY, PRODUCERS, RESULTS, VISION, ArtifactStore
from decoup.cost import Cost
from decoup.errors import UserError
from decoup.progress import progress
from decoup.rollout import Hook, run_jobs
from decoup.sim import catalog
from decoup.sim.env import FLOATING, state_layout
from decoup.stats import mean_ci95

KIND = RESULTS
SCHEMA_VERSION = 2


def per_seed(episodes: list[dict], seeds: list[int]) -> list[dict]:
    out = []
    for s in seeds:
        eps = [e for e in episodes if e["seed"] == s]
        if eps:
            out.append(dict(seed=s, episodes=len(eps), success_rate=float(np.mean([e["success"] for e in eps])),
                            mean_length=float(np.mean([e["length"] for e in eps]))))
    return out


def aggregate(episodes: list[dict], seeds: list[int]) -> dict:
    rows = per_seed(episodes, seeds)
    succ, succ_ci = mean_ci95([r["success_rate"] for r in rows])
    length, length_ci = mean_ci95([r["mean_length"] for r in rows])
    out = dict(episodes=len(episodes), seeds=list(seeds), success_rate=succ, success_ci95=succ_ci,
               mean_length=length, mean_length_ci95=length_ci,
               mean_return=float(np.mean([e["ret"] for e in episodes])))
    if "grasped" in episodes[0]:  # results written before the tally had it lack it
        out["grasp_rate"] = float(np.mean([e["grasped"] for e in episodes]))
    if "hooked" in episodes[0]:  # opened mostly with the fingers outside the grasp box (decoup/sim/episode.py)
        out["hook_rate"] = float(np.mean([e["hooked"] for e in episodes]))
    numeric = [k for k, v in episodes[0].items() if isinstance(v, float) and k not in ("ret", "wall_s", "opening")]
    for k in numeric:
        vals = [e[k] for e in episodes if np.isfinite(e[k])]
        if vals:
            out[k] = float(np.max(vals)) if k.startswith("max_") else float(np.mean(vals))
    return out


def _load_policy(cfg, store):
    """(policy, id, agent) of the configured policy artifact, or (None, 'oracle', 'floating_gripper'). Runs before
    any environment is built, so a missing or incompatible artifact fails at once."""
    from decoup.rl import policy as policy_mod

    if cfg.eval.il_policy:  # BC-robot / BCQ-robot: the robot acts itself, from point clouds
        from decoup.il import policy as il_policy

        if cfg.eval.agent != "robot" or cfg.eval.state != "truth":
            raise UserError("eval.il_policy drives the robot from its own point cloud",
                            "evaluate it with eval.agent=robot eval.state=truth")
        pol = il_policy.load(store, cfg.eval.il_policy)
        return pol, pol.id, cfg.robot.name
    if cfg.eval.policy == "oracle":
        return None, "oracle", "floating_gripper"
    art = store.resolve(policy_mod.KIND, cfg.eval.policy, schema_version=policy_mod.SCHEMA_VERSION)
    agent = art.manifest.get("agent", FLOATING)
    if agent != FLOATING and agent != cfg.robot.name:
        raise UserError(f"policy {art.id} controls the robot {agent} directly (SAC-robot), not {cfg.robot.name}",
                        f"evaluate it with robot={agent}")
    pol = policy_mod.load(store, str(art.path), layout=state_layout(cfg, agent).version)
    if agent != FLOATING and cfg.eval.agent != "robot":
        raise UserError(f"policy {art.id} controls the robot directly (SAC-robot)", "evaluate it with --agent robot")
    return pol, art.id, agent


def variant_name(cfg, policy_agent: str, pol=None) -> str:
    """The variant an evaluation of `pol` (a skill, a SAC-robot or an IL policy; None: the oracle) is."""
    il_algo = getattr(pol, "algo", None)
    acting = variants.IL if il_algo else variants.SAC_ROBOT if policy_agent != FLOATING else variants.SKILL
    training = variants.training_of(getattr(pol, "rl", {}))
    return variants.identify(cfg.eval.agent, cfg.eval.state, acting, il_algo or "", training).name


STEP_BYTES = 128  # a robot episode's trace per step: joint velocities and the hand's position, compressed
RECORDED_STEP_BYTES = 40_000  # a recorded step: its MCAP frame (a 1,200-point cloud) and its rerun entries


def disk_needed(cfg) -> int:
    """Every episode at its longest: its row and trace, the recorded ones' frames, and the tables and plots."""
    episodes, steps = len(cfg.eval.seeds) * cfg.eval.episodes, cfg.sim.max_episode_steps
    return 200_000 + episodes * (steps * STEP_BYTES + 512) + min(cfg.eval.record, episodes) * steps * \
        RECORDED_STEP_BYTES


def _upstream(cfg) -> dict[str, str]:
    """The artifacts this evaluation reads, by kind, as configured (run id, path or latest)."""
    upstream = {VISION: cfg.eval.vision} if cfg.eval.state == "vision" else {}
    if cfg.eval.il_policy:
        upstream[IL_POLICY] = cfg.eval.il_policy
    elif cfg.eval.policy != "oracle":
        upstream[POLICY] = cfg.eval.policy
    return upstream


def check(cfg, store: ArtifactStore | None = None) -> tuple[str, str]:
    """Everything that can fail before the simulation starts: (variant, skill reference)."""
    store = store or ArtifactStore(config.outputs_dir(cfg))
    catalog.select(cfg.cabinets)
    moved = bool(cfg.eval.handle_offset or cfg.eval.handle_noise)
    if moved and (cfg.eval.state == "vision" or cfg.eval.il_policy or cfg.eval.policy == "oracle"):
        raise UserError("eval.handle_offset and eval.handle_noise move the true handle position a skill is given",
                        "use them with eval.state=truth and a floating-gripper policy (the oracle reads the simulator)")
    if cfg.eval.agent == "ee" and cfg.robot.locked_joints:
        raise UserError("robot.locked_joints needs eval.agent=robot", "drop robot.locked_joints or use --agent robot")
    check_unseen(cfg, store, _upstream(cfg))
    pol, ref, agent = _load_policy(cfg, store)
    if moved and agent != FLOATING:
        raise UserError("eval.handle_offset and eval.handle_noise are for the decoupled skill (ee-s, robot-s)",
                        "evaluate SAC-robot without them")
    if cfg.eval.state == "vision":
        from decoup.vision import artifact as vision_artifact

        if agent != FLOATING:
            raise UserError("state=vision is for the decoupled skill (ee-v, robot-v), not SAC-robot",
                            "evaluate SAC-robot with eval.state=truth")
        if ref == "oracle":
            raise UserError("the oracle reads the simulator, not the state: state=vision needs a policy",
                            "pass --policy latest (a train-rl artifact)")
        vision_artifact.resolve(store, cfg.eval.vision)
    return variant_name(cfg, agent, pol), ref


def check_unseen(cfg, store, upstream: dict[str, str]) -> None:
    """Off the train split, the cabinets must be unseen by every model behind the skill (their manifests'
    `trained_on`): a policy trained under split 0 and tested under --split-id 1 would meet 6 of its own. On the
    train split they must be the acting policy's own training cabinets: --split train under another split's settings
    would fill a train column with cabinets the skill never saw."""
    ids = {s.id for s in catalog.select(cfg.cabinets)}
    for kind, ref in upstream.items():
        art = store.resolve(kind, ref, verify=False)
        seen = art.manifest.get("trained_on")
        if seen is None:
            raise UserError(f"{kind} {art.id} does not record the cabinets it trained on",
                            f"make it again with this decoup ('{PRODUCERS[kind]}')")
        if cfg.cabinets.split == "train":
            unseen = sorted(ids - set(seen))
            if unseen and kind in (POLICY, IL_POLICY):
                own = art.manifest.get("config", {}).get("cabinets", {})
                raise UserError(f"{kind} {art.id} never trained on {len(unseen)} of these train cabinets "
                                f"({', '.join(unseen[:3])}): the train split is the skill's own training cabinets",
                                f"use its split (cabinets.split_id={own.get('split_id')} "
                                f"cabinets.train_size={own.get('train_size')}), or an unseen split")
            continue
        both = sorted(ids & set(seen))
        if both:
            raise UserError(f"{kind} {art.id} trained on {len(both)} of these {cfg.cabinets.split} cabinets "
                            f"({', '.join(both[:3])}): they are not unseen",
                            "evaluate under the split it trained for (its cabinets.split_id), or use --split train")


class Evaluator:
    """The worlds of one variant, built once per process (`decoup.rollout`); runs seeded episodes."""

    def __init__(self, cfg, store_root: Path | str, pointcloud: bool = False):
        from decoup.rollout import Rollout

        threads.for_simulation()
        self.cfg = cfg
        store = ArtifactStore(store_root)
        self.specs = catalog.select(cfg.cabinets)
        pol, _, agent = _load_policy(cfg, store)
        vision = cfg.eval.state == "vision"
        obs_mode = "pointcloud" if (pointcloud or vision or cfg.eval.il_policy) else "state"
        body = "direct" if agent != FLOATING else cfg.eval.agent
        estimator = None
        if vision:
            from decoup.vision import artifact as vision_artifact

            estimator = vision_artifact.estimator(store, cfg.eval.vision, cfg.eval.open_margin)
        self.rollout = Rollout(cfg, self.specs, pol, body, obs_mode=obs_mode, estimator=estimator,
                               handle=(list(cfg.eval.handle_offset), cfg.eval.handle_noise))
        self.variant = variant_name(cfg, agent, pol)

    def __call__(self, job: tuple[int, int]) -> tuple[dict, dict]:
        return self.episode(*job)

    def episode(self, s: int, i: int, record_stem: Path | None = None) -> tuple[dict, dict]:
        """(record, trace) of episode i of seed s; trace: per-step joint velocities and hand positions (robot)."""
        ci = i % len(self.specs)
        seed = seeds.evaluation(s, i)
        hooks = [] if record_stem is None else [Recorder(self, record_stem, s, i, seed, ci)]
        res, trace = self.rollout.episode(seed, dict(reconfigure=True, cabinet_index=ci), hooks=hooks)
        record = dict(episode=i, seed=s, reset_seed=seed, cabinet=self.specs[ci].id,
                      drawer=(self.rollout.floating or self.rollout.acting).target_index[0], **res)
        return record, trace

    def close(self) -> None:
        self.rollout.close()


class Recorder(Hook):
    """A rollout hook: the episode as a rerun .rrd + MCAP recording (hand, the floating gripper it follows, point
    cloud, joint velocities, reward)."""

    def __init__(self, ev: Evaluator, stem: Path, s: int, i: int, seed: int, ci: int):
        from decoup.viz.recording import EpisodeRecording

        r = ev.rollout
        meta = dict(variant=ev.variant, seed=s, episode=i, reset_seed=seed, cabinet=ev.specs[ci].id,
                    split=ev.cfg.cabinets.split, controller=ev.cfg.controller.kind if r.tracker else None)
        joints = list(r.acting.robot.model.qp_joints) if r.on_robot else None
        self.rec = EpisodeRecording(stem, meta, joint_names=joints)

    def after_step(self, rollout, t: int, out) -> None:
        from decoup.viz.recording import Frame

        obs, r, _, _, info = out
        u = rollout.acting
        pose = lambda link: (link.pose.p[0].numpy(), link.pose.q[0].numpy())  # noqa: E731
        gripper = pose(rollout.floating.agent.hand) if rollout.tracker is not None else None
        pc = obs["pointcloud"] if isinstance(obs, dict) and "pointcloud" in obs else None
        points = (pc["xyz"][0].numpy(), pc["rgb"][0].numpy(), pc["mask"][0].numpy()) if pc is not None else None
        qdot = u.agent.qp_qvel()[0].numpy() if rollout.on_robot else None
        self.rec.add(Frame(step=t, time_s=t / u.control_freq, hand=pose(u.agent.hand), gripper=gripper,
                           reward=float(r[0]), success=bool(info["success"][0]), joint_vel=qdot, points=points))

    def end(self, rollout, record: dict) -> None:
        self.rec.save()


def _evaluator(cfg_dict: dict, root: str) -> Evaluator:
    """An Evaluator in a worker process (the configuration travels as plain data)."""
    from omegaconf import OmegaConf

    return Evaluator(OmegaConf.create(cfg_dict), root)


def run(cfg) -> int:
    threads.for_simulation()
    store = ArtifactStore(config.outputs_dir(cfg))
    variant, policy_ref = check(cfg, store)
    jobs = [(s, i) for s in cfg.eval.seeds for i in range(cfg.eval.episodes)]
    recorded = jobs[:cfg.eval.record]
    from decoup.artifacts import new_run_id

    rec_dir = store.root / KIND / f".recordings-{new_run_id()}"  # moved into the artifact when it is published
    try:
        return _episodes(cfg, store, variant, policy_ref, jobs, recorded, rec_dir)
    finally:  # published (moved), or interrupted: nothing left beside the artifacts
        shutil.rmtree(rec_dir, ignore_errors=True)


def _episodes(cfg, store, variant, policy_ref, jobs, recorded, rec_dir) -> int:
    results: dict[tuple[int, int], tuple[dict, dict]] = {}
    cost = Cost()
    with progress("episodes") as bar, cost.phase("episodes", unit="env steps") as phase:
        task = bar.add_task(f"eval {variant}", total=len(jobs), status="")

        def done(job, res):
            results[job] = res
            phase.count += res[0]["length"]
            rate = np.mean([r[0]["success"] for r in results.values()])
            bar.update(task, advance=1, status=f"success {rate:.2f}")

        if recorded:  # recorded episodes need the cameras: their own worlds, in this process
            rec_dir.mkdir(parents=True, exist_ok=True)
            ev = Evaluator(cfg, store.root, pointcloud=True)
            try:
                for s, i in recorded:
                    done((s, i), ev.episode(s, i, record_stem=rec_dir / f"{variant}-seed{s}-ep{i:04d}"))
            finally:
                ev.close()
        rest = [j for j in jobs if j not in results]
        for job, res in run_jobs(_evaluator, (config.to_dict(cfg), str(store.root)), rest, cfg.eval.workers):
            done(job, res)
    episodes = [results[j][0] for j in jobs]
    return _publish(cfg, store, variant, policy_ref, episodes, [results[j][1] for j in jobs], rec_dir, cost)


def _publish(cfg, store, variant, policy_ref, episodes, traces, rec_dir, cost) -> int:
    summary = aggregate(episodes, list(cfg.eval.seeds))
    kind = IL_POLICY if cfg.eval.il_policy else POLICY
    parents = {} if policy_ref == "oracle" else {kind: policy_ref}  # its id, also when given as a path elsewhere
    if cfg.eval.state == "vision":
        parents[VISION] = store.resolve(VISION, cfg.eval.vision, verify=False).id
    with store.write(KIND, schema_version=SCHEMA_VERSION, config=config.to_dict(cfg), parents=parents) as w:
        with open(w.dir / "episodes.jsonl", "w") as f:
            for e in episodes:
                f.write(json.dumps(e) + "\n")
        robot = variants.get(variant).tracked  # the controller is what the tracked variants' robot follows with
        info = dict(variant=variant, controller=cfg.controller.kind if robot else None,
                    track=cfg.controller.track if robot else None,
                    state=cfg.eval.state, split=cfg.cabinets.split, train_size=cfg.cabinets.train_size,
                    split_id=cfg.cabinets.split_id, skill=policy_ref, locked_joints=list(cfg.robot.locked_joints),
                    aggregated=summary, per_seed=per_seed(episodes, list(cfg.eval.seeds)),
                    cell=cells.cell_key(config.to_dict(cfg), store, variant, parents,
                                        # those given by path may live in another outputs folder
                                        {k: ref for k, ref in _upstream(cfg).items() if Path(ref).is_dir()}))
        (w.dir / "eval_info.json").write_text(json.dumps(info, indent=2))
        if any(len(t.get("qdot", [])) for t in traces):
            idx = np.concatenate([np.full(len(t["qdot"]), k) for k, t in enumerate(traces)])
            np.savez_compressed(w.dir / "traces.npz", qdot=np.concatenate([t["qdot"] for t in traces]),
                                ee_pos=np.concatenate([t["ee_pos"] for t in traces]), episode=idx)
        if rec_dir.exists():
            shutil.move(str(rec_dir), str(w.dir / "recordings"))
        w.metrics.update(summary)
        w.extra.update(variant=variant, skill=policy_ref)
        w.cost = cost
    _print(variant, cfg, summary, store.root / KIND / w.run_id)
    return 0


def _print(variant, cfg, s, path) -> None:
    table = Table(title=f"{variant} on {cfg.cabinets.split} cabinets, {s['episodes']} episodes, seeds {s['seeds']}")
    cols = [("success", f"{s['success_rate']:.3f}" + (f" ± {s['success_ci95']:.3f}" if np.isfinite(s['success_ci95'])
                                                      else "")),
            ("length", f"{s['mean_length']:.1f}")]
    for key, name, fmt in (("grasp_rate", "grasped", "{:.2f}"), ("hook_rate", "hooked", "{:.2f}"),
                           ("reach_cm", "reach (cm)", "{:.1f}"),
                           ("ee_pos_err_cm", "EE err (cm)", "{:.2f}"), ("ee_rot_err_deg", "EE err (deg)", "{:.2f}"),
                           ("max_qdot", "max |q̇| arm", "{:.2f}"), ("share_at_vel_limit", "at limit", "{:.3f}"),
                           ("base_motion_share", "base share", "{:.2f}"), ("qp_solve_ms_p99", "QP p99 (ms)", "{:.2f}"),
                           ("vision_handle_err_cm", "handle est. err (cm)", "{:.2f}"),
                           ("vision_opening_err_cm", "opening est. err (cm)", "{:.2f}"),
                           ("vision_travel_err_cm", "travel est. − true (cm)", "{:+.1f}"),
                           ("vision_infer_ms", "vision (ms)", "{:.2f}")):
        if key in s:
            cols.append((name, fmt.format(s[key])))
    for name, _ in cols:
        table.add_column(name)
    table.add_row(*[v for _, v in cols])
    console = Console()
    console.print(table)
    console.print(f"artifact: {path}")
