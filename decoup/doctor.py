"""`decoup doctor`: is this machine ready? Each check prints one line; each failure prints a remedy line."""

from __future__ import annotations

import importlib.metadata as md
import os

from rich.console import Console

from decoup.sim.vulkan_probe import probe

PACKAGES = ["decoup", "mani-skill", "sapien", "torch", "torchrl", "tensordict", "hydra-core", "placo", "rerun-sdk",
            "mcap", "gymnasium", "numpy"]

LAVAPIPE_FIX = ("no usable Vulkan device: run scripts/setup.sh (Debian 12: installs Mesa lavapipe from "
                "bookworm-backports; Ubuntu >= 24.04: apt install mesa-vulkan-drivers libvulkan1), or install your "
                "GPU's Vulkan driver")


def run(cfg) -> int:
    console = Console(highlight=False)
    failures: list[str] = []

    console.print("[bold]packages[/bold]")
    for name in PACKAGES:
        try:
            console.print(f"  {name:<12} {md.version(name)}")
        except md.PackageNotFoundError:
            console.print(f"  {name:<12} [red]missing[/red]")
            failures.append(f"{name} is not installed: run scripts/setup.sh (or pip install -e '.[dev]')")

    console.print("[bold]vulkan + physics + render[/bold] (10 physics steps, one 32x32 picture, in a subprocess)")
    result = probe(cfg.sim.render_backend)
    if result["ok"]:
        console.print(f"  device       {result['device']} ({result['kind']})")
        console.print("  check        ok: 10 physics steps, render finite")
    else:
        console.print(f"  [red]failed[/red]       {result['error'] or 'physics or render check failed'}")
        failures.append(LAVAPIPE_FIX)

    console.print("[bold]torch[/bold]")
    try:
        import torch

        cuda = torch.cuda.is_available()
        console.print(f"  threads      {torch.get_num_threads()} (cpu cores: {os.cpu_count()})")
        console.print(f"  device       {'cuda: ' + torch.cuda.get_device_name(0) if cuda else 'cpu'}")
        if cfg.device == "cuda" and not cuda:
            failures.append("device=cuda but torch sees no CUDA device: use device=auto or install a CUDA torch build")
    except ImportError:
        failures.append("torch is not installed: run scripts/setup.sh")

    if failures:
        for fix in failures:
            console.print(f"[red]doctor: {fix}[/red]")
        return 2
    console.print("[green]doctor: all checks passed[/green]")
    return 0
