"""Any override a user can type ends in a configuration or a one-line UserError, never a traceback (hypothesis)."""

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from decoup import config
from decoup.errors import UserError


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


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(st.sampled_from(KEYS), VALUES), min_size=1, max_size=3))
def test_generated_overrides_load_or_fail_with_one_line(pairs):
    overrides = [f"{k}={v}" for k, v in pairs]
    try:
        config.load(overrides)
    except UserError as exc:
        assert "\n" not in str(exc) and str(exc).strip()
