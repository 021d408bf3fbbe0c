"""`decoup train-vision`: two PointNet ensembles on a `dataset` artifact, one for the static object state
(cabinet pose, fully-open link and handle poses, travel) and one for the dynamic state (link and handle poses
now, opening). Validation split by episode, early stopping, L2 on normalized targets.

The MCAP shards are decoded once into a cached tensor file keyed by the dataset's file hashes
(<outputs_dir>/cache/). Metrics on held-out frames (the validation episodes, or `vision.test_dataset`, e.g. one
collected on the test cabinets): handle position error (cm), opening error (cm), handle orientation error (deg),
per member and for the ensemble mean, and the ensemble's spread. Artifact `vision`: static.pt, dynamic.pt,
metrics.json, loss_curves.png, the state layout it predicts.
"""

from __future__ import annotations

import hashlib
import json

import numpy as np
import torch
from rich.console import Console

from decoup import config
from decoup.artifacts import ArtifactStore
from decoup.progress import progress
from decoup.sim.state import DYNAMIC, LAYOUT, STATIC
from decoup.vision.pointnet import HANDLE, Ensemble, anchor

KIND = "vision"
SCHEMA_VERSION = 2  # 2: clouds anchored, positions predicted relative to the anchor
SIZES = dict(LAYOUT.fields)


def load_frames(store: ArtifactStore, ref: str) -> dict:
    """Decode a dataset artifact into tensors (cached): pts [N, 1200, 9], static [N, 22], dynamic [N, 15], episode [N]."""
    from decoup.stages.collect import KIND as DATASET
    from decoup.stages.collect import SCHEMA_VERSION as DATASET_SCHEMA
    from decoup.viz.mcap_io import read_frames

    art = store.resolve(DATASET, ref, schema_version=DATASET_SCHEMA, expect={"state_layout": LAYOUT.version})
    key = hashlib.sha256(json.dumps(art.manifest["files"], sort_keys=True).encode()).hexdigest()[:16]
    cache = store.root / "cache" / f"vision-{key}.pt"
    if cache.exists():
        return torch.load(cache, weights_only=False) | {"dataset": art.id}
    info = json.loads(art.file("info.json").read_text())
    pts, static, dynamic, episode = [], [], [], []
    for shard in info["shards"]:
        for fr in read_frames(art.file(shard["file"])):
            pts.append(np.concatenate([fr["xyz"], fr["rgb"], fr["mask"].astype(np.float32)], 1))
            static.append(np.concatenate([fr["state"][k] for k in STATIC]))
            dynamic.append(np.concatenate([fr["state"][k] for k in DYNAMIC]))
            episode.append(fr["episode"])
    data = dict(pts=torch.as_tensor(np.stack(pts), dtype=torch.float32),
                static=torch.as_tensor(np.stack(static)), dynamic=torch.as_tensor(np.stack(dynamic)),
                episode=torch.as_tensor(episode))
    cache.parent.mkdir(parents=True, exist_ok=True)
    tmp = cache.with_suffix(".tmp")
    torch.save(data, tmp)
    tmp.replace(cache)
    return data | {"dataset": art.id}


def _slices(fields) -> dict[str, slice]:
    out, i = {}, 0
    for f in fields:
        out[f] = slice(i, i + SIZES[f])
        i += SIZES[f]
    return out


def positions(fields) -> tuple[int, ...]:
    """Start indices of the xyz part of every pose field (position, quaternion) in a target vector."""
    s = _slices(fields)
    return tuple(s[f].start for f in fields if f.endswith("_pose"))


