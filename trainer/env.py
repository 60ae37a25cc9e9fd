"""Set-point tracking as a reinforcement-learning task, over the shared vectorised ``Plant``.

The task is Part 2 of docs/ddpg.md (after [AdCONIP 2017] Algorithm 1):

- observation: the model-input window of ``runtime.features`` (flattened), i.e. exactly what the
  runtime's ``History`` will feed the exported actor, so nothing is lost between training and
  deployment;
- action: u in the plant's bounds (``absolute``) or a move Δu (``increment``), the action kinds
  of ``runtime.action``, applied with the runtime's limit rule (``runtime.limits.limit``: rate
  limit around u[k-1], then the bounds, the rule ``ControllerCore._limit`` applies);
- reward: ``c`` if every output is within ``eps`` of its set point, else ``-sum_i |y_i - y_sp,i|``,
  computed on the output the action produced, y[k+1] (noise-free: measurement noise, where
  training adds it, only reaches the observation);
- episodes: at most ``episode_steps`` samples, ending early (``terminated``) once every output has
  been within ``eps`` for ``hold_steps`` consecutive samples; a random set point and a random
  initial output (the plant at rest there) per episode.

``TrackingVecEnv`` steps ``n_envs`` copies with one ``Plant(batch=n_envs)`` (no per-copy Python
objects); ``TrackingEnv`` is the one-copy ``gymnasium.Env`` that SB3 and the env checker see,
registered as ``gymnasium.make("neuroctl/Tracking-v0", plant="siso")`` when this module is
imported (``import neuroctl.trainer`` does it); ``trainer/sb3_vec_env.py`` wraps the batch as an
SB3 ``VecEnv``;
``closed_loop_batch`` runs a policy from rest over many set points at once, the way
``neuroctl eval`` runs one (used for the periodic greedy evaluation during training).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
from neuroctl.runtime.action import ABSOLUTE, INCREMENT, check_action_kind, command
from neuroctl.runtime.features import FeatureSpec
from neuroctl.runtime.limits import limit, unchanged_interval
from neuroctl.runtime.plant_spec import PlantSpec, load_plant_spec
from neuroctl.sim_bridge.closed_loop import OE_TAIL
from neuroctl.sim_bridge.plant import Plant


@dataclass(frozen=True)
class TaskConfig:
    """What the agent is asked to do; the values not given by the papers are marked so."""

    action_kind: str = "absolute"
    episode_steps: int = 200          # [AdCONIP]
    eps: float = 0.01                 # AIChE example 1 uses 0.01
    bonus: float = 1.0                # c: not given in the papers; any c > 0 rewards being on target
    hold_steps: int = 5               # [AdCONIP]: 5 consecutive samples within eps end the episode
    # Increments: the largest move per sample the agent may command (None: the plant's du_max).
    # It becomes the manifest's du_max, so the runtime limits exactly as training did.
    du_limit: float | None = None
    # Training set points: a grid over the output range with this spacing (1.0: the integers of
    # [AdCONIP]), keeping pairs whose outputs differ by at most ``max_sp_diff`` and whose steady
    # input lies inside the bounds (the column cannot reach every pair).
    sp_spacing: float = 1.0
    max_sp_diff: float | None = None
    # Initial output: "uniform" over the output range (subject to the same two conditions) or
    # "grid" (drawn from the training set points).
    y0_mode: str = "uniform"
    # Measurement noise during training: per episode a variance drawn uniformly from [0, this],
    # added to the observed outputs only.  Reward and termination use the noise-free output (the
    # simulator knows it), so the agent is paid for tracking, not for what the noise did.
    output_variance_max: float = 0.0
    # Per-output error scale of the reward and of eps (None: engineering units, the papers' form).
    # A plant whose outputs span 100 units would otherwise be paid 10x what one spanning 10 is,
    # and eps would mean something else on each; the derived settings use a tenth of the span.
    y_scale: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        check_action_kind(self.action_kind)
        if self.y0_mode not in ("uniform", "grid"):
            raise ValueError(f"y0_mode must be 'uniform' or 'grid', got {self.y0_mode!r}")


def reachable(plant: Plant, y: np.ndarray, margin: float = 0.0) -> np.ndarray:
    """Rows of ``y`` (M, n_y) whose steady input lies inside the bounds (shrunk by ``margin``)."""
    u = plant.steady_input(y)
    span = plant.u_max - plant.u_min
    ok = np.all((u >= plant.u_min + margin * span) & (u <= plant.u_max - margin * span), axis=1)
    # A non-square or singular plant: the least-squares input must really produce y.
    ok &= np.all(np.abs(u @ plant.dc_gain().T - y) < 1e-6, axis=1)
    return ok


def training_setpoints(plant: Plant, task: TaskConfig) -> np.ndarray:
    """The grid of set points an agent trains on, (M, n_y)."""
    axes = [np.arange(lo, hi + 1e-9, task.sp_spacing) for lo, hi in zip(plant.spec.y_min, plant.spec.y_max)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, plant.n_y)
    keep = reachable(plant, grid)
    if task.max_sp_diff is not None and plant.n_y > 1:
        keep &= (grid.max(axis=1) - grid.min(axis=1)) <= task.max_sp_diff + 1e-9
    return grid[keep]


def action_bounds(plant: Plant | PlantSpec, task: TaskConfig) -> tuple[np.ndarray, np.ndarray]:
    """The agent's action box: u's bounds, or +-du_limit for increments."""
    if task.action_kind == ABSOLUTE:
        return np.asarray(plant.u_min, float), np.asarray(plant.u_max, float)
    du = np.asarray(plant.du_max if task.du_limit is None else
                    np.minimum(task.du_limit, plant.du_max), float)
    return -du, du


def limits_for(plant: Plant | PlantSpec, task: TaskConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(u_min, u_max, du_max) the runtime applies; training applies the same."""
    du = np.asarray(plant.du_max, float)
    if task.action_kind == INCREMENT and task.du_limit is not None:
        du = np.minimum(du, task.du_limit)
    return np.asarray(plant.u_min, float), np.asarray(plant.u_max, float), du


