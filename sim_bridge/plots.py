"""Closed-loop plots as a control engineer reads them.

One row per output (the run solid, its set point dashed in the same colour), one per input (the
input as the zero-order-hold staircase the plant really sees, with the input bounds), and one per
input for its moves Δu[k] = u[k] - u[k-1] (with ± the rate limit).  The plant's limits are drawn
grey; the controller's, where they are tighter (manifest or deploy file), red.  A right-hand
column repeats every row over the opening transient (about five times the time the slowest run
needs to get 90 % of the way to its set point) so a 20-sample response is not lost on a
1000-sample axis; the zoomed span is shaded in the full view.  Axes carry the plant's units
(``units`` in the plant YAML, docs/plants.md), the time axis its time unit.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from neuroctl.runtime.plant_spec import PlantSpec
    from neuroctl.sim_bridge.closed_loop import Trajectory

PLANT_COLOUR, CONTROLLER_COLOUR = "0.45", "tab:red"


def transient_samples(trajs: list[Trajectory], fraction: float = 0.5, factor: float = 5.0, floor: int = 10) -> int:
    """Samples worth a zoom: ``factor`` x the latest first arrival at ``fraction`` of the step, or 0 for none.

    Clamped to [``floor``, a quarter of the run]; 0 (no zoom) for runs of 40 samples or fewer.
    """
    steps = len(trajs[0].y)
    if steps <= 4 * floor:
        return 0
    rise = 0
    for traj in trajs:
        step = traj.y_sp - traj.y[:1]
        big = np.abs(step) > 1e-9
        reached = (traj.y - traj.y[:1]) * np.sign(step) >= fraction * np.abs(step)
        for i in np.flatnonzero(big.any(axis=0)):
            hits = np.flatnonzero(reached[:, i] & big[:, i])
            rise = max(rise, int(hits[0]) if hits.size else steps)
    return _nice(min(max(floor, np.ceil(factor * rise)), steps // 4))


def _nice(n: float) -> int:
    """The smallest of 1, 2, 2.5, 5 x 10^k samples that is >= n (a zoom of 48 reads as 50)."""
    scale = 10 ** np.floor(np.log10(max(n, 1)))
    for m in (1, 2, 2.5, 5, 10):
        if m * scale >= n:
            return int(np.ceil(m * scale))
    return int(n)


def _label(name: str, unit: str) -> str:
    return f"{name} [{unit}]" if unit else name


def plot_trajectories(trajs: list[Trajectory], labels: list[str], path: str, title: str = "",
                      ts: float = 1.0, output_names=None, input_names=None, *, spec: PlantSpec | None = None,
                      limits=None) -> None:
    """Write the figure of ``trajs`` (one line per run, ``labels`` in the legend) to ``path``.

    ``spec`` gives names, units, the sample time and the plant's limits; ``limits`` is the
    controller's (u_min, u_max, du_max) when it enforces tighter ones (drawn only where tighter).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n_y, n_u = trajs[0].y.shape[1], trajs[0].u.shape[1]
    if spec is not None:
        ts, output_names, input_names = spec.ts, list(spec.outputs), list(spec.inputs)
    out_units = list(getattr(spec, "output_units", ()) or [""] * n_y)
    in_units = list(getattr(spec, "input_units", ()) or [""] * n_u)
    time_unit = getattr(spec, "time_unit", "") or "s"
    output_names = output_names or [f"y{i + 1}" for i in range(n_y)]
    input_names = input_names or [f"u{j + 1}" for j in range(n_u)]

    zoom = transient_samples(trajs)
    rows = n_y + 2 * n_u
    ratios = [1.0] * (n_y + n_u) + [0.7] * n_u
    cols = 2 if zoom else 1
    fig, axes = plt.subplots(rows, cols, figsize=(12 if zoom else 8, 1.9 * sum(ratios) + 0.9), squeeze=False,
                             sharex="col", gridspec_kw={"height_ratios": ratios, "width_ratios": [2, 1][:cols]})
    for c in range(cols):
        ax = axes[:, c]
        end = zoom if c == 1 else None
        for traj, label in zip(trajs, labels):
            _draw_run(ax, traj, label, ts, end, n_y, n_u)
        _draw_limits(ax, spec, _tighter(spec, limits), n_y, n_u)
        ax[-1].set_xlabel(f"time [{time_unit}]")
        for a in ax:
            a.grid(alpha=0.3)
    for i in range(n_y):
        axes[i, 0].set_ylabel(_label(output_names[i], out_units[i]))
    for j in range(n_u):
        axes[n_y + j, 0].set_ylabel(_label(input_names[j], in_units[j]))
        unit = f"{in_units[j]}/sample" if in_units[j] else "per sample"
        axes[n_y + n_u + j, 0].set_ylabel(f"Δ{input_names[j]}\n[{unit}]")
    fig.align_ylabels(axes[:, 0])
    if zoom:
        axes[0, 1].set_title(f"first {zoom * ts:g} {time_unit} (zoom)", fontsize=9)
        for a in axes[:, 0]:
            a.axvspan(0, zoom * ts, color="0.85", alpha=0.5, lw=0)
        axes[0, 0].set_title("whole run", fontsize=9)
    handles, names = axes[0, 0].get_legend_handles_labels()
    extra = _limit_handles(spec, _tighter(spec, limits))
    handles, names = handles + extra, names + [h.get_label() for h in extra]
    height = fig.get_figheight()
    fig.legend(handles, names, loc="upper center", ncol=min(len(names), 6), fontsize=8, frameon=False,
               bbox_to_anchor=(0.5, 1.0 - 0.36 / height))
    if title:
        fig.suptitle(title, y=1.0 - 0.05 / height, fontsize=11, va="top")
    fig.text(0.01, 0.005, "solid: output; dashed: its set point; inputs as applied (zero-order hold)",
             fontsize=7, color="0.35")
    fig.tight_layout(rect=(0, 0.2 / height, 1, 1.0 - 0.5 / height), h_pad=0.4)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _draw_run(ax, traj: Trajectory, label: str, ts: float, end: int | None, n_y: int, n_u: int) -> None:
    steps = len(traj.y) if end is None else min(end, len(traj.y))
    t = np.arange(steps) * ts
    # The staircase is drawn to the end of the last hold period: u[k] is applied over [k, k+1).
    t_hold = np.append(t, steps * ts)
    colour = None
    for i in range(n_y):
        (line,) = ax[i].plot(t, traj.y[:steps, i], lw=1.2, label=label, color=colour)
        colour = line.get_color()
        ax[i].plot(t, traj.y_sp[:steps, i], "--", lw=1.0, color=colour, alpha=0.9)
    du = np.diff(np.vstack([traj.u_rest[None, :], traj.u]), axis=0)
    for j in range(n_u):
        u = traj.u[:steps, j]
        ax[n_y + j].stairs(u, t_hold, baseline=None, lw=1.0, color=colour)
        ax[n_y + n_u + j].stairs(du[:steps, j], t_hold, baseline=None, lw=0.9, color=colour)


