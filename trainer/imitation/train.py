"""Imitation of the MPC teacher: fit an LSTMSNN / NN / LSTM policy to ``neuroctl mpc-data`` sets.

Reads top to bottom: hyperparameters, data loading and checks, windows (made with
``runtime.features.windows_from_log``, the same code the runtime's ``History`` mirrors, so the
model is fed at run time exactly what it was trained on; optionally with their past set points
erased), the training loop with a validation split, early stopping and optional DAgger rounds
(``trainer.imitation.dagger``), the loss-curve plot, and the export through
``trainer.export.export_policy`` (ONNX + manifest, torch/onnxruntime parity checked).
"""

from __future__ import annotations

import copy
import dataclasses
import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from types import ModuleType

import numpy as np
import torch
from neuroctl.runtime.features import FeatureSpec, windows_from_log
from neuroctl.runtime.plant_spec import PlantSpec, load_plant_spec
from neuroctl.runtime.yamlconf import UserError
from neuroctl.trainer.export import ExportRecord, export_policy, sha256_file
from neuroctl.trainer.imitation import lstm as lstm_arch
from neuroctl.trainer.imitation import lstmsnn as lstmsnn_arch
from neuroctl.trainer.imitation import lstmsnn_inc as lstmsnn_inc_arch
from neuroctl.trainer.imitation import nn as nn_arch
from tqdm import tqdm

ARCHS: dict[str, ModuleType] = {"lstmsnn": lstmsnn_arch, "nn": nn_arch, "lstm": lstm_arch,
                                 "lstmsnn_inc": lstmsnn_inc_arch}
STATEFUL_ARCHS = ("lstm", "lstmsnn_inc")  # LSTM rows that never change once read (trainer.imitation.stateful)
PARITY_TRAJECTORY = 2000  # samples of one data set on which the stateful export must match the windowed


