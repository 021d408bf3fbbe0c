"""`decoup train-vision`: PointNet ensembles on a `dataset` artifact, one for the static object state (cabinet
pose, fully-open link and handle poses, travel) and one for the dynamic state (link and handle poses now,
opening), as in the paper; beyond it, a third (`vision.handle_points` > 0) sees only the points nearest the
anchor and predicts the handle pose, which replaces the dynamic one's. Validation split by episode, early
stopping, L2 on normalized targets.

The MCAP shards are decoded once into a cached tensor file keyed by the dataset's file hashes
(<outputs_dir>/cache/). Metrics on held-out frames (the validation episodes, or `vision.heldout_dataset`, e.g. one
collected on the val cabinets): handle position error (cm), opening error (cm), handle orientation error (deg),
per member and for the ensemble mean, and the ensemble's spread; also the dynamic ensemble alone and the handle
points' centroid alone, for comparison. Artifact `vision`: <ensemble>.pt, metrics.json, loss_curves.png, the
state layout it predicts.
"""

from __future__ import annotations

import hashlib
import json

import numpy as np
import torch
from rich.console import Console

from decoup import config, threads
from decoup.artifacts import DATASET, ArtifactStore, cache_bytes, cached, require_finite
from decoup.checkpoint import finished
from decoup.cost import Cost
from decoup.errors import UserError
from decoup.processes import raise_if_stopped
from decoup.progress import progress
from decoup.sim import catalog
from decoup.sim.state import DYNAMIC, LAYOUT, STATIC
from decoup.vision.artifact import KIND, SCHEMA_VERSION
from decoup.vision.estimator import SIZES, field_slices, predict_fields
from decoup.vision.pointnet import HANDLE, Ensemble, anchor, nearest, strided


def dataset(store: ArtifactStore, ref: str):
    """A dataset artifact that this vision training can read."""
    from decoup.stages.collect import SCHEMA_VERSION as DATASET_SCHEMA

    return store.resolve(DATASET, ref, schema_version=DATASET_SCHEMA, expect={"state_layout": LAYOUT.version})


def load_frames(store: ArtifactStore, ref: str) -> dict:
    """Decode a dataset artifact into tensors (cached): pts [N, 1200, 9], static [N, 22], dynamic [N, 15],
    episode [N]."""
    art = dataset(store, ref)
    key = hashlib.sha256(json.dumps(art.manifest["files"], sort_keys=True).encode()).hexdigest()[:16]
    cache = store.root / "cache" / f"vision-{key}.pt"
    return cached(cache, lambda: _decode(art)) | {"dataset": art.id}


def _decode(art) -> dict:
    from decoup.viz.mcap_io import read_frames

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
    return data


def positions(fields) -> tuple[int, ...]:
    """Start indices of the xyz part of every pose field (position, quaternion) in a target vector."""
    s = field_slices(fields)
    return tuple(s[f].start for f in fields if f.endswith("_pose"))


def groups(v) -> list[tuple[str, tuple[str, ...], int]]:
    """The ensembles to train: (name, fields, crop)."""
    out = [("static", STATIC, 0), ("dynamic", DYNAMIC, 0)]
    return out + ([("handle", ("handle_pose",), v.handle_points)] if v.handle_points else [])


def open_axis(static: torch.Tensor, dynamic: torch.Tensor, tol: float = 1e-2) -> list[float] | None:
    """The direction in which the drawers open, in their link frame, when every training frame agrees on one
    (the procedural catalog: -x); None otherwise (the estimator then keeps the static ensemble's open poses)."""
    from mani_skill.utils.geometry.rotation_conversions import quaternion_apply, quaternion_invert

    ss, sd = field_slices(STATIC), field_slices(DYNAMIC)
    rem = static[:, ss["travel"]] - dynamic[:, sd["opening"]]
    moving = rem[:, 0] > 0.02  # frames with some travel left, where the direction is well defined
    if not moving.any():
        return None
    world = (static[moving, ss["handle_open_pose"]][:, :3] - dynamic[moving, sd["handle_pose"]][:, :3]) / rem[moving]
    q = dynamic[moving, sd["link_pose"]][:, 3:]
    local = quaternion_apply(quaternion_invert(q / q.norm(dim=1, keepdim=True)), world)
    axis = local.mean(0) / local.mean(0).norm()
    return [round(float(v), 6) for v in axis] if float((local - axis).norm(dim=1).max()) < tol else None


