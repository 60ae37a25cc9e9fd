"""DDPG for set-point tracking, top to bottom like Algorithm 1 of [AdCONIP 2017] (CleanRL style).

    hyperparameters (one dataclass, the paper's values as defaults) and per-plant presets
    actor and critic (400/300, optional batch norm), the actor's fixed input/output scaling
    inverted gradients, OU noise, replay memory
    train(), Algorithm 1 as one short loop over named pieces:
        setup           networks, target copies, optimisers, replay memory, OU noise
        prefill         random-policy tuples before learning
        explore         a = pi(s) + N, store <s, a, r, s'>
        learn           critic step towards r + gamma Q'(s', pi'(s')), actor step along dQ/da
                        (inverted at the bounds), soft target updates
        end_episodes    per finished episode: log, reset OU noise, random set point and initial output
        evaluate_and_select   every ``eval_every`` steps the target actor runs greedily from rest
                        on fixed set points; the best one is kept
        stop_rule       passes in a row, steps, minutes (episodes: the loop's condition)
        finish          final evaluation, the best actor, parity windows for the export
    export(): the best actor -> ONNX + manifest (trainer.export), with the training record
    learning-curve plot

The actor reads the window ``runtime.features`` defines and returns u (or Δu) in engineering
units; every scaling is a fixed buffer inside it, so the exported ONNX graph is self-contained.
docs/ddpg.md explains each preset's deviations from the paper and what they measured.
"""

from __future__ import annotations

import copy
import json
import math
import os
import time
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn as nn
from neuroctl.runtime.features import FeatureSpec, windows_from_log
from neuroctl.runtime.plant_spec import PlantSpec, load_plant_spec
from neuroctl.sim_bridge.plant import Plant
from neuroctl.trainer.env import TaskConfig, TrackingVecEnv, closed_loop_batch, limits_for
from neuroctl.trainer.export import ExportRecord, export_policy

# ----------------------------------------------------------------------------------------------
# Hyperparameters
# ----------------------------------------------------------------------------------------------


@dataclass
class DDPGConfig:
    """Every knob of the algorithm.  Defaults: the paper [AIChE 2019 tables; AdCONIP 2017].

    Values the papers do not give are marked "not given" with the value chosen.
    """

    # --- learning (AIChE tables) ---
    actor_lr: float = 1e-4
    critic_lr: float = 1e-4            # the author's code used 1e-3
    tau: float = 1e-3
    gamma: float = 0.99                # MIMO: 0.95
    batch_size: int = 128
    replay_size: int = 50_000          # MIMO: 500,000
    hidden: tuple[int, int] = (400, 300)
    batch_norm: bool = True
    final_init: float = 3e-3           # last layers ~ U[-0.003, 0.003]
    weight_decay: float = 0.0          # not given
    # --- exploration: Ornstein-Uhlenbeck, in units of half the action range ---
    ou_theta: float = 0.15
    ou_sigma: float = 0.3
    ou_sigma_final: float = 0.3        # == ou_sigma: no decay (paper)
    ou_decay_steps: int = 40_000       # linear decay of sigma over this many steps
    prefill_steps: int = 2_000         # random-policy tuples before learning (count not given)
    # --- gradient inversion: "full" (paper, always), "outside" (only outside the bounds), "none"
    invert: str = "full"
    # --- the task ---
    episodes: int = 500                # SISO 500, MIMO 5,000
    episode_steps: int = 200
    eps: float = 0.01
    bonus: float = 1.0                 # c: not given
    hold_steps: int = 5
    action_kind: str = "absolute"
    du_limit: float | None = None      # increments: largest move per sample
    sp_spacing: float = 1.0            # training set points: integers [AdCONIP]
    max_sp_diff: float | None = None
    y0_mode: str = "uniform"
    output_variance_max: float = 0.0   # training measurement noise: variance ~ U[0, this] per episode
    y_scale: tuple[float, ...] | None = None  # reward/eps error scale per output (None: engineering units)
    # --- observation (the manifest's features) and the actor's view of it ---
    signals: tuple[str, ...] = ("y", "e")   # the journal's state <y, y - y_sp> (here e = y_sp - y)
    window: int = 1
    e_int_limit: float | None = None
    actor_signals: tuple[str, ...] | None = None   # None: all of ``signals``; "du": moves made (from u_prev)
    error_scale: float = 1.0           # e (and e_int) are multiplied by this after normalisation
    decouple: bool = False             # y-space signals premultiplied by K^-1 (static decoupler)
    actor_bias: bool = True            # False (with only e/e_int inputs): pi(0) = 0 exactly
    # --- budget, evaluation, bookkeeping ---
    max_steps: int | None = None       # environment steps (None: no limit besides episodes)
    minutes: float | None = None       # wall-clock limit
    n_envs: int = 1
    eval_every: int = 2_000            # environment steps between greedy evaluations
    eval_steps: int = 1_000            # like `neuroctl eval --steps 1000`
    eval_setpoints: tuple[tuple[float, ...], ...] = ((2.0,), (5.0,))
    eval_policy: str = "target"        # "target" (the averaged copy) or "online"
    oe_target: float = 0.02
    stop_after_passes: int = 0         # stop once this many consecutive evaluations pass (0: never)
    seed: int = 0

    def check(self) -> None:
        if self.invert not in ("full", "outside", "none"):
            raise ValueError(f"invert must be full, outside or none, got {self.invert!r}")
        if self.eval_policy not in ("target", "online"):
            raise ValueError(f"eval_policy must be target or online, got {self.eval_policy!r}")
        if not self.actor_bias:
            bad = [s for s in (self.actor_signals or self.signals) if s not in ("e", "e_int", "du")]
            if bad or self.batch_norm:
                raise ValueError("a bias-free actor (pi(0) = 0) may read only e, e_int and du and use no batch norm; "
                                 f"got signals {bad} batch_norm={self.batch_norm}")

    def task(self) -> TaskConfig:
        return TaskConfig(action_kind=self.action_kind, episode_steps=self.episode_steps, eps=self.eps,
                          bonus=self.bonus, hold_steps=self.hold_steps, du_limit=self.du_limit,
                          sp_spacing=self.sp_spacing, max_sp_diff=self.max_sp_diff, y0_mode=self.y0_mode,
                          output_variance_max=self.output_variance_max, y_scale=self.y_scale)

    def features(self, spec: PlantSpec) -> FeatureSpec:
        return FeatureSpec(tuple(self.signals), self.window, spec.n_u, spec.n_y, spec.ts, self.e_int_limit)

    def to_dict(self) -> dict[str, Any]:
        return json.loads(json.dumps(asdict(self)))

    def override(self, items: dict[str, str]) -> DDPGConfig:
        """``key=value`` strings (from ``--set``), parsed by the field's type."""
        known = {f.name: f for f in fields(self)}
        out = {}
        for key, text in items.items():
            if key not in known:
                raise KeyError(f"unknown hyperparameter {key!r}; known: {', '.join(sorted(known))}")
            current = getattr(self, key)
            try:
                out[key] = _parse_like(current, text)
            except (ValueError, TypeError) as exc:  # json.JSONDecodeError is a ValueError
                raise ValueError(f"{key}={text}: expected {_kind_of(current)} like the preset's {current!r} "
                                 f"({exc})") from None
        return replace(self, **out)


