"""Any override a user can type ends in a configuration or a one-line UserError, never a traceback (hypothesis):
for the configuration alone, and for every stage's checks before it runs (`--check`)."""

import pytest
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


def _schema_numbers(node=config.Config, prefix=""):
    """Every dotted key the schema types as a number or a list of numbers (None allowed or not)."""
    import dataclasses
    import typing

    hints = typing.get_type_hints(node)
    for f in dataclasses.fields(node):
        key, hint = f"{prefix}{f.name}", hints[f.name]
        if dataclasses.is_dataclass(hint):
            yield from _schema_numbers(hint, f"{key}.")
            continue
        if _numeric(hint):
            yield key


def _numeric(hint) -> bool:
    """int, float, a list of them, or one of those or None (a list of lists is not: robot.model.finger_pads)."""
    import typing

    args = [a for a in typing.get_args(hint) if a is not type(None)]
    if typing.get_origin(hint) is list:
        return args[0] in (int, float)
    if args and typing.get_origin(hint) is not dict:
        return all(_numeric(a) for a in args)
    return hint in (int, float)


NUMERIC = sorted(_schema_numbers())


def test_every_numeric_key_declares_its_range():
    assert len(NUMERIC) > 80
    assert [k for k in NUMERIC if k not in config.RANGES] == []
    assert [k for k in config.RANGES if k not in NUMERIC] == []


def _outside(r: config.Range, integer: bool, is_list: bool) -> list[str]:
    """Values just outside a declared range, as a user would type them."""
    out = []
    if r.lo is not None:
        out.append(r.lo if r.lo_open else (r.lo - 1 if integer else r.lo - 1e-3))
    if r.hi is not None:
        out.append(r.hi if r.hi_open else (r.hi + 1 if integer else r.hi + 1e-3))
    fmt = (lambda v: str(int(v))) if integer else repr
    texts = [f"[{fmt(v)}]" if is_list and r.length is None else
             f"[{','.join([fmt(v)] * r.length)}]" if is_list else fmt(v) for v in out]
    if is_list and r.length is not None:
        texts.append(f"[{','.join(['1'] * (r.length + 1))}]")
    if is_list and r.nonempty:
        texts.append("[]")
    if is_list and r.distinct:
        texts.append("[1,1]")
    if not r.optional and not is_list:
        texts.append("null")
    return texts


def _kind(key: str) -> tuple[bool, bool]:
    """(integer, list) as the schema types the key."""
    import typing

    node, *path = key.split(".")
    hint = typing.get_type_hints(config.Config)[node]
    for part in path:
        hint = typing.get_type_hints(hint)[part]
    text = str(hint)
    return "int" in text and "float" not in text, "list" in text


CASES = [(key, text) for key in NUMERIC for text in _outside(config.RANGES[key], *_kind(key))]


@pytest.mark.parametrize("key, text", CASES)
def test_a_value_outside_a_declared_range_is_one_line_naming_its_key(key, text):
    with pytest.raises(UserError) as exc:
        config.load([f"{key}={text}"])
    assert f"'{key}'" in str(exc.value) or f"key '{key}'" in str(exc.value), (key, text, str(exc.value))
    assert "\n" not in str(exc.value)