@dataclass
class Hyperparameters:
    """Every training knob in one place; the manifest records the instance that was used."""

    epochs: int = 12
    batch_size: int = 512          # the secondary code's batch size
    lr: float = 2e-3               # Adam; the paper gives no optimiser (secondary code: RMSprop)
    lr_final_factor: float = 0.1   # cosine decay to lr * this over the epochs
    weight_decay: float = 0.0
    grad_clip: float = 1.0
    val_fraction: float = 0.1      # the last 10 % of every data set (contiguous: no leakage of
                                   # neighbouring, nearly identical windows into validation)
    patience: int = 2              # epochs without a validation improvement before stopping
    min_rel_improvement: float = 1e-3
    # Never stop before this fraction of the epoch budget: with the cosine schedule the early
    # epochs run at a high learning rate and their validation loss bounces, which a short
    # patience reads as a plateau (a plant with active bounds stopped at epoch 5 of 20 that way).
    min_epoch_fraction: float = 0.0
    # Where the teacher's input sat at a bound or its rate limit, its move is censored: any
    # prediction further in that direction gives the same applied input once the runtime limits
    # it, so the loss there is one-sided (only falling short counts).  Without it the model
    # learns the clipped moves as if they were wanted, and is timid where the bound is not active.
    censor_at_limits: bool = True
    seed: int = 0
    window: int | None = 5         # None: derived from the plant (default_window)
    # Multiplies the derived window (window None).  The derived one is the least that spans the
    # plant's state; on single-output plants with dead time a window twice as long removed a
    # limit cycle the model otherwise kept (docs/generality.md), at about 25 % more training time.
    window_scale: int = 1
    # "none": plain MSE (the paper's).  "action2": sample k weighs 1 + (a[k] / rms(a))^2, which
    # puts the loss where the teacher acts (set-point changes) rather than on its reaction to
    # measurement noise at rest; docs/imitation.md ("Why the loss weighting") gives why and its effect.
    sample_weighting: str = "none"
    linear_path_lr_scale: float = 0.1  # LSTMSNN only: learning rate of the ridge-initialised block
    # Fraction of training windows whose past set points are replaced by the present one.  The
    # MPC teacher's move depends on its state and the present set point only, never on earlier
    # set points, so such a window keeps its target.  Without it the model learns to act on the
    # set point's *change* (it coincides with the error in the data) and is timid wherever an
    # error comes without one: at start-up with the set point already away from the output (every
    # eval run, a restarted device), and after a disturbance.
    setpoint_history_erase: float = 0.0
    # DAgger rounds (trainer.imitation.dagger): after epochs E/(R+1), 2E/(R+1), ... the student
    # runs in closed loop on the simulator and the teacher's moves in the states it reaches join
    # the training set; the model is then chosen among the epochs after the last round.
    dagger_rounds: int = 0
    # Noise on the student's moves in the DAgger rollouts, as a fraction of the rate limit
    # (trainer.imitation.dagger.collect: fast input motion in the windows, with the teacher's answer).
    dagger_dither: float = 0.0
    # LSTMSNN only: tell the model where u[k-1] lies against the teacher's bounds (lstmsnn
    # docstring, point 6).  Shift-invariant features cannot, and on ill-conditioned 2x2 plants the
    # teacher's move in the weak direction depends on whether the other input rests on a bound.
    bound_features: bool = False
    # Closed-loop refinement after imitation (trainer.imitation.refine): gradient steps that bring
    # the student's closed loop onto the teacher's, on a differentiable copy of the plant; 0: none.
    refine_steps: int = 0
    refine_lr: float = 3e-4
    refine_anchor: float = 1.0     # weight of the imitation loss beside the closed-loop deviation
    # Segment length, in teacher prediction horizons.  An ill-conditioned plant's weak direction
    # moves on the open-loop time scale, far slower than the horizon: with 3 (60 samples on
    # mimo_ill_11_07, time constant 72) the loss never saw the creep that the eval's MSE pays for,
    # and 400 steps shrank the validation deviation from 0.0029 to 0.0019 while the eval's worst
    # MSE ratio rose from 1.063 (200 steps) to 1.209.  With 8 it fell on the three hardest 2x2
    # plants (docs/generality.md, "What changed since 23 of 24").
    refine_horizons: int = 8

    @classmethod
    def for_arch(cls, arch: str, **overrides) -> Hyperparameters:
        """The defaults of one architecture: the baselines train as the paper's, plain MSE."""
        # Epoch budgets keep the three trainings of exported_models/reproduce_imitation.sh within
        # about 3 minutes on 2 CPU cores; the loss curves (PNG beside each model) show the plateau.
        base = {"lstmsnn": {"window": None, "sample_weighting": "action2", "epochs": 6, "patience": 4,
                            "min_epoch_fraction": 0.5},
                "lstmsnn_inc": {"window": 6, "sample_weighting": "action2", "epochs": 6},
                "nn": {"window": 1, "epochs": 20}, "lstm": {"window": 5, "epochs": 8}}[arch]
        return cls(**{**base, **{k: v for k, v in overrides.items() if v is not None}})


@dataclass
class Run:
    """One data set: a closed-loop MPC trajectory."""

    file: str
    sha256: str
    u: np.ndarray
    y: np.ndarray
    y_sp: np.ndarray
    u_init: np.ndarray
    meta: dict = field(default_factory=dict)

    @property
    def samples(self) -> int:
        return int(self.u.shape[0])


# -- data ---------------------------------------------------------------------------------------
def _read_dataset(path: str, plant: PlantSpec) -> Run:
    """One ``neuroctl mpc-data`` file, checked by ``trainer.mpc_data.load_dataset``: a missing,
    truncated or foreign file, or one made on another plant, is a UserError naming the file."""
    from neuroctl.trainer.mpc_data import load_dataset

    ds = load_dataset(path, plant=plant)
    return Run(str(path), sha256_file(path), ds.u, ds.y, ds.y_sp, ds.u_init, ds.meta)


