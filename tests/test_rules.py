"""The shared rules of the runtime, each tested once where it is defined (no torch, no simulator).

The limit rule (runtime.limits), the bounds checks, the action kinds (runtime.action), the
fallback reasons and their wire codes (runtime.fallback), the plant-name resolver
(runtime.plant_spec).  Every user imports these, so there is no copy left to compare with.
"""

import re
from pathlib import Path

import numpy as np
import pytest
from neuroctl.runtime.action import ACTION_KINDS, INCREMENT, check_action_kind, command
from neuroctl.runtime.fallback import OTHER_REASON_CODE, REASON_CODES, REASONS
from neuroctl.runtime.limits import Limits, bounds_problem, limit, limit_floats, looser_problems, unchanged_interval
from neuroctl.runtime.plant_spec import PLANTS_DIR, load_plant_spec, resolve_plant_path
from neuroctl.runtime.yamlconf import ConfigError

REPO = Path(__file__).resolve().parents[1]


def test_rate_limit_then_bounds_and_the_bounds_win():
    u_prev = np.array([[40.0, 10.0]])
    assert limit(u_prev + [[30.0, -30.0]], u_prev, 0, 50, 5).tolist() == [[45.0, 5.0]]
    assert limit(u_prev + [[30.0, -30.0]], u_prev, 0, 50, 50).tolist() == [[50.0, 0.0]]
    # u[k-1] = 80 rests above tightened bounds [0, 50]: u jumps inside at once, rate limit or not.
    assert limit(np.array([79.0]), np.array([80.0]), 0.0, 50.0, 2.0).tolist() == [50.0]


def test_the_float_form_is_the_array_form_bit_for_bit():
    rng = np.random.default_rng(0)
    for _ in range(2000):
        n = int(rng.integers(1, 4))
        lo = rng.uniform(-50, 0, n)
        hi = lo + rng.uniform(0.1, 100, n)
        du = rng.uniform(0.01, 20, n)
        prev = rng.uniform(lo - 30, hi + 30)          # sometimes outside the bounds
        cmd = prev + rng.normal(0, 25, n)
        got, rate_hit, bound_hit = limit_floats(cmd.tolist(), prev.tolist(), lo.tolist(), hi.tolist(), du.tolist())
        want = limit(cmd, prev, lo, hi, du)
        assert got == want.tolist()
        rated = np.clip(cmd, prev - du, prev + du)
        assert rate_hit == bool(np.any(rated != cmd)) and bound_hit == bool(np.any(want != rated))


def test_the_unchanged_interval_is_what_the_rule_leaves_alone():
    rng = np.random.default_rng(1)
    prev, lo, hi, du = rng.uniform(0, 100, (500, 2)), np.zeros(2), np.full(2, 100.0), np.array([3.0, 30.0])
    a, b = unchanged_interval(prev, lo, hi, du)
    inside = rng.uniform(a, b)
    np.testing.assert_array_equal(limit(inside, prev, lo, hi, du), inside)
    outside = np.where(rng.random(a.shape) < 0.5, a - 1.0, b + 1.0)
    np.testing.assert_array_equal(limit(outside, prev, lo, hi, du), np.clip(outside, a, b))
    lim = Limits.of(lo, hi, du, 2)
    np.testing.assert_array_equal(lim.clip(outside, prev), np.clip(outside, a, b))


def test_bounds_checks():
    assert bounds_problem(np.array([0.0]), np.array([1.0]), np.array([0.5])) is None
    key, value, expected = bounds_problem(np.array([2.0]), np.array([1.0]), np.array([0.5]))
    assert (key, value) == ("u_min", [2.0]) and "u_min < u_max" in expected
    assert bounds_problem(np.array([0.0]), np.array([1.0]), np.array([0.0]))[0] == "du_max"
    with pytest.raises(ValueError, match="du_max"):
        Limits.of(0.0, 1.0, -1.0, 1)
    outer = Limits.of([0.0, 0.0], [10.0, 10.0], [1.0, 1.0], 2)
    assert looser_problems(Limits.of([1.0, 0.0], [9.0, 10.0], [0.5, 1.0], 2), outer) == []
    found = looser_problems(Limits.of([-1.0, 0.0], [10.0, 11.0], [1.0, 2.0], 2), outer)
    assert [k for k, _, _ in found] == ["u_min", "u_max", "du_max"]
    assert found[1] == ("u_max", [10.0, 11.0], "<= [10.0, 10.0]")


def test_action_kinds():
    assert ACTION_KINDS == ("absolute", "increment")
    u_prev = np.array([40.0])
    assert command(np.array([3.0]), u_prev, INCREMENT).tolist() == [43.0]
    assert command(np.array([3.0]), u_prev, "absolute").tolist() == [3.0]
    assert check_action_kind("increment") == "increment"
    with pytest.raises(ValueError, match="absolute, increment"):
        check_action_kind("delta")


def test_fallback_reason_codes_are_the_dbc_and_protocol_tables():
    dbc = (REPO / "runtime" / "neuroctl.dbc").read_text()
    line = next(x for x in dbc.splitlines() if x.startswith("VAL_") and "FallbackReason" in x)
    table = {int(code): name for code, name in re.findall(r'(\d+) "([a-z_]+)"', line)}
    assert table.pop(0) == "none" and table.pop(OTHER_REASON_CODE) == "other"
    assert table == {REASON_CODES[r]: r for r in REASONS}
    doc = (REPO / "docs" / "protocol.md").read_text()
    row = next(x for x in doc.splitlines() if "`FallbackReason`" in x)
    for reason in REASONS:
        assert f"{REASON_CODES[reason]} {reason}" in row


def test_plant_names_and_paths_resolve_by_one_rule(tmp_path, monkeypatch):
    assert resolve_plant_path("siso") == PLANTS_DIR / "siso.yaml"
    own = tmp_path / "plants" / "mine.yaml"
    own.parent.mkdir()
    own.write_text((PLANTS_DIR / "siso.yaml").read_text())
    assert resolve_plant_path("plants/mine.yaml", base=tmp_path) == own
    assert resolve_plant_path(own) == own
    assert load_plant_spec("mine.yaml", base=own.parent).name == "siso"
    # A file in the working directory named like a shipped plant does not shadow it.
    monkeypatch.chdir(tmp_path)
    (tmp_path / "siso").write_text("not a plant")
    assert resolve_plant_path("siso") == PLANTS_DIR / "siso.yaml"
    with pytest.raises(ConfigError) as err:
        resolve_plant_path("no_such_plant", file="deploy.yaml", key="plant")
    assert err.value.file == "deploy.yaml" and "siso" in str(err.value) and "no_such_plant" in str(err.value)
    with pytest.raises(ConfigError, match="looked for"):
        resolve_plant_path("gone.yaml", base=tmp_path)
