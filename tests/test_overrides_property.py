"""Any override a user can type ends in a configuration or a one-line UserError, never a traceback (hypothesis):
for the configuration alone, and for every stage's checks before it runs (`--check`)."""

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from decoup import config
from decoup.errors import UserError
from tests.conftest import run_main


def _keys(node, prefix=""):
    for k, v in node.items():
        yield from _keys(v, f"{prefix}{k}.") if isinstance(v, dict) else [f"{prefix}{k}"]


KEYS = sorted(_keys(config.to_dict(config.load([]))))
VALUES = st.one_of(
    st.sampled_from(["nan", "inf", "-inf", "-1", "0", "1e9", "true", "null", "[]", "[0]", "[1,2]", "[nan,1]", "''",
                     "abc", "[", "]", "'", "{a:1}", "1,2", "test", "val", "oracle", "latest", "=", "a b"]),
    st.integers(-10**12, 10**12).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.text(alphabet="abc01[]{}',.=-+ :e", max_size=8),
)


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(st.sampled_from(KEYS), VALUES), min_size=1, max_size=3))
def test_generated_overrides_load_or_fail_with_one_line(pairs):
    overrides = [f"{k}={v}" for k, v in pairs]
    try:
        config.load(overrides)
    except UserError as exc:
        assert "\n" not in str(exc) and str(exc).strip()


STAGES = [["oracle"], ["cabinets", "preview"], ["train-rl"], ["eval"], ["collect"], ["train-vision"], ["train-il"],
          ["report"], ["pipeline"]]
STAGE_KEYS = [k for k in KEYS if k != "outputs_dir"]


@settings(max_examples=60, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(st.sampled_from(STAGES), st.lists(st.tuples(st.sampled_from(STAGE_KEYS), VALUES), max_size=3),
       st.sampled_from(["", "eval.policy=oracle", "collect.skill=oracle", "cabinets.split=val"]))
def test_every_stage_checks_generated_overrides_with_exit_0_or_one_line(tmp_path, command, pairs, extra):
    """An empty outputs folder: stages with inputs stop at the missing artifact, the others check everything."""
    args = [*command, "--check", "preset=smoke", *[f"{k}={v}" for k, v in pairs], *([extra] if extra else []),
            f"outputs_dir={tmp_path}"]
    proc = run_main(*args)
    assert proc.returncode in (0, 2), (args, proc.stderr)
    assert "Traceback" not in proc.stderr, (args, proc.stderr)
    if proc.returncode == 2:
        assert len(proc.stderr.strip().splitlines()) == 1, (args, proc.stderr)
    else:
        assert "ready" in proc.stdout, (args, proc.stdout)