def apply_action(a: np.ndarray, u_prev: np.ndarray, kind: str, u_min, u_max, du_max) -> np.ndarray:
    """The input the runtime applies for action ``a``: its command (``kind``), then the limit rule."""
    return limit(command(a, u_prev, kind), u_prev, u_min, u_max, du_max)


def effective_action_bounds(u_prev: np.ndarray, kind: str, u_min, u_max, du_max) -> tuple[np.ndarray, np.ndarray]:
    """Per-sample interval of actions that the limit rule leaves unchanged (for gradient inversion).

    Outside it the applied input no longer moves with the action, so the critic learns nothing
    about it and the actor should not go there.
    """
    lo, hi = unchanged_interval(u_prev, u_min, u_max, du_max)
    if kind == INCREMENT:
        return lo - u_prev, hi - u_prev
    return lo, hi


class BatchFeatures:
    """``runtime.features.History`` for a batch: (B, window, width) windows, rows reset independently.

    Same numbers as ``History`` for every copy (tests/test_env.py holds them to it), in numpy only.
    """

    def __init__(self, spec: FeatureSpec, batch: int) -> None:
        self.spec = spec
        self.buf = np.zeros((batch, spec.window, spec.width), dtype=np.float32)
        self.e_int = np.zeros((batch, spec.n_y))

    def _rows(self, y: np.ndarray, y_sp: np.ndarray, u_prev: np.ndarray, e_int: np.ndarray) -> np.ndarray:
        e = y_sp - y
        parts = {"y": y, "y_sp": y_sp, "u_prev": u_prev, "e": e, "e_int": e_int}
        return np.concatenate([parts[s] for s in self.spec.signals], axis=1)

    def _integrate(self, idx, y: np.ndarray, y_sp: np.ndarray) -> np.ndarray:
        if "e_int" in self.spec.signals:
            lim = float(self.spec.e_int_limit)
            self.e_int[idx] = np.clip(self.e_int[idx] + (y_sp - y) * self.spec.ts, -lim, lim)
        return self.e_int[idx]

    def reset(self, idx: np.ndarray, y: np.ndarray, y_sp: np.ndarray, u_prev: np.ndarray) -> None:
        """Start copies ``idx`` afresh at their first sample (the window repeats that row)."""
        self.e_int[idx] = 0.0
        row = self._rows(y, y_sp, u_prev, self._integrate(idx, y, y_sp))
        self.buf[idx] = row[:, None, :]

    def push(self, y: np.ndarray, y_sp: np.ndarray, u_prev: np.ndarray) -> None:
        """Add the next sample to every copy."""
        row = self._rows(y, y_sp, u_prev, self._integrate(slice(None), y, y_sp))
        self.buf[:, :-1] = self.buf[:, 1:]
        self.buf[:, -1] = row

    def flat(self) -> np.ndarray:
        return self.buf.reshape(self.buf.shape[0], -1).copy()


