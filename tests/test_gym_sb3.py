"""The tracking task as gymnasium and stable-baselines3 users meet it: make, check_env, VecEnv, TD3."""

from __future__ import annotations

import warnings

import gymnasium
import numpy as np
import pytest
import torch
from stable_baselines3.common.env_checker import check_env

torch.set_num_threads(1)


def test_make_works_after_importing_the_trainer():
    import neuroctl.trainer  # noqa: F401 - registers neuroctl/Tracking-v0

    env = gymnasium.make("neuroctl/Tracking-v0", plant="siso")
    obs, info = env.reset(seed=0)
    assert obs.shape == (2,) and obs.dtype == np.float32 and set(info) == {"y", "y_sp", "u", "t"}
    # Normalised action: +1 is the top of the input range, the plant's u_max = 100.
    env.step(np.array([1.0], np.float32))
    _, _, _, _, info = env.step(np.array([1.0], np.float32))
    assert info["u"].tolist() == [100.0]


@pytest.mark.parametrize("plant,kw", [
    ("siso", {}),
    ("paper_machine", {}),
    ("distillation", dict(action_kind="increment", du_limit=10.0, signals=("y", "y_sp", "u_prev", "e", "e_int"),
                          window=2)),
])
def test_sb3_check_env_passes_without_warnings(plant, kw):
    env = gymnasium.make("neuroctl/Tracking-v0", plant=plant, **kw)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # every warning SB3 or gymnasium would give fails the test
        check_env(env.unwrapped)
    assert np.all(np.isfinite(env.observation_space.low)) and np.all(np.isfinite(env.observation_space.high))


def test_observations_stay_inside_the_derived_bounds_under_bang_bang_inputs():
    # The bounds come from the plant's model and input bounds, not from a hand-written table:
    # the harshest inputs (switching between the bounds) must not leave them.
    env = gymnasium.make("neuroctl/Tracking-v0", plant="distillation", signals=("y", "e"), window=1).unwrapped
    box = env.observation_space
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    for k in range(600):
        a = np.sign(rng.normal(size=2)).astype(np.float32) if k % 40 < 20 else np.ones(2, np.float32)
        obs, _, term, trunc, _ = env.step(a)
        assert box.contains(obs), (k, obs, box)
        if term or trunc:
            env.reset()


def test_the_vec_env_is_an_sb3_vec_env_with_auto_reset():
    from neuroctl.trainer.env import TaskConfig
    from neuroctl.trainer.sb3_vec_env import TrackingSB3VecEnv
    from stable_baselines3.common.vec_env import VecEnv

    env = TrackingSB3VecEnv("siso", n_envs=3, task=TaskConfig(episode_steps=4), seed=0)
    assert isinstance(env, VecEnv) and env.num_envs == 3
    obs = env.reset()
    assert obs.shape == (3, 2) and obs.dtype == np.float32
    for _ in range(3):
        obs, reward, done, infos = env.step(np.zeros((3, 1), np.float32))
        assert not done.any()
    obs, reward, done, infos = env.step(np.zeros((3, 1), np.float32))
    assert done.all() and all(i["TimeLimit.truncated"] for i in infos)
    assert all(i["terminal_observation"].shape == (2,) for i in infos)
    assert np.all(env.get_attr("t")[0] == 0)  # reset at once, as SB3 expects


def test_sb3_td3_trains_a_few_hundred_steps_through_gymnasium_make():
    from stable_baselines3 import TD3

    env = gymnasium.make("neuroctl/Tracking-v0", plant="siso", seed=0)
    model = TD3("MlpPolicy", env, learning_starts=100, train_freq=1, batch_size=32, seed=0,
                policy_kwargs={"net_arch": [16, 16]}, device="cpu")
    model.learn(300)
    assert model.num_timesteps == 300
    assert model.replay_buffer.size() == 300
    action, _ = model.predict(env.reset(seed=1)[0], deterministic=True)
    assert env.action_space.contains(action)
