"""Closed-loop runs and their metrics: one definition for ``eval``, ``sil``, tests and docs.

A controller is anything with ``reset(u0)`` and ``update(y, y_sp, t) -> u`` (the runtime's
``ControllerCore``, the MPC teacher).  Sample convention as in ``sim_bridge.plant``: at sample k
the controller reads y[k] and y_sp[k] and returns u[k]; the plant then moves to y[k+1].
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from neuroctl.sim_bridge.plant import Plant

OE_TAIL = 100  # OE: mean abs error over the last 100 samples ("after the output has converged")
BOUND_TOL = 1e-9


class Controller(Protocol):
    def reset(self, u0: np.ndarray) -> None: ...

    def update(self, y: np.ndarray, y_sp: np.ndarray, t: float) -> np.ndarray: ...


@dataclass
class Trajectory:
    y: np.ndarray      # (T, n_y) measured outputs y[0..T-1]
    u: np.ndarray      # (T, n_u) inputs applied u[0..T-1]
    y_sp: np.ndarray   # (T, n_y) set points
    u_rest: np.ndarray  # (n_u,) input the plant rested on before k = 0


def setpoint_schedule(setpoint, steps: int, n_y: int) -> np.ndarray:
    """A constant set point (scalar or n_y values) or an explicit (steps, n_y) array, as (steps, n_y).

    ``None`` (not known, e.g. to a plant bridge that only sees y and u) gives NaN.
    """
    if setpoint is None:
        return np.full((steps, n_y), np.nan)
    sp = np.asarray(setpoint, float)
    if sp.ndim == 2:
        if sp.shape != (steps, n_y):
            raise ValueError(f"set-point schedule must be ({steps}, {n_y}), got {sp.shape}")
        return sp
    return np.broadcast_to(sp.reshape(-1), (steps, n_y)).copy()


def run_closed_loop(plant: Plant, controller: Controller, y_sp: np.ndarray, y0=None) -> Trajectory:
    """Run one copy of ``plant`` (batch 1) under ``controller`` along the schedule ``y_sp``."""
    steps = y_sp.shape[0]
    ys = np.empty((steps, plant.n_y))
    us = np.empty((steps, plant.n_u))
    y = plant.reset(y0)[0]
    u_rest = plant.u_rest[0].copy()
    controller.reset(u_rest)
    for k in range(steps):
        u = np.asarray(controller.update(y, y_sp[k], k * plant.ts), float)
        ys[k], us[k] = y, u
        y = plant.step(u)[0]
    return Trajectory(ys, us, y_sp.copy(), u_rest)


def count_bound_violations(u: np.ndarray, u_rest: np.ndarray, u_min, u_max, du_max) -> int:
    """Samples at which any input is outside its bounds or moved more than its rate limit."""
    du = np.diff(np.vstack([u_rest[None, :], u]), axis=0)
    bad = (u < np.asarray(u_min) - BOUND_TOL) | (u > np.asarray(u_max) + BOUND_TOL)
    bad |= np.abs(du) > np.asarray(du_max) + BOUND_TOL
    return int(np.any(bad, axis=1).sum())


def run_metrics(traj: Trajectory, u_min, u_max, du_max, tail: int = OE_TAIL) -> dict:
    """The per-run record of ``neuroctl eval --json``.

    MSE = mean over the run of (y - y_sp)^2; OE = mean abs(y - y_sp) over the last ``tail``
    samples; one entry per output.  u_min/u_max are the extremes of the applied inputs.
    """
    err = traj.y - traj.y_sp
    return {
        "setpoint": traj.y_sp[-1].tolist(),
        "mse": np.mean(err**2, axis=0).tolist(),
        "oe": np.mean(np.abs(err[-tail:]), axis=0).tolist(),
        "u_min": traj.u.min(axis=0).tolist(),
        "u_max": traj.u.max(axis=0).tolist(),
        "bound_violations": count_bound_violations(traj.u, traj.u_rest, u_min, u_max, du_max),
        # The largest move applied to the plant, per input, the first one (from rest) included.
        "max_du": np.abs(np.diff(np.vstack([traj.u_rest[None, :], traj.u]), axis=0)).max(axis=0).tolist(),
    }


def report(plant_name: str, model: str, steps: int, runs: list[dict], **extra) -> dict:
    """The JSON object ``eval`` and ``sil`` print."""
    return {"plant": plant_name, "model": model, "steps": steps, "runs": runs, **extra}


def format_table(rep: dict) -> str:
    """A human-readable table of a report, one line per run."""
    lines = [f"{rep['plant']} / {rep['model']} / {rep['steps']} steps",
             f"{'setpoint':<18}{'MSE':<24}{'OE':<24}{'u range':<28}violations"]
    for r in rep["runs"]:
        sp = ",".join(f"{v:g}" for v in r["setpoint"])
        mse = ",".join(f"{v:.4g}" for v in r["mse"])
        oe = ",".join(f"{v:.3g}" for v in r["oe"])
        ur = ",".join(f"[{a:.3g},{b:.3g}]" for a, b in zip(r["u_min"], r["u_max"]))
        lines.append(f"{sp:<18}{mse:<24}{oe:<24}{ur:<28}{r['bound_violations']}")
    return "\n".join(lines)


def plot_trajectories(*args, **kwargs) -> None:
    """The closed-loop figure; see ``sim_bridge.plots.plot_trajectories`` (matplotlib loads only here)."""
    from neuroctl.sim_bridge.plots import plot_trajectories as plot

    plot(*args, **kwargs)