class TrackingVecEnv:
    """``n_envs`` tracking episodes on one ``Plant(batch=n_envs)``; copies reset on request.

    ``step`` returns the next observation before any reset (the transition's s'), the reward and
    the ``terminated``/``truncated`` flags; ``reset_done(mask)`` then starts new episodes there.
    """

    def __init__(self, plant: PlantSpec | str, features: FeatureSpec, task: TaskConfig, *, n_envs: int = 1,
                 seed: int = 0, setpoints: np.ndarray | None = None, output_variance=None,
                 input_variance=None) -> None:
        spec = load_plant_spec(plant) if isinstance(plant, str) else plant
        self.plant = Plant(spec, batch=n_envs, seed=seed, output_variance=output_variance,
                           input_variance=input_variance)
        if (features.n_u, features.n_y) != (self.plant.n_u, self.plant.n_y):
            raise ValueError("feature spec and plant disagree on the number of inputs/outputs")
        self.spec, self.features, self.task, self.n_envs = spec, features, task, n_envs
        self.rng = np.random.default_rng(seed)
        self.setpoints = training_setpoints(self.plant, task) if setpoints is None else np.atleast_2d(setpoints)
        self.u_min, self.u_max, self.du_max = limits_for(spec, task)
        self.act_low, self.act_high = action_bounds(spec, task)
        self.obs_dim = features.window * features.width
        self.n_u, self.n_y = self.plant.n_u, self.plant.n_y
        self.hist = BatchFeatures(features, n_envs)
        self.y = np.zeros((n_envs, self.n_y))
        self.y_sp = np.zeros((n_envs, self.n_y))
        self.u_prev = np.zeros((n_envs, self.n_u))
        self.t = np.zeros(n_envs, dtype=int)
        self.hold = np.zeros(n_envs, dtype=int)
        self.noise_std = np.zeros((n_envs, 1))

    def seed(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)
        self.plant.rng = np.random.default_rng(seed + 1)

    def _sample_y0(self, n: int) -> np.ndarray:
        if self.task.y0_mode == "grid":
            return self.setpoints[self.rng.integers(0, len(self.setpoints), n)]
        lo, hi = self.spec.y_min, self.spec.y_max
        out = np.empty((n, self.n_y))
        filled = 0
        while filled < n:  # rejection sampling: only outputs the plant can rest at
            cand = self.rng.uniform(lo, hi, size=(4 * (n - filled) + 8, self.n_y))
            ok = reachable(self.plant, cand)
            if self.task.max_sp_diff is not None and self.n_y > 1:
                ok &= (cand.max(axis=1) - cand.min(axis=1)) <= self.task.max_sp_diff
            cand = cand[ok][: n - filled]
            out[filled:filled + len(cand)] = cand
            filled += len(cand)
        return out

    def reset_done(self, mask: np.ndarray, y0: np.ndarray | None = None, y_sp: np.ndarray | None = None) -> np.ndarray:
        """New episodes in the copies where ``mask``; returns every copy's observation."""
        idx = np.flatnonzero(mask)
        if idx.size:
            n = idx.size
            y0 = self._sample_y0(n) if y0 is None else np.broadcast_to(y0, (n, self.n_y))
            sp = self.setpoints[self.rng.integers(0, len(self.setpoints), n)] if y_sp is None else \
                np.broadcast_to(y_sp, (n, self.n_y))
            u_rest = self.plant.steady_input(y0)
            self.plant.settle(u_rest, idx)
            if self.task.output_variance_max > 0:
                self.noise_std[idx, 0] = np.sqrt(self.rng.uniform(0, self.task.output_variance_max, n))
            y = self._measure(self.plant.output())[idx]  # measured (noise included) like any sample
            self.y[idx], self.y_sp[idx], self.u_prev[idx] = y, sp, u_rest
            self.t[idx] = 0
            self.hold[idx] = 0
            self.hist.reset(idx, y, sp, u_rest)
        return self.hist.flat()

    def reset(self) -> np.ndarray:
        return self.reset_done(np.ones(self.n_envs, bool))

    def _measure(self, y: np.ndarray) -> np.ndarray:
        if self.task.output_variance_max > 0:
            return y + self.rng.normal(size=y.shape) * self.noise_std
        return y

    def action_interval(self) -> tuple[np.ndarray, np.ndarray]:
        """Per-copy interval of effective actions at the present sample."""
        return effective_action_bounds(self.u_prev, self.task.action_kind, self.u_min, self.u_max, self.du_max)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        a = np.asarray(action, float).reshape(self.n_envs, self.n_u)
        u = apply_action(a, self.u_prev, self.task.action_kind, self.u_min, self.u_max, self.du_max)
        y = self._measure(self.plant.step(u))
        err = np.abs(self.plant.x @ self.plant.C.T - self.y_sp)  # the true output, without noise
        if self.task.y_scale is not None:
            err = err / np.asarray(self.task.y_scale, float)
        inside = np.all(err <= self.task.eps, axis=1)
        reward = np.where(inside, self.task.bonus, -err.sum(axis=1))
        self.hold = np.where(inside, self.hold + 1, 0)
        self.t += 1
        terminated = self.hold >= self.task.hold_steps
        truncated = ~terminated & (self.t >= self.task.episode_steps)
        self.y, self.u_prev = y, u
        self.hist.push(y, self.y_sp, u)
        return self.hist.flat(), reward, terminated, truncated


