"""`decoup eval`: a skill on the cabinets of a split, n seeds x m episodes, deterministic for given seeds.

Variants (the paper's Table I): `ee-s` (`eval.agent=ee`: the floating gripper itself), `robot-s`
(`eval.agent=robot`: the mobile Panda tracking it through the whole-body controller), `ee-v` / `robot-v`
(`eval.state=vision`: the object part of the state comes from the PointNet ensembles, seeing through the robot's
body cameras), `sac-robot` (a policy trained on the robot itself), and `bc-robot` / `bcq-robot` (`eval.il_policy`:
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
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

from decoup import config, seeds, threads
from decoup.artifacts import PRODUCERS, ArtifactStore
from decoup.errors import UserError
from decoup.progress import progress
from decoup.sim import catalog
from decoup.sim.episode import EpisodeTally
from decoup.sim.joints import ARM_JOINTS, BASE_JOINTS
from decoup.sim.state import LAYOUT, ROBOT_LAYOUT
from decoup.stats import mean_ci95

KIND = "results"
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
        return pol, pol.id, "mobile_panda"
    if cfg.eval.policy == "oracle":
        return None, "oracle", "floating_gripper"
    art = store.resolve(policy_mod.KIND, cfg.eval.policy, schema_version=policy_mod.SCHEMA_VERSION)
    agent = art.manifest.get("agent", "floating_gripper")
    layout = ROBOT_LAYOUT if agent == "mobile_panda" else LAYOUT
    pol = policy_mod.load(store, str(art.path), layout=layout.version)
    if agent == "mobile_panda" and cfg.eval.agent != "robot":
        raise UserError(f"policy {art.id} controls the robot directly (SAC-robot)", "evaluate it with --agent robot")
    return pol, art.id, agent


def variant_name(cfg, policy_agent: str, il_algo: str | None = None) -> str:
    if il_algo:
        return f"{il_algo}-robot"
    if policy_agent == "mobile_panda":
        return "sac-robot"
    return f"{cfg.eval.agent}-{'v' if cfg.eval.state == 'vision' else 's'}"


def check(cfg, store) -> tuple[str, str]:
    """Fail fast, before any simulation: (variant, skill reference)."""
    if cfg.eval.agent == "ee" and cfg.robot.locked_joints:
        raise UserError("robot.locked_joints needs eval.agent=robot", "drop robot.locked_joints or use --agent robot")
    upstream = {"vision": cfg.eval.vision} if cfg.eval.state == "vision" else {}
    if cfg.eval.il_policy:
        upstream["il-policy"] = cfg.eval.il_policy
    elif cfg.eval.policy != "oracle":
        upstream["policy"] = cfg.eval.policy
    check_unseen(cfg, store, upstream)
    pol, ref, agent = _load_policy(cfg, store)
    if cfg.eval.state == "vision":
        from decoup.stages import train_vision

        if agent == "mobile_panda":
            raise UserError("state=vision is for the decoupled skill (ee-v, robot-v), not SAC-robot",
                            "evaluate SAC-robot with eval.state=truth")
        if ref == "oracle":
            raise UserError("the oracle reads the simulator, not the state: state=vision needs a policy",
                            "pass --policy latest (a train-rl artifact)")
        train_vision.load(store, cfg.eval.vision)
    return variant_name(cfg, agent, getattr(pol, "algo", None)), ref


def check_unseen(cfg, store, upstream: dict[str, str]) -> None:
    """Off the train split, the cabinets must be unseen by every model behind the skill (their manifests'
    `trained_on`): a policy trained under split 0 and tested under --split-id 1 would meet 6 of its own."""
    if cfg.cabinets.split == "train":
        return
    ids = {s.id for s in catalog.select(cfg.cabinets)}
    for kind, ref in upstream.items():
        art = store.resolve(kind, ref, verify=False)
        seen = art.manifest.get("trained_on")
        if seen is None:
            raise UserError(f"{kind} {art.id} does not record the cabinets it trained on",
                            f"make it again with this decoup ('{PRODUCERS[kind]}')")
        both = sorted(ids & set(seen))
        if both:
            raise UserError(f"{kind} {art.id} trained on {len(both)} of these {cfg.cabinets.split} cabinets "
                            f"({', '.join(both[:3])}): they are not unseen",
                            "evaluate under the split it trained for (its cabinets.split_id), or use --split train")


class Evaluator:
    """The worlds of one variant, built once per process; runs seeded episodes."""

    def __init__(self, cfg, store_root: Path, pointcloud: bool = False):
        from decoup.control.sync import OracleDriver, PolicyDriver, RobotTracker, VisionDriver
        from decoup.sim.env import make_env, reference_drive
        from decoup.sim.oracle import Oracle

        threads.for_simulation()
        self.cfg = cfg
        store = ArtifactStore(store_root)
        self.specs = catalog.select(cfg.cabinets)
        pol, _, agent = _load_policy(cfg, store)
        vision = cfg.eval.state == "vision"
        obs_mode = "pointcloud" if (pointcloud or vision or cfg.eval.il_policy) else "state"
        self.tracker = None
        drive = getattr(pol, "drive", None)  # a skill acts in a world with the drive it trained with
        if agent == "mobile_panda":  # SAC-robot: the policy drives the robot's joints itself
            self.env = make_env(cfg, agent="mobile_panda", obs_mode=obs_mode, cabinets=self.specs)
            self.float_env = None
        elif cfg.eval.agent == "robot":
            self.float_env = make_env(cfg, cabinets=self.specs, floating_drive=reference_drive(cfg, drive))
            self.env = make_env(cfg, agent="mobile_panda", obs_mode=obs_mode, cabinets=self.specs)
        else:
            self.float_env = self.env = make_env(cfg, obs_mode=obs_mode, cabinets=self.specs, floating_drive=drive)
        if cfg.eval.il_policy:
            from decoup.il.policy import ILDriver

            driver = ILDriver(pol)
        else:
            driver = OracleDriver(Oracle(self.float_env)) if pol is None else PolicyDriver(pol)
        self.variant = variant_name(cfg, agent, getattr(pol, "algo", None))
        self.estimator = None
        if vision:
            from decoup.stages import train_vision

            self.estimator = train_vision.estimator(store, cfg.eval.vision, cfg.eval.open_margin)
            driver = VisionDriver(driver, self.estimator)
        self.driver = driver
        if cfg.eval.agent == "robot" and agent != "mobile_panda":
            joints = BASE_JOINTS + ARM_JOINTS
            self.tracker = RobotTracker(self.float_env, self.env, driver, cfg.eval.controller, cfg.eval.lookahead_k,
                                        cfg.eval.omega1, cfg.eval.omega2,
                                        locked=[joints.index(j) for j in cfg.robot.locked_joints], track=cfg.robot.track)
        self.robot = self.env.unwrapped.robot_uids == "decoup_mobile_panda"

    def episode(self, s: int, i: int, record_stem: Path | None = None) -> tuple[dict, dict]:
        """(record, trace) of episode i of seed s; trace: per-step joint velocities and hand positions (robot)."""
        cfg = self.cfg
        ci = i % len(self.specs)
        seed = seeds.evaluation(s, i)
        options = dict(reconfigure=True, cabinet_index=ci)
        rec = self._recording(record_stem, s, i, seed, ci) if record_stem is not None else None
        if self.tracker is not None:
            on_step = (lambda t, out: rec.add(self._frame(t, out))) if rec else None
            res = self.tracker.run_episode(seed, options, cfg.sim.max_episode_steps, on_step=on_step)
            trace = {k: np.asarray(v, dtype=np.float32) for k, v in self.tracker.trace.items()}
        else:
            res, trace = self._direct_episode(seed, options, rec)
        if self.estimator is not None:
            res["vision_infer_ms"] = float(np.median(self.estimator.infer_s) * 1e3)
            err = np.asarray(self.estimator.errors, dtype=float).reshape(-1, 3)
            for k, name in enumerate(("vision_handle_err_cm", "vision_opening_err_cm", "vision_travel_err_cm")):
                res[name] = float(np.median(err[:, k])) if len(err) else float("nan")  # median over the steps
            self.estimator.infer_s.clear()
            self.estimator.errors.clear()
        u = (self.float_env or self.env).unwrapped
        record = dict(episode=i, seed=s, reset_seed=seed, cabinet=self.specs[ci].id, drawer=u.target_index[0], **res)
        if rec is not None:
            rec.save()
        return record, trace

    def _direct_episode(self, seed: int, options: dict, rec) -> tuple[dict, dict]:
        """The skill acts on this env's own agent: the floating gripper (ee-s, ee-v) or the robot (SAC-robot)."""
        env, driver = self.env, self.driver
        obs, info = env.reset(seed=seed, options=options)
        driver.reset()
        observe = getattr(driver, "observe", None)
        tally = EpisodeTally()
        trace = dict(qdot=[], ee_pos=[])
        for t in range(self.cfg.sim.max_episode_steps):
            if observe is not None:
                observe(obs["pointcloud"])
            out = env.step(driver.act(env.unwrapped, obs))
            obs, r, term, trunc, info = out
            tally.add(r, info)
            if self.robot:
                trace["qdot"].append(env.unwrapped.agent.robot.get_qvel()[0, :11].numpy().astype(np.float32))
                trace["ee_pos"].append(env.unwrapped.hand_pose()[0][0].numpy().astype(np.float32))
            if rec is not None:
                rec.add(self._frame(t, out))
            if bool(term[0]) or bool(trunc[0]):
                break
        res = tally.record()
        trace = {k: np.asarray(v, dtype=np.float32) for k, v in trace.items()}
        if self.robot:
            res["max_qdot"] = float(np.abs(trace["qdot"][:, len(BASE_JOINTS):]).max(initial=0.0))
        return res, trace

    # ---- recordings -------------------------------------------------------------------------------
    def _recording(self, stem: Path, s: int, i: int, seed: int, ci: int):
        from decoup.viz.recording import EpisodeRecording

        meta = dict(variant=self.variant,
                    seed=s, episode=i, reset_seed=seed, cabinet=self.specs[ci].id, split=self.cfg.cabinets.split,
                    controller=self.cfg.eval.controller if self.tracker else None)
        return EpisodeRecording(stem, meta, joint_names=list(BASE_JOINTS + ARM_JOINTS) if self.robot else None)

    def _frame(self, t: int, out):
        from decoup.viz.recording import Frame

        obs, r, _, _, info = out
        u = self.env.unwrapped
        pose = lambda link: (link.pose.p[0].numpy(), link.pose.q[0].numpy())  # noqa: E731
        gripper = pose(self.float_env.unwrapped.agent.hand) if self.tracker is not None else None
        pc = obs["pointcloud"] if isinstance(obs, dict) and "pointcloud" in obs else None
        points = (pc["xyz"][0].numpy(), pc["rgb"][0].numpy(), pc["mask"][0].numpy()) if pc is not None else None
        qdot = u.agent.robot.get_qvel()[0, :11].numpy() if self.robot else None
        return Frame(step=t, time_s=t / u.control_freq, hand=pose(u.agent.hand), gripper=gripper,
                     reward=float(r[0]), success=bool(info["success"][0]), joint_vel=qdot, points=points)

    def close(self) -> None:
        self.env.close()
        if self.float_env is not None and self.float_env is not self.env:
            self.float_env.close()


