"""`decoup cabinets preview`: a PNG contact sheet of the selected cabinets, rendered by SAPIEN, each with its
target drawer half open and the drawer id, size and handle family written under it. Artifact `cabinet-preview`.
"""

from __future__ import annotations

import numpy as np
from PIL import Image, ImageDraw
from rich.console import Console

from decoup import config, threads
from decoup.artifacts import PREVIEW, ArtifactStore
from decoup.progress import progress
from decoup.sim import catalog
from decoup.sim.env import make_env

SCHEMA_VERSION = 1
LABEL_H = 30


def frame_camera(env, spec) -> None:
    """Point the render camera at the cabinet from the front-left, far enough to see all of it."""
    import sapien
    from mani_skill.utils import sapien_utils

    size = max(spec.width, spec.height, 0.6)
    eye = np.array([-1.55 * size - 0.5, -0.9 * size - 0.2, spec.height * 0.8 + 0.45])
    target = np.array([-spec.depth / 2, 0.0, spec.height / 2])
    pose = sapien_utils.look_at(eye=eye.tolist(), target=target.tolist())
    cam = env.unwrapped._human_render_cameras["render_camera"]
    cam.camera.set_local_pose(sapien.Pose(pose.raw_pose[0, :3].numpy(), pose.raw_pose[0, 3:].numpy()))


def check(cfg) -> None:
    """Everything that can fail before the simulation starts: the cabinets exist."""
    catalog.select(cfg.cabinets)


def run(cfg) -> int:
    threads.for_simulation()
    import torch

    specs = catalog.select(cfg.cabinets)
    size = cfg.preview.size
    env = make_env(cfg, cabinets=specs, render_mode="rgb_array",
                   human_render_camera_configs=dict(width=size, height=size, shader_pack=cfg.preview.shader))
    tiles = []
    with progress("cabinets") as bar:
        task = bar.add_task("preview", total=len(specs), status="")
        for ci, spec in enumerate(specs):
            k = ci % len(spec.drawers)
            env.reset(seed=cfg.seed + ci, options=dict(reconfigure=True, cabinet_index=ci, target_drawer=k))
            u = env.unwrapped
            qpos = u.cabinet.get_qpos().clone()
            qpos[:, u.target_link.joint.active_index[0]] = 0.5 * spec.drawers[k].travel
            u.cabinet.set_qpos(qpos)
            frame_camera(env, spec)
            u.scene.update_render()
            img = env.render()
            img = img[0].cpu().numpy() if isinstance(img, torch.Tensor) else np.asarray(img)[0]
            tiles.append((Image.fromarray(img.astype(np.uint8)), f"{spec.id}  {len(spec.drawers)} dr  "
                                                                  f"{','.join(spec.handle_families)}"))
            bar.update(task, advance=1, status=spec.id)
    env.close()
    cols = min(cfg.preview.cols, len(tiles))
    rows = (len(tiles) + cols - 1) // cols
    sheet = Image.new("RGB", (cols * size, rows * (size + LABEL_H)), "white")
    draw = ImageDraw.Draw(sheet)
    for i, (img, label) in enumerate(tiles):
        x, y = (i % cols) * size, (i // cols) * (size + LABEL_H)
        sheet.paste(img.resize((size, size)), (x, y))
        draw.text((x + 4, y + size + 8), label, fill="black")
    store = ArtifactStore(config.outputs_dir(cfg))
    with store.write(PREVIEW, schema_version=SCHEMA_VERSION, config=config.to_dict(cfg)) as w:
        sheet.save(w.dir / "contact_sheet.png")
        w.metrics.update(cabinets=[s.id for s in specs])
    Console().print(f"contact sheet: {store.root / 'cabinet-preview' / w.run_id / 'contact_sheet.png'}")
    return 0