def output_bounds(plant: Plant, margin: float = 0.1, horizon: int = 100_000) -> tuple[np.ndarray, np.ndarray]:
    """Bounds no output of the (stable) plant leaves while its inputs stay inside their bounds.

    y[k] = sum_j h[j] u[k-j] with h the impulse response: each output's extremes are the sums of
    h's entries times the input bound that extremises them.  The sum runs until the response has
    decayed; then ``margin`` x the interval (and 6 sigma of the output noise) are added on each side
    for measurement noise and gain mismatch.  An unstable or undecayed plant falls back to the
    output range widened by the same rule.
    """
    a, b, c = plant.A, plant.B * plant.gain, plant.C
    lo = np.zeros(plant.n_y)
    hi = np.zeros(plant.n_y)
    x = b.copy()  # A^j B
    for _ in range(horizon):
        h = c @ x  # (n_y, n_u)
        lo += np.minimum(h * plant.u_min, h * plant.u_max).sum(axis=1)
        hi += np.maximum(h * plant.u_min, h * plant.u_max).sum(axis=1)
        x = a @ x
        if np.abs(x).max() < 1e-12:
            break
    else:
        lo, hi = np.asarray(plant.spec.y_min, float), np.asarray(plant.spec.y_max, float)
    lo = np.minimum(lo, plant.spec.y_min)
    hi = np.maximum(hi, plant.spec.y_max)
    pad = margin * (hi - lo) + 6.0 * plant.output_std
    return lo - pad, hi + pad


def observation_bounds(vec: TrackingVecEnv) -> tuple[np.ndarray, np.ndarray]:
    """Finite per-entry bounds of the flattened window, derived from the plant's bounds and ranges.

    y from ``output_bounds`` (widened by the largest training noise), y_sp from the output range,
    u_prev from the input bounds (the limit rule keeps it there), e = y_sp - y from both, e_int
    from its clip.
    """
    y_lo, y_hi = output_bounds(vec.plant)
    noise = 6.0 * np.sqrt(vec.task.output_variance_max)
    y_lo, y_hi = y_lo - noise, y_hi + noise
    sp_lo, sp_hi = np.asarray(vec.spec.y_min, float), np.asarray(vec.spec.y_max, float)
    lim = np.full(vec.n_y, float(vec.features.e_int_limit or 0.0))
    parts = {"y": (y_lo, y_hi), "y_sp": (sp_lo, sp_hi), "u_prev": (vec.u_min, vec.u_max),
             "e": (sp_lo - y_hi, sp_hi - y_lo), "e_int": (-lim, lim)}
    lo = np.concatenate([parts[sig][0] for sig in vec.features.signals])
    hi = np.concatenate([parts[sig][1] for sig in vec.features.signals])
    return np.tile(lo, vec.features.window), np.tile(hi, vec.features.window)


class TrackingEnv(gym.Env):
    """One tracking episode at a time, as a ``gymnasium.Env`` (float32 observation and action).

    The observation box is finite (``observation_bounds``).  With ``normalized_actions`` the
    action is in [-1, 1] per input, mapped affinely onto the action box (what SB3 recommends);
    without, it is in engineering units (u, or Δu for increments).
    """

    metadata = {"render_modes": []}

    def __init__(self, plant: PlantSpec | str, features: FeatureSpec, task: TaskConfig, *, seed: int = 0,
                 setpoints: np.ndarray | None = None, output_variance=None, input_variance=None,
                 normalized_actions: bool = False) -> None:
        super().__init__()
        self.vec = TrackingVecEnv(plant, features, task, n_envs=1, seed=seed, setpoints=setpoints,
                                  output_variance=output_variance, input_variance=input_variance)
        self.observation_space, self.action_space = spaces_for(self.vec, normalized_actions)
        self.normalized_actions = normalized_actions

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self.vec.seed(seed)
        options = options or {}
        obs = self.vec.reset_done(np.ones(1, bool), y0=options.get("y0"), y_sp=options.get("y_sp"))
        return obs[0].astype(np.float32), self._info()

    def step(self, action):
        a = np.asarray(action, float)
        if self.normalized_actions:
            a = unnormalize_action(self.vec, a)
        obs, r, term, trunc = self.vec.step(a)
        return obs[0].astype(np.float32), float(r[0]), bool(term[0]), bool(trunc[0]), self._info()

    def _info(self) -> dict:
        v = self.vec
        return {"y": v.y[0].copy(), "y_sp": v.y_sp[0].copy(), "u": v.u_prev[0].copy(), "t": int(v.t[0])}


