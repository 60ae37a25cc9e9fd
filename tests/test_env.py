"""The DDPG tracking environment: gymnasium's checker, the episode rules, and runtime parity."""

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from neuroctl.runtime.features import FeatureSpec, History, windows_from_log
from neuroctl.sim_bridge.plant import Plant
from neuroctl.trainer.env import (
    BatchFeatures,
    TaskConfig,
    TrackingEnv,
    TrackingVecEnv,
    closed_loop_batch,
    training_setpoints,
)

SISO_FEATURES = FeatureSpec(("y", "e"), 1, 1, 1)


@pytest.mark.parametrize("plant,kind", [("siso", "absolute"), ("distillation", "increment")])
def test_gymnasium_env_checker_passes(plant, kind):
    p = Plant(plant)
    fs = FeatureSpec(("y", "y_sp", "u_prev", "e", "e_int"), 3, p.n_u, p.n_y, 1.0, e_int_limit=50.0)
    env = TrackingEnv(plant, fs, TaskConfig(action_kind=kind, du_limit=5.0, sp_spacing=0.5, max_sp_diff=0.5), seed=3)
    check_env(env, skip_render_check=True)
    obs, _ = env.reset(seed=1)
    assert obs.shape == env.observation_space.shape and obs.dtype == np.float32
    if kind == "increment":
        assert np.allclose(env.action_space.high, 5.0) and np.allclose(env.action_space.low, -5.0)


def test_episode_ends_after_five_samples_on_target_and_rewards_the_bonus():
    task = TaskConfig(eps=0.01, bonus=2.0, hold_steps=5)
    env = TrackingEnv("siso", SISO_FEATURES, task, seed=0)
    # Start at rest on the set point and hold its steady input: every sample is on target.
    env.reset(options={"y0": [4.0], "y_sp": [4.0]})
    u_ss = 4.0 / 0.125
    for k in range(1, 6):
        _, r, term, trunc, info = env.step(np.array([u_ss], np.float32))
        assert r == pytest.approx(2.0)
        assert term == (k == 5) and not trunc
    # Off target: reward is minus the absolute error of the output the action produced.
    env.reset(options={"y0": [0.0], "y_sp": [4.0]})
    _, r, term, _, info = env.step(np.array([0.0], np.float32))
    assert r == pytest.approx(-4.0) and not term


def test_hold_counter_restarts_when_the_output_leaves_the_band():
    env = TrackingVecEnv("siso", SISO_FEATURES, TaskConfig(hold_steps=5), n_envs=1, seed=0)
    env.reset_done(np.ones(1, bool), y0=np.array([4.0]), y_sp=np.array([4.0]))
    u_ss = np.array([[32.0]])
    for _ in range(4):
        _, _, term, _ = env.step(u_ss)
        assert not term[0]
    env.step(u_ss + 10.0)              # kicked out of the band: the count starts again
    assert env.hold[0] == 0
    _, _, term, _ = env.step(u_ss)
    assert not term[0]


def test_episode_is_truncated_at_episode_steps():
    env = TrackingEnv("siso", SISO_FEATURES, TaskConfig(episode_steps=7), seed=0)
    env.reset(options={"y0": [0.0], "y_sp": [5.0]})
    flags = [env.step(np.array([0.0], np.float32))[2:4] for _ in range(7)]
    assert flags[-1] == (False, True) and all(f == (False, False) for f in flags[:-1])


def test_random_setpoints_and_initial_outputs_vary_and_are_reachable():
    env = TrackingVecEnv("distillation", FeatureSpec(("y", "e"), 1, 2, 2),
                         TaskConfig(sp_spacing=0.5, max_sp_diff=0.5), n_envs=64, seed=0)
    env.reset()
    assert len(np.unique(env.y_sp, axis=0)) > 10
    u0 = env.plant.steady_input(env.y)
    assert np.all(u0 >= -1e-9) and np.all(u0 <= 50 + 1e-9)
    assert np.all(np.abs(env.y[:, 0] - env.y[:, 1]) <= 0.5 + 1e-9)
    sps = training_setpoints(env.plant, env.task)
    assert not any(np.allclose(s, [2.0, 2.5]) for s in sps)   # unreachable inside the bounds
    assert any(np.allclose(s, [2.5, 2.0]) for s in sps)


def test_batch_features_match_the_runtime_history():
    fs = FeatureSpec(("y", "y_sp", "u_prev", "e", "e_int"), 4, 1, 1, 1.0, e_int_limit=3.0)
    rng = np.random.default_rng(0)
    y, sp, u = rng.normal(size=(20, 1)), np.full((20, 1), 2.0), rng.normal(size=(20, 1))
    want = windows_from_log(fs, u, y, sp, np.array([0.5]))
    bf, h = BatchFeatures(fs, 1), History(fs)
    u_prev = np.vstack([[0.5], u[:-1]])
    for k in range(20):
        if k == 0:
            bf.reset(np.arange(1), y[:1], sp[:1], u_prev[:1])
        else:
            bf.push(y[k:k + 1], sp[k:k + 1], u_prev[k:k + 1])
        np.testing.assert_allclose(bf.buf[0], want[k], rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(h.push(y[k], sp[k], u_prev[k])[0], want[k], rtol=1e-6, atol=1e-6)


def test_closed_loop_batch_matches_run_closed_loop_with_a_linear_policy():
    from neuroctl.sim_bridge.closed_loop import run_closed_loop

    fs = FeatureSpec(("e",), 1, 1, 1)

    def policy(window):  # integral controller in increment form: du = 2 e
        return 2.0 * window[:, -1, :]

    class Ctl:
        def reset(self, u0):
            self.u = np.array(u0, float)

        def update(self, y, y_sp, t):
            self.u = np.clip(self.u + np.clip(2.0 * (y_sp - y), -100, 100), 0, 100)
            return self.u.copy()

    run = closed_loop_batch(policy, "siso", fs, "increment", np.array([[3.0], [7.0]]), steps=200)
    for j, sp in enumerate((3.0, 7.0)):
        traj = run_closed_loop(Plant("siso"), Ctl(), np.full((200, 1), sp))
        np.testing.assert_allclose(run["y"][:, j], traj.y, atol=1e-9)
    assert np.all(run["oe"] < 1e-6)