def load_runs(paths: list[str], plant: PlantSpec, window: int, val_fraction: float) -> list[Run]:
    runs = [_read_dataset(p, plant) for p in paths]
    for r in runs:
        # The validation tail and the training head must each hold at least one full window.
        need = max(window, int(np.ceil(window / val_fraction)))
        if r.samples < window:
            raise UserError(f"data set {r.file} has {r.samples} samples, fewer than the window of {window}")
        if r.samples < need:
            raise UserError(f"data set {r.file} has {r.samples} samples: too few for a window of {window} "
                            f"and a {val_fraction:.0%} validation split (need at least {need})")
    return runs


def windows_and_actions(spec: FeatureSpec, run: Run, action_kind: str) -> tuple[np.ndarray, np.ndarray]:
    """Model inputs (T, window, width) and targets (T, n_u): u[k], or du[k] = u[k] - u[k-1]."""
    x = windows_from_log(spec, run.u, run.y, run.y_sp, run.u_init)
    if action_kind == "absolute":
        return x, run.u
    u_prev = np.vstack([run.u_init[None, :], run.u[:-1]])
    return x, run.u - u_prev


def limit_signs(run: Run, u_min: np.ndarray, u_max: np.ndarray, du_max: np.ndarray) -> np.ndarray:
    """(T, n_u): +1 where the teacher's input sat at its upper limit (bound or u[k-1] + rate),
    -1 at its lower limit, 0 elsewhere.  There the teacher's move is censored by the limit."""
    return signs_at_limits(run.u, np.vstack([run.u_init[None, :], run.u[:-1]]), u_min, u_max, du_max)


def signs_at_limits(u: np.ndarray, u_prev: np.ndarray, u_min, u_max, du_max) -> np.ndarray:
    """``limit_signs`` of inputs ``u`` applied after ``u_prev`` (both (T, n_u))."""
    tol = 1e-6 * (np.asarray(u_max) - np.asarray(u_min))
    hi = np.minimum(u_max, u_prev + du_max)
    lo = np.maximum(u_min, u_prev - du_max)
    return np.where(u >= hi - tol, 1.0, 0.0) - np.where(u <= lo + tol, 1.0, 0.0)


def censored_error(pred: torch.Tensor, target: torch.Tensor, sign: torch.Tensor | None) -> torch.Tensor:
    """pred - target, except that overshooting a censored target (sign +1: above, -1: below) costs nothing."""
    err = pred - target
    if sign is None:
        return err
    err = torch.where(sign > 0, torch.clamp(err, max=0.0), err)
    return torch.where(sign < 0, torch.clamp(err, min=0.0), err)


def erase_setpoint_history(spec: FeatureSpec, x: np.ndarray, fraction: float, seed: int) -> np.ndarray:
    """Copy of windows ``x`` (N, W, width) in which ``fraction`` of them, drawn with ``seed``, hold
    their last row's set point on every row ("e" rows follow: e[j] = y_sp[k] - y[j])."""
    if fraction <= 0.0 or "y_sp" not in spec.signals:
        return x
    if "e_int" in spec.signals:
        raise ValueError("setpoint_history_erase cannot rewrite an integrated error (signal 'e_int')")
    cols, start = {}, 0
    for name in spec.signals:
        cols[name] = slice(start, start + spec.width_of(name))
        start += spec.width_of(name)
    pick = np.random.default_rng(seed).random(len(x)) < fraction
    out = x.copy()
    sp_now = out[pick, -1:, cols["y_sp"]]
    out[pick, :, cols["y_sp"]] = sp_now
    if "e" in cols:
        if "y" not in cols:
            raise ValueError("setpoint_history_erase needs signal 'y' beside 'e'")
        out[pick, :, cols["e"]] = sp_now - out[pick, :, cols["y"]]
    return out


