"""Can SAPIEN open a Vulkan device and render? Run as `python -m decoup.sim.vulkan_probe` in a subprocess:
a broken driver can abort the process, and the caller must survive to tell the user the fix.

Prints one JSON line: {"ok": bool, "device": name, "kind": "gpu"|"lavapipe"|..., "error": str}.
"""

from __future__ import annotations

import json
import subprocess
import sys


def probe_in_process(device: str = "auto") -> dict:
    import numpy as np
    import sapien

    summary = sapien.render.get_device_summary()
    names = [ln.split(":", 1)[1].strip() for ln in summary.splitlines() if ln.startswith(("GPU:", "CPU:"))]
    sapien_device = sapien.Device("cpu" if device == "cpu" else "cuda" if device == "gpu" else "auto") \
        if device != "auto" else None
    system = sapien.render.RenderSystem(sapien_device) if sapien_device else sapien.render.RenderSystem()
    scene = sapien.Scene([sapien.physx.PhysxCpuSystem(), system])
    builder = scene.create_actor_builder()
    builder.add_box_collision(half_size=[0.1, 0.1, 0.1])
    builder.add_box_visual(half_size=[0.1, 0.1, 0.1], material=[0.8, 0.2, 0.2])
    box = builder.build(name="box")
    box.set_pose(sapien.Pose([0, 0, 0.5]))
    scene.add_ground(0)
    scene.set_ambient_light([0.5, 0.5, 0.5])
    cam = scene.add_camera("probe", 32, 32, 1.0, 0.01, 10.0)
    cam.set_local_pose(sapien.Pose([-1.0, 0, 0.5]))
    for _ in range(10):
        scene.step()
    scene.update_render()
    cam.take_picture()
    rgba = cam.get_picture("Color")
    fell = float(box.get_pose().p[2]) < 0.5
    name = names[0] if names else "unknown"
    kind = "lavapipe" if "llvmpipe" in name.lower() else "gpu"
    return {"ok": bool(np.isfinite(rgba).all()) and fell, "device": name, "kind": kind,
            "physics_ok": fell, "render_shape": list(rgba.shape), "error": ""}


def probe(device: str = "auto", timeout: float = 120.0) -> dict:
    """Run the probe in a fresh interpreter; never raises."""
    try:
        out = subprocess.run([sys.executable, "-m", "decoup.sim.vulkan_probe", device], capture_output=True,
                             text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return {"ok": False, "device": "", "kind": "", "error": f"probe timed out after {timeout:.0f}s"}
    for line in reversed(out.stdout.strip().splitlines()):
        if line.startswith("{"):
            return json.loads(line)
    tail = (out.stderr.strip().splitlines() or [f"exit code {out.returncode}"])[-1]
    return {"ok": False, "device": "", "kind": "", "error": f"SAPIEN crashed opening Vulkan ({tail})"}


def render_device_for(render_backend: str) -> str:
    """ManiSkill's render_backend for our config value: 'auto' takes the GPU when there is one, else lavapipe."""
    if render_backend != "auto":
        return render_backend
    import sapien

    summary = sapien.render.get_device_summary()
    return "gpu" if ("cudaId:    -1" not in summary and "GPU:" in summary) else "cpu"


def main() -> int:
    device = sys.argv[1] if len(sys.argv) > 1 else "auto"
    try:
        result = probe_in_process(device)
    except Exception as exc:  # noqa: BLE001 - every failure becomes a report
        result = {"ok": False, "device": "", "kind": "", "error": f"{type(exc).__name__}: {exc}".splitlines()[0]}
    print(json.dumps(result))
    return 0 if result["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
