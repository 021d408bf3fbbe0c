"""Re-run the bar-handle episodes of a `results` artifact with the worlds' physics or the skill's commands changed,
and compare episode by episode (what robot-s loses on bar handles).

    .venv/bin/python benchmarks/bar_episodes.py --policy <id> --ref <results id> [--agent robot|ee]
        [--pos-iters 15] [--vel-iters 1] [--sim-freq 100] [--both-worlds] [--act-noise 0.0] [key=value ...]

- `--ref`: the results artifact whose episodes (seed, index) are re-run, only those whose target has a bar handle
  (`--family ''`: every episode); it also gives the split. The policy should be the one it evaluated.
- `--pos-iters`, `--vel-iters`, `--sim-freq`: PhysX solver iterations and physics rate of the robot's world (with
  `--both-worlds` of the floating world as well); ManiSkill's defaults are 15, 1 and our 100 Hz.
- `--act-noise s`: Gaussian noise (std, normalized units) on the skill's six hand commands: how far a skill's
  success depends on its hand landing where it sent it.
- overrides: e.g. `robot.track=reached`.

Prints one JSON line per episode and a summary: successes against the reference's on the same episodes, and the
episodes that flipped.
"""

from __future__ import annotations

import argparse
import json

import torch

from decoup import config
from decoup.artifacts import ArtifactStore
from decoup.sim import catalog
from decoup.sim import env as sim_env
from decoup.stages import evaluate


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--policy", required=True)
    ap.add_argument("--ref", required=True)
    ap.add_argument("--agent", default="robot", choices=["robot", "ee"])
    ap.add_argument("--family", default="bar")
    ap.add_argument("--pos-iters", type=int, default=15)
    ap.add_argument("--vel-iters", type=int, default=1)
    ap.add_argument("--sim-freq", type=int, default=100)
    ap.add_argument("--both-worlds", action="store_true")
    ap.add_argument("--act-noise", type=float, default=0.0)
    ap.add_argument("overrides", nargs="*")
    a = ap.parse_args()

    physics = dict(sim_freq=a.sim_freq, control_freq=20, scene_config=dict(
        solver_position_iterations=a.pos_iters, solver_velocity_iterations=a.vel_iters))
    make_env = sim_env.make_env

    def patched(cfg, *, agent="floating_gripper", **kw):
        if agent == "mobile_panda" or a.both_worlds:
            kw["sim_config"] = physics
        return make_env(cfg, agent=agent, **kw)

    sim_env.make_env = patched  # Evaluator imports it when it builds its worlds
    cfg = config.load([f"eval.agent={a.agent}", f"eval.policy={a.policy}", *a.overrides])
    store = ArtifactStore(config.outputs_dir(cfg))
    ref = store.resolve("results", a.ref)
    split = json.loads(ref.file("eval_info.json").read_text())["split"]
    cfg = config.load([f"eval.agent={a.agent}", f"eval.policy={a.policy}", f"cabinets.split={split}", *a.overrides])
    specs = catalog.load_catalog("default").specs
    rows = [json.loads(line) for line in ref.file("episodes.jsonl").read_text().splitlines() if line]
    rows = [r for r in rows if not a.family or specs[r["cabinet"]].targets()[r["drawer"]].family == a.family]

    ev = evaluate.Evaluator(cfg, config.outputs_dir(cfg))
    if a.act_noise:
        gen, act = torch.Generator().manual_seed(0), ev.driver.act

        def noisy(env, obs):
            x = act(env, obs).clone()
            x[:, :6] += a.act_noise * torch.randn(x.shape[0], 6, generator=gen)
            return x.clamp(-1, 1)

        ev.driver.act = noisy
    flips, ok = [], 0
    for r in rows:
        rec, _ = ev.episode(r["seed"], r["episode"])
        ok += bool(rec["success"])
        if bool(rec["success"]) != bool(r["success"]):
            flips.append(f"{r['seed']}/{r['episode']} {r['cabinet']} {bool(r['success'])}->{bool(rec['success'])}")
        print(json.dumps(dict(seed=r["seed"], episode=r["episode"], cabinet=r["cabinet"], success=bool(rec["success"]),
                              reference=bool(r["success"]))), flush=True)
    ev.close()
    base = sum(bool(r["success"]) for r in rows)
    print(json.dumps(dict(episodes=len(rows), successes=ok, reference_successes=base, flips=flips,
                          physics=physics, both_worlds=a.both_worlds, act_noise=a.act_noise, overrides=a.overrides)))


if __name__ == "__main__":
    main()
