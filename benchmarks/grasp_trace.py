"""Per step of `decoup eval`'s episodes, the grasp test (`ee_close_to_handle`) and what it is made of: each
finger's distance to the handle's grasp box, the fingers' midpoint test, the finger joints, the pads' depth
against the box and the drawer's opening. Shows whether a drawer that opened without `grasped` was hooked (the
fingers outside the box while the drawer moved) or grasped where the test does not see it.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/grasp_trace.py --agent robot --split val --episodes 4 \
        [--policy oracle | <policy artifact: run id, path, latest>] [--seed 0] [--first 0] [--every 5] \
        [--outputs outputs] [key=value ...]

Episode i of seed s is `decoup eval`'s own (same reset seed and cabinet), so a record printed here is the one
eval wrote for that episode. Columns:

    t           step
    q1 q2       finger joint positions (mm; 0 closed, 40 open)
    d1 d2       each finger's distance to the grasp box (cm; 0 = a pad point touches or is inside it)
    mid         the deepest of the midpoints between the two pads, its depth inside the box (cm; > 0 inside, the
                test wants > 0)
    depth       the pads' centre along the approach, from the box centre (cm; + deeper into the cabinet),
                against the box's half depth given in the episode header
    grasp       the test: both d <= 1 cm and mid > 0
    open        the drawer's opening (% of its travel)
    float       (--agent robot) the same test with the floating gripper put where the robot is (its hand, fingers
                and the drawer mirrored, as the tracker does each step): d1 d2 and the test. Equal to the robot's
                when the test reads both bodies' fingers alike.

Rows print every `--every` steps and whenever the test or the finger state (open/closed) changes. Each episode
ends with its record (success, grasped, reach, opened_ungrasped: the share of the travel opened while the fingers
were outside the box, hooked) and where the fingers were when the drawer first moved.
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from decoup import config, seeds
from decoup.rollout import Hook

CLOSED_MM = 20.0  # a finger joint below this counts as closed (open is 40 mm)


def pad_frame(u) -> tuple[torch.Tensor, torch.Tensor]:
    """Both fingers' pad points [2, n, 3] in the target drawer's frame from the grasp box centre (env 0), and the
    approach direction (into the cabinet) in that frame."""
    info = u.last_evaluation
    handle_p, handle_R = info["handle_pos"][0], info["handle_rot"][0]
    pads = u.agent.pad_points_local
    pts = []
    for k, link in enumerate((u.agent.finger1_link, u.agent.finger2_link)):
        T = link.pose.to_transformation_matrix()[0]
        pts.append(pads[k] @ T[:3, :3].T + T[:3, 3])
    local = (torch.stack(pts) - handle_p) @ handle_R
    return local, torch.as_tensor(u.episode_targets[0].fwd, dtype=local.dtype)


def finger_mm(u) -> np.ndarray:
    """The fingers' joint positions (mm), both bodies."""
    if hasattr(u.agent, "finger_index"):
        return u.agent.robot.get_qpos()[0, u.agent.finger_index].numpy() * 1e3
    return u.agent.robot.get_qpos()[0, -2:].numpy() * 1e3