def sample_weights(actions: np.ndarray, scheme: str, rms: np.ndarray | None = None) -> np.ndarray:
    """Per-sample loss weights (``rms`` from the training set; ``fit`` rescales them to mean 1)."""
    if scheme == "none":
        return np.ones(len(actions))
    if scheme == "action2":
        rms = np.sqrt(np.mean(actions**2, axis=0)) + 1e-9 if rms is None else rms
        return 1.0 + np.sum((actions / rms) ** 2, axis=1) / actions.shape[1]
    raise ValueError(f"unknown sample_weighting {scheme!r}")


def teacher_bounds(run: Run, plant: PlantSpec) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(u_min, u_max, du_max) the data set's teacher ran with, as its file records them (a teacher
    may be tighter than the plant); the plant's own for a bound the file does not record."""
    mpc = run.meta.get("mpc", {})
    u_min, u_max, du_max = (np.asarray(mpc.get(k, getattr(plant, k)), float) for k in ("u_min", "u_max", "du_max"))
    return u_min, u_max, du_max


def split(runs: list[Run], spec: FeatureSpec, action_kind: str, val_fraction: float, plant: PlantSpec | None = None):
    """Training and validation windows and targets; with ``plant``, also the limit signs of each."""
    xs_t, ys_t, xs_v, ys_v, cs_t, cs_v = [], [], [], [], [], []
    for r in runs:
        x, a = windows_and_actions(spec, r, action_kind)
        cut = r.samples - int(round(r.samples * val_fraction))
        xs_t.append(x[:cut])
        ys_t.append(a[:cut])
        xs_v.append(x[cut:])
        ys_v.append(a[cut:])
        if plant is not None:
            c = limit_signs(r, *teacher_bounds(r, plant))
            cs_t.append(c[:cut])
            cs_v.append(c[cut:])
    out = (np.concatenate(xs_t), np.concatenate(ys_t), np.concatenate(xs_v), np.concatenate(ys_v))
    return out if plant is None else (*out, np.concatenate(cs_t), np.concatenate(cs_v))


def default_window(arch: str, plant: PlantSpec) -> int:
    """The architecture's window, lengthened for the LSTMSNN until it spans the plant's state.

    The teacher acts on its model state (dead-time shift register included); a law on the past
    window can reproduce it once the window holds about n_x / n_y past samples plus the present,
    so a plant with 8 samples of dead time needs at least 10 rows, not the paper's 5.
    """
    if arch != "lstmsnn":
        return int(Hyperparameters.for_arch(arch).window)
    from neuroctl.sim_bridge.plant import discrete_model

    n_x = discrete_model(plant)[0].shape[0]
    return max(lstmsnn_arch.WINDOW, int(np.ceil(n_x / plant.n_y)) + 1)


# -- training -----------------------------------------------------------------------------------
def pick_device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise UserError("--device cuda: this machine has no CUDA device (use --device auto or cpu)")
    return torch.device(name)


@torch.no_grad()
def _eval_loss(policy, x: torch.Tensor, t: torch.Tensor, w: torch.Tensor, c: torch.Tensor | None = None,
               batch: int = 8192) -> float:
    policy.eval()
    total = 0.0
    for i in range(0, len(x), batch):
        sign = None if c is None else c[i:i + batch]
        err = censored_error(policy.forward_normalised(x[i:i + batch]), t[i:i + batch], sign) ** 2
        total += float(torch.sum(w[i:i + batch, None] * err))
    return total / float(torch.sum(w)) / t.shape[1]


def dagger_epochs(hp: Hyperparameters) -> list[int]:
    """The epochs after which a DAgger round runs."""
    return [round(hp.epochs * (i + 1) / (hp.dagger_rounds + 1)) for i in range(hp.dagger_rounds)]


def training_tensors(policy, x_t: np.ndarray, a_t: np.ndarray, w_t: np.ndarray, c_t: np.ndarray | None,
                     device: torch.device | str = "cpu"):
    """The training set as ``minibatch_loss`` reads it: windows, normalised targets, weights scaled
    to mean 1, and the limit signs (None where no target sits at a limit)."""
    as_t = lambda a: torch.as_tensor(a, dtype=torch.float32, device=device)  # noqa: E731
    ct = None if c_t is None or not np.any(c_t) else as_t(c_t)
    return as_t(x_t), policy.normalised_action(as_t(a_t)), as_t(w_t / np.mean(w_t)), ct