def _draw_limits(ax, spec, limits, n_y: int, n_u: int) -> None:
    plant = None if spec is None else (spec.u_min, spec.u_max, spec.du_max)
    for j in range(n_u):
        a_u, a_du = ax[n_y + j], ax[n_y + n_u + j]
        if plant is not None:
            for v in (plant[0][j], plant[1][j]):
                a_u.axhline(v, color=PLANT_COLOUR, ls="-.", lw=0.9)
            for v in (-plant[2][j], plant[2][j]):
                a_du.axhline(v, color=PLANT_COLOUR, ls="-.", lw=0.9)
        if limits is not None:
            u_min, u_max, du_max = (np.asarray(x, float) for x in limits)
            for v, p in ((u_min[j], None if plant is None else plant[0][j]),
                         (u_max[j], None if plant is None else plant[1][j])):
                if p is None or abs(v - p) > 1e-9:
                    a_u.axhline(v, color=CONTROLLER_COLOUR, ls=":", lw=1.1)
            if plant is None or abs(du_max[j] - plant[2][j]) > 1e-9:
                for v in (-du_max[j], du_max[j]):
                    a_du.axhline(v, color=CONTROLLER_COLOUR, ls=":", lw=1.1)


def _tighter(spec, limits):
    """The controller's limits if any of them is tighter than the plant's (or there is no plant), else None."""
    if limits is None or spec is None:
        return limits
    u_min, u_max, du_max = (np.asarray(x, float) for x in limits)
    tol = 1e-9
    if np.any(u_min > spec.u_min + tol) or np.any(u_max < spec.u_max - tol) or np.any(du_max < spec.du_max - tol):
        return limits
    return None


def _limit_handles(spec, limits) -> list:
    from matplotlib.lines import Line2D

    out = []
    if spec is not None:
        out.append(Line2D([], [], color=PLANT_COLOUR, ls="-.", lw=0.9, label="plant bounds / rate limit"))
    if limits is not None:
        out.append(Line2D([], [], color=CONTROLLER_COLOUR, ls=":", lw=1.1, label="controller's tighter limits"))
    return out