def train_ensemble(cfg, x, anchors, y, fields, crop, tr_idx, va_idx, name, seed, bar, task) -> tuple[Ensemble, list]:
    """x: anchored clouds (cropped to `crop` points already), anchors [N, 3]; y: world-frame targets of `fields`."""
    v = cfg.vision
    ens = Ensemble(v.members, y.shape[1], tuple(v.width), positions=positions(fields), fields=fields, crop=crop,
                   points=v.train_points)
    xv = strided(x[va_idx], ens.points)  # validated on what it sees at inference
    y = ens.relative(y, anchors)
    ens.mean.copy_(y[tr_idx].mean(0))
    ens.std.copy_(y[tr_idx].std(0).clamp(min=1e-3))
    yn = (y - ens.mean) / ens.std
    curves = []
    for m, net in enumerate(ens.members):
        gen = torch.Generator().manual_seed(cfg.seed * 1000 + m + seed)
        opt = torch.optim.Adam(net.parameters(), lr=v.lr)
        best, best_state, bad = float("inf"), None, 0
        for epoch in range(v.epochs):
            raise_if_stopped()
            net.train()
            perm = tr_idx[torch.randperm(len(tr_idx), generator=gen)]
            losses = []
            for i in range(0, len(perm), v.batch_size):
                b = perm[i:i + v.batch_size]
                if len(b) < 2:
                    continue
                xb = x[b]
                if 0 < ens.points < xb.shape[1]:
                    xb = xb[:, torch.randperm(xb.shape[1], generator=gen)[:ens.points]]
                loss = ((net(xb) - yn[b]) ** 2).mean()
                opt.zero_grad()
                loss.backward()
                opt.step()
                losses.append(float(loss.detach()))
            net.eval()
            with torch.no_grad():
                val = float(((net(xv) - yn[va_idx]) ** 2).mean()) if len(va_idx) else float("nan")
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
    s = field_slices(DYNAMIC)
    hp, op = s["handle_pose"], s["opening"]
    pos = (pred[:, hp][:, :3] - true[:, hp][:, :3]).norm(dim=1) * 100
    ang = _quat_angle_deg(pred[:, hp][:, 3:], true[:, hp][:, 3:])
    opening = (pred[:, op] - true[:, op]).abs()[:, 0] * 100
    return dict(handle_pos_err_cm_median=float(pos.median()), handle_pos_err_cm_mean=float(pos.mean()),
                opening_err_cm_median=float(opening.median()), handle_rot_err_deg_median=float(ang.median()))


def held_out_metrics(ensembles: dict, hx: torch.Tensor, hy: torch.Tensor) -> dict:
    """Errors of the dynamic estimate (the dynamic ensemble, its handle pose replaced by the handle ensemble's)
    on held-out clouds hx against their world-frame dynamic state hy."""
    def vectors(est):  # (mean, spread, members), each over DYNAMIC's layout
        return tuple(torch.cat([est[f][i] for f in DYNAMIC], -1) for i in range(3))

    alone = predict_fields(ensembles, ("dynamic",), hx)
    # As StateEstimator combines them (DYNAMIC_GROUPS): the handle ensemble's fields override the dynamic one's.
    mean, spread, members = vectors(alone | predict_fields(ensembles, ("handle",), hx))
    out = dict(ensemble=dynamic_errors(mean, hy))
    if "handle" in ensembles:
        out["dynamic_ensemble_alone"] = dynamic_errors(vectors(alone)[0], hy)
    # What the networks add over their anchor alone (the handle points' centroid) where the handle is seen.
    seen = hx[..., HANDLE].sum(1) > 0
    out["held_out_frames_with_handle_points"] = float(seen.float().mean())
    hp = field_slices(DYNAMIC)["handle_pose"]
    if seen.any():
        base = (anchor(hx[seen]) - hy[seen][:, hp][:, :3]).norm(dim=1) * 100
        pos = dynamic_errors(mean[seen], hy[seen])["handle_pos_err_cm_median"]
        out["handle_seen"] = dict(handle_pos_err_cm_median=pos,
                                  handle_points_centroid_err_cm_median=float(base.median()))
    out["members"] = [dynamic_errors(members[m], hy) for m in range(members.shape[0])]
    out["handle_pos_spread_cm"] = float(spread[:, hp][:, :3].norm(dim=1).mean() * 100)
    return out


def disk_needed(cfg) -> int:
    """The tensor caches of its datasets, and room for its models."""
    store = ArtifactStore(config.outputs_dir(cfg))
    need = 20_000_000
    for ref in (cfg.vision.dataset, cfg.vision.heldout_dataset):
        try:
            need += cache_bytes(store.resolve(DATASET, ref, verify=False)) if ref else 0
        except UserError:  # named by check
            pass
    return need


def check(cfg) -> list[str]:
    """Everything that can fail before training: the datasets exist, are intact and current, and the training one
    holds training cabinets only. The cabinet ids it trains on."""

    store = ArtifactStore(config.outputs_dir(cfg))
    # Held-out cabinets first: that is the mistake to name, whatever else is wrong with the dataset.
    trained_on = catalog.training_data(store.resolve(DATASET, cfg.vision.dataset, verify=False), "train-vision",
                                       "vision.dataset")
    dataset(store, cfg.vision.dataset)
    if cfg.vision.heldout_dataset:
        dataset(store, cfg.vision.heldout_dataset)
    return trained_on


