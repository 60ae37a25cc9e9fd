"""The closed-loop figure: the zoom follows the transient, and every run draws with limits and units."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from neuroctl.runtime.plant_spec import load_plant_spec
from neuroctl.sim_bridge.closed_loop import Trajectory, run_closed_loop, setpoint_schedule
from neuroctl.sim_bridge.plant import Plant
from neuroctl.sim_bridge.plots import plot_trajectories, transient_samples


class Proportional:
    def __init__(self, gain: float, u_max: float) -> None:
        self.gain, self.u_max = gain, u_max

    def reset(self, u0) -> None:
        self.u = np.asarray(u0, float)

    def update(self, y, y_sp, t):
        self.u = np.clip(self.u + self.gain * (np.asarray(y_sp) - y), 0.0, self.u_max)
        return self.u


def first_order(tau_samples: float, steps: int) -> Trajectory:
    k = np.arange(steps)[:, None]
    y = 1.0 - np.exp(-k / tau_samples)
    return Trajectory(y, np.ones((steps, 1)), np.ones((steps, 1)), np.zeros(1))


def test_the_zoom_spans_a_few_rise_times_and_vanishes_on_short_or_slow_runs():
    fast = transient_samples([first_order(2.0, 1000)])       # 50 % at sample 2
    assert 10 <= fast <= 20
    assert transient_samples([first_order(2.0, 1000), first_order(8.0, 1000)]) >= 25   # the slower run rules
    assert transient_samples([first_order(2.0, 40)]) == 0      # nothing to zoom on
    assert transient_samples([first_order(400.0, 1000)]) == 250  # at most a quarter of the run


def test_a_mimo_figure_with_the_controllers_limits_is_written(tmp_path: Path):
    spec = load_plant_spec("distillation")
    trajs = [run_closed_loop(Plant(spec), Proportional(2.0, 50.0), setpoint_schedule(sp, 300, 2))
             for sp in ([2.5, 2.0], [4.0, 4.5])]
    out = tmp_path / "col.png"
    plot_trajectories(trajs, ["SP 2.5,2", "SP 4,4.5"], str(out), title="column", spec=spec,
                      limits=(spec.u_min, spec.u_max, np.array([10.0, 10.0])))
    assert out.stat().st_size > 20_000
