"""One progress bar style for long work: count, rate, ETA and a live status (e.g. the success rate so far).

When stderr is not a terminal (a log file, CI), the bar prints a plain status line every `LOG_EVERY_S`
seconds instead, so background runs can be followed with `tail -f`.
"""

from __future__ import annotations

import sys
import time

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    ProgressColumn,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)
from rich.text import Text

LOG_EVERY_S = 30.0


def rate(task) -> float | None:
    """Rich's windowed rate, or the average since the start where the window holds too few updates (work that
    advances in coarse steps, e.g. one collect shard a minute, would otherwise read 0/s)."""
    speed = task.finished_speed or task.speed
    if not speed and task.elapsed and task.completed:
        speed = task.completed / task.elapsed
    return speed


def rate_text(speed: float | None, unit: str) -> str:
    """'12.3 steps/s', or seconds per unit where fewer than one a second (a 25 s episode: '25.0 s/episode')."""
    if not speed:
        return f"      - {unit}/s"
    if speed < 1:
        return f"{1 / speed:7.1f} s/{unit.removesuffix('s')}"
    return f"{speed:7.1f} {unit}/s"


class RateColumn(ProgressColumn):
    def __init__(self, unit: str):
        super().__init__()
        self.unit = unit

    def render(self, task) -> Text:
        return Text(rate_text(rate(task), self.unit), style="cyan")


class _Progress(Progress):
    def __init__(self, *columns, unit: str, **kwargs):
        super().__init__(*columns, **kwargs)
        self.unit = unit
        self._last_log = 0.0
        self._plain = not self.console.is_terminal

    def update(self, task_id, **kwargs):
        super().update(task_id, **kwargs)
        self._log(task_id)

    def advance(self, task_id, advance: float = 1) -> None:
        super().advance(task_id, advance)
        self._log(task_id)

    def _log(self, task_id) -> None:
        now = time.monotonic()
        if self._plain and now - self._last_log >= LOG_EVERY_S:
            self._last_log = now
            t = self._tasks[task_id]
            speed = rate(t) or 0.0
            remaining = t.time_remaining
            if remaining is None and speed and t.total:
                remaining = (t.total - t.completed) / speed
            eta = f"{remaining:.0f}s" if remaining is not None else "-"
            speed_text = rate_text(speed, self.unit).strip()
            print(f"[{t.description}] {t.completed:.0f}/{t.total:.0f} {self.unit}, {speed_text}, "
                  f"eta {eta}, {t.fields.get('status', '')}", file=sys.stderr, flush=True)


def progress(unit: str = "it") -> Progress:
    """Use as `with progress("episodes") as p: t = p.add_task("oracle", total=n, status="")`."""
    return _Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(), RateColumn(unit),
                     TimeElapsedColumn(), TextColumn("eta"), TimeRemainingColumn(), TextColumn("{task.fields[status]}"),
                     unit=unit, console=Console(stderr=True), refresh_per_second=4)
