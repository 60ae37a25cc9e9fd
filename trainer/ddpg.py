"""DDPG for set-point tracking, top to bottom like Algorithm 1 of [AdCONIP 2017] (CleanRL style).

    hyperparameters (one dataclass, the paper's values as defaults) and per-plant presets
    actor and critic (400/300, optional batch norm), the actor's fixed input/output scaling
    inverted gradients, OU noise, replay memory
    train(): random-policy prefill; per episode: reset OU noise, random set point and initial
             output; per step: a = pi(s) + N, store <s, a, r, s'>, critic step towards
             r + gamma Q'(s', pi'(s')), actor step along dQ/da (inverted at the bounds), soft
             target updates; every ``eval_every`` steps the target actor is run greedily from
             rest on fixed set points and the best one is kept
    learning-curve plot

The actor reads the window ``runtime.features`` defines and returns u (or Δu) in engineering
units; every scaling is a fixed buffer inside it, so the exported ONNX graph is self-contained.
docs/ddpg.md explains each preset's deviations from the paper and what they measured.
"""

from __future__ import annotations

import copy
import json
import math
import time
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn as nn
from neuroctl.runtime.features import FeatureSpec
from neuroctl.runtime.plant_spec import PlantSpec, load_plant_spec
from neuroctl.sim_bridge.plant import Plant
from neuroctl.trainer.env import TaskConfig, TrackingVecEnv, closed_loop_batch, limits_for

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
    # --- observation (the manifest's features) and the actor's view of it ---
    signals: tuple[str, ...] = ("y", "e")   # the journal's state <y, y - y_sp> (here e = y_sp - y)
    window: int = 1
    e_int_limit: float | None = None
    actor_signals: tuple[str, ...] | None = None   # None: all of ``signals``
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
            bad = [s for s in (self.actor_signals or self.signals) if s not in ("e", "e_int")]
            if bad or self.batch_norm:
                raise ValueError("a bias-free actor (pi(0) = 0) may read only e and e_int and use no batch norm; "
                                 f"got signals {bad} batch_norm={self.batch_norm}")

    def task(self) -> TaskConfig:
        return TaskConfig(action_kind=self.action_kind, episode_steps=self.episode_steps, eps=self.eps,
                          bonus=self.bonus, hold_steps=self.hold_steps, du_limit=self.du_limit,
                          sp_spacing=self.sp_spacing, max_sp_diff=self.max_sp_diff, y0_mode=self.y0_mode,
                          output_variance_max=self.output_variance_max)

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
            out[key] = _parse_like(getattr(self, key), text)
        return replace(self, **out)


def _parse_like(current: Any, text: str) -> Any:
    if text.lower() in ("none", "null"):
        return None
    if text.lower() in ("true", "false"):
        value: Any = text.lower() == "true"
    else:
        value = json.loads(text) if text[:1] in "[{" else text
    if isinstance(current, bool):
        return bool(value) if not isinstance(value, str) else value.lower() in ("1", "yes", "true")
    if isinstance(current, int) and not isinstance(current, bool):
        return int(float(value))
    if isinstance(current, float) or (current is None and _is_number(value)):
        return float(value)
    if isinstance(current, tuple) or isinstance(value, list):
        value = json.loads(text) if isinstance(value, str) else value
        return tuple(tuple(v) if isinstance(v, list) else v for v in value)
    return value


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
    # siso: the four changes of the calibration notes together (methods.md), each measured alone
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


def preset_for(plant_name: str) -> DDPGConfig:
    return PRESETS.get(plant_name, PAPER)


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
             towards mid-range, methods.md).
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
# Training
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
    duration_s: float
    first_pass: dict[str, Any] | None  # first evaluation that met oe_target (step, time)
    evals: list[dict[str, Any]] = field(default_factory=list)
    episode_returns: list[float] = field(default_factory=list)
    parity_windows: np.ndarray | None = None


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
            "u_min": run["u"].min(axis=(0, 1)).tolist(), "u_max": run["u"].max(axis=(0, 1)).tolist(),
            "windows": None}


def _score(ev: dict[str, Any]) -> float:
    # Worst offset first; among (nearly) offset-free actors the faster transient (mean MSE) wins.
    return max(ev["worst_oe"], 1e-3) + 1e-3 * ev["mean_mse"]