def minibatch_loss(policy, xt: torch.Tensor, tt: torch.Tensor, wt: torch.Tensor, ct: torch.Tensor | None,
                   idx: torch.Tensor) -> torch.Tensor:
    """The training loss on rows ``idx``: weighted MSE, censored at the limits, in normalised action units."""
    err = censored_error(policy.forward_normalised(xt[idx]), tt[idx], None if ct is None else ct[idx])
    return torch.mean(wt[idx, None] * err ** 2)


def fit(policy: torch.nn.Module, x_t: np.ndarray, a_t: np.ndarray, x_v: np.ndarray, a_v: np.ndarray,
        hp: Hyperparameters, device: torch.device, w_t: np.ndarray, w_v: np.ndarray, desc: str = "train",
        c_t: np.ndarray | None = None, c_v: np.ndarray | None = None, progress: bool = True,
        augment: Callable[[torch.nn.Module], tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] | None = None
        ) -> dict:
    """Adam on (weighted, censored at the limits) MSE in normalised action units, early-stopped on the
    validation loss; keeps the best.

    ``augment(policy)``, called after each of ``dagger_epochs(hp)``, returns more training windows,
    targets, weights and limit signs (a DAgger round).  The best epoch is then looked for afresh,
    and each epoch still takes as many minibatches as at the start (drawn from the grown set), so
    the learning-rate schedule and the cost per epoch stay as planned."""
    policy.to(device)
    xt, tt, wt, ct = training_tensors(policy, x_t, a_t, w_t, c_t, device)
    xv = torch.as_tensor(x_v, dtype=torch.float32, device=device)
    tv = policy.normalised_action(torch.as_tensor(a_v, dtype=torch.float32, device=device))
    wv = torch.as_tensor(w_v, dtype=torch.float32, device=device)
    cv = None if ct is None else torch.as_tensor(c_v, dtype=torch.float32, device=device)
    lin = getattr(policy, "linear_path", None)
    if lin is not None:
        lin_ids = {id(p) for p in lin.parameters()}
        groups = [{"params": [p for p in policy.parameters() if id(p) not in lin_ids], "lr": hp.lr},
                  {"params": list(lin.parameters()), "lr": hp.lr * hp.linear_path_lr_scale}]
    else:
        groups = [{"params": list(policy.parameters()), "lr": hp.lr}]
    opt = torch.optim.Adam(groups, lr=hp.lr, weight_decay=hp.weight_decay)
    n_batches = int(np.ceil(len(xt) / hp.batch_size))
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=max(1, hp.epochs * n_batches),
                                                       eta_min=hp.lr * hp.lr_final_factor)
    gen = torch.Generator(device="cpu").manual_seed(hp.seed)
    history = {"epoch": [0], "train": [_eval_loss(policy, xt, tt, wt, ct)], "val": [_eval_loss(policy, xv, tv, wv, cv)]}
    best_val, best_state, best_epoch, stale = history["val"][0], copy.deepcopy(policy.state_dict()), 0, 0
    rounds = dagger_epochs(hp) if augment is not None else []
    no_stop_before = max([hp.min_epoch_fraction * hp.epochs] + [r + hp.patience for r in rounds])
    added = 0
    bar = tqdm(range(1, hp.epochs + 1), desc=desc, unit="epoch", dynamic_ncols=True, disable=not progress)
    for epoch in bar:
        policy.train()
        perm = torch.randperm(len(xt), generator=gen).to(device)
        run_loss = 0.0
        for b in range(n_batches):
            loss = minibatch_loss(policy, xt, tt, wt, ct, perm[b * hp.batch_size:(b + 1) * hp.batch_size])
            opt.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(policy.parameters(), hp.grad_clip)
            opt.step()
            sched.step()
            run_loss += loss.item()
        val = _eval_loss(policy, xv, tv, wv, cv)
        history["epoch"].append(epoch)
        history["train"].append(run_loss / n_batches)
        history["val"].append(val)
        bar.set_postfix(train=f"{run_loss / n_batches:.3g}", val=f"{val:.3g}", best=f"{min(best_val, val):.3g}")
        if val < best_val * (1 - hp.min_rel_improvement):
            best_val, best_state, best_epoch, stale = val, copy.deepcopy(policy.state_dict()), epoch, 0
        else:
            stale += 1
            if stale >= hp.patience and epoch >= no_stop_before:
                break
        if epoch in rounds:
            xt, tt, wt, ct = _grow(policy, augment(policy), xt, tt, wt, ct)
            added = len(xt) - len(x_t)
            best_val, stale = float("inf"), 0
    bar.total = bar.n  # early stopping ends the run before the epoch budget: so does the bar
    bar.refresh()
    bar.close()
    policy.load_state_dict(best_state)
    return {"history": history, "best_epoch": best_epoch, "epochs_run": history["epoch"][-1],
            "best_val_loss": best_val, "dagger_windows": added}


