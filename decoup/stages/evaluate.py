"""`decoup eval`: a skill on the cabinets of a split, n seeds x m episodes, deterministic for given seeds.

Variants: `eval.agent=ee` (the floating gripper itself, the paper's ee-s) and `eval.agent=robot` (the mobile
Panda tracking it through the whole-body controller, robot-s); the skill is a policy artifact or the oracle.
Episode i of seed s uses reset seed s * 100000 + i and cabinet i mod n of the split (target drawer drawn from
the seed). Artifact `results`: episodes.jsonl (one record per episode: seed, cabinet, success, length, return,
controller metrics) and eval_info.json (aggregates; success with a 95% confidence interval across seeds).
"""

from __future__ import annotations

import json

import numpy as np
from rich.console import Console
from rich.table import Table

from decoup import config, threads
from decoup.artifacts import ArtifactStore
from decoup.errors import UserError
from decoup.progress import progress
from decoup.sim import catalog
from decoup.sim.env import make_env
from decoup.sim.joints import ARM_JOINTS, BASE_JOINTS
from decoup.sim.state import LAYOUT, ROBOT_LAYOUT

KIND = "results"
SCHEMA_VERSION = 1
T_975 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306, 9: 2.262}


def mean_ci95(values: list[float]) -> tuple[float, float]:
    """Mean and half-width of the 95% t-interval (nan with one value)."""
    x = np.asarray(values, dtype=float)
    if len(x) < 2:
        return float(x.mean()) if len(x) else float("nan"), float("nan")
    t = T_975.get(len(x) - 1, 1.96)
    return float(x.mean()), float(t * x.std(ddof=1) / np.sqrt(len(x)))


def aggregate(episodes: list[dict], seeds: list[int]) -> dict:
    per_seed = [[e for e in episodes if e["seed"] == s] for s in seeds]
    succ, succ_ci = mean_ci95([np.mean([e["success"] for e in eps]) for eps in per_seed if eps])
    length, length_ci = mean_ci95([np.mean([e["length"] for e in eps]) for eps in per_seed if eps])
    out = dict(episodes=len(episodes), seeds=list(seeds), success_rate=succ, success_ci95=succ_ci,
               mean_length=length, mean_length_ci95=length_ci,
               mean_return=float(np.mean([e["ret"] for e in episodes])))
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

    if cfg.eval.policy == "oracle":
        return None, "oracle", "floating_gripper"
    art = store.resolve(policy_mod.KIND, cfg.eval.policy, schema_version=policy_mod.SCHEMA_VERSION)
    agent = art.manifest.get("agent", "floating_gripper")
    layout = ROBOT_LAYOUT if agent == "mobile_panda" else LAYOUT
    pol = policy_mod.load(store, str(art.path), layout=layout.version)
    if agent == "mobile_panda" and cfg.eval.agent != "robot":
        raise UserError(f"policy {art.id} controls the robot directly (SAC-robot)", "evaluate it with --agent robot")
    return pol, art.id, agent


