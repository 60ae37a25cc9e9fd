"""ControllerCore: limits at one point, action kinds, fallback and bumpless recovery, history parity."""

from __future__ import annotations

import numpy as np
import pytest
import runtime_models as rm
from neuroctl.runtime.controller import ControllerCore, FallbackPolicy
from neuroctl.runtime.features import windows_from_log
from neuroctl.runtime.limits import Limits
from neuroctl.runtime.plant_spec import load_plant_spec
from neuroctl.sim_bridge.closed_loop import run_closed_loop, setpoint_schedule
from neuroctl.sim_bridge.plant import Plant


def core(model, **kw) -> ControllerCore:
    return ControllerCore.from_manifest(model, **kw)


def test_bounds_and_rate_limits_hold_at_every_step():
    c = core(rm.proportional(), limits=Limits.of(10.0, 60.0, 5.0, 1))
    c.reset([20.0])
    up = [c.update([0.0], [5.0], k)[0] for k in range(12)]  # the model asks for 5000
    assert up == [25.0, 30.0, 35.0, 40.0, 45.0, 50.0, 55.0, 60.0, 60.0, 60.0, 60.0, 60.0]
    down = [c.update([5.0], [0.0], 12 + k)[0] for k in range(12)]  # the model asks for -5000
    assert down[:3] == [55.0, 50.0, 45.0] and down[-1] == 10.0 and min(down) == 10.0
    assert c.counters.limited["rate"] >= 18 and c.counters.limited["bounds"] >= 6
    assert c.counters.model_steps == 24 and c.mode == "model"


def test_bounds_win_over_the_rate_limit():
    c = core(rm.proportional(), limits=Limits.of(10.0, 60.0, 5.0, 1))
    c.reset([0.0])  # at rest below the tightened bounds
    assert c.update([1.0], [0.0], 0.0)[0] == 10.0  # rate limit says -5, bounds say >= 10


def test_limits_may_only_tighten_the_manifest():
    with pytest.raises(ValueError, match="u_max"):
        core(rm.proportional(), limits=Limits.of(0.0, 150.0, 5.0, 1))


def test_returned_input_is_a_fresh_array():
    c = core(rm.proportional())
    c.reset([0.0])
    u1 = c.update([0.0], [0.01], 0.0)
    u1[0] = -123.0
    assert c.u[0] == pytest.approx(10.0, rel=1e-5)
    assert c.update([0.0], [0.01], 1.0) is not u1


def test_increment_action_integrates_and_is_rate_limited():
    c = core(rm.incremental(0.5), limits=Limits.of(0.0, 100.0, 0.2, 1))
    c.reset([3.0])
    assert c.update([1.0], [1.2], 0.0)[0] == pytest.approx(3.1, abs=1e-6)   # du = 0.5 * 0.2
    assert c.update([1.0], [1.2], 1.0)[0] == pytest.approx(3.2, abs=1e-6)   # and again: integral action
    assert c.update([0.0], [4.0], 2.0)[0] == pytest.approx(3.4, abs=1e-6)   # du = 2 clipped to 0.2
    assert c.update([1.0], [1.0], 3.0)[0] == pytest.approx(3.4, abs=1e-6)   # no error: no move


def test_nan_model_output_falls_back_to_hold_then_recovers_bumplessly():
    c = core(rm.nan_above(50.0), limits=Limits.of(0.0, 100.0, 0.5, 1))
    c.reset([1.0])
    # The model asks for 0.1 * 40 + 1 = 5; from 1.0 the rate limit gives 1.5, 2.0, ...
    assert [c.update([0.0], [40.0], k)[0] for k in range(3)] == [1.5, 2.0, 2.5]
    held = [c.update([60.0], [40.0], 3 + k)[0] for k in range(3)]  # y > 50: the graph returns NaN
    assert held == [2.5, 2.5, 2.5]
    assert c.mode == "fallback" and c.fallback_reason == "model_nonfinite"
    assert c.counters.fallback_steps == {"model_nonfinite": 3} and c.counters.fallback_entries == 1
    assert c.update([0.0], [40.0], 6)[0] == 3.0  # back on the model, one rate step from the held value
    assert c.mode == "model" and c.fallback_reason is None


def test_safe_fallback_moves_to_the_safe_value_at_the_rate_limit():
    c = core(rm.nan_above(50.0), limits=Limits.of(0.0, 100.0, 2.0, 1),
             fallback=FallbackPolicy("safe", np.array([0.0])))
    c.reset([5.0])
    assert [c.update([60.0], [40.0], k)[0] for k in range(4)] == [3.0, 1.0, 0.0, 0.0]