def run(cfg) -> int:
    from decoup.viz.plots import loss_curves

    trained_on = check(cfg)
    threads.for_learning()
    torch.manual_seed(cfg.seed)
    store = ArtifactStore(config.outputs_dir(cfg))
    if finished(store, KIND, cfg, Console(stderr=True).print,
                {DATASET: store.resolve(DATASET, cfg.vision.dataset, verify=False).id}):
        return 0
    cost = Cost()
    with cost.phase("load", unit="frames") as phase:
        data = load_frames(store, cfg.vision.dataset)
        phase.count += len(data["pts"])
    x, episodes = data["pts"], data["episode"]
    eps = torch.unique(episodes)
    gen = torch.Generator().manual_seed(cfg.seed)
    n_val = max(1, int(round(cfg.vision.val_fraction * len(eps)))) if len(eps) > 1 else 0
    val_eps = eps[torch.randperm(len(eps), generator=gen)[:n_val]]
    is_val = torch.isin(episodes, val_eps)
    tr_idx, va_idx = (~is_val).nonzero()[:, 0], is_val.nonzero()[:, 0]
    if cfg.vision.heldout_dataset:
        with cost.phase("load", unit="frames") as phase:
            held = load_frames(store, cfg.vision.heldout_dataset)
            phase.count += len(held["pts"])
        hx, hy, held_name = held["pts"], held["dynamic"], f"held-out dataset {held['dataset']}"
    else:
        hx, hy, held_name = x[va_idx].clone(), data["dynamic"][va_idx], "validation episodes"
    anchors = anchor(x)
    x[..., :3] -= anchors[:, None]  # in place: the dataset can be large
    targets = {f: data[k][:, sl] for k, fields in (("static", STATIC), ("dynamic", DYNAMIC))
               for f, sl in field_slices(fields).items()}
    plan = groups(cfg.vision)
    ensembles, curves = {}, []
    with progress("epochs") as bar, cost.phase("train", unit="epochs") as phase:
        task = bar.add_task("train-vision", total=len(plan) * cfg.vision.members * cfg.vision.epochs, status="")
        for i, (name, fields, crop) in enumerate(plan):
            y = torch.cat([targets[f] for f in fields], 1)
            ensembles[name], c = train_ensemble(cfg, nearest(x, crop), anchors, y, fields, crop, tr_idx, va_idx,
                                                name, 500 * i, bar, task)
            curves += c
            phase.count += len(c)  # member-epochs run (patience ends some early)
    axis = open_axis(data["static"][tr_idx], data["dynamic"][tr_idx])
    metrics = dict(frames=len(x), train_frames=len(tr_idx), held_out=held_name, held_out_frames=len(hx))
    if len(hx):
        with cost.phase("held-out errors", unit="frames") as phase:
            metrics |= held_out_metrics(ensembles, hx, hy)
            phase.count += len(hx)
    require_finite("train-vision", {name: ens.state_dict() for name, ens in ensembles.items()},
                   "lower vision.lr or check vision.val_fraction and the dataset's size, then train again")
    parents = {DATASET: data["dataset"]}
    with store.write(KIND, schema_version=SCHEMA_VERSION, config=config.to_dict(cfg), parents=parents) as w:
        for name, ens in ensembles.items():
            torch.save(dict(state_dict=ens.state_dict(), fields=list(ens.fields), crop=ens.crop, points=ens.points,
                            members=cfg.vision.members, width=list(cfg.vision.width),
                            out_dim=sum(SIZES[f] for f in ens.fields), positions=list(ens.positions)),
                       w.dir / f"{name}.pt")
        (w.dir / "metrics.json").write_text(json.dumps(metrics, indent=2))
        loss_curves(curves, w.dir / "loss_curves.png")
        w.metrics.update({k: v for k, v in metrics.items() if k != "members"})
        w.extra.update(state_layout=LAYOUT.version, static_fields=list(STATIC), dynamic_fields=list(DYNAMIC),
                       ensembles={name: list(ens.fields) for name, ens in ensembles.items()}, open_axis=axis,
                       trained_on=trained_on)
        w.cost = cost
    e = metrics.get("ensemble", {})
    Console().print(f"vision: {store.root / KIND / w.run_id}  (held-out: {held_name}, handle position error "
                    f"median {e.get('handle_pos_err_cm_median', float('nan')):.2f} cm, opening "
                    f"{e.get('opening_err_cm_median', float('nan')):.2f} cm)")
    return 0