def run(cfg) -> int:
    from decoup.control.sync import OracleDriver, PolicyDriver, RobotTracker
    from decoup.sim.oracle import Oracle

    threads.for_simulation()
    if cfg.eval.agent == "ee" and cfg.robot.locked_joints:
        raise UserError("robot.locked_joints needs eval.agent=robot", "drop robot.locked_joints or use --agent robot")
    store = ArtifactStore(config.outputs_dir(cfg))
    specs = catalog.select(cfg.cabinets)
    pol, policy_ref, policy_agent = _load_policy(cfg, store)
    float_env = make_env(cfg, cabinets=specs)
    driver = OracleDriver(Oracle(float_env)) if pol is None else PolicyDriver(pol)
    tracker, direct_env = None, float_env
    if policy_agent == "mobile_panda":  # SAC-robot: the policy drives the robot's joints itself
        float_env.close()
        float_env = direct_env = make_env(cfg, agent="mobile_panda", cabinets=specs)
    elif cfg.eval.agent == "robot":
        robot_env = make_env(cfg, agent="mobile_panda", cabinets=specs)
        joints = BASE_JOINTS + ARM_JOINTS
        tracker = RobotTracker(float_env, robot_env, driver, cfg.eval.controller, cfg.eval.lookahead_k,
                               cfg.eval.omega1, cfg.eval.omega2, locked=[joints.index(j) for j in cfg.robot.locked_joints])
    episodes = []
    total = len(cfg.eval.seeds) * cfg.eval.episodes
    with progress("episodes") as bar:
        task = bar.add_task(f"eval {cfg.eval.agent}", total=total, status="")
        for s in cfg.eval.seeds:
            for i in range(cfg.eval.episodes):
                ci = i % len(specs)
                seed = s * 100_000 + i
                options = dict(reconfigure=True, cabinet_index=ci)
                if tracker is not None:
                    res = tracker.run_episode(seed, options, cfg.sim.max_episode_steps)
                else:
                    res = _run_direct_episode(direct_env, driver, seed, options, cfg.sim.max_episode_steps)
                u = direct_env.unwrapped if tracker is None else float_env.unwrapped
                episodes.append(dict(episode=i, seed=s, reset_seed=seed, cabinet=specs[ci].id,
                                     drawer=u.target_index[0], **res))
                rate = np.mean([e["success"] for e in episodes])
                bar.update(task, advance=1, status=f"success {rate:.2f}")
    summary = aggregate(episodes, list(cfg.eval.seeds))
    variant = "sac-robot" if policy_agent == "mobile_panda" else \
        f"{cfg.eval.agent}-s" + ("" if cfg.eval.agent == "ee" else f" ({cfg.eval.controller})")
    parents = {} if policy_ref == "oracle" else {"policy": store.resolve("policy", policy_ref, verify=False).id}
    with store.write(KIND, schema_version=SCHEMA_VERSION, config=config.to_dict(cfg), parents=parents) as w:
        with open(w.dir / "episodes.jsonl", "w") as f:
            for e in episodes:
                f.write(json.dumps(e) + "\n")
        info = dict(variant=variant, split=cfg.cabinets.split, skill=policy_ref, aggregated=summary,
                    locked_joints=list(cfg.robot.locked_joints))
        (w.dir / "eval_info.json").write_text(json.dumps(info, indent=2))
        w.metrics.update(summary)
        w.extra.update(variant=variant, skill=policy_ref)
    _print(variant, cfg, summary, store.root / KIND / w.run_id)
    return 0


def _run_direct_episode(env, driver, seed: int, options: dict, max_steps: int) -> dict:
    """The skill acts on this env's own agent: the floating gripper (ee-s) or the robot (SAC-robot)."""
    obs, info = env.reset(seed=seed, options=options)
    driver.reset()
    success, length, ret, max_qdot = False, 0, 0.0, 0.0
    robot = env.unwrapped.robot_uids == "decoup_mobile_panda"
    for t in range(max_steps):
        obs, r, term, trunc, info = env.step(driver.act(env.unwrapped, obs))
        ret += float(r[0])
        length = t + 1
        success |= bool(info["success"][0])
        if robot:
            max_qdot = max(max_qdot, float(env.unwrapped.agent.robot.get_qvel()[0, 4:11].abs().max()))
        if bool(term[0]) or bool(trunc[0]):
            break
    out = dict(success=success, length=length, ret=ret, opening=float(info["opening_frac"][0]))
    return out | (dict(max_qdot=max_qdot) if robot else {})


def _print(variant, cfg, s, path) -> None:
    table = Table(title=f"{variant} on {cfg.cabinets.split} cabinets, {s['episodes']} episodes, seeds {s['seeds']}")
    cols = [("success", f"{s['success_rate']:.3f}" + (f" ± {s['success_ci95']:.3f}" if np.isfinite(s['success_ci95'])
                                                      else "")),
            ("length", f"{s['mean_length']:.1f}")]
    for key, name, fmt in (("ee_pos_err_cm", "EE err (cm)", "{:.2f}"), ("ee_rot_err_deg", "EE err (deg)", "{:.2f}"),
                           ("max_qdot", "max |q̇| arm", "{:.2f}"), ("share_at_vel_limit", "at limit", "{:.3f}"),
                           ("base_motion_share", "base share", "{:.2f}"), ("qp_solve_ms_p99", "QP p99 (ms)", "{:.2f}")):
        if key in s:
            cols.append((name, fmt.format(s[key])))
    for name, _ in cols:
        table.add_column(name)
    table.add_row(*[v for _, v in cols])
    console = Console()
    console.print(table)
    console.print(f"artifact: {path}")