# ---- process pool: one Evaluator per worker -----------------------------------------------------------
_WORKER: Evaluator | None = None


def _init_worker(cfg_dict: dict, root: str) -> None:
    global _WORKER
    from omegaconf import OmegaConf

    from decoup.processes import die_with_parent

    die_with_parent()
    _WORKER = Evaluator(OmegaConf.create(cfg_dict), Path(root))


def _run_job(job: tuple[int, int]) -> tuple[dict, dict]:
    return _WORKER.episode(*job)


def run(cfg) -> int:
    threads.for_simulation()
    store = ArtifactStore(config.outputs_dir(cfg))
    variant, policy_ref = check(cfg, store)
    jobs = [(s, i) for s in cfg.eval.seeds for i in range(cfg.eval.episodes)]
    recorded = jobs[:cfg.eval.record]
    results: dict[tuple[int, int], tuple[dict, dict]] = {}
    from decoup.artifacts import new_run_id

    rec_dir = store.root / KIND / f".recordings-{new_run_id()}"  # moved into the artifact when it is published
    with progress("episodes") as bar:
        task = bar.add_task(f"eval {variant}", total=len(jobs), status="")

        def done(job, res):
            results[job] = res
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
        if rest and cfg.eval.workers > 1:
            import multiprocessing as mp

            with mp.get_context("spawn").Pool(min(cfg.eval.workers, len(rest)), initializer=_init_worker,
                                              initargs=(config.to_dict(cfg), str(store.root))) as pool:
                for job, res in zip(rest, pool.imap(_run_job, rest)):
                    done(job, res)
        elif rest:
            ev = Evaluator(cfg, store.root)
            try:
                for job in rest:
                    done(job, ev.episode(*job))
            finally:
                ev.close()
    episodes = [results[j][0] for j in jobs]
    return _publish(cfg, store, variant, policy_ref, episodes, [results[j][1] for j in jobs], rec_dir)