def spaces_for(vec: TrackingVecEnv, normalized_actions: bool) -> tuple[gym.spaces.Box, gym.spaces.Box]:
    """The observation and action spaces of one copy of ``vec``."""
    lo, hi = observation_bounds(vec)
    obs = gym.spaces.Box(lo.astype(np.float32), hi.astype(np.float32), dtype=np.float32)
    if normalized_actions:
        act = gym.spaces.Box(-1.0, 1.0, shape=(vec.n_u,), dtype=np.float32)
    else:
        act = gym.spaces.Box(vec.act_low.astype(np.float32), vec.act_high.astype(np.float32), dtype=np.float32)
    return obs, act


def unnormalize_action(vec: TrackingVecEnv, a: np.ndarray) -> np.ndarray:
    """[-1, 1] -> the action box (values outside are clipped, as SB3's own unscaling would be)."""
    a = np.clip(a, -1.0, 1.0)
    return vec.act_low + 0.5 * (a + 1.0) * (vec.act_high - vec.act_low)


def make_tracking_env(plant: PlantSpec | str = "siso", *, signals: tuple[str, ...] = ("y", "e"), window: int = 1,
                      e_int_limit: float | None = None, seed: int = 0, normalized_actions: bool = True,
                      output_variance=None, input_variance=None, **task: object) -> TrackingEnv:
    """The entry point of ``gymnasium.make("neuroctl/Tracking-v0", plant=...)``.

    ``signals``/``window`` choose the observation (runtime/features.py), any ``TaskConfig`` field
    may be given by keyword (``action_kind="increment"``, ``eps=0.05`` ...).  Actions are
    normalised to [-1, 1] by default.
    """
    spec = load_plant_spec(plant) if isinstance(plant, str) else plant
    if "e_int" in signals and e_int_limit is None:
        e_int_limit = float(np.max(np.asarray(spec.y_max) - np.asarray(spec.y_min))) * 10.0 * spec.ts
    features = FeatureSpec(tuple(signals), window, spec.n_u, spec.n_y, spec.ts, e_int_limit)
    return TrackingEnv(spec, features, TaskConfig(**task), seed=seed, normalized_actions=normalized_actions,
                       output_variance=output_variance, input_variance=input_variance)


Policy = Callable[[np.ndarray], np.ndarray]  # (B, window, width) float32 -> (B, n_u) raw actions


def closed_loop_batch(policy: Policy, plant: PlantSpec | str, features: FeatureSpec, kind: str,
                      setpoints: np.ndarray, *, steps: int = 1000, y0=None, limits=None, seed: int = 0,
                      output_variance=None, input_variance=None) -> dict[str, np.ndarray]:
    """``neuroctl eval``'s run for many constant set points at once: from rest at ``y0``.

    Same sample convention and limit rule as ``sim_bridge.closed_loop.run_closed_loop`` with
    ``ControllerCore``; returns y, u (steps, M, n) and per-set-point OE/MSE (M, n_y).
    """
    spec = load_plant_spec(plant) if isinstance(plant, str) else plant
    sps = np.atleast_2d(np.asarray(setpoints, float))
    m = len(sps)
    p = Plant(spec, batch=m, seed=seed, output_variance=output_variance, input_variance=input_variance)
    u_min, u_max, du_max = limits if limits is not None else (spec.u_min, spec.u_max, spec.du_max)
    y = p.reset(y0)
    u_prev = p.u_rest.copy()
    hist = BatchFeatures(features, m)
    ys, us = np.empty((steps, m, p.n_y)), np.empty((steps, m, p.n_u))
    for k in range(steps):
        if k == 0:
            hist.reset(np.arange(m), y, sps, u_prev)
        else:
            hist.push(y, sps, u_prev)
        a = np.asarray(policy(hist.buf), float).reshape(m, p.n_u)
        u = apply_action(a, u_prev, kind, u_min, u_max, du_max)
        ys[k], us[k] = y, u
        y = p.step(u)
        u_prev = u
    err = ys - sps[None]
    tail = min(OE_TAIL, steps)
    return {"y": ys, "u": us, "oe": np.mean(np.abs(err[-tail:]), axis=0), "mse": np.mean(err**2, axis=0)}