class GraspTrace(Hook):
    def __init__(self, every: int):
        self.every = every

    def reset(self, rollout, obs) -> None:
        u = rollout.acting
        t = u.episode_targets[0]
        fwd = np.asarray(t.fwd)
        half_depth = float(np.abs(fwd) @ np.asarray(u.grasp_half[0]))
        print(f"  cabinet {u.episode_specs[0].id} drawer {u.target_index[0]} handle {t.handle_link or t.link}: box "
              f"half sizes {[round(float(h) * 100, 2) for h in u.grasp_half[0]]} cm (half depth "
              f"{half_depth * 100:.2f}), travel {float(u.travel[0]) * 100:.1f} cm")
        head = f"  {'t':>4} {'q1':>5} {'q2':>5} {'d1':>5} {'d2':>5} {'mid':>6} {'depth':>6} {'grasp':>5} {'open':>5}"
        print(head + ("   float: d1    d2 grasp" if rollout.tracker is not None else ""))
        self.last_key, self.first_move = None, None

    def after_step(self, rollout, t: int, out) -> None:
        from decoup.control.sync import mirror

        info = out[4]
        u = rollout.acting
        d = info["dist_ee_to_handle"][0].numpy() * 100
        close = bool(info["ee_close_to_handle"][0])
        q = finger_mm(u)
        local, fwd = pad_frame(u)
        depth = float(local.mean(dim=(0, 1)) @ fwd) * 100
        opening = float(info["opening_frac"][0])
        if self.first_move is None and opening > 0.02:
            self.first_move = (t, d.copy(), q.copy(), close)
        key = (close, bool((q < CLOSED_MM).all()))
        if t % self.every and key == self.last_key:
            return
        self.last_key = key
        row = (f"  {t:4d} {q[0]:5.1f} {q[1]:5.1f} {d[0]:5.2f} {d[1]:5.2f} "
               f"{float(info['dist_ee_mid_to_handle'][0]) * 100:6.2f} {depth:6.2f} {'yes' if close else '-':>5} "
               f"{opening * 100:5.1f}")
        if rollout.tracker is not None:
            # The tracker mirrors the robot into the floating world at the start of every step, before anything
            # reads it, so mirroring here as well changes no episode.
            f = rollout.floating
            mirror(f, u)
            fi = f.evaluate()
            fd = fi["dist_ee_to_handle"][0].numpy() * 100
            row += f"   {fd[0]:5.2f} {fd[1]:5.2f} {'yes' if bool(fi['ee_close_to_handle'][0]) else '-':>5}"
        print(row)

    def end(self, rollout, record: dict) -> None:
        keys = ("success", "length", "grasped", "hooked", "reach_cm", "opened_ungrasped", "opening")
        print("  record: " + ", ".join(f"{k}={record[k]:.3f}" if isinstance(record[k], float) else f"{k}={record[k]}"
                                      for k in keys if k in record))
        if self.first_move is not None:
            t, d, q, close = self.first_move
            far = "level" if abs(d[0] - d[1]) < 1e-3 else f"finger {int(np.argmax(d)) + 1} farther"
            print(f"  drawer first moved (2% of its travel) at step {t}: d1 {d[0]:.2f} d2 {d[1]:.2f} cm ({far}), "
                  f"fingers {q[0]:.1f} / {q[1]:.1f} mm, grasp test {'yes' if close else 'no'}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--agent", default="robot", choices=("ee", "robot"))
    ap.add_argument("--policy", default="oracle", help="oracle, or a policy artifact (run id, path, latest)")
    ap.add_argument("--split", default="val")
    ap.add_argument("--episodes", type=int, default=4)
    ap.add_argument("--first", type=int, default=0, help="first episode index (eval's numbering)")
    ap.add_argument("--seed", type=int, default=0, help="evaluation seed (eval.seeds)")
    ap.add_argument("--every", type=int, default=5, help="print every n-th step (and every change)")
    ap.add_argument("--outputs", default=None, help="outputs folder holding the policy artifact")
    ap.add_argument("overrides", nargs="*")
    args = ap.parse_args()
    from decoup.stages.evaluate import Evaluator

    overrides = [f"eval.agent={args.agent}", f"eval.policy={args.policy}", f"cabinets.split={args.split}",
                 *([f"outputs_dir={args.outputs}"] if args.outputs else []), *args.overrides]
    cfg = config.load(overrides)
    ev = Evaluator(cfg, config.outputs_dir(cfg))
    try:
        print(f"{ev.variant}, skill {args.policy}, {args.split} split, seed {args.seed}")
        for i in range(args.first, args.first + args.episodes):
            ci = i % len(ev.specs)
            print(f"episode {i} (reset seed {seeds.evaluation(args.seed, i)})")
            ev.rollout.episode(seeds.evaluation(args.seed, i), dict(reconfigure=True, cabinet_index=ci),
                               hooks=[GraspTrace(args.every)])
    finally:
        ev.close()


if __name__ == "__main__":
    main()