def train_ensemble(cfg, x, anchors, y, fields, tr_idx, va_idx, name, bar, task) -> tuple[Ensemble, list[dict]]:
    """x: anchored clouds, anchors [N, 3]; y: world-frame targets of `fields`."""
    v = cfg.vision
    ens = Ensemble(v.members, y.shape[1], tuple(v.width), positions=positions(fields))
    y = ens.relative(y, anchors)
    ens.mean.copy_(y[tr_idx].mean(0))
    ens.std.copy_(y[tr_idx].std(0).clamp(min=1e-3))
    yn = (y - ens.mean) / ens.std
    curves = []
    for m, net in enumerate(ens.members):
        gen = torch.Generator().manual_seed(cfg.seed * 1000 + m + (0 if name == "static" else 500))
        opt = torch.optim.Adam(net.parameters(), lr=v.lr)
        best, best_state, bad = float("inf"), None, 0
        for epoch in range(v.epochs):
            net.train()
            perm = tr_idx[torch.randperm(len(tr_idx), generator=gen)]
            losses = []
            for i in range(0, len(perm), v.batch_size):
                b = perm[i:i + v.batch_size]
                if len(b) < 2:
                    continue
                xb = x[b]
                if 0 < v.train_points < xb.shape[1]:
                    xb = xb[:, torch.randperm(xb.shape[1], generator=gen)[:v.train_points]]
                loss = ((net(xb) - yn[b]) ** 2).mean()
                opt.zero_grad()
                loss.backward()
                opt.step()
                losses.append(float(loss.detach()))
            net.eval()
            with torch.no_grad():
                val = float(((net(x[va_idx]) - yn[va_idx]) ** 2).mean()) if len(va_idx) else float("nan")
            curves.append(dict(ensemble=name, member=m, epoch=epoch, train=float(np.mean(losses)), val=val))
            bar.update(task, advance=1, status=f"{name} #{m} val {val:.3f}")
            if val < best - 1e-4:
                best, best_state, bad = val, {k: t.clone() for k, t in net.state_dict().items()}, 0
            else:
                bad += 1
                if bad >= v.patience:
                    bar.update(task, advance=v.epochs - epoch - 1)
                    break
        if best_state is not None:
            net.load_state_dict(best_state)
    return ens, curves


def _quat_angle_deg(q1: torch.Tensor, q2: torch.Tensor) -> torch.Tensor:
    q1 = q1 / q1.norm(dim=-1, keepdim=True).clamp(min=1e-8)
    q2 = q2 / q2.norm(dim=-1, keepdim=True).clamp(min=1e-8)
    return torch.rad2deg(2 * torch.arccos((q1 * q2).sum(-1).abs().clamp(max=1.0)))


def dynamic_errors(pred: torch.Tensor, true: torch.Tensor) -> dict:
    s = _slices(DYNAMIC)
    hp, op = s["handle_pose"], s["opening"]
    pos = (pred[:, hp][:, :3] - true[:, hp][:, :3]).norm(dim=1) * 100
    ang = _quat_angle_deg(pred[:, hp][:, 3:], true[:, hp][:, 3:])
    opening = (pred[:, op] - true[:, op]).abs()[:, 0] * 100
    return dict(handle_pos_err_cm_median=float(pos.median()), handle_pos_err_cm_mean=float(pos.mean()),
                opening_err_cm_median=float(opening.median()), handle_rot_err_deg_median=float(ang.median()))


