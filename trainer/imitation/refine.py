"""Closed-loop refinement: the imitated student made to follow its teacher's closed loop, not only its moves.

Imitation fits the teacher's moves sample by sample, in action units, and a small error in a
move can cost the closed loop far more than its size: on an ill-conditioned 2x2 plant, a student
slightly timid on one input while the other sits on its bound leaves the weak output direction
behind, and it then creeps back over hundreds of samples (docs/generality.md).  DAgger labels the
states such errors lead to, but each label still only fits one move.  Here the student drives a
differentiable copy of the plant from the teacher's own states, and its weights follow the
gradient of how far its closed loop strays from the teacher's over a segment:

    D = mean over segments and samples of  |(y[k+1] - y_T[k+1]) / y_span|^2 + |(u[k] - u_T[k]) / u_span|^2

    1. demonstrations: ``ROLLOUTS`` noise-free runs of the MPC teacher (the data's settings)
       along seeded ``jump`` profiles drawn as the data's, with the plant's states replayed;
    2. each step draws ``BATCH`` segments of ``horizons`` x the teacher's prediction horizon,
       half of them starting shortly before a set-point change (where the teacher acts), and rolls
       the student from the teacher's state, window and last input with gradient (backpropagation
       through time), the plant's measurement noise in the windows it reads;
    3. the loss is D / D_0 + ``anchor`` x (imitation loss / its value at the start) on a minibatch
       of the training windows: the data keep the student near its teacher where segments do not go;
    4. every ``VALIDATE_EVERY`` steps the student runs from rest along other demonstrations (their
       own seeds: never an evaluation's set points), and D over those whole runs is measured; the
       best weights are kept, the imitated ones included, so refinement never leaves the student's
       closed loop further from the teacher's on validation than imitation left it.

The rollouts run under the runtime's rules: its window (rows ``u_prev, y, y_sp``, padded with the
first row at start-up as ``runtime.features.History``), its limit rule (``runtime.limits.limit``
through ``torch.clamp``) and the plant's own step matrices (``sim_bridge.plant.Plant``).
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch
from neuroctl.runtime.features import FeatureSpec
from neuroctl.runtime.limits import limit
from neuroctl.runtime.plant_spec import PlantSpec

ROLLOUTS = 8          # teacher demonstrations for training, and as many for validation
BATCH = 32            # segments per gradient step
VALIDATE_EVERY = 25   # gradient steps between validations
WINDOW_SIGNALS = ("u_prev", "y", "y_sp")  # the row layout the rollouts build (LSTMSNN's)


def teacher_settings(mpc_meta: dict):
    """The teacher of a data set, from its ``meta.mpc`` (``MPC.describe``)."""
    from dataclasses import fields

    from neuroctl.trainer.mpc import MPCSettings

    known = {f.name for f in fields(MPCSettings)}
    return MPCSettings(**{k: v for k, v in mpc_meta.items() if k in known})


@dataclass
class Start:
    """Where rollouts begin: plant state (B, n_x), the window read last (B, W, width; None at
    start-up, padded from the first row), and the input applied last (B, n_u)."""

    x: torch.Tensor
    window: torch.Tensor | None
    u_prev: torch.Tensor


class ClosedLoop:
    """The plant, the runtime's window and limit rule, in torch (float64), for a student."""

    def __init__(self, plant: PlantSpec, spec: FeatureSpec) -> None:
        from neuroctl.sim_bridge.plant import Plant

        if tuple(spec.signals) != WINDOW_SIGNALS:
            raise ValueError(f"closed-loop refinement builds windows of {WINDOW_SIGNALS}, not {spec.signals}")
        self.plant, self.spec, self.window = plant, spec, spec.window
        sim = Plant(plant, batch=1, seed=0)
        t = lambda a: torch.as_tensor(np.asarray(a, float), dtype=torch.float64)  # noqa: E731
        self.At, self.Bgt, self.Ct = (t(m) for m in sim.step_matrices())
        self.output_std = t(sim.output_std)
        self.u_min, self.u_max, self.du_max = t(plant.u_min), t(plant.u_max), t(plant.du_max)
        self.y_span, self.u_span = t(plant.y_max - plant.y_min), t(plant.u_max - plant.u_min)

    def run(self, policy: torch.nn.Module, start: Start, y_sp: torch.Tensor,
            noise: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """Roll the student len(y_sp) samples (y_sp: (T, B, n_y)); returns its inputs u[k] (T, B, n_u)
        and the outputs y[k+1] (T, B, n_y) they led to.  ``noise`` (T, B, n_y) is added to the
        output the student reads, not to the one returned."""
        x, window, u_prev = start.x, start.window, start.u_prev
        us, ys = [], []
        for k in range(len(y_sp)):
            y = x @ self.Ct if noise is None else x @ self.Ct + noise[k]
            row = torch.cat([u_prev, y, y_sp[k]], dim=-1)
            window = row[:, None].expand(-1, self.window, -1) if window is None else \
                torch.cat([window[:, 1:], row[:, None]], dim=1)
            du = policy(window.float()).double()
            u = limit(u_prev + du, u_prev, self.u_min, self.u_max, self.du_max, clip=torch.clamp)
            x = x @ self.At + u @ self.Bgt  # u is within the bounds (the limit rule): no saturation left
            us.append(u)
            ys.append(x @ self.Ct)
            u_prev = u
        return torch.stack(us), torch.stack(ys)


@dataclass
class Demonstration:
    """One noise-free closed-loop run of the teacher: the plant state, window and input entering
    each sample k, and what the teacher then did (u[k], y[k+1]), along set points y_sp."""

    x: torch.Tensor          # (T, n_x) state at k
    window: torch.Tensor     # (T, W, width) the window the controller read at k (row k last)
    u_prev: torch.Tensor     # (T, n_u) u[k-1]
    u: torch.Tensor          # (T, n_u) the teacher's u[k]
    y_next: torch.Tensor     # (T, n_y) y[k+1]
    y_sp: torch.Tensor       # (T, n_y)
    changes: np.ndarray      # samples where the set point changes


def demonstrations(loop: ClosedLoop, seed: int, steps: int, levels: str, settings) -> list[Demonstration]:
    """``ROLLOUTS`` noise-free runs of the MPC teacher along seeded ``jump`` profiles drawn as the
    data's (``trainer.mpc_data.generate``), the plant's states replayed through ``Plant.step``."""
    from neuroctl.runtime.features import windows_from_log
    from neuroctl.sim_bridge.plant import Plant
    from neuroctl.trainer.mpc_data import generate

    t = lambda a: torch.as_tensor(np.asarray(a, float))  # noqa: E731
    out = []
    for i in range(ROLLOUTS):
        ds = generate(loop.plant, "jump", steps, seed=seed * 1000 + i, output_variance=0.0, settings=settings,
                      levels=levels)
        sim = Plant(loop.plant, batch=1, seed=0, output_variance=0.0, input_variance=0.0)
        sim.settle(ds.u_init[None])
        xs, ys = [], []
        for u in ds.u:
            xs.append(sim.x[0].copy())
            ys.append(sim.step(u[None])[0])
        u_prev = np.vstack([ds.u_init[None], ds.u[:-1]])
        changes = np.flatnonzero(np.any(np.diff(ds.y_sp, axis=0), axis=1)) + 1
        windows = windows_from_log(loop.spec, ds.u, ds.y, ds.y_sp, ds.u_init)
        out.append(Demonstration(t(xs), t(windows), t(u_prev), t(ds.u), t(ys), t(ds.y_sp), changes))
    return out


def draw(demos: list[Demonstration], rng: np.random.Generator, batch: int, horizon: int, window: int):
    """``batch`` segments of ``horizon`` samples: half start shortly before a set-point change
    (where the teacher acts), half anywhere.  Returns the start and the teacher's (y_sp, u, y_next)."""
    starts, sps, us, ys = [], [], [], []
    for b in range(batch):
        d = demos[rng.integers(len(demos))]
        last = len(d.u) - horizon
        if b % 2 == 0 and len(d.changes):
            k = int(np.clip(rng.choice(d.changes) - rng.integers(0, window + 1), 1, last))
        else:
            k = int(rng.integers(1, last))
        starts.append((d.x[k], d.window[k - 1], d.u_prev[k]))
        sps.append(d.y_sp[k:k + horizon])
        us.append(d.u[k:k + horizon])
        ys.append(d.y_next[k:k + horizon])
    x, w, u_prev = (torch.stack(v) for v in zip(*starts))
    return Start(x, w, u_prev), *(torch.stack(v, dim=1) for v in (sps, us, ys))


def distance(loop: ClosedLoop, u, y, u_teacher, y_teacher) -> torch.Tensor:
    """D: the mean squared distance, in spans of each output and input, of one closed loop from another."""
    return (((y - y_teacher) / loop.y_span) ** 2).sum(-1).mean() + (((u - u_teacher) / loop.u_span) ** 2).sum(-1).mean()


def deviation(loop: ClosedLoop, policy, start: Start, y_sp, u_teacher, y_teacher, noise=None) -> torch.Tensor:
    """D of the student's closed loop from the teacher's over the segments."""
    return distance(loop, *loop.run(policy, start, y_sp, noise), u_teacher, y_teacher)


@torch.no_grad()
def validate(policy: torch.nn.Module, loop: ClosedLoop, demos: list[Demonstration]) -> tuple[float, float]:
    """The student from rest along the demonstrations' set points (all in one batch, noise free):
    (its closed loop's deviation D from the teacher's over the whole runs, the mean over runs of
    its span-normalised tracking MSE over the teacher's, the suite's mse_ratio on these runs)."""
    policy.eval()
    y_sp = torch.stack([d.y_sp for d in demos], dim=1)                                   # (T, R, n_y)
    u_t, y_t = (torch.stack([getattr(d, k) for d in demos], dim=1) for k in ("u", "y_next"))
    start = Start(torch.stack([d.x[0] for d in demos]), None, torch.stack([d.u_prev[0] for d in demos]))
    u, y = loop.run(policy, start, y_sp)
    dev = distance(loop, u, y, u_t, y_t)
    ours, theirs = ((((v - y_sp) / loop.y_span) ** 2).sum(-1).mean(0) for v in (y, y_t))
    return float(dev), float((ours / theirs).mean())


def refine(policy: torch.nn.Module, loop: ClosedLoop, settings, steps: int, lr: float, anchor: float,
           imitation_loss: Callable[[np.random.Generator], torch.Tensor], seed: int, levels: str,
           demo_steps: int, horizons: int) -> dict:
    """Refine ``policy`` in place for ``steps`` gradient steps (module docstring); keeps the best
    on validation.  ``imitation_loss(rng)``: the trainer's loss on a random training minibatch;
    ``horizons``: the segments' length in teacher prediction horizons."""
    rng = np.random.default_rng([seed, 0x2EF1])
    horizon = min(horizons * settings.horizon, demo_steps // 2)  # a long teacher horizon still leaves starts to draw
    train, val = (demonstrations(loop, s, demo_steps, levels, settings) for s in (seed + 101, seed + 202))
    noise_gen = torch.Generator().manual_seed(seed)
    opt = torch.optim.Adam(policy.parameters(), lr=lr)
    best, ratio = validate(policy, loop, val)
    history = {"step": [0], "validation_deviation": [best], "validation_ratio": [ratio]}
    best_state, best_step, refs = copy.deepcopy(policy.state_dict()), 0, None
    for step in range(1, steps + 1):
        policy.train()
        start, y_sp, u_t, y_t = draw(train, rng, BATCH, horizon, loop.window)
        noise = torch.randn(y_sp.shape, generator=noise_gen, dtype=torch.float64) * loop.output_std
        dev, imit = deviation(loop, policy, start, y_sp, u_t, y_t, noise), imitation_loss(rng)
        refs = refs or (float(dev.detach()) + 1e-12, float(imit.detach()) + 1e-12)
        loss = dev / refs[0] + anchor * imit / refs[1]
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(policy.parameters(), 1.0)
        opt.step()
        if step % VALIDATE_EVERY == 0 or step == steps:
            dev, ratio = validate(policy, loop, val)
            history["step"].append(step)
            history["validation_deviation"].append(dev)
            history["validation_ratio"].append(ratio)
            if dev < best:
                best, best_state, best_step = dev, copy.deepcopy(policy.state_dict()), step
    policy.load_state_dict(best_state)
    kept = history["step"].index(best_step)
    return {"best_step": best_step, "validation_deviation_imitated": history["validation_deviation"][0],
            "validation_deviation_kept": best, "validation_ratio_imitated": history["validation_ratio"][0],
            "validation_ratio_kept": history["validation_ratio"][kept], "history": history}
