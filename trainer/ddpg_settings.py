"""DDPG settings for any plant, derived from its description and a bump test: no table per plant.

``derive_config(spec)`` returns the ``DDPGConfig`` that ``neuroctl train ddpg`` uses when no
``--preset`` is given, and the reasons, recorded in the manifest.  Every value follows from what
the plant description says (ranges, bounds, rate limits, sizes) or from what a bump test on the
simulator measures (gain K, dead time, settling time; ``sim_bridge.bump_test``):

    structure     increment actions (u[k] = u[k-1] + du[k]: the runtime integrates) from a
                  bias-free actor that reads only the error window, premultiplied by K^-1: du = 0
                  exactly at zero error, so every steady state of the loop is offset-free whatever
                  the gain or sign; K^-1 makes each input see one unit-gain channel (a static
                  decoupler for 2x2 plants, the sign and size of the gain for SISO)
    window        dead time + 2 samples: the actor sees the error from before its last moves
                  reached the output, and one difference beyond that
    moves made    with a dead time of 2 samples or more the actor also reads its own last moves
                  (u_prev differences, zero at rest): the pipeline the error does not show yet
    du_limit      a fifth of each input's range per sample, or the rate limit if tighter
    episodes      1.3 x the open-loop settling time, rounded up to 50, within [200, 1000] samples
    reward        errors scaled by a tenth of each output's span; eps = 0.01 of that (0.1 % of span)
    training set  a grid of a tenth of each output span, kept where the steady input is inside the
    points        bounds (the reachable region); initial outputs from the same grid
    evaluation    12 set points across the reachable part of the output range (SISO) or 4 reachable
    set points    grid points inside it (steady inputs 5 % clear of the bounds), spread by
                  farthest-point sampling (MIMO)
    noise         training measurement noise, variance up to (1 % of span)^2 per episode
    target        OE <= 0.002 x the smallest output span
    stop          the first passing evaluation (every 1,000 steps; the best actor so far is the
                  one exported) or 25,000 environment steps, which fit in 10 minutes on one core
                  (counted, not timed)

The learning hyperparameters are the ones both shipped presets share (docs/ddpg.md): no batch norm,
critic lr 1e-3, OU sigma 0.3 decayed to 0.05, inversion outside the bounds only, error x 10,
gamma 0.95.  ``check_config`` refuses, in one line, a configuration whose shapes do not fit the
plant (``--set`` values included).
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np
from neuroctl.runtime.plant_spec import PlantSpec
from neuroctl.sim_bridge.bump_test import BumpTest, bump_test
from neuroctl.sim_bridge.plant import Plant
from neuroctl.trainer.ddpg import PAPER, DDPGConfig
from neuroctl.trainer.env import reachable

EVAL_POINTS_SISO = 12
EVAL_POINTS_MIMO = 4
MAX_STEPS = 25_000
EVAL_EVERY = 1_000
MOVES_FROM_DEAD_TIME = 2


def siso_eval_setpoints(plant: Plant, n: int = EVAL_POINTS_SISO) -> tuple[tuple[float, ...], ...]:
    """n set points over [5 %, 95 %] of the reachable part of the output range."""
    spec = plant.spec
    k = float(plant.dc_gain()[0, 0])
    ends = sorted((k * float(plant.u_min[0]), k * float(plant.u_max[0])))
    lo, hi = max(float(spec.y_min[0]), ends[0]), min(float(spec.y_max[0]), ends[1])
    if hi <= lo:
        raise ValueError(f"plant {spec.name}: no output in its range can be held inside the input bounds")
    pts = lo + (hi - lo) * np.linspace(0.05, 0.95, n)
    return tuple((round(float(v), 6),) for v in pts)


def mimo_eval_setpoints(grid: np.ndarray, spec: PlantSpec, n: int = EVAL_POINTS_MIMO) -> tuple[tuple[float, ...], ...]:
    """n reachable grid points spread by farthest-point sampling, starting next to the range's centre."""
    if len(grid) == 0:
        raise ValueError(f"plant {spec.name}: no set-point pair in its output range is reachable inside the bounds")
    z = (grid - spec.y_min) / (spec.y_max - spec.y_min)
    chosen = [int(np.argmin(np.sum((z - 0.5) ** 2, axis=1)))]
    while len(chosen) < min(n, len(grid)):
        d = np.min(np.sum((z[:, None, :] - z[None, chosen, :]) ** 2, axis=2), axis=1)
        chosen.append(int(np.argmax(d)))
    return tuple(tuple(round(float(v), 6) for v in grid[i]) for i in chosen)