def run(cfg) -> int:
    from decoup.viz.plots import loss_curves

    torch.manual_seed(cfg.seed)
    store = ArtifactStore(config.outputs_dir(cfg))
    data = load_frames(store, cfg.vision.dataset)
    x, episodes = data["pts"], data["episode"]
    eps = torch.unique(episodes)
    gen = torch.Generator().manual_seed(cfg.seed)
    n_val = max(1, int(round(cfg.vision.val_fraction * len(eps)))) if len(eps) > 1 else 0
    val_eps = eps[torch.randperm(len(eps), generator=gen)[:n_val]]
    is_val = torch.isin(episodes, val_eps)
    tr_idx, va_idx = (~is_val).nonzero()[:, 0], is_val.nonzero()[:, 0]
    if cfg.vision.test_dataset:
        held = load_frames(store, cfg.vision.test_dataset)
        hx, hy, held_name = held["pts"], held["dynamic"], f"test dataset {held['dataset']}"
    else:
        hx, hy, held_name = x[va_idx].clone(), data["dynamic"][va_idx], "validation episodes"
    anchors = anchor(x)
    x[..., :3] -= anchors[:, None]  # in place: the dataset can be large
    with progress("epochs") as bar:
        task = bar.add_task("train-vision", total=2 * cfg.vision.members * cfg.vision.epochs, status="")
        static, c1 = train_ensemble(cfg, x, anchors, data["static"], STATIC, tr_idx, va_idx, "static", bar, task)
        dynamic, c2 = train_ensemble(cfg, x, anchors, data["dynamic"], DYNAMIC, tr_idx, va_idx, "dynamic", bar,
                                     task)
    metrics = dict(frames=len(x), train_frames=len(tr_idx), held_out=held_name, held_out_frames=len(hx))
    if len(hx):
        mean, spread, members = dynamic.predict(hx)
        metrics["ensemble"] = dynamic_errors(mean, hy)
        # What the network adds over its anchor alone (the handle points' centroid) where the handle is seen.
        seen = hx[..., HANDLE].sum(1) > 0
        metrics["held_out_frames_with_handle_points"] = float(seen.float().mean())
        if seen.any():
            pos = dynamic_errors(mean[seen], hy[seen])["handle_pos_err_cm_median"]
            base = (anchor(hx[seen]) - hy[seen][:, _slices(DYNAMIC)["handle_pose"]][:, :3]).norm(dim=1) * 100
            metrics["handle_seen"] = dict(handle_pos_err_cm_median=pos,
                                          handle_points_centroid_err_cm_median=float(base.median()))
        metrics["members"] = [dynamic_errors(members[m], hy) for m in range(members.shape[0])]
        metrics["handle_pos_spread_cm"] = float(spread[:, _slices(DYNAMIC)["handle_pose"]][:, :3].norm(dim=1).mean()
                                                * 100)
    parents = {"dataset": data["dataset"]}
    with store.write(KIND, schema_version=SCHEMA_VERSION, config=config.to_dict(cfg), parents=parents) as w:
        for name, ens, fields in (("static", static, STATIC), ("dynamic", dynamic, DYNAMIC)):
            torch.save(dict(state_dict=ens.state_dict(), fields=list(fields), members=cfg.vision.members,
                            width=list(cfg.vision.width), out_dim=sum(SIZES[f] for f in fields),
                            positions=list(ens.positions)), w.dir / f"{name}.pt")
        (w.dir / "metrics.json").write_text(json.dumps(metrics, indent=2))
        loss_curves(c1 + c2, w.dir / "loss_curves.png")
        w.metrics.update({k: v for k, v in metrics.items() if k != "members"})
        w.extra.update(state_layout=LAYOUT.version, static_fields=list(STATIC), dynamic_fields=list(DYNAMIC))
    e = metrics.get("ensemble", {})
    Console().print(f"vision: {store.root / KIND / w.run_id}  (held-out: {held_name}, handle position error "
                    f"median {e.get('handle_pos_err_cm_median', float('nan')):.2f} cm, opening "
                    f"{e.get('opening_err_cm_median', float('nan')):.2f} cm)")
    return 0


def load(store: ArtifactStore, ref: str = "latest", layout: str = LAYOUT.version) -> dict[str, Ensemble]:
    """The two ensembles of a vision artifact; refused when it predicts another state layout."""
    art = store.resolve(KIND, ref, schema_version=SCHEMA_VERSION, expect={"state_layout": layout})
    out = {}
    for name in ("static", "dynamic"):
        blob = torch.load(art.file(f"{name}.pt"), weights_only=False)
        ens = Ensemble(blob["members"], blob["out_dim"], tuple(blob["width"]), positions=tuple(blob["positions"]))
        ens.load_state_dict(blob["state_dict"])
        out[name] = ens
    return out
