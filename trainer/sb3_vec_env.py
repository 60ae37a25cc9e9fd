"""The batched tracking task as a stable-baselines3 ``VecEnv`` (one vectorised Plant, no subprocesses).

SB3's algorithms take it where they take ``DummyVecEnv``/``SubprocVecEnv``; the copies step in
one numpy call, so many copies cost little more than one:

    from stable_baselines3 import TD3
    from neuroctl.trainer.sb3_vec_env import TrackingSB3VecEnv

    env = TrackingSB3VecEnv("siso", n_envs=8, seed=0)
    TD3("MlpPolicy", env).learn(10_000)

It follows SB3's conventions: actions in [-1, 1] (mapped onto the action box), a finished copy is
reset at once and its last observation is in ``infos[i]["terminal_observation"]``, with
``infos[i]["TimeLimit.truncated"]`` set when the episode ran out of samples rather than ending
on target.  Needs stable-baselines3 (the ``dev`` extra).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from neuroctl.runtime.features import FeatureSpec
from neuroctl.runtime.plant_spec import PlantSpec, load_plant_spec
from neuroctl.trainer.env import TaskConfig, TrackingVecEnv, spaces_for, unnormalize_action
from stable_baselines3.common.vec_env import VecEnv


class TrackingSB3VecEnv(VecEnv):
    """``n_envs`` tracking episodes on one ``TrackingVecEnv``, with SB3's auto-reset."""

    def __init__(self, plant: PlantSpec | str = "siso", n_envs: int = 4, *, features: FeatureSpec | None = None,
                 task: TaskConfig | None = None, seed: int = 0, output_variance=None, input_variance=None) -> None:
        spec = load_plant_spec(plant) if isinstance(plant, str) else plant
        features = features or FeatureSpec(("y", "e"), 1, spec.n_u, spec.n_y, spec.ts)
        self.vec = TrackingVecEnv(spec, features, task or TaskConfig(), n_envs=n_envs, seed=seed,
                                  output_variance=output_variance, input_variance=input_variance)
        obs_space, act_space = spaces_for(self.vec, normalized_actions=True)
        self.render_mode = None  # nothing to render; SB3 asks before it sets its own
        super().__init__(n_envs, obs_space, act_space)
        self._actions = np.zeros((n_envs, self.vec.n_u))

    def reset(self) -> np.ndarray:
        seed = self._seeds[0] if self._seeds else None
        if seed is not None:
            self.vec.seed(int(seed))
        self._reset_seeds()
        return self.vec.reset().astype(np.float32)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = unnormalize_action(self.vec, np.asarray(actions, float).reshape(self.num_envs, -1))

    def step_wait(self):
        obs, reward, terminated, truncated = self.vec.step(self._actions)
        done = terminated | truncated
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        for i in np.flatnonzero(done):
            infos[i]["terminal_observation"] = obs[i].astype(np.float32)
            infos[i]["TimeLimit.truncated"] = bool(truncated[i])
        if done.any():
            obs = self.vec.reset_done(done)
        return obs.astype(np.float32), reward.astype(np.float32), done, infos

    def close(self) -> None:
        pass

    # One object holds every copy, so attributes and methods are the batch's, reported per copy.
    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        owner = self if attr_name == "render_mode" else self.vec
        return [getattr(owner, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        setattr(self.vec, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        result = getattr(self.vec, method_name)(*method_args, **method_kwargs)
        return [result for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]