def derive_config(spec: PlantSpec, seed: int = 0) -> tuple[DDPGConfig, dict[str, Any]]:
    """The settings for ``spec`` and a record of what they were derived from."""
    from neuroctl.trainer.env import TaskConfig, training_setpoints

    bump = bump_test(spec)
    if np.any(bump.dead_time < 0) and np.all(bump.gain == 0):
        raise ValueError(f"plant {spec.name}: the bump test saw no response to any input")
    plant = Plant(spec, batch=1, seed=0)
    if np.linalg.matrix_rank(bump.gain) < min(spec.n_u, spec.n_y):
        raise ValueError(f"plant {spec.name}: its gain matrix is singular, so no input can set every output")
    y_span = spec.y_max - spec.y_min
    u_span = spec.u_max - spec.u_min
    dead = bump.max_dead_time
    window = dead + 2
    du_limit = float(np.min(np.minimum(spec.du_max, 0.2 * u_span)))
    episode_steps = int(min(1000, max(200, 50 * math.ceil(1.3 * bump.max_settling / 50))))
    spacing = float(np.min(y_span)) / 10
    y_scale = tuple(float(s) / 10 for s in y_span)
    task = TaskConfig(action_kind="increment", sp_spacing=spacing)
    grid = training_setpoints(plant, task)
    if len(grid) < 2:
        raise ValueError(f"plant {spec.name}: fewer than 2 reachable training set points on a grid of {spacing:g}")
    # MIMO evaluation pairs from the interior of the reachable region (steady inputs at least 5 % of
    # their range inside the bounds): a pair on its edge can only be held with an input at a bound.
    evals = siso_eval_setpoints(plant) if spec.n_y == 1 else \
        mimo_eval_setpoints(grid[reachable(plant, grid, margin=0.05)], spec)
    cfg = replace(
        PAPER, batch_norm=False, critic_lr=1e-3, gamma=0.95, replay_size=200_000, episodes=10**6,
        ou_sigma=0.3, ou_sigma_final=0.05, ou_decay_steps=30_000, invert="outside",
        action_kind="increment", du_limit=du_limit, signals=("y", "y_sp", "u_prev", "e"), window=window,
        actor_signals=("e", "du") if dead >= MOVES_FROM_DEAD_TIME else ("e",), error_scale=10.0,
        decouple=True, actor_bias=False,
        sp_spacing=spacing, max_sp_diff=None, y0_mode="grid", episode_steps=episode_steps, y_scale=y_scale,
        output_variance_max=float(np.min((0.01 * y_span) ** 2)),
        eval_setpoints=evals, eval_steps=int(max(1000, 3 * bump.max_settling)),
        oe_target=float(0.002 * np.min(y_span)), max_steps=MAX_STEPS, minutes=None, stop_after_passes=1,
        eval_every=EVAL_EVERY,
        seed=seed,
    )
    why = {
        "bump_test": bump.to_dict(),
        "window": f"dead time {dead} + 2",
        "actor_signals": f"e{', du (moves made)' if dead >= MOVES_FROM_DEAD_TIME else ''}: dead time {dead}",
        "du_limit": f"min(rate {spec.du_max.tolist()}, 0.2 x input range {u_span.tolist()})",
        "episode_steps": f"1.3 x settling {bump.max_settling} samples, rounded up to 50, in [200, 1000]",
        "training_setpoints": f"{len(grid)} reachable points of a grid of {spacing:g}",
        "eval_setpoints": "SISO: 12 over 5-95 % of the reachable output range; MIMO: 4 reachable grid points, "
                          "farthest-point sampled",
        "oe_target": "0.002 x smallest output span",
    }
    return cfg, why


def check_config(cfg: DDPGConfig, spec: PlantSpec) -> DDPGConfig:
    """Refuse, in one line (ValueError), settings whose shapes do not fit the plant; normalise set points.

    A SISO plant's set points may be given flat (``[0.5, 1, 2]``); a plant with n_y outputs needs
    n_y values per set point (``[[1, 1], [2.5, 2]]``).
    """
    n_y = spec.n_y
    sps = cfg.eval_setpoints
    flat = all(not isinstance(s, (tuple, list)) for s in sps)
    if flat and n_y == 1:
        sps = tuple((float(s),) for s in sps)
    if not sps or (flat and n_y > 1) or any(len(s) != n_y for s in sps):
        example = "[0.5, 5, 9.5]" if n_y == 1 else "[" + ", ".join("[" + ", ".join([v] * n_y) + "]" for v in "12") + "]"
        raise ValueError(f"eval_setpoints: got {_show(cfg.eval_setpoints)}, expected a list of set points with "
                         f"{n_y} value{'s' if n_y > 1 else ''} each (plant {spec.name} has {n_y} output"
                         f"{'s' if n_y > 1 else ''}), e.g. {example}")
    arr = np.array(sps, float)
    if np.any(arr < spec.y_min - 1e-9) or np.any(arr > spec.y_max + 1e-9):
        raise ValueError(f"eval_setpoints: got {_show(sps)}, expected values inside the output range "
                         f"{spec.y_min.tolist()}..{spec.y_max.tolist()}")
    if cfg.y_scale is not None and (len(cfg.y_scale) != n_y or min(cfg.y_scale) <= 0):
        raise ValueError(f"y_scale: got {_show(cfg.y_scale)}, expected {n_y} positive numbers")
    if len(cfg.hidden) != 2 or any(not isinstance(h, int) or h < 1 for h in cfg.hidden):
        raise ValueError(f"hidden: got {_show(cfg.hidden)}, expected two positive layer widths, e.g. [400, 300]")
    if cfg.window < 1:
        raise ValueError(f"window: got {cfg.window}, expected >= 1")
    if cfg.du_limit is not None and cfg.du_limit <= 0:
        raise ValueError(f"du_limit: got {cfg.du_limit}, expected a positive move per sample")
    cfg.check()
    return replace(cfg, eval_setpoints=tuple(tuple(float(v) for v in s) for s in sps))


def _show(v: Any) -> str:
    return str(list(v) if isinstance(v, tuple) else v).replace("(", "[").replace(")", "]").replace(",]", "]")


__all__ = ["BumpTest", "check_config", "derive_config"]