def _parse_like(current: Any, text: str) -> Any:
    if text.lower() in ("none", "null"):
        return None
    if text.lower() in ("true", "false"):
        value: Any = text.lower() == "true"
    else:
        value = json.loads(text) if text[:1] in "[{" else text
    if isinstance(current, bool):
        if isinstance(value, bool):
            return value
        if str(value).lower() in ("1", "yes", "0", "no"):
            return str(value).lower() in ("1", "yes")
        raise ValueError(f"not a boolean: {text!r}")
    if isinstance(current, int) and not isinstance(current, bool):
        return int(float(value))
    if isinstance(current, float) or (current is None and _is_number(value)):
        return float(value)
    if isinstance(current, tuple) or isinstance(value, list):
        value = json.loads(text) if isinstance(value, str) else value
        return tuple(tuple(v) if isinstance(v, list) else v for v in value)
    return value


def _kind_of(current: Any) -> str:
    if isinstance(current, bool):
        return "true or false"
    if isinstance(current, int):
        return "an integer"
    if isinstance(current, float):
        return "a number"
    if isinstance(current, tuple):
        return "a JSON list"
    return "a value"


def _is_number(v: Any) -> bool:
    try:
        float(v)
        return True
    except (TypeError, ValueError):
        return False


SISO_SETPOINTS = tuple((v,) for v in (0.5, 1, 2, 2.5, 3, 4, 5, 6, 7, 8, 9, 9.5))
DISTILLATION_SETPOINTS = ((1.0, 1.0), (2.5, 2.0), (3.0, 3.0), (4.0, 4.5))

PAPER = DDPGConfig()

# The presets: the paper's algorithm with the deviations docs/ddpg.md measures.  Why each:
PRESETS: dict[str, DDPGConfig] = {
    "paper": PAPER,
    # siso: four changes from the paper together, each measured alone
    # in docs/ddpg.md: no batch norm; OU sigma 0.3 -> 0.05; error feature x10; inversion only
    # outside the bounds (the full rule tilts the steady-state map towards mid-range).  The
    # author's critic rate 1e-3 (1e-4 was slower).
    "siso": replace(
        PAPER, batch_norm=False, ou_sigma_final=0.05, ou_decay_steps=30_000, error_scale=10.0,
        invert="outside", critic_lr=1e-3, eval_setpoints=SISO_SETPOINTS, minutes=10.0,
        stop_after_passes=10,
    ),
    # distillation: integral action by construction, since the calibration run's offsets lay in
    # the low-gain direction where the reward barely sees them.  The actor outputs a move Δu
    # (action kind "increment": u[k] = u[k-1] + Δu), reads only the error window premultiplied by
    # K^-1 (static decoupler: each input then sees one identical unit-gain first-order channel)
    # and has no biases, so Δu = 0 exactly at zero error: every steady state is offset-free.
    # K^-1 magnifies measurement noise 72x along the low-gain direction: trained noise-free, the
    # actor chattered between the bounds under the robustness test's output noise (variance 0.01:
    # offsets 0.3-0.5); trained with a variance drawn from [0, 0.01] per episode the offsets fell
    # to 0.01-0.05 and the nominal runs stayed offset-free (docs/ddpg.md).
    "distillation": replace(
        PAPER, batch_norm=False, ou_sigma=0.3, ou_sigma_final=0.05, ou_decay_steps=40_000,
        invert="outside", critic_lr=1e-3, gamma=0.95, replay_size=500_000, episodes=5_000,
        action_kind="increment", du_limit=10.0, signals=("y", "y_sp", "u_prev", "e"), window=2,
        actor_signals=("e",), error_scale=10.0, decouple=True, actor_bias=False,
        sp_spacing=0.5, max_sp_diff=0.5, y0_mode="grid", episode_steps=400,
        eval_setpoints=DISTILLATION_SETPOINTS, minutes=15.0, stop_after_passes=10, output_variance_max=0.01,
    ),
}


# ----------------------------------------------------------------------------------------------
# Networks
# ----------------------------------------------------------------------------------------------


def signal_slices(spec: FeatureSpec) -> dict[str, slice]:
    out, at = {}, 0
    for s in spec.signals:
        w = spec.width_of(s)
        out[s] = slice(at, at + w)
        at += w
    return out


