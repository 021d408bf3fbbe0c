"""`decoup sweep`: hydra multirun jobs, each one `decoup pipeline` for its configuration (conf/sweep.yaml).

Every combination is checked before anything is launched, so a bad key fails in one line instead of in N jobs.
The jobs share outputs_dir (artifacts have unique ids; each job's finished steps are in the pipeline ledger), and
one report gathers them after the last job.
"""

from __future__ import annotations

import itertools
import sys

import hydra
from omegaconf import DictConfig

from decoup import config
from decoup.errors import UserError

HYDRA_PREFIXES = ("hydra/", "hydra.", "+hydra", "~hydra")


def combinations(overrides: list[str]) -> list[list[str]]:
    """The job overrides a sweep expands to (hydra's own override grammar: a=1,2 b=range(3) ...)."""
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.errors import HydraException

    try:
        parsed = OverridesParser.create().parse_overrides(overrides)
    except HydraException as exc:
        raise UserError(f"bad sweep override: {str(exc).splitlines()[0]}", "write key=v1,v2 (hydra syntax)") from None
    axes = []
    for ov in parsed:
        key = ov.get_key_element()
        values = list(ov.sweep_string_iterator()) if ov.is_sweep_override() else [ov.get_value_element_as_str()]
        axes.append([f"{key}={v}" for v in values])
    return [list(c) for c in itertools.product(*axes)]


@hydra.main(config_path=str(config.CONF_DIR), config_name="sweep", version_base="1.3")
def _job(cfg: DictConfig) -> int:
    import multiprocessing

    from decoup.stages import pipeline

    # joblib's loky workers mark their start method "loky", which the stages' own spawn-started worker processes
    # would try (and fail) to reuse.
    multiprocessing.set_start_method("spawn", force=True)
    config.validate(cfg)
    return pipeline.run(cfg)


def run(overrides: list[str]) -> int:
    job_overrides = [o for o in overrides if not o.startswith(HYDRA_PREFIXES)]
    cfgs = [config.load(["pipeline.report=false", *combo]) for combo in combinations(job_overrides)]
    config._register_schema()
    argv, sys.argv = sys.argv, ["decoup sweep", "--multirun", *overrides]
    try:
        _job()
    finally:
        sys.argv = argv
    from decoup.stages import report

    return report.run(cfgs[0])
