"""`decoup sweep a=1,2 b=x,y`: the pipeline over a grid, written as hydra's sweep syntax. Each swept key becomes one
of pipeline.grid's (a swept `seed` becomes pipeline.trainings); the pipeline then schedules every point's steps on
its slots (or as SLURM jobs, pipeline.launcher=slurm) and writes one report. Variants default to ee-s here.
"""

from __future__ import annotations

from decoup import config
from decoup.errors import UserError


def pipeline_overrides(overrides: list[str]) -> list[str]:
    """The pipeline overrides a sweep stands for (hydra's override grammar: a=1,2 b=range(3) ...)."""
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.errors import HydraException

    try:
        parsed = OverridesParser.create().parse_overrides(overrides)
    except HydraException as exc:
        raise UserError(f"bad sweep override: {str(exc).splitlines()[0]}", "write key=v1,v2 (hydra syntax)") from None
    out = []
    for ov, text in zip(parsed, overrides):
        if not ov.is_sweep_override():
            out.append(text)
            continue
        key, values = ov.get_key_element(), ",".join(ov.sweep_string_iterator())
        out.append(f"pipeline.trainings=[{values}]" if key == "seed" else f"+pipeline.grid.{key}=[{values}]")
    if not any(o.startswith("pipeline.variants=") for o in out):
        out.append("pipeline.variants=[ee-s]")
    return out


def run(overrides: list[str]) -> int:
    from decoup.stages import pipeline

    cfg = config.load(pipeline_overrides(overrides))
    config.check_outputs_dir(cfg, pipeline.disk_needed(cfg), "decoup sweep")
    return pipeline.run(cfg)
