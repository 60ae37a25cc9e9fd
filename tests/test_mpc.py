"""The MPC teacher: offset-free tracking (nominal, ±20 % gain, output disturbance), bounds, its QP."""

from __future__ import annotations

import numpy as np
import pytest
from neuroctl.runtime.plant_spec import load_plant_spec
from neuroctl.sim_bridge.closed_loop import count_bound_violations, run_closed_loop, run_metrics, setpoint_schedule
from neuroctl.sim_bridge.plant import Plant, discrete_model
from neuroctl.trainer.mpc import MPC, MPCSettings

PM = load_plant_spec("paper_machine")


class DisturbedPlant(Plant):
    """A constant output disturbance of ``d`` added to the measurement from sample ``at`` on."""

    def __init__(self, *args, d: float, at: int, **kw) -> None:
        super().__init__(*args, **kw)
        self.d, self.at, self.k = d, at, 0

    def reset(self, y0=None):
        self.k = 0
        return super().reset(y0)

    def step(self, u):
        self.k += 1
        return super().step(u)

    def output(self):
        return super().output() + (self.d if self.k >= self.at else 0.0)


def run(plant: Plant, sp, steps: int = 1000, mpc: MPC | None = None):
    mpc = mpc or MPC(plant.spec).setup()
    traj = run_closed_loop(plant, mpc, setpoint_schedule(sp, steps, plant.n_y))
    return traj, run_metrics(traj, plant.u_min, plant.u_max, plant.du_max), mpc


@pytest.mark.parametrize("gain", [1.0, 0.8, 1.2])
def test_offset_free_at_2_5_10_also_with_gain_error(gain):
    for sp in (2.0, 5.0, 10.0):
        traj, m, mpc = run(Plant(PM, gain_scale=gain), sp)
        assert m["oe"][0] <= 0.01, (gain, sp, m)
        assert m["bound_violations"] == 0
        assert mpc.n_failed == 0
        # Settled long before the OE window: within 1 % by sample 100.
        assert np.max(np.abs(traj.y[100:, 0] - sp)) <= 0.01 * sp, (gain, sp)


@pytest.mark.parametrize("d", [0.7, -1.5])
def test_constant_output_disturbance_is_rejected(d):
    plant = DisturbedPlant(PM, d=d, at=300)
    traj, m, _ = run(plant, 5.0)
    assert m["oe"][0] <= 0.01, m
    assert abs(traj.y[300, 0] - 5.0 - d) < 1e-9          # the step really hit the measurement
    # The input moved to cancel it: y_true = y_meas - d = 5 - d, so u = (5 - d) / 0.125.
    assert traj.u[-1, 0] == pytest.approx((5.0 - d) / 0.125, abs=1e-3)


def test_tight_bounds_and_rate_limits_are_respected():
    s = MPCSettings(u_min=[-20.0], u_max=[30.0], du_max=[2.0])
    mpc = MPC(PM, s).setup()
    traj, _, _ = run(Plant(PM), 5.0, steps=300, mpc=mpc)  # SP 5 needs u = 40 > 30: saturates
    u = traj.u[:, 0]
    assert u.max() <= 30.0 and u.min() >= -20.0
    assert np.max(np.abs(np.diff(np.concatenate([[0.0], u])))) <= 2.0
    assert count_bound_violations(traj.u, traj.u_rest, [-20.0], [30.0], [2.0]) == 0
    assert u[-1] == 30.0 and mpc.n_failed == 0
    # And down again, at the rate limit.
    traj, _, _ = run(Plant(PM), -3.0, steps=100, mpc=mpc)
    assert count_bound_violations(traj.u, traj.u_rest, [-20.0], [30.0], [2.0]) == 0
    assert traj.u[:, 0].min() == -20.0


def test_distillation_reaches_a_reachable_pair_within_bounds():
    spec = load_plant_spec("distillation")
    traj, m, _ = run(Plant(spec), [3.0, 3.0], steps=2000)
    assert max(m["oe"]) <= 0.01, m
    assert m["bound_violations"] == 0
    assert traj.u.min() >= 0.0 and traj.u.max() <= 50.0