def _grow(policy, new, xt, tt, wt, ct):
    """The training tensors with a DAgger round's windows, targets, weights (scaled as the
    training set's) and signs appended."""
    x, a, w, c = (torch.as_tensor(v, dtype=torch.float32, device=xt.device) for v in new)
    ct = torch.zeros_like(tt) if ct is None else ct
    return (torch.cat([xt, x]), torch.cat([tt, policy.normalised_action(a)]),
            torch.cat([wt, w]), torch.cat([ct, c]))


LOSS_TEXT = {"none": "MSE on normalised actions",
             "action2": "weighted MSE on normalised actions, weight 1 + (a / rms(a))^2"}


def _wrap(text: str, width: int) -> str:
    import textwrap

    return "\n".join(textwrap.wrap(text, width))


def plot_losses(history: dict, path: Path, title: str, ylabel: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.2))
    ax.semilogy(history["epoch"], history["train"], "o-", ms=3,
                label="training (epoch 0: at the start; then mean over the epoch)")
    ax.semilogy(history["epoch"], history["val"], "s-", ms=3, label="validation (end of epoch)")
    ax.set_xlabel("epoch (0: before training)")
    ax.set_ylabel(_wrap(ylabel, 40), fontsize=8)
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def loss_plot_path(out: Path) -> Path:
    return out.with_name(out.stem + ".loss.png")


def levels_of(runs: list[Run]) -> str:
    """How the data drew its jump levels: the first set that records them, else the default."""
    return next((r.meta["levels"] for r in runs if "levels" in r.meta), "diagonal")


def _dagger_round(plant: PlantSpec, spec: FeatureSpec, hp: Hyperparameters, runs: list[Run], rms: np.ndarray,
                  weight_scale: float):
    """``fit``'s ``augment``: one DAgger round per call, each with its own seed.  The rollouts' teacher
    has the first data set's bounds, and their set points are drawn as the data's (the first set
    that records its levels, else the default)."""
    from neuroctl.trainer.imitation.dagger import collect

    bounds, levels = teacher_bounds(runs[0], plant), levels_of(runs)
    calls = iter(range(hp.dagger_rounds))

    def augment(policy):
        x, a, c = collect(policy, plant, spec, seed=hp.seed * 1000 + next(calls), bounds=bounds,
                          dither=hp.dagger_dither, levels=levels)
        policy.train()
        if not hp.censor_at_limits:
            c = np.zeros_like(c)
        return x, a, sample_weights(a, hp.sample_weighting, rms) / weight_scale, c
    return augment