@pytest.mark.parametrize("bad,reason", [
    ([np.nan], "y_nonfinite"), ([np.inf], "y_nonfinite"), ([-np.inf], "y_nonfinite"),
    ([1.0, 2.0], "y_length"), ([], "y_length"), (["hot"], "y_type"), (None, "y_nonfinite"),  # None reads as NaN
])
def test_invalid_measurements_are_rejected_counted_and_held(bad, reason):
    c = core(rm.nan_above(50.0))
    c.reset([0.0])
    u_good = c.update([0.0], [20.0], 0.0)[0]
    assert u_good == pytest.approx(3.0)
    assert c.update(bad, [20.0], 1.0)[0] == u_good
    assert c.counters.rejected == {reason: 1}
    assert c.counters.fallback_steps == {"invalid_measurement": 1} and c.mode == "fallback"
    assert c.update([0.0], [20.0], 2.0)[0] == pytest.approx(3.0) and c.mode == "model"


def test_invalid_setpoint_keeps_the_last_valid_one():
    c = core(rm.nan_above(50.0))
    c.reset([0.0])
    assert c.update([0.0], [np.nan], 0.0)[0] == 0.0  # no valid set point yet: hold u0
    assert c.fallback_reason == "no_setpoint"
    assert c.update([0.0], [20.0], 1.0)[0] == pytest.approx(3.0)
    assert c.update([0.0], [1.0, 2.0], 2.0)[0] == pytest.approx(3.0)  # 20 still in force
    assert c.counters.rejected == {"setpoint_nonfinite": 1, "setpoint_length": 1}


def test_stale_fallback_keeps_feeding_the_history_and_recovers_bumplessly():
    c = core(rm.incremental(0.5), limits=Limits.of(0.0, 100.0, 0.2, 1))
    c.reset([3.0])
    c.update([1.0], [2.0], 0.0)
    rows_before = c.history.buf[0].copy()
    held = [c.fallback(1.0 + k, "stale")[0] for k in range(3)]
    assert held == [pytest.approx(3.2)] * 3
    assert c.counters.fallback_steps == {"stale": 3} and c.mode == "fallback"
    # Three more rows went in, all with the held input as u_prev, so the window is coherent.
    assert not np.array_equal(rows_before, c.history.buf[0])
    np.testing.assert_allclose(c.history.buf[0][:, 0], [3.2, 3.2, 3.2], rtol=1e-6)
    u = c.update([1.0], [10.0], 4.0)[0]  # large error: the model wants +4.5, the rate limit allows 0.2
    assert u == pytest.approx(3.4) and c.mode == "model"


def test_hold_before_any_model_output_holds_u0_inside_the_bounds():
    c = core(rm.proportional())
    c.reset([250.0])  # outside [0, 100]: the one limit point still applies
    assert c.fallback(0.0, "stale")[0] == 100.0


class Recorder:
    """Duck-typed controller for run_closed_loop that records the core's window at every step."""

    def __init__(self, c: ControllerCore) -> None:
        self.c, self.windows, self.raw = c, [], []

    def reset(self, u0):
        self.c.reset(u0)

    def update(self, y, y_sp, t):
        u = self.c.update(y, y_sp, t)
        self.windows.append(self.c.history.buf[0].copy())
        self.raw.append(self.c.last_raw[0])
        return u


def test_history_equals_training_windows_on_a_closed_loop_trajectory():
    signals = ("u_prev", "y", "y_sp", "e", "e_int")
    onnx = rm.model("hist", weights=((0.9, -0.1, 0.2, 3.0, 0.3),), bias=(2.0,), signals=signals, window=4,
                    e_int_limit=4.0)
    plant_spec = load_plant_spec("siso")
    c = core(onnx, plant_spec=plant_spec, limits=Limits.of(0.0, 100.0, 3.0, 1))
    rec = Recorder(c)
    schedule = setpoint_schedule(np.r_[np.full(30, 2.0), np.full(30, 6.0)][:, None], 60, 1)
    traj = run_closed_loop(Plant(plant_spec), rec, schedule)
    offline = windows_from_log(c.manifest.features, traj.u, traj.y, traj.y_sp, traj.u_rest)
    np.testing.assert_allclose(np.array(rec.windows), offline, rtol=1e-6, atol=1e-5)
    # The fed-back u_prev is the applied (limited) input, and the limits really bit on this run.
    assert c.counters.limited.get("rate", 0) > 0
    assert np.all(np.abs(np.diff(np.r_[traj.u_rest, traj.u[:, 0]])) <= 3.0 + 1e-9)
    assert traj.y[-1, 0] == pytest.approx(6.0, abs=1.0)