def test_first_move_is_the_least_squares_optimum_of_the_simulated_cost():
    """Independent check of the condensed QP: build the cost by simulating the model per move."""
    s = MPCSettings(horizon=12, control_horizon=4, w_y=2.0, w_du=0.3)
    mpc = MPC(PM, s).setup()
    a, b, c = discrete_model(PM)
    rng = np.random.default_rng(0)
    u_prev, y_meas, sp = np.array([7.0]), np.array([0.4]), np.array([1.5])
    mpc.reset(u_prev)
    # An observer state away from steady state (xhat[k-1]; the MPC advances it to xhat[k]).
    mpc._xprev[:] = np.linalg.solve(np.eye(a.shape[0]) - a, b @ u_prev) + rng.normal(size=a.shape[0]) * 0.1
    x = mpc.observer_state()
    d = y_meas - c @ x

    def outputs(moves: np.ndarray) -> np.ndarray:
        xs, uu, out = x.copy(), u_prev.copy(), []
        for i in range(s.horizon):
            if i < s.control_horizon:
                uu = uu + moves[i]
            xs = a @ xs + b @ uu
            out.append((c @ xs + d)[0])
        return np.array(out)

    base = outputs(np.zeros(s.control_horizon))
    cols = np.stack([outputs(np.eye(s.control_horizon)[j]) - base for j in range(s.control_horizon)], axis=1)
    # min w_y |sp - base - cols m|^2 + w_du |m|^2, unconstrained (bounds are far away here).
    lhs = s.w_y * cols.T @ cols + s.w_du * np.eye(s.control_horizon)
    rhs = s.w_y * cols.T @ (sp[0] - base)
    m = np.linalg.solve(lhs, rhs)
    u = mpc.update(y_meas, sp, 0.0)
    assert u[0] == pytest.approx(u_prev[0] + m[0], abs=1e-5)


def test_infeasible_start_is_counted_and_the_input_goes_inside_the_bounds():
    mpc = MPC(PM, MPCSettings(u_max=[10.0], du_max=[1.0])).setup()
    mpc.reset(np.array([50.0]))  # resting far above the bound: no move of <= 1 can get inside
    u = mpc.update(np.array([6.25]), np.array([6.25]), 0.0)
    assert mpc.n_failed == 1
    assert u[0] == 10.0  # bounds win over the rate limit, as in the runtime's ControllerCore


def test_settings_are_checked():
    with pytest.raises(ValueError, match="control_horizon"):
        MPCSettings(horizon=5, control_horizon=8)
    with pytest.raises(ValueError, match="w_du"):
        MPCSettings(w_du=0.0)


@pytest.mark.parametrize("plant", ["paper_machine", "distillation"])
def test_solver_extension_path_equals_the_osqp_wrapper_bit_for_bit(plant):
    """update() calls OSQP's compiled solver directly (the wrapper's per-step overhead is more
    than the solve): the same closed loop through the public wrapper gives the same inputs."""
    spec = load_plant_spec(plant)
    fast, slow = MPC(spec).setup(), MPC(spec).setup()
    assert fast._ext is not None
    slow._ext = None  # the public osqp API: update(q, l, u) and solve()
    sp = np.tile(spec.y0 + 2.0, (300, 1))
    sp[150:] = spec.y0 + 5.0  # a set-point jump: the rate limits become active
    trajs = [run_closed_loop(Plant(spec, seed=3), mpc, sp) for mpc in (fast, slow)]
    assert np.array_equal(trajs[0].u, trajs[1].u) and np.array_equal(trajs[0].y, trajs[1].y)
    assert np.ptp(trajs[0].u) > 0  # the inputs moved: a loop that did nothing would pass too
    assert fast.stats() == slow.stats()


def test_a_teacher_told_the_applied_input_tracks_the_plant_driven_by_another_controller():
    """``MPC.applied``: the teacher labels moves in another controller's loop (DAgger); its
    observer must follow the inputs really applied, or its labels are for a plant state that
    does not exist."""
    spec = load_plant_spec("siso")
    rng = np.random.default_rng(0)
    for told in (True, False):
        plant = Plant(spec, seed=0)
        y = plant.reset()[0]
        teacher = MPC(spec).setup()
        teacher.reset(plant.u_rest[0])
        u = plant.u_rest[0].copy()
        for _ in range(60):
            teacher.update(y, [5.0])
            u = np.clip(u + rng.uniform(-0.5, 0.5, size=1), spec.u_min, spec.u_max)   # someone else's input
            if told:
                teacher.applied(u)
            y = plant.step(u)[0]
        gap = np.abs(teacher.observer_state() - plant.x[0]).max()
        assert (gap < 1e-9) if told else (gap > 1e-3)
