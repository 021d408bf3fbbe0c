"""What a stage costs: wall-clock, CPU time and the rate of its work per phase, recorded in the artifact's manifest
(`cost`) so that every change shows its cost beside its effect (`decoup report`, "Where the time went").

    cost = Cost()
    with cost.phase("episodes", unit="episodes") as p:
        ...
        p.count += 1
    writer.extra["cost"] = cost.summary()

CPU time is this process's and that of its children that have ended (worker processes), so CPU / wall above 1
means work ran in parallel. A resumed run carries the cost of its earlier invocations (`carry`, from its
checkpoint), so the manifest tells what the whole artifact cost.
"""

from __future__ import annotations

import contextlib
import os
import time
from dataclasses import asdict, dataclass


def cpu_seconds() -> float:
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


@dataclass
class Phase:
    unit: str = ""
    wall_s: float = 0.0
    cpu_s: float = 0.0
    count: float = 0.0  # units of work done in the phase (env steps, updates, episodes, frames)


class Cost:
    def __init__(self):
        self.phases: dict[str, Phase] = {}
        self.before_wall = self.before_cpu = 0.0
        self.invocations = 1
        self.t0, self.c0 = time.perf_counter(), cpu_seconds()

    def carry(self, state: dict | None) -> None:
        """Add what earlier invocations of a resumed run cost (their `state()`, from its checkpoint)."""
        if not state:
            return
        self.before_wall += state["wall_s"]
        self.before_cpu += state["cpu_s"]
        self.invocations += state["invocations"]
        for name, p in state["phases"].items():
            mine = self.phases.setdefault(name, Phase(unit=p["unit"]))
            mine.wall_s, mine.cpu_s, mine.count = mine.wall_s + p["wall_s"], mine.cpu_s + p["cpu_s"], \
                mine.count + p["count"]

    @contextlib.contextmanager
    def phase(self, name: str, unit: str = ""):
        """Time the block as (part of) phase `name`; the yielded Phase's `count` is the work done in it."""
        p = self.phases.setdefault(name, Phase(unit=unit))
        t, c = time.perf_counter(), cpu_seconds()
        try:
            yield p
        finally:
            p.wall_s += time.perf_counter() - t
            p.cpu_s += cpu_seconds() - c

    def state(self) -> dict:
        """For a checkpoint: what a resumed run starts from."""
        return dict(wall_s=self.before_wall + time.perf_counter() - self.t0,
                    cpu_s=self.before_cpu + cpu_seconds() - self.c0, invocations=self.invocations,
                    phases={k: asdict(p) for k, p in self.phases.items()})

    def summary(self) -> dict:
        """The manifest's `cost`: totals, and per phase its wall, CPU, share of the wall-clock and rate."""
        s = self.state()
        wall = max(s["wall_s"], 1e-9)
        phases = {}
        for name, p in self.phases.items():
            row = dict(wall_s=round(p.wall_s, 2), cpu_s=round(p.cpu_s, 2), share=round(p.wall_s / wall, 3))
            if p.count:
                row |= dict(count=round(p.count, 3), unit=p.unit, per_s=round(p.count / max(p.wall_s, 1e-9), 3))
            phases[name] = row
        return dict(wall_s=round(s["wall_s"], 2), cpu_s=round(s["cpu_s"], 2), invocations=s["invocations"],
                    phases=phases)