def _publish(cfg, store, variant, policy_ref, episodes, traces, rec_dir) -> int:
    import shutil

    summary = aggregate(episodes, list(cfg.eval.seeds))
    kind = "il-policy" if cfg.eval.il_policy else "policy"
    parents = {} if policy_ref == "oracle" else {kind: policy_ref}  # its id, also when given as a path elsewhere
    if cfg.eval.state == "vision":
        parents["vision"] = store.resolve("vision", cfg.eval.vision, verify=False).id
    with store.write(KIND, schema_version=SCHEMA_VERSION, config=config.to_dict(cfg), parents=parents) as w:
        with open(w.dir / "episodes.jsonl", "w") as f:
            for e in episodes:
                f.write(json.dumps(e) + "\n")
        robot = variant.startswith("robot")
        info = dict(variant=variant, controller=cfg.eval.controller if robot else None,
                    track=cfg.robot.track if robot else None,
                    state=cfg.eval.state, split=cfg.cabinets.split, train_size=cfg.cabinets.train_size,
                    split_id=cfg.cabinets.split_id, skill=policy_ref, locked_joints=list(cfg.robot.locked_joints),
                    aggregated=summary, per_seed=per_seed(episodes, list(cfg.eval.seeds)))
        (w.dir / "eval_info.json").write_text(json.dumps(info, indent=2))
        if any(len(t.get("qdot", [])) for t in traces):
            idx = np.concatenate([np.full(len(t["qdot"]), k) for k, t in enumerate(traces)])
            np.savez_compressed(w.dir / "traces.npz", qdot=np.concatenate([t["qdot"] for t in traces]),
                                ee_pos=np.concatenate([t["ee_pos"] for t in traces]), episode=idx)
        if rec_dir.exists():
            shutil.move(str(rec_dir), str(w.dir / "recordings"))
        w.metrics.update(summary)
        w.extra.update(variant=variant, skill=policy_ref)
    _print(variant, cfg, summary, store.root / KIND / w.run_id)
    return 0


def _print(variant, cfg, s, path) -> None:
    table = Table(title=f"{variant} on {cfg.cabinets.split} cabinets, {s['episodes']} episodes, seeds {s['seeds']}")
    cols = [("success", f"{s['success_rate']:.3f}" + (f" ± {s['success_ci95']:.3f}" if np.isfinite(s['success_ci95'])
                                                      else "")),
            ("length", f"{s['mean_length']:.1f}")]
    for key, name, fmt in (("grasp_rate", "grasped", "{:.2f}"), ("reach_cm", "reach (cm)", "{:.1f}"),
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
