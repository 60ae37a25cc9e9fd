"""``neuroctl certify --report DIR``: a Markdown report with the plots a control engineer reviews.

``DIR/report.md`` holds the verdict, the files the certificate binds (with their hashes), the
criteria, a table of every scenario (worst first) and one figure per plotted scenario, worst
first: each output with its set point and the output range, each input as the zero-order-hold
steps the actuator received with its bounds, the fault window shaded and the samples in fallback
marked.  ``DIR/margins.png`` shows every scenario's worst figure/limit ratio at once.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np

MAX_PLOTS = 16   # the failing ones (up to this many), then the worst passing ones


def write_report(folder: Path, cert: dict[str, Any], scenarios, results, spec) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    folder.mkdir(parents=True, exist_ok=True)
    order = sorted(range(len(results)), key=lambda i: -results[i].score)
    _margins(folder / "margins.png", [results[i] for i in order], cert)
    plotted = order[:MAX_PLOTS]
    figures = []
    for rank, i in enumerate(plotted):
        name = f"{rank + 1:02d}_{_safe(results[i].name)}.png"
        _scenario_plot(folder / name, scenarios[i], results[i], spec)
        figures.append((i, name))
    path = folder / "report.md"
    path.write_text(_markdown(cert, scenarios, results, order, figures, spec))
    return path


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.+-]", "_", name)


def _fmt(v, digits: int = 3) -> str:
    if v is None:
        return "-"
    if isinstance(v, list):
        return ", ".join(_fmt(x, digits) for x in v)
    if isinstance(v, float):
        return f"{v:.{digits}g}"
    return str(v)


def _markdown(cert, scenarios, results, order, figures, spec) -> str:
    s = cert["summary"]
    verdict = "PASSED" if cert["passed"] else "FAILED"
    lines = [f"# Certificate report: {cert['model']['name']} on plant '{cert['plant']['name']}'", "",
             f"**{verdict}**: {s['passed']} of {s['scenarios']} scenarios passed "
             f"(neuroctl {cert['tool']['version']}, {cert['created']}).", ""]
    if s["failing"]:
        lines += ["Failing scenarios: " + ", ".join(f"`{n}`" for n in s["failing"]), ""]
    lines += ["| file | sha256 |", "|---|---|"]
    for key in ("model", "manifest", "plant"):
        lines.append(f"| {key}: `{cert[key]['file']}` | `{cert[key]['sha256']}` |")
    lines += ["", f"Command: `{cert['command']}`", "", "## By kind", "", "| kind | passed |", "|---|---|"]
    lines += [f"| {k} | {v['passed']} / {v['total']} |" for k, v in s["by_kind"].items()]
    plan = cert["settings"]["matrix"]
    lines += ["", "## How the runs were made", "",
              f"- {plan['steps']} samples per run (OE over the last 100); the plant's open-loop settling time "
              f"is {plan['settle']} samples; ramps take {plan['ramp']} samples.",
              f"- Stale timeout {cert['settings']['stale_timeout_s']} s ({plan['stale_samples']} samples); "
              f"base seed {cert['settings']['seed']}, each scenario's own seed from it and its name.",
              "- Figures on the plant's true (noise-free) output; OE and settling limits as fractions of the "
              f"output span {(spec.y_max - spec.y_min).tolist()}."]
    if plan.get("skipped"):
        lines += ["- Left out (no controller could pass them): " + "; ".join(plan["skipped"])]
    lines += ["", "## Criteria (defaults, then per kind)", "", "| | " + " | ".join(cert["settings"]["criteria"]) + " |",
              "|---" * (len(cert["settings"]["criteria"]) + 1) + "|",
              "| all | " + " | ".join(_fmt(v) for v in cert["settings"]["criteria"].values()) + " |"]
    for kind, over in cert["settings"]["kinds"].items():
        row = [_fmt(over[k]) if k in over else "" for k in cert["settings"]["criteria"]]
        lines.append(f"| {kind} | " + " | ".join(row) + " |")
    lines += ["", "## Every scenario, worst first", "", "![margins](margins.png)", "",
              "| scenario | verdict | OE | OE limit | overshoot | settling (limit) | violations | fallback samples "
              "| failed |", "|---|---|---|---|---|---|---|---|---|"]
    for i in order:
        r, sc = results[i], scenarios[i]
        f = r.figures
        oe_check = next((c for c in r.checks if c["criterion"] == "oe"), None)
        lim = _fmt(oe_check["limit"]) if oe_check else "-"
        failed = ", ".join(c["criterion"] for c in r.checks if not c["ok"]) or ""
        over = "-" if f["overshoot"] is None else f"{100 * f['overshoot']:.1f} %"
        lines.append(f"| `{r.name}` | {'pass' if r.passed else '**FAIL**'} | {_fmt(f['oe'])} | {lim} | {over} | "
                     f"{f['settling']} ({_fmt(sc.criteria.settling_max)}) | {f['bound_violations']} | "
                     f"{f['fallback_steps']} | {failed} |")
    lines += ["", "## Responses, worst first", ""]
    for i, name in figures:
        r = results[i]
        lines += [f"### `{r.name}`: {'pass' if r.passed else 'FAIL'}", "", _describe(scenarios[i]), "",
                  f"![{r.name}]({name})", ""]
    return "\n".join(lines) + "\n"


def _describe(sc) -> str:
    parts = [f"from rest at y0 = {_fmt(list(sc.y0))}", f"set point {_fmt(list(sc.setpoint))}"
             + (f" as a ramp over {sc.ramp} samples" if sc.ramp else " as a step")]
    if sc.gain is not None:
        parts.append(f"plant gain x{_fmt(list(sc.gain))}")
    if sc.dead_time:
        parts.append(f"dead time {sc.dead_time:+d} sample")
    if sc.output_variance is not None:
        parts.append(f"measurement noise variance {_fmt(list(sc.output_variance))}")
    if sc.input_variance is not None:
        parts.append(f"input noise variance {_fmt(list(sc.input_variance))}")
    if sc.fault is not None:
        f = sc.fault
        parts.append(f"link fault '{f.kind}' over samples {f.start}-{f.end - 1}" + (f" (p = {f.p})" if f.kind == "drop"
                                                                                     else ""))
    if sc.transport != "core":
        parts.append(f"true SIL over {sc.transport}")
    return "; ".join(parts) + "."


def _margins(path: Path, ordered, cert) -> None:
    import matplotlib.pyplot as plt

    raw = [max((c["ratio"] or 0.0) for c in r.checks) if r.checks else 0.0 for r in ordered]
    ratios = [min(v, 3.0) for v in raw]
    colors = ["#2a7" if r.passed else "#d33" for r in ordered]
    fig, ax = plt.subplots(figsize=(10, 3.2))
    ax.bar(range(len(ordered)), ratios, color=colors, width=0.85)
    ax.axhline(1.0, color="k", lw=0.8, ls="--")
    ax.set_xlim(-1, len(ordered))
    ax.set_ylabel("worst figure / limit")
    ax.set_xlabel("scenarios, worst first (green: passed, red: failed; ratios above 3 drawn at 3)")
    ax.set_title(f"{cert['model']['name']} on {cert['plant']['name']}: "
                 f"{cert['summary']['passed']}/{cert['summary']['scenarios']} passed")
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _zoom(sc, r) -> tuple[int, int]:
    """The samples worth a close look: around the fault, else the set-point move and its settling."""
    if sc.fault is not None:
        return max(0, sc.fault.start - 10), min(sc.steps, sc.fault.end + 30)
    settle = max(r.figures["settling"], 10)
    return 0, min(sc.steps, max(40, int(sc.ramp + 2 * settle)))


def _scenario_plot(path: Path, sc, r, spec) -> None:
    """Left: a close look (the move, or the fault); right: the whole run.  Outputs on top, inputs below."""
    import matplotlib.pyplot as plt

    n_y, n_u = r.y.shape[1], r.u.shape[1]
    t = np.arange(r.y.shape[0]) * spec.ts
    rows = n_y + n_u
    fig, axes = plt.subplots(rows, 2, figsize=(11, 2.2 * rows + 0.7), sharex="col", squeeze=False,
                             gridspec_kw={"width_ratios": [1, 1.4]})
    a, b = _zoom(sc, r)
    for col, (lo_k, hi_k) in enumerate(((a, b), (0, len(t)))):
        view = slice(lo_k, hi_k)
        for i in range(n_y):
            _output_panel(axes[i, col], sc, r, spec, t, i, view)
        for j in range(n_u):
            _input_panel(axes[n_y + j, col], r, spec, t, j, view)
        for ax in axes[:, col]:
            _marks(ax, sc, r, spec, t)
            ax.set_xlim(t[lo_k], t[hi_k - 1])
        axes[-1, col].set_xlabel("time [s]" + (" (close look)" if col == 0 else " (whole run)"))
    axes[0, 1].legend(loc="best", fontsize=7, ncol=2)
    axes[n_y, 1].legend(loc="best", fontsize=7)
    f = r.figures
    failed = [c["criterion"] for c in r.checks if not c["ok"]]
    over = "-" if f["overshoot"] is None else f"{100 * f['overshoot']:.1f} %"
    oe_check = next((c for c in r.checks if c["criterion"] == "oe"), None)
    oe_lim = f" (limit {_fmt(oe_check['limit'])})" if oe_check else ""
    fig.suptitle(f"{r.name}: {'PASS' if r.passed else 'FAIL (' + ', '.join(failed) + ')'}   "
                 f"OE {_fmt(f['oe'])}{oe_lim}, overshoot {over}, settling {f['settling']} samples, "
                 f"violations {f['bound_violations']}, fallback {f['fallback_steps']} samples", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _marks(ax, sc, r, spec, t) -> None:
    if sc.fault is not None:
        ax.axvspan(sc.fault.start * spec.ts, sc.fault.end * spec.ts, color="orange", alpha=0.18, lw=0,
                   label=f"link fault ({sc.fault.kind})")
    if r.fallback.any():
        ax.fill_between(t, 0, 1, where=r.fallback, step="post", transform=ax.get_xaxis_transform(),
                        color="red", alpha=0.15, lw=0, label="core in fallback")


def _output_panel(ax, sc, r, spec, t, i: int, view: slice) -> None:
    if sc.output_variance is not None:
        ax.plot(t, r.y_meas[:, i], color="0.65", lw=0.6, label="measured")
    ax.plot(t, r.y[:, i], color="C0", lw=1.3, label="output (true)")
    ax.step(t, r.y_sp[:, i], where="post", ls="--", color="k", lw=1.0, label="set point")
    ax.axhline(spec.y_min[i], color="C3", lw=0.8, ls=":", label="output range")
    ax.axhline(spec.y_max[i], color="C3", lw=0.8, ls=":")
    ys = np.concatenate([r.y[view, i], r.y_sp[view, i]])
    lo, hi = ys.min(), ys.max()
    pad = 0.1 * max(hi - lo, 1e-3 * (spec.y_max[i] - spec.y_min[i]))
    ax.set_ylim(lo - pad, hi + pad)  # the response fills the panel; the range lines show where it lies
    ax.set_ylabel(spec.outputs[i])
    ax.grid(alpha=0.3)


def _input_panel(ax, r, spec, t, j: int, view: slice) -> None:
    ax.step(t, r.u[:, j], where="post", color="C2", lw=1.1, label="input (zero-order hold)")
    ax.axhline(spec.u_min[j], color="C3", lw=0.8, ls=":", label="input bounds")
    ax.axhline(spec.u_max[j], color="C3", lw=0.8, ls=":")
    span = spec.u_max[j] - spec.u_min[j]
    ax.set_ylim(spec.u_min[j] - 0.05 * span, spec.u_max[j] + 0.05 * span)
    ax.set_ylabel(spec.inputs[j])
    ax.grid(alpha=0.3)