def input_map(spec: FeatureSpec, plant: PlantSpec, signals: tuple[str, ...], cfg: DDPGConfig,
              extra_decoupled: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """A fixed affine map z = flat(window) @ W + b that normalises the chosen signals.

    y, y_sp: centred and scaled to [-1, 1] over the output range; u_prev: over the input range;
    e: by the half output range times ``error_scale`` (small errors must move the network);
    e_int: by its clip limit times ``error_scale``.  With ``decouple`` the y-space signals are
    first premultiplied by K^-1 (K the DC gain) and scaled like inputs: the column's low-gain
    direction, 140 times weaker than the other, then weighs as much in the features as in the
    inputs it needs.  ``extra_decoupled`` (critic) adds decoupled copies next to plain ones.
    """
    p = Plant(plant, batch=1, seed=0)
    k_inv = np.linalg.pinv(p.dc_gain())
    y_mid, y_half = (plant.y_max + plant.y_min) / 2, (plant.y_max - plant.y_min) / 2
    u_mid, u_half = (plant.u_max + plant.u_min) / 2, (plant.u_max - plant.u_min) / 2
    sl = signal_slices(spec)
    width, win = spec.width, spec.window
    cols_w, cols_b = [], []

    def add(sig: str, mat: np.ndarray, offset: np.ndarray) -> None:
        # mat: (width_of(sig), k) per row; one block per window row.
        for r in range(win):
            w = np.zeros((win * width, mat.shape[1]))
            w[r * width + sl[sig].start: r * width + sl[sig].stop] = mat
            cols_w.append(w)
            cols_b.append(-offset)

    for sig in signals:
        if sig == "du":
            cols_w.extend(_increment_rows(spec, sl, plant, cfg))
            cols_b.extend(np.zeros(spec.n_u) for _ in range(win - 1))
            continue
        if sig not in sl:
            raise ValueError(f"signal {sig!r} is not in the observation {spec.signals}")
        n = spec.width_of(sig)
        variants = [cfg.decouple] if not extra_decoupled else ([False, True] if sig != "u_prev" else [False])
        for dec in variants:
            if sig == "u_prev":
                add(sig, np.diag(1 / u_half), u_mid / u_half)
            elif sig in ("y", "y_sp"):
                if dec:
                    add(sig, k_inv.T / u_half, u_mid / u_half)
                else:
                    add(sig, np.diag(1 / y_half), y_mid / y_half)
            else:
                scale = y_half if sig == "e" else np.full(n, float(spec.e_int_limit))
                if dec:
                    # K^-1 e in input units, over the half input range per unit of y_half.
                    add(sig, k_inv.T * (y_half[:, None] / scale[:, None]) / u_half * cfg.error_scale,
                        np.zeros(spec.n_u))
                else:
                    add(sig, np.diag(cfg.error_scale / scale), np.zeros(n))
    return np.hstack(cols_w).astype(np.float32), np.concatenate(cols_b).astype(np.float32)


def _increment_rows(spec: FeatureSpec, sl: dict[str, slice], plant: PlantSpec, cfg: DDPGConfig) -> list[np.ndarray]:
    """The actor's "du" view: the moves already made, u_prev[r] - u_prev[r-1] for each window row.

    They are what a dead-time plant has in its pipeline and the error does not show yet (what a
    Smith predictor adds to a PI); at rest they are all zero, so a bias-free actor keeps pi(0) = 0.
    Scaled by the largest move (``du_limit``, else the half input range) rounded to a power of
    two: then u * w is exact, and the matmul's fused multiply-adds cancel two equal inputs to
    exactly 0 (with any other scale they leave the rounding error of u * w, ~1e-7 relative).
    """
    if "u_prev" not in sl:
        raise ValueError(f"the actor's 'du' view needs u_prev in the observation {spec.signals}")
    size = np.full(spec.n_u, cfg.du_limit) if cfg.du_limit else (plant.u_max - plant.u_min) / 2
    scale = 2.0 ** np.round(np.log2(size))
    cols = []
    for r in range(1, spec.window):
        w = np.zeros((spec.window * spec.width, spec.n_u))
        at, before = r * spec.width + sl["u_prev"].start, (r - 1) * spec.width + sl["u_prev"].start
        w[at:at + spec.n_u] += np.diag(1 / scale)
        w[before:before + spec.n_u] -= np.diag(1 / scale)
        cols.append(w)
    return cols


def mlp(n_in: int, hidden: tuple[int, ...], n_out: int, *, batch_norm: bool, bias: bool,
        final_init: float) -> nn.Sequential:
    layers: list[nn.Module] = []
    last = n_in
    for h in hidden:
        layers.append(nn.Linear(last, h, bias=bias))
        if batch_norm:
            layers.append(nn.BatchNorm1d(h))
        layers.append(nn.ReLU())
        last = h
    out = nn.Linear(last, n_out, bias=bias)
    nn.init.uniform_(out.weight, -final_init, final_init)
    if bias:
        nn.init.uniform_(out.bias, -final_init, final_init)
    layers.append(out)
    return nn.Sequential(*layers)


class Actor(nn.Module):
    """Window [B, window, width] in engineering units -> action [B, n_u] in engineering units.

    action = mid + half * net(flat(window) @ W + b): absolute u has mid/half of the input range;
    an increment has mid 0 and half du_limit.  The output layer is linear (the bounds are kept by
    inverted gradients, as in the paper) and the runtime clips whatever comes out.
    """

    def __init__(self, w: np.ndarray, b: np.ndarray, n_u: int, mid: np.ndarray, half: np.ndarray,
                 cfg: DDPGConfig) -> None:
        super().__init__()
        self.register_buffer("w_in", torch.from_numpy(w))
        self.register_buffer("b_in", torch.from_numpy(b))
        self.register_buffer("a_mid", torch.tensor(mid, dtype=torch.float32))
        self.register_buffer("a_half", torch.tensor(half, dtype=torch.float32))
        self.net = mlp(w.shape[1], cfg.hidden, n_u, batch_norm=cfg.batch_norm, bias=cfg.actor_bias,
                       final_init=cfg.final_init)

    def forward(self, window: torch.Tensor) -> torch.Tensor:
        z = window.flatten(1) @ self.w_in + self.b_in
        return self.a_mid + self.a_half * self.net(z)


class Critic(nn.Module):
    """Q(s, a): normalised observation features and normalised action, concatenated at the input."""

    def __init__(self, w: np.ndarray, b: np.ndarray, n_u: int, mid: np.ndarray, half: np.ndarray,
                 cfg: DDPGConfig) -> None:
        super().__init__()
        self.register_buffer("w_in", torch.from_numpy(w))
        self.register_buffer("b_in", torch.from_numpy(b))
        self.register_buffer("a_mid", torch.tensor(mid, dtype=torch.float32))
        self.register_buffer("a_half", torch.tensor(half, dtype=torch.float32))
        self.net = mlp(w.shape[1] + n_u, cfg.hidden, 1, batch_norm=cfg.batch_norm, bias=True,
                       final_init=cfg.final_init)

    def forward(self, obs_flat: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        z = obs_flat @ self.w_in + self.b_in
        return self.net(torch.cat([z, (action - self.a_mid) / self.a_half], dim=1)).squeeze(1)


# ----------------------------------------------------------------------------------------------
# Inverted gradients, exploration noise, replay memory
# ----------------------------------------------------------------------------------------------


def invert_gradients(grad: torch.Tensor, action: torch.Tensor, p_min: torch.Tensor, p_max: torch.Tensor,
                     mode: str = "full") -> torch.Tensor:
    """Hausknecht & Stone's inverted gradients [AdCONIP eq. 5] on ``grad`` = dQ/da (ascent direction).

    full:    grad * (p_max - a)/(p_max - p_min) where grad > 0 (it would raise a), else
             grad * (a - p_min)/(p_max - p_min); inside the bounds this damps the push towards the
             nearer bound, outside it inverts the push further out.
    outside: the same factor only where a is already outside [p_min, p_max]; inside, the critic's
             gradient is used unchanged (the full rule's asymmetric damping tilts a noisy policy
             towards mid-range, docs/ddpg.md).
    none:    grad unchanged.
    """
    if mode == "none":
        return grad
    span = torch.clamp(p_max - p_min, min=1e-12)
    factor = torch.where(grad > 0, (p_max - action) / span, (action - p_min) / span)
    if mode == "full":
        return grad * factor
    if mode == "outside":
        outside = (action > p_max) | (action < p_min)
        return torch.where(outside, grad * factor, grad)
    raise ValueError(f"unknown inversion mode {mode!r}")


class OUNoise:
    """Ornstein-Uhlenbeck process per environment copy: x += theta (0 - x) + sigma N(0, 1)."""

    def __init__(self, shape: tuple[int, ...], theta: float, sigma: float, rng: np.random.Generator) -> None:
        self.theta, self.sigma, self.rng = theta, sigma, rng
        self.x = np.zeros(shape)

    def reset(self, mask: np.ndarray | None = None) -> None:
        if mask is None:
            self.x[:] = 0.0
        else:
            self.x[mask] = 0.0

    def sample(self) -> np.ndarray:
        self.x += -self.theta * self.x + self.sigma * self.rng.normal(size=self.x.shape)
        return self.x.copy()


class ReplayMemory:
    """A fixed-capacity ring of transitions; ``sample`` draws uniformly with its own seeded generator."""

    FIELDS = ("obs", "act", "rew", "next_obs", "done", "lo", "hi", "next_lo", "next_hi")

    def __init__(self, capacity: int, obs_dim: int, act_dim: int, seed: int = 0) -> None:
        self.capacity = int(capacity)
        dims = {"obs": obs_dim, "next_obs": obs_dim, "rew": None, "done": None}
        self.data = {k: np.zeros((self.capacity,) if dims.get(k, act_dim) is None else
                                 (self.capacity, dims.get(k, act_dim)), dtype=np.float32) for k in self.FIELDS}
        self.pos = 0
        self.size = 0
        self.rng = np.random.default_rng(seed)

    def __len__(self) -> int:
        return self.size

    def add(self, **batch: np.ndarray) -> None:
        """Append n transitions (every field with a leading dimension n), overwriting the oldest."""
        n = len(batch["rew"])
        idx = (self.pos + np.arange(n)) % self.capacity
        for k in self.FIELDS:
            self.data[k][idx] = batch[k]
        self.pos = int((self.pos + n) % self.capacity)
        self.size = min(self.size + n, self.capacity)

    def sample(self, n: int, device: torch.device | str = "cpu") -> dict[str, torch.Tensor]:
        idx = self.rng.integers(0, self.size, n)
        return {k: torch.from_numpy(v[idx]).to(device) for k, v in self.data.items()}


# ----------------------------------------------------------------------------------------------
# Building, running and judging an actor
# ----------------------------------------------------------------------------------------------


def build_networks(cfg: DDPGConfig, spec: PlantSpec, features: FeatureSpec,
                   act_low: np.ndarray, act_high: np.ndarray) -> tuple[Actor, Critic]:
    mid, half = (act_high + act_low) / 2, (act_high - act_low) / 2
    wa, ba = input_map(features, spec, tuple(cfg.actor_signals or cfg.signals), cfg)
    wc, bc = input_map(features, spec, tuple(cfg.signals), cfg, extra_decoupled=cfg.decouple)
    return Actor(wa, ba, spec.n_u, mid, half, cfg), Critic(wc, bc, spec.n_u, mid, half, cfg)


def actor_policy(actor: nn.Module, device: torch.device | str = "cpu"):
    """A numpy policy for ``closed_loop_batch`` (eval mode, no gradients)."""

    def policy(window: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return actor(torch.from_numpy(np.ascontiguousarray(window, dtype=np.float32)).to(device)).cpu().numpy()

    return policy


def evaluate(actor: nn.Module, cfg: DDPGConfig, spec: PlantSpec, features: FeatureSpec, limits,
             device: torch.device | str = "cpu") -> dict[str, Any]:
    """Greedy closed loop from rest on ``eval_setpoints`` for ``eval_steps`` (as ``neuroctl eval``)."""
    was_training = actor.training
    actor.eval()
    sps = np.array(cfg.eval_setpoints, float)
    run = closed_loop_batch(actor_policy(actor, device), spec, features, cfg.action_kind, sps,
                            steps=cfg.eval_steps, limits=limits, seed=cfg.seed)
    actor.train(was_training)
    oe = run["oe"]
    worst = float(np.max(oe)) if np.all(np.isfinite(oe)) else math.inf
    return {"worst_oe": worst, "oe": oe.tolist(), "mse": run["mse"].tolist(),
            "mean_mse": float(np.mean(run["mse"])), "passed": bool(worst <= cfg.oe_target),
            "u_min": run["u"].min(axis=(0, 1)).tolist(), "u_max": run["u"].max(axis=(0, 1)).tolist()}


def _score(ev: dict[str, Any]) -> float:
    # Worst offset first; among (nearly) offset-free actors the faster transient (mean MSE) wins.
    return max(ev["worst_oe"], 1e-3) + 1e-3 * ev["mean_mse"]



# ----------------------------------------------------------------------------------------------
# Training: Algorithm 1
# ----------------------------------------------------------------------------------------------


@dataclass
class TrainResult:
    actor: Actor                      # the best evaluated actor (cpu, eval mode)
    features: FeatureSpec
    config: DDPGConfig
    limits: tuple[np.ndarray, np.ndarray, np.ndarray]
    best: dict[str, Any]              # its evaluation: step, episode, worst_oe, oe per set point
    final: dict[str, Any]             # the last evaluation
    episodes: int
    steps: int
    duration_s: float                 # the learning loop (after prefill) and the final evaluation
    first_pass: dict[str, Any] | None  # first evaluation that met oe_target (step, time)
    evals: list[dict[str, Any]] = field(default_factory=list)
    episode_returns: list[float] = field(default_factory=list)
    parity_windows: np.ndarray | None = None
    stop: str = "episodes"            # the stop rule that ended the loop
    device: str = "cpu"
    wall_s: float = 0.0               # the whole call: setup, prefill, learning, selection
    host: dict[str, Any] = field(default_factory=dict)  # cpus, torch threads, load average before/after


def train(cfg: DDPGConfig, plant: PlantSpec | str, *, device: str = "cpu", log_path: str | Path | None = None,
          progress: bool = True, plot_path: str | Path | None = None, checkpoint: str | Path | None = None,
          resume: bool = False) -> TrainResult:
    """Algorithm 1: prefill the replay memory, then per step act with noise, store, learn; every
    ``eval_every`` steps evaluate greedily and keep the best actor; stop at the first stop rule.

    With ``checkpoint`` the whole training state (networks, optimisers, replay memory, noise,
    random generators, counters, evaluations and the best actor) is written there after every
    evaluation and on Ctrl-C, which then ends the run like a stop rule (the best actor so far is
    returned).  ``resume`` continues from that file instead of starting afresh.
    """
    cfg.check()
    wall0, load0 = time.perf_counter(), os.getloadavg()
    spec = load_plant_spec(plant) if isinstance(plant, str) else plant
    agent = setup(cfg, spec, device)
    tally, sel = Tally(cfg.n_envs), Selection()
    next_eval, stop = cfg.eval_every, "episodes"
    if resume:
        obs, next_eval = load_checkpoint(checkpoint, agent, tally, sel)
    log = TrainLog(log_path, cfg, progress, f"ddpg {spec.name}", append=resume)
    if resume:
        log.write({"type": "resume", "steps": tally.steps, "episodes": tally.episodes})
        log.progress(tally)
    else:
        log.write({"type": "config", "plant": spec.name, "config": cfg.to_dict(),
                   "features": agent.features.to_dict()})
        prefill(agent)
        obs = agent.env.reset()
        agent.ou.reset()
    try:
        while tally.episodes < cfg.episodes:
            next_obs, r, term, trunc = explore(agent, obs, tally.steps)
            tally.step(r)
            learn(agent, agent.memory.sample(cfg.batch_size, agent.device))
            obs = end_episodes(agent, tally, log, next_obs, term, trunc)
            log.progress(tally)
            if tally.steps >= next_eval:
                next_eval += cfg.eval_every
                evaluate_and_select(agent, sel, tally, log)
                if checkpoint:
                    save_checkpoint(checkpoint, agent, tally, sel, obs, next_eval)
            reason = stop_rule(cfg, tally.steps, sel.passes_in_row, tally.elapsed())
            if reason:
                stop = reason
                break
    except KeyboardInterrupt:
        # Between two steps or inside one: either way the state saved is that of the last whole
        # step (an interrupted step's transition may be stored twice on resume, nothing worse).
        stop = "interrupted"
        if checkpoint:
            save_checkpoint(checkpoint, agent, tally, sel, obs, next_eval)

    result = finish(agent, sel, tally, log, stop)
    result.wall_s = time.perf_counter() - wall0
    result.host = {"cpus": os.cpu_count(), "torch_threads": torch.get_num_threads(),
                   "loadavg_start": [round(x, 2) for x in load0],
                   "loadavg_end": [round(x, 2) for x in os.getloadavg()]}
    if plot_path:
        plot_learning_curve(result, plot_path, title=f"DDPG on {spec.name}")
    return result


@dataclass
class Agent:
    """What Algorithm 1 initialises: the environment, actor and critic with their target copies,
    the optimisers, the replay memory and the exploration noise."""

    cfg: DDPGConfig
    spec: PlantSpec
    features: FeatureSpec
    env: TrackingVecEnv
    limits: tuple[np.ndarray, np.ndarray, np.ndarray]
    device: torch.device
    actor: Actor
    critic: Critic
    actor_t: Actor
    critic_t: Critic
    opt_a: torch.optim.Optimizer
    opt_c: torch.optim.Optimizer
    memory: ReplayMemory
    ou: OUNoise
    rng: np.random.Generator
    target_pairs: list[tuple[list[torch.Tensor], ...]] = field(default_factory=list)

    def windows(self, flat: torch.Tensor) -> torch.Tensor:
        return flat.reshape(-1, self.features.window, self.features.width)

    def judged(self) -> nn.Module:
        """The policy that evaluation judges and selection keeps (``eval_policy``)."""
        return self.actor_t if self.cfg.eval_policy == "target" else self.actor


def setup(cfg: DDPGConfig, spec: PlantSpec, device: str) -> Agent:
    torch.set_num_threads(1)  # small batches: more threads were 10-150x slower on 2 cores
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    dev = torch.device(device)
    features, task = cfg.features(spec), cfg.task()
    env = TrackingVecEnv(spec, features, task, n_envs=cfg.n_envs, seed=cfg.seed)
    actor, critic = build_networks(cfg, spec, features, env.act_low, env.act_high)
    actor, critic = actor.to(dev), critic.to(dev)
    actor_t, critic_t = copy.deepcopy(actor), copy.deepcopy(critic)
    for m in (actor_t, critic_t):
        m.requires_grad_(False)
        m.eval()
    # foreach Adam and foreach soft updates: one kernel per step instead of one per tensor (the
    # per-tensor loops were a fifth of the step time on one CPU thread).
    opt_a = torch.optim.Adam(actor.parameters(), lr=cfg.actor_lr, foreach=True)
    opt_c = torch.optim.Adam(critic.parameters(), lr=cfg.critic_lr, weight_decay=cfg.weight_decay, foreach=True)
    pairs = [(list(net.parameters()), list(tgt.parameters()), list(net.buffers()), list(tgt.buffers()))
             for net, tgt in ((actor, actor_t), (critic, critic_t))]
    return Agent(cfg, spec, features, env, limits_for(spec, task), dev, actor, critic, actor_t, critic_t,
                 opt_a, opt_c, ReplayMemory(cfg.replay_size, env.obs_dim, spec.n_u, seed=cfg.seed),
                 OUNoise((cfg.n_envs, spec.n_u), cfg.ou_theta, cfg.ou_sigma, rng), rng, pairs)


def step_and_store(agent: Agent, obs: np.ndarray, a: np.ndarray, lo: np.ndarray,
                   hi: np.ndarray) -> tuple[np.ndarray, ...]:
    """Apply ``a``, store <s, a, r, s'> with the action intervals of s and s'."""
    next_obs, r, term, trunc = agent.env.step(a)
    nlo, nhi = agent.env.action_interval()
    agent.memory.add(obs=obs, act=a, rew=r, next_obs=next_obs, done=term.astype(np.float32), lo=lo, hi=hi,
                     next_lo=nlo, next_hi=nhi)
    return next_obs, r, term, trunc


def prefill(agent: Agent) -> None:
    """Replay memory pre-filled by a random policy (uniform over the effective action interval)."""
    obs = agent.env.reset()
    for _ in range(agent.cfg.prefill_steps // agent.cfg.n_envs):
        lo, hi = agent.env.action_interval()
        _, _, term, trunc = step_and_store(agent, obs, agent.rng.uniform(lo, hi), lo, hi)
        obs = agent.env.reset_done(term | trunc)


def explore(agent: Agent, obs: np.ndarray, steps: int) -> tuple[np.ndarray, ...]:
    """a = pi(s) + N_t (OU sigma decayed linearly), kept inside the effective action interval."""
    cfg, env = agent.cfg, agent.env
    frac = min(1.0, steps / max(1, cfg.ou_decay_steps))
    agent.ou.sigma = cfg.ou_sigma + (cfg.ou_sigma_final - cfg.ou_sigma) * frac
    lo, hi = env.action_interval()
    agent.actor.eval()
    with torch.no_grad():
        a = agent.actor(agent.windows(torch.from_numpy(obs)).to(agent.device)).cpu().numpy()
    agent.actor.train()
    a = np.clip(a + agent.ou.sample() * (env.act_high - env.act_low) / 2, lo, hi)
    return step_and_store(agent, obs, a, lo, hi)


def learn(agent: Agent, b: dict[str, torch.Tensor]) -> None:
    """One critic step towards r + gamma Q'(s', pi'(s')), one actor step along dQ/da (inverted at
    the bounds), then the soft target updates."""
    cfg = agent.cfg
    with torch.no_grad():
        na = torch.clamp(agent.actor_t(agent.windows(b["next_obs"])), b["next_lo"], b["next_hi"])  # what the plant gets
        target = b["rew"] + cfg.gamma * (1.0 - b["done"]) * agent.critic_t(b["next_obs"], na)
    loss_c = torch.mean((agent.critic(b["obs"], b["act"]) - target) ** 2)
    agent.opt_c.zero_grad(set_to_none=True)
    loss_c.backward()
    agent.opt_c.step()

    a_pi = agent.actor(agent.windows(b["obs"]))
    a_in = a_pi.detach().requires_grad_(True)
    dq_da = torch.autograd.grad(agent.critic(b["obs"], a_in).sum(), a_in)[0]
    g = invert_gradients(dq_da, a_in.detach(), b["lo"], b["hi"], cfg.invert)
    agent.opt_a.zero_grad(set_to_none=True)
    a_pi.backward(-g / cfg.batch_size)  # ascent on mean Q
    agent.opt_a.step()

    with torch.no_grad():  # W' <- tau W + (1 - tau) W'
        for params, tparams, bufs, tbufs in agent.target_pairs:
            torch._foreach_lerp_(tparams, params, cfg.tau)
            if cfg.batch_norm:  # batch-norm statistics are copied, not averaged
                for bt, bb in zip(tbufs, bufs):
                    bt.copy_(bb)


class Tally:
    """Steps, episodes and per-episode returns; the learning clock starts after prefill."""

    def __init__(self, n_envs: int) -> None:
        self.n_envs = n_envs
        self.steps = self.episodes = 0
        self.returns: list[float] = []
        self.ep_return = np.zeros(n_envs)
        self.ep_len = np.zeros(n_envs, dtype=int)
        self.t0 = time.perf_counter()

    def step(self, r: np.ndarray) -> None:
        self.ep_return += r
        self.ep_len += 1
        self.steps += self.n_envs

    def elapsed(self) -> float:
        return time.perf_counter() - self.t0


class TrainLog:
    """The JSON-lines training log and the progress bar, each optional.

    The bar counts environment steps when a step budget is set, else episodes; it is closed at
    the count the run really reached, so it ends where the run ends (a stop rule usually ends a
    run before its episode budget).
    """

    def __init__(self, path: str | Path | None, cfg: DDPGConfig, progress: bool, desc: str,
                 append: bool = False) -> None:
        self.file = open(path, "a" if append else "w") if path else None  # noqa: SIM115 - closed by close()
        self.bar = None
        self.by_steps = bool(cfg.max_steps)
        if progress:
            from tqdm import tqdm

            total, unit = (cfg.max_steps, "step") if self.by_steps else (cfg.episodes, "ep")
            self.bar = tqdm(total=total, unit=unit, desc=desc, dynamic_ncols=True, mininterval=0.5)

    def progress(self, tally: Tally) -> None:
        if self.bar:
            n = tally.steps if self.by_steps else tally.episodes
            self.bar.update(n - self.bar.n)

    def write(self, rec: dict[str, Any]) -> None:
        if self.file:
            self.file.write(json.dumps(rec) + "\n")
            self.file.flush()

    def close_bar(self) -> None:
        if self.bar:
            self.bar.total = self.bar.n  # the run ends here, whatever its budget said
            self.bar.refresh()
            self.bar.close()
            self.bar = None

    def close(self) -> None:
        self.close_bar()
        if self.file:
            self.file.close()


def end_episodes(agent: Agent, tally: Tally, log: TrainLog, next_obs: np.ndarray, term: np.ndarray,
                 trunc: np.ndarray) -> np.ndarray:
    """Episodes that ended: log them, reset their OU noise, new random set point and initial output."""
    done = term | trunc
    if not done.any():
        return next_obs
    for i in np.flatnonzero(done):
        tally.episodes += 1
        tally.returns.append(float(tally.ep_return[i]))
        log.write({"type": "episode", "episode": tally.episodes, "step": tally.steps,
                   "return": float(tally.ep_return[i]), "length": int(tally.ep_len[i]), "reached": bool(term[i]),
                   "setpoint": agent.env.y_sp[i].tolist(), "sigma": agent.ou.sigma,
                   "time_s": round(tally.elapsed(), 2)})
    tally.ep_return[done] = 0.0
    tally.ep_len[done] = 0
    agent.ou.reset(done)
    return agent.env.reset_done(done)


@dataclass
class Selection:
    """The greedy evaluations so far and the best judged actor (``_score``: worst OE, then MSE)."""

    evals: list[dict[str, Any]] = field(default_factory=list)
    best: dict[str, Any] | None = None
    best_state: dict[str, torch.Tensor] | None = None
    first_pass: dict[str, Any] | None = None
    passes_in_row: int = 0

    def offer(self, ev: dict[str, Any], policy: nn.Module) -> None:
        if self.best is None or _score(ev) < _score(self.best):
            self.best, self.best_state = ev, copy.deepcopy(policy.state_dict())


def evaluate_and_select(agent: Agent, sel: Selection, tally: Tally, log: TrainLog) -> None:
    """Run the judged actor greedily from rest on the fixed set points; keep it if it is the best."""
    pol = agent.judged()
    ev = evaluate(pol, agent.cfg, agent.spec, agent.features, agent.limits, agent.device)
    ev.update(step=tally.steps, episode=tally.episodes, time_s=round(tally.elapsed(), 2))
    sel.evals.append(ev)
    log.write({"type": "eval", **ev})
    sel.offer(ev, pol)
    if ev["passed"]:
        sel.passes_in_row += 1
        if sel.first_pass is None:
            sel.first_pass = {"step": tally.steps, "episode": tally.episodes, "time_s": ev["time_s"]}
    else:
        sel.passes_in_row = 0
    if log.bar:
        log.bar.set_postfix(worst_oe=f"{ev['worst_oe']:.3g}", best=f"{sel.best['worst_oe']:.3g}", step=tally.steps)


def stop_rule(cfg: DDPGConfig, steps: int, passes_in_row: int, elapsed_s: float) -> str | None:
    """The rule that ends training now, if any (the episode budget is the loop's own condition)."""
    if cfg.stop_after_passes and passes_in_row >= cfg.stop_after_passes:
        return "passes"
    if cfg.max_steps and steps >= cfg.max_steps:
        return "steps"
    if cfg.minutes and elapsed_s > cfg.minutes * 60:
        return "minutes"
    return None


# ----------------------------------------------------------------------------------------------
# Checkpoints: everything the loop needs to go on where it stopped
# ----------------------------------------------------------------------------------------------

CHECKPOINT_FORMAT = "neuroctl.ddpg-checkpoint/1"
_ENV_ARRAYS = ("y", "y_sp", "u_prev", "t", "hold", "noise_std")


def save_checkpoint(path: str | Path, agent: Agent, tally: Tally, sel: Selection, obs: np.ndarray,
                    next_eval: int) -> None:
    """Write the training state to ``path`` (atomically: a crash mid-write keeps the previous one)."""
    env = agent.env
    state = {
        "format": CHECKPOINT_FORMAT, "config": agent.cfg.to_dict(), "plant": agent.spec.name,
        "nets": {k: getattr(agent, k).state_dict() for k in ("actor", "critic", "actor_t", "critic_t")},
        "optim": {"opt_a": agent.opt_a.state_dict(), "opt_c": agent.opt_c.state_dict()},
        "memory": {"data": agent.memory.data, "pos": agent.memory.pos, "size": agent.memory.size,
                   "rng": agent.memory.rng.bit_generator.state},
        "noise": {"x": agent.ou.x, "sigma": agent.ou.sigma}, "rng": agent.rng.bit_generator.state,
        "torch_rng": torch.get_rng_state(),
        "env": {**{k: getattr(env, k) for k in _ENV_ARRAYS}, "plant_x": env.plant.x, "u_rest": env.plant.u_rest,
                "hist_buf": env.hist.buf, "hist_e_int": env.hist.e_int, "rng": env.rng.bit_generator.state,
                "plant_rng": env.plant.rng.bit_generator.state},
        "tally": {"steps": tally.steps, "episodes": tally.episodes, "returns": tally.returns,
                  "ep_return": tally.ep_return, "ep_len": tally.ep_len, "elapsed": tally.elapsed()},
        "selection": {"evals": sel.evals, "best": sel.best, "best_state": sel.best_state,
                      "first_pass": sel.first_pass, "passes_in_row": sel.passes_in_row},
        "obs": obs, "next_eval": next_eval,
    }
    path = Path(path)
    tmp = path.with_name(path.name + ".part")
    torch.save(state, tmp)
    tmp.replace(path)


def load_checkpoint(path: str | Path, agent: Agent, tally: Tally, sel: Selection) -> tuple[np.ndarray, int]:
    """Restore ``agent``, ``tally`` and ``sel`` from ``path``; return the observation and next evaluation step.

    The configuration must be the checkpoint's, but for the stop budgets (episodes, steps,
    minutes, stop_after_passes), which a resumed run may extend.
    """
    state = torch.load(path, map_location=agent.device, weights_only=False)
    if not isinstance(state, dict) or state.get("format") != CHECKPOINT_FORMAT:
        raise ValueError(f"{path}: not a DDPG checkpoint ({CHECKPOINT_FORMAT})")
    budgets = {"episodes", "max_steps", "minutes", "stop_after_passes"}
    ours, theirs = agent.cfg.to_dict(), state["config"]
    changed = sorted(k for k in set(ours) | set(theirs) if k not in budgets and ours.get(k) != theirs.get(k))
    if state["plant"] != agent.spec.name or changed:
        what = f"plant {state['plant']!r}" if state["plant"] != agent.spec.name else ", ".join(changed)
        raise ValueError(f"{path} was made with another {'plant' if 'plant' in what else 'configuration'}: "
                         f"{what} differ (resume with the same --plant, --preset, --seed and --set)")
    for k, sd in state["nets"].items():
        getattr(agent, k).load_state_dict(sd)
    agent.opt_a.load_state_dict(state["optim"]["opt_a"])
    agent.opt_c.load_state_dict(state["optim"]["opt_c"])
    mem = state["memory"]
    agent.memory.data, agent.memory.pos, agent.memory.size = mem["data"], mem["pos"], mem["size"]
    agent.memory.rng.bit_generator.state = mem["rng"]
    agent.ou.x, agent.ou.sigma = state["noise"]["x"], state["noise"]["sigma"]
    agent.rng.bit_generator.state = state["rng"]
    torch.set_rng_state(state["torch_rng"])
    env, es = agent.env, state["env"]
    for k in _ENV_ARRAYS:
        setattr(env, k, es[k])
    env.plant.x, env.plant.u_rest = es["plant_x"], es["u_rest"]
    env.hist.buf, env.hist.e_int = es["hist_buf"], es["hist_e_int"]
    env.rng.bit_generator.state = es["rng"]
    env.plant.rng.bit_generator.state = es["plant_rng"]
    t = state["tally"]
    tally.steps, tally.episodes, tally.returns = t["steps"], t["episodes"], list(t["returns"])
    tally.ep_return, tally.ep_len = t["ep_return"], t["ep_len"]
    tally.t0 = time.perf_counter() - t["elapsed"]
    for k, v in state["selection"].items():
        setattr(sel, k, v)
    return state["obs"], int(state["next_eval"])


def finish(agent: Agent, sel: Selection, tally: Tally, log: TrainLog, stop: str) -> TrainResult:
    """A last evaluation (offered to selection like the others), the best actor on the cpu and
    representative windows of its own runs for the export's parity check."""
    cfg = agent.cfg
    duration = tally.elapsed()
    log.close_bar()
    final = evaluate(agent.judged(), cfg, agent.spec, agent.features, agent.limits, agent.device)
    final.update(step=tally.steps, episode=tally.episodes)
    sel.offer(final, agent.judged())
    actor = copy.deepcopy(agent.actor).cpu()
    actor.load_state_dict({k: v.cpu() for k, v in sel.best_state.items()})
    actor.eval()
    log.write({"type": "end", "stop": stop, "episodes": tally.episodes, "steps": tally.steps,
               "duration_s": duration, "best": sel.best, "final": final, "first_pass": sel.first_pass})
    log.close()
    return TrainResult(actor, agent.features, cfg, agent.limits, sel.best, final, tally.episodes, tally.steps,
                       duration, sel.first_pass, sel.evals, tally.returns,
                       parity_windows(actor, cfg, agent.spec, agent.features, agent.limits), stop, str(agent.device))


def parity_windows(actor: Actor, cfg: DDPGConfig, spec: PlantSpec, features: FeatureSpec,
                   limits: tuple[np.ndarray, np.ndarray, np.ndarray]) -> np.ndarray:
    """The windows the actor meets in its own evaluation runs (the export checks ONNX on them)."""
    sps = np.array(cfg.eval_setpoints, float)
    run = closed_loop_batch(actor_policy(actor), spec, features, cfg.action_kind, sps,
                            steps=min(cfg.eval_steps, 300), limits=limits)
    u_rest = Plant(spec).steady_input(spec.y0)[0]
    out = []
    for j in range(run["y"].shape[1]):
        sp = np.broadcast_to(sps[j], run["y"][:, j].shape)
        out.append(windows_from_log(features, run["u"][:, j], run["y"][:, j], sp, u_rest))
    return np.concatenate(out).astype(np.float32)


# ----------------------------------------------------------------------------------------------
# Export: ONNX + manifest through trainer.export, with the training record
# ----------------------------------------------------------------------------------------------


def export(result: TrainResult, spec: PlantSpec, out: str | Path, *, command: str, preset: str,
           extra_hyperparameters: dict[str, Any] | None = None) -> Path:
    """Write the best actor as ``out`` (.onnx) and its manifest; return the manifest path.

    ``extra_hyperparameters`` (e.g. what derived settings were derived from) join the manifest's record.
    """
    cfg, b = result.config, result.best
    metrics = {
        "selection": "best greedy evaluation of the target actor (worst OE over the set points, then mean MSE)",
        "eval_setpoints": [list(s) for s in cfg.eval_setpoints], "eval_steps": cfg.eval_steps,
        "best": {k: b[k] for k in ("step", "episode", "worst_oe", "oe", "mse", "passed") if k in b},
        "final": {k: result.final[k] for k in ("step", "episode", "worst_oe", "oe", "passed")},
        "first_pass": result.first_pass, "evaluations": len(result.evals),
        "evaluations_passed": sum(e["passed"] for e in result.evals),
        "episodes": result.episodes, "env_steps": result.steps, "train_time_s": round(result.duration_s, 1),
        "host": result.host,
    }
    record = ExportRecord(
        algorithm="ddpg", command=command, seed=cfg.seed, duration_s=round(result.wall_s, 1),
        device=result.device, arch=f"actor MLP {cfg.hidden[0]}-{cfg.hidden[1]} ReLU, linear output"
        + (", batch norm" if cfg.batch_norm else "") + ("" if cfg.actor_bias else ", no biases (pi(0) = 0)"),
        hyperparameters={"preset": preset, **cfg.to_dict(), **(extra_hyperparameters or {})}, metrics=metrics,
    )
    u_min, u_max, du_max = result.limits
    return export_policy(result.actor, out, plant=spec, features=result.features, action_kind=cfg.action_kind,
                         record=record, normalisation=describe_normalisation(cfg, du_max), u_min=u_min,
                         u_max=u_max, du_max=du_max, parity_samples=result.parity_windows)


def describe_normalisation(cfg: DDPGConfig, du_max: np.ndarray) -> str:
    """The manifest's words for the fixed scaling inside the actor (``input_map`` and ``Actor``)."""
    return ("inside the graph: the window is flattened and mapped by a fixed affine layer: "
            f"signals {list(cfg.actor_signals or cfg.signals)} read; y, y_sp to [-1, 1] over the output range, "
            f"u_prev over the input range, e over the half output range times {cfg.error_scale:g}"
            + (", y-space signals premultiplied by the inverse DC gain K^-1 (static decoupler)" if cfg.decouple else "")
            + "; output = mid + half * net, with mid/half of "
            + ("the input range (absolute u)" if cfg.action_kind == "absolute" else f"+-{du_max.tolist()} (Δu)"))


# ----------------------------------------------------------------------------------------------
# Learning curve (thesis fig. 4.3: total reward per episode)
# ----------------------------------------------------------------------------------------------


def plot_learning_curve(result: TrainResult, path: str | Path, title: str = "") -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rets = np.array(result.episode_returns)
    fig, axes = plt.subplots(2, 1, figsize=(8, 5.5), sharex=False)
    ep = np.arange(1, len(rets) + 1)
    axes[0].plot(ep, rets, lw=0.6, alpha=0.5, label="per episode")
    if len(rets) >= 10:
        k = max(5, len(rets) // 50)
        smooth = np.convolve(rets, np.ones(k) / k, mode="valid")
        axes[0].plot(ep[k - 1:], smooth, lw=1.5, label=f"mean of {k}")
    axes[0].set_xlabel("episode #")
    axes[0].set_ylabel("total reward per episode")
    axes[0].grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    # The evaluations, the final one after the loop included, and the one whose actor was exported.
    evals = list(result.evals)
    if result.final and all(e is not result.final and e.get("step") != result.final.get("step") for e in evals):
        evals.append(result.final)
    if evals:
        st = [e["step"] for e in evals]
        axes[1].semilogy(st, [max(e["worst_oe"], 1e-6) for e in evals], ".-", lw=0.8, label="evaluation")
        fin = result.final
        axes[1].semilogy([fin["step"]], [max(fin["worst_oe"], 1e-6)], "s", ms=7, mfc="none", color="tab:purple",
                         label=f"final, step {fin['step']}: {fin['worst_oe']:.3g}")
        best = result.best
        axes[1].semilogy([best["step"]], [max(best["worst_oe"], 1e-6)], "*", ms=11, color="tab:green",
                         label=f"exported (best), step {best['step']}: {best['worst_oe']:.3g}")
        axes[1].axhline(result.config.oe_target, color="k", ls="--", lw=0.8,
                        label=f"target OE {result.config.oe_target}")
        axes[1].set_xlabel("environment step")
        axes[1].set_ylabel("greedy target actor:\nworst OE over the set points")
        axes[1].grid(alpha=0.3, which="both")
        axes[1].legend(fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