def _refine(policy, plant: PlantSpec, spec: FeatureSpec, hp: Hyperparameters, runs: list[Run], train_set) -> dict:
    """Closed-loop refinement (``trainer.imitation.refine``), anchored by ``fit``'s loss on the training set."""
    from neuroctl.trainer.imitation import refine
    from neuroctl.trainer.imitation.dagger import rollout_length

    xt, tt, wt, ct = training_tensors(policy, *train_set)

    def imitation_loss(rng: np.random.Generator) -> torch.Tensor:
        return minibatch_loss(policy, xt, tt, wt, ct, torch.as_tensor(rng.integers(0, len(xt), hp.batch_size)))

    return refine.refine(policy, refine.ClosedLoop(plant, spec), refine.teacher_settings(runs[0].meta.get("mpc", {})),
                         hp.refine_steps, hp.refine_lr, hp.refine_anchor, imitation_loss, hp.seed,
                         levels_of(runs), rollout_length(plant), hp.refine_horizons)


def train_imitation(arch: str, plant_name: str, data: list[str], out: str, hp: Hyperparameters,
                    device_name: str = "auto", command: str = "", stateful: bool = False,
                    progress: bool = True) -> dict:
    """The whole job: returns the manifest's training metrics.

    ``stateful``: also write ``<out stem>.stateful.onnx``, the same trained policy exported with
    one LSTM cell step per sample (``trainer.imitation.stateful``; ``lstm`` and ``lstmsnn_inc``).
    """
    torch.set_num_threads(1)  # 2 threads were 10-150x slower for these small batches on 2 cores
    t0 = time.perf_counter()
    torch.manual_seed(hp.seed)
    np.random.seed(hp.seed)
    device = pick_device(device_name)
    mod = ARCHS[arch]
    plant = load_plant_spec(plant_name)
    window = hp.window
    if window is not None and hp.window_scale != 1:
        raise UserError(f"--window-scale {hp.window_scale} scales the window derived from the plant (--arch lstmsnn "
                        f"without --window); here the window is fixed at {window}: give the one you want with --window")
    if window is None:
        window = default_window(arch, plant) * hp.window_scale
        hp = dataclasses.replace(hp, window=window)
    if window < 1:
        raise UserError(f"--window must be >= 1, got {window}")
    if stateful and arch not in STATEFUL_ARCHS:
        raise UserError(f"--stateful needs an architecture whose LSTM rows do not change once read "
                        f"({', '.join(STATEFUL_ARCHS)}); {arch!r} reruns its window every sample")
    for flag, on in (("--bound-features", hp.bound_features), ("--refine-steps", hp.refine_steps > 0)):
        if on and arch != "lstmsnn":
            raise UserError(f"{flag} is an option of --arch lstmsnn, not of {arch!r}")
    if arch in ("lstmsnn", "lstmsnn_inc") and window < 2:
        raise UserError("--window must be >= 2 for lstmsnn (its features are differences along the window)")
    spec = FeatureSpec(signals=mod.SIGNALS, window=window, n_u=plant.n_u, n_y=plant.n_y, ts=plant.ts)
    runs = load_runs(data, plant, window, hp.val_fraction)
    x_t, a_t, x_v, a_v, c_t, c_v = split(runs, spec, mod.ACTION_KIND, hp.val_fraction, plant)
    if not hp.censor_at_limits:
        c_t, c_v = np.zeros_like(c_t), np.zeros_like(c_v)
    x_t = erase_setpoint_history(spec, x_t, hp.setpoint_history_erase, hp.seed + 1)

    bounds = {"bounds": teacher_bounds(runs[0], plant)[:2]} if hp.bound_features else {}
    policy = mod.build(plant.n_u, plant.n_y, window, **bounds)
    policy.fit_normalisation(x_t, a_t)
    rms = np.sqrt(np.mean(a_t**2, axis=0)) + 1e-9
    w_t = sample_weights(a_t, hp.sample_weighting, rms)
    w_v = sample_weights(a_v, hp.sample_weighting, rms)
    extra = {}
    if hasattr(policy, "init_linear_path"):
        extra["linear_path_r2"] = policy.init_linear_path(x_t, a_t, w_t, c_t)
    extra["samples_at_limits"] = int(np.count_nonzero(np.any(c_t != 0, axis=1)))
    augment = None
    if hp.dagger_rounds > 0:
        augment = _dagger_round(plant, spec, hp, runs, rms, float(np.mean(w_t)))
    result = fit(policy, x_t, a_t, x_v, a_v, hp, device, w_t, w_v, desc=f"{arch} {plant.name}", c_t=c_t, c_v=c_v,
                 progress=progress, augment=augment)
    extra["dagger_windows"] = result["dagger_windows"]
    policy.to("cpu")
    if hp.refine_steps > 0:
        extra["refinement"] = _refine(policy, plant, spec, hp, runs, (x_t, a_t, w_t, c_t))

    with torch.no_grad():
        pred = policy(torch.as_tensor(x_v, dtype=torch.float32)).numpy()
    val_mse = np.mean((pred - a_v) ** 2, axis=0)
    duration = time.perf_counter() - t0
    metrics = {
        "validation_mse_action_units": val_mse.tolist(),  # u^2 for absolute, du^2 for increment
        "validation_rmse_action_units": np.sqrt(val_mse).tolist(),
        "validation_loss": result["best_val_loss"],  # the training loss (see hyperparameters.loss)
        "best_epoch": result["best_epoch"],
        "epochs_run": result["epochs_run"],
        "train_windows": int(len(x_t)),
        "validation_windows": int(len(x_v)),
        "loss_history": {k: [round(float(v), 8) for v in vals] for k, vals in result["history"].items()},
        **extra,
    }
    out_path = Path(out)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    plot_losses(result["history"], loss_plot_path(out_path),
                f"{arch} on {plant.name}: {len(x_t)} training windows, best epoch {result['best_epoch']}",
                LOSS_TEXT[hp.sample_weighting])
    record = ExportRecord(
        algorithm="imitation", command=command, seed=hp.seed, duration_s=round(duration, 2),
        device=str(device), arch=arch,
        datasets=[{"file": r.file, "sha256": r.sha256, "samples": r.samples,
                   **({"profile": r.meta["profile"]} if "profile" in r.meta else {})} for r in runs],
        hyperparameters={**asdict(hp), "optimizer": "Adam", "loss": LOSS_TEXT[hp.sample_weighting],
                         "torch": torch.__version__, "torch_threads": torch.get_num_threads(),
                         "action_target": "u[k]" if mod.ACTION_KIND == "absolute" else "u[k] - u[k-1]"},
        metrics=metrics,
    )
    rng = np.random.default_rng(hp.seed)
    parity = x_v[rng.integers(0, len(x_v), min(512, len(x_v)))]
    mpath = export_policy(policy, out_path, plant=plant, features=spec, action_kind=mod.ACTION_KIND,
                          record=record, normalisation=policy.describe_normalisation(), parity_samples=parity)
    # The export and its parity check are part of what a user waits for: record the full time.
    manifest = json.loads(mpath.read_text())
    manifest["training"]["duration_s"] = round(time.perf_counter() - t0, 2)
    manifest["training"]["duration_note"] = "wall time of the whole command: loading, fitting, export and parity check"
    mpath.write_text(json.dumps(manifest, indent=2) + "\n")
    result = {"manifest": str(mpath), "duration_s": manifest["training"]["duration_s"], **metrics}
    if stateful:
        from neuroctl.trainer.imitation.stateful import export_stateful

        trajectory = windows_and_actions(spec, runs[0], mod.ACTION_KIND)[0][:PARITY_TRAJECTORY]
        spath = out_path.with_name(out_path.stem + ".stateful.onnx")
        result["stateful_manifest"] = str(export_stateful(
            policy, spath, windows=trajectory, plant=plant, features=spec, action_kind=mod.ACTION_KIND,
            record=record, normalisation=policy.describe_normalisation()))
    return result