def train(cfg: DDPGConfig, plant: PlantSpec | str, *, device: str = "cpu", log_path: str | Path | None = None,
          progress: bool = True, plot_path: str | Path | None = None) -> TrainResult:
    cfg.check()
    torch.set_num_threads(1)  # small batches: more threads were 10-150x slower on 2 cores
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    dev = torch.device(device)
    spec = load_plant_spec(plant) if isinstance(plant, str) else plant
    features = cfg.features(spec)
    task = cfg.task()
    env = TrackingVecEnv(spec, features, task, n_envs=cfg.n_envs, seed=cfg.seed)
    limits = limits_for(spec, task)
    n_u = spec.n_u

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
    memory = ReplayMemory(cfg.replay_size, env.obs_dim, n_u, seed=cfg.seed)
    ou = OUNoise((cfg.n_envs, n_u), cfg.ou_theta, cfg.ou_sigma, rng)
    act_half = (env.act_high - env.act_low) / 2

    log = open(log_path, "w") if log_path else None  # noqa: SIM115 - closed at the end

    def write(rec: dict[str, Any]) -> None:
        if log:
            log.write(json.dumps(rec) + "\n")
            log.flush()

    write({"type": "config", "plant": spec.name, "config": cfg.to_dict(), "features": features.to_dict()})

    # Replay memory pre-filled by a random policy (uniform over the effective action interval).
    obs = env.reset()
    for _ in range(cfg.prefill_steps // cfg.n_envs):
        lo, hi = env.action_interval()
        a = rng.uniform(lo, hi)
        next_obs, r, term, trunc = env.step(a)
        nlo, nhi = env.action_interval()
        memory.add(obs=obs, act=a, rew=r, next_obs=next_obs, done=term.astype(np.float32), lo=lo, hi=hi,
                   next_lo=nlo, next_hi=nhi)
        obs = env.reset_done(term | trunc)

    t0 = time.perf_counter()
    budget_s = cfg.minutes * 60 if cfg.minutes else math.inf
    max_steps = cfg.max_steps or math.inf
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=cfg.episodes, unit="ep", desc=f"ddpg {spec.name}", dynamic_ncols=True)

    obs = env.reset()
    ou.reset()
    ep_return = np.zeros(cfg.n_envs)
    ep_len = np.zeros(cfg.n_envs, dtype=int)
    episodes = steps = 0
    returns: list[float] = []
    evals: list[dict[str, Any]] = []
    best: dict[str, Any] | None = None
    best_state: dict[str, torch.Tensor] | None = None
    first_pass = None
    passes_in_row = 0
    parity = []
    next_eval = cfg.eval_every
    stop_reason = "episodes"

    while episodes < cfg.episodes:
        # --- act: a = pi(s) + N_t, kept inside the effective action interval ---
        frac = min(1.0, steps / max(1, cfg.ou_decay_steps))
        ou.sigma = cfg.ou_sigma + (cfg.ou_sigma_final - cfg.ou_sigma) * frac
        lo, hi = env.action_interval()
        actor.eval()
        with torch.no_grad():
            a = actor(torch.from_numpy(obs.reshape(cfg.n_envs, features.window, features.width)).to(dev)).cpu().numpy()
        actor.train()
        a = np.clip(a + ou.sample() * act_half, lo, hi)
        next_obs, r, term, trunc = env.step(a)
        nlo, nhi = env.action_interval()
        memory.add(obs=obs, act=a, rew=r, next_obs=next_obs, done=term.astype(np.float32), lo=lo, hi=hi,
                   next_lo=nlo, next_hi=nhi)
        ep_return += r
        ep_len += 1
        steps += cfg.n_envs

        # --- learn: one critic and one actor step per environment step ---
        b = memory.sample(cfg.batch_size, dev)
        with torch.no_grad():
            nw = b["next_obs"].view(-1, features.window, features.width)
            na = torch.clamp(actor_t(nw), b["next_lo"], b["next_hi"])  # the action the plant would get
            target = b["rew"] + cfg.gamma * (1.0 - b["done"]) * critic_t(b["next_obs"], na)
        q = critic(b["obs"], b["act"])
        loss_c = torch.mean((q - target) ** 2)
        opt_c.zero_grad(set_to_none=True)
        loss_c.backward()
        opt_c.step()

        a_pi = actor(b["obs"].view(-1, features.window, features.width))
        a_in = a_pi.detach().requires_grad_(True)
        dq_da = torch.autograd.grad(critic(b["obs"], a_in).sum(), a_in)[0]
        g = invert_gradients(dq_da, a_in.detach(), b["lo"], b["hi"], cfg.invert)
        opt_a.zero_grad(set_to_none=True)
        a_pi.backward(-g / cfg.batch_size)  # ascent on mean Q
        opt_a.step()

        with torch.no_grad():  # W' <- tau W + (1 - tau) W'
            for params, tparams, bufs, tbufs in pairs:
                torch._foreach_lerp_(tparams, params, cfg.tau)
                if cfg.batch_norm:  # batch-norm statistics are copied, not averaged
                    for bt, bb in zip(tbufs, bufs):
                        bt.copy_(bb)

        # --- episode ends: log, reset OU noise, new random set point and initial output ---
        done = term | trunc
        if done.any():
            for i in np.flatnonzero(done):
                episodes += 1
                returns.append(float(ep_return[i]))
                write({"type": "episode", "episode": episodes, "step": steps, "return": float(ep_return[i]),
                       "length": int(ep_len[i]), "reached": bool(term[i]), "setpoint": env.y_sp[i].tolist(),
                       "sigma": ou.sigma, "time_s": round(time.perf_counter() - t0, 2)})
                if bar:
                    bar.update(1)
            ep_return[done] = 0.0
            ep_len[done] = 0
            ou.reset(done)
            obs = env.reset_done(done)
        else:
            obs = next_obs

        # --- greedy evaluation of the target actor; keep the best ---
        if steps >= next_eval:
            next_eval += cfg.eval_every
            pol = actor_t if cfg.eval_policy == "target" else actor
            ev = evaluate(pol, cfg, spec, features, limits, dev)
            ev.update(step=steps, episode=episodes, time_s=round(time.perf_counter() - t0, 2))
            ev.pop("windows")
            evals.append(ev)
            write({"type": "eval", **ev})
            if best is None or _score(ev) < _score(best):
                best, best_state = ev, copy.deepcopy(pol.state_dict())
            if ev["passed"]:
                passes_in_row += 1
                if first_pass is None:
                    first_pass = {"step": steps, "episode": episodes, "time_s": ev["time_s"]}
            else:
                passes_in_row = 0
            if bar:
                bar.set_postfix(worst_oe=f"{ev['worst_oe']:.3g}", best=f"{best['worst_oe']:.3g}", step=steps)
            if cfg.stop_after_passes and passes_in_row >= cfg.stop_after_passes:
                stop_reason = "passes"
                break
        if steps >= max_steps:
            stop_reason = "steps"
            break
        if time.perf_counter() - t0 > budget_s:
            stop_reason = "minutes"
            break

    duration = time.perf_counter() - t0
    if bar:
        bar.close()
    final = evaluate(actor_t if cfg.eval_policy == "target" else actor, cfg, spec, features, limits, dev)
    final.update(step=steps, episode=episodes)
    final.pop("windows")
    if best is None or _score(final) < _score(best):
        best = final
        best_state = copy.deepcopy((actor_t if cfg.eval_policy == "target" else actor).state_dict())
    out_actor = copy.deepcopy(actor).cpu()
    out_actor.load_state_dict({k: v.cpu() for k, v in best_state.items()})
    out_actor.eval()
    # Representative windows for the export's parity check: the best actor's own eval runs.
    run = closed_loop_batch(actor_policy(out_actor), spec, features, cfg.action_kind,
                            np.array(cfg.eval_setpoints, float), steps=min(cfg.eval_steps, 300), limits=limits)
    from neuroctl.runtime.features import windows_from_log

    u_rest = Plant(spec).steady_input(spec.y0)[0]
    for j in range(run["y"].shape[1]):
        sp = np.broadcast_to(np.array(cfg.eval_setpoints[j], float), run["y"][:, j].shape)
        parity.append(windows_from_log(features, run["u"][:, j], run["y"][:, j], sp, u_rest))
    write({"type": "end", "stop": stop_reason, "episodes": episodes, "steps": steps, "duration_s": duration,
           "best": best, "final": final, "first_pass": first_pass})
    if log:
        log.close()
    result = TrainResult(out_actor, features, cfg, limits, best, final, episodes, steps, duration, first_pass,
                         evals, returns, np.concatenate(parity).astype(np.float32))
    if plot_path:
        plot_learning_curve(result, plot_path, title=f"DDPG on {spec.name}")
    return result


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
    if result.evals:
        st = [e["step"] for e in result.evals]
        axes[1].semilogy(st, [max(e["worst_oe"], 1e-6) for e in result.evals], ".-", lw=0.8)
        axes[1].axhline(result.config.oe_target, color="k", ls="--", lw=0.8, label=f"OE {result.config.oe_target}")
        axes[1].set_xlabel("environment step")
        axes[1].set_ylabel("greedy target actor: worst OE")
        axes[1].grid(alpha=0.3, which="both")
        axes[1].legend(fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
