"""Results of the shipped paper-machine imitation models: the tables and figures of docs/imitation.md.

Every run is a shipped ONNX model in the runtime's ``ControllerCore`` (or the MPC teacher), built by
``trainer.controllers.make_controller`` and run by ``sim_bridge.closed_loop.run_closed_loop`` on a
fresh seeded ``Plant``: exactly what ``neuroctl eval`` does.  Nothing here imports torch.

    .venv/bin/python bench/imitation_results.py               # print the tables
    .venv/bin/python bench/imitation_results.py --write-doc   # also refresh docs/imitation.md

writes bench/results/imitation_results.json and docs/figures/imitation_*.png.  With --write-doc
the blocks between ``<!-- BEGIN GENERATED: name -->`` and ``<!-- END GENERATED: name -->`` in
docs/imitation.md are replaced by the freshly computed tables; the prose around them is not.

Metrics (``run_metrics``): MSE = mean (y - y_sp)^2 over the run, start-up included; OE = mean
|y - y_sp| over the last 100 samples.  With output noise OE mostly measures the noise, so ``bias`` =
|mean(y - y_sp)| over the same samples is reported there as well.
"""

from __future__ import annotations

import argparse
import json
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from neuroctl.runtime.plant_spec import load_plant_spec
from neuroctl.sim_bridge.closed_loop import (
    OE_TAIL,
    Trajectory,
    run_closed_loop,
    run_metrics,
    setpoint_schedule,
)
from neuroctl.sim_bridge.plant import Plant
from neuroctl.trainer.controllers import make_controller

ROOT = Path(__file__).resolve().parents[1]
FIG = ROOT / "docs" / "figures"
DOC = ROOT / "docs" / "imitation.md"
OUT_JSON = ROOT / "bench" / "results" / "imitation_results.json"
PLANT = "paper_machine"
CONTROLLERS = {
    "MPC teacher": "mpc",
    "LSTMSNN": "exported_models/paper_machine_lstmsnn.onnx",
    "NN-only": "exported_models/paper_machine_nn.onnx",
    "LSTM-only": "exported_models/paper_machine_lstm.onnx",
}
MODELS = [k for k in CONTROLLERS if k != "MPC teacher"]
# [ADCHEM 2018] Table 1: (MSE, OE) per set point; None = "no convergence".
PUBLISHED = {
    "LSTMSNN": {2: (0.06, 0.01), 5: (0.078, 0.01), 10: (0.01, 0.01)},
    "NN-only": {2: (0.07, 0.23), 5: (0.53, 0.7), 10: (2.21, 1.3)},
    "LSTM-only": {2: (5.56, None), 5: (62.42, None), 10: (167.78, None)},
}
SETPOINTS = [2, 5, 10]
GAINS = [0.8, 1.2]
INITIAL = [-3.0, 0.0, 6.0]     # y0 of the initial-condition runs (6 lies outside the training range)
IC_SETPOINT = 2.0
NOISE_VAR = 1e-4               # the training data's output noise


@dataclass
class Case:
    key: str
    setpoint: object               # a number or a (steps, 1) schedule
    steps: int = 1000
    gain: float | None = None
    y0: float | None = None
    output_variance: float | None = None
    label: str = ""
    results: dict = field(default_factory=dict)      # controller -> metrics
    trajs: dict = field(default_factory=dict)        # controller -> Trajectory


def ramp(steps: int, start: int, stop: int, top: float) -> np.ndarray:
    """0 until ``start``, a straight ramp to ``top`` at ``stop``, then held."""
    t = np.arange(steps)
    return (np.clip((t - start) / (stop - start), 0.0, 1.0) * top)[:, None]


def cases() -> list[Case]:
    out = [Case(f"sp{sp}", sp, label=f"SP {sp}") for sp in SETPOINTS]
    out += [Case(f"sp{sp}_g{g}", sp, gain=g, label=f"SP {sp}, gain x{g}") for g in GAINS for sp in SETPOINTS]
    out += [Case(f"ic{y0:g}", IC_SETPOINT, steps=300, y0=y0, label=f"SP {IC_SETPOINT:g} from y0 = {y0:g}")
            for y0 in INITIAL]
    out += [Case("ramp3", ramp(200, 20, 90, 3.0), steps=200, label="ramp 0 -> 3 over samples 20-90 (200 samples)"),
            Case("ramp10", ramp(1000, 50, 550, 10.0), label="ramp 0 -> 10 over samples 50-550 (1000 samples)")]
    out += [Case("sp5_noise", 5, output_variance=NOISE_VAR, label=f"SP 5, output noise variance {NOISE_VAR:g}")]
    return out


def run_all(selected: dict[str, str]) -> list[Case]:
    spec = load_plant_spec(PLANT)
    all_cases = cases()
    for name, model in selected.items():
        ctrl = make_controller(str(ROOT / model) if model != "mpc" else model, spec)
        for c in all_cases:
            # A fresh plant per run, seed 0, as neuroctl eval: every controller sees the same noise.
            plant = Plant(spec, seed=0, gain_scale=c.gain, output_variance=c.output_variance)
            sched = setpoint_schedule(c.setpoint, c.steps, spec.n_y)
            traj = run_closed_loop(plant, ctrl, sched, y0=None if c.y0 is None else [c.y0])
            m = run_metrics(traj, spec.u_min, spec.u_max, spec.du_max)
            m["bias"] = np.abs(np.mean((traj.y - traj.y_sp)[-OE_TAIL:], axis=0)).tolist()
            c.results[name] = m
            c.trajs[name] = traj
    return all_cases


# -- tables -------------------------------------------------------------------------------------
def _f(v: float | None, digits: int = 4) -> str:
    if v is None:
        return "n/c"
    if v == 0:
        return "0"
    return f"{v:.{digits}g}" if abs(v) >= 1e-3 else f"{v:.1e}"


def _by_key(all_cases: list[Case]) -> dict[str, Case]:
    return {c.key: c for c in all_cases}


def table_published(cs: dict[str, Case]) -> str:
    head = "| model | " + " | ".join(f"SP {sp}: published MSE / OE | SP {sp}: ours MSE / OE" for sp in SETPOINTS) + " |"
    lines = [head, "|---|" + "---|---|" * len(SETPOINTS)]
    for name in ["LSTMSNN", "NN-only", "LSTM-only", "MPC teacher"]:
        cells = []
        for sp in SETPOINTS:
            pub = PUBLISHED.get(name, {}).get(sp)
            cells.append("—" if pub is None else f"{_f(pub[0])} / {'no convergence' if pub[1] is None else _f(pub[1])}")
            r = cs[f"sp{sp}"].results.get(name)
            cells.append("—" if r is None else f"{_f(r['mse'][0])} / {_f(r['oe'][0], 3)}")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def table_vs_mpc(cs: dict[str, Case], keys: list[str], with_violations: bool = True) -> str:
    """One row per run, per model: MSE, MSE relative to the MPC teacher's on the same run, OE."""
    names = [n for n in CONTROLLERS if n in cs[keys[0]].results]
    head = "| run | " + " | ".join(f"{n}: MSE / OE" for n in names) + " | " + \
        " | ".join(f"{n}: MSE vs MPC" for n in names if n != "MPC teacher") + \
        (" | bound violations (all) |" if with_violations else " |")
    lines = [head, "|---|" + "---|" * (len(names) + len(names) - 1 + (1 if with_violations else 0))]
    for k in keys:
        c = cs[k]
        mpc = c.results.get("MPC teacher")
        cells = [f"{_f(c.results[n]['mse'][0])} / {_f(c.results[n]['oe'][0], 3)}" for n in names]
        rel = [f"{100 * (c.results[n]['mse'][0] / mpc['mse'][0] - 1):+.2f} %" if mpc else "—"
               for n in names if n != "MPC teacher"]
        row = f"| {c.label} | " + " | ".join(cells) + " | " + " | ".join(rel)
        if with_violations:
            row += " | " + str(sum(c.results[n]["bound_violations"] for n in names))
        lines.append(row + " |")
    return "\n".join(lines)


def table_noise(cs: dict[str, Case]) -> str:
    c = cs["sp5_noise"]
    names = [n for n in CONTROLLERS if n in c.results]
    lines = ["| controller | MSE | OE (mostly the noise) | bias = abs(mean(y - y_sp)), last 100 | u range |",
             "|---|---|---|---|---|"]
    for n in names:
        r = c.results[n]
        lines.append(f"| {n} | {_f(r['mse'][0])} | {_f(r['oe'][0], 3)} | {_f(r['bias'][0], 2)} | "
                     f"[{r['u_min'][0]:.1f}, {r['u_max'][0]:.1f}] |")
    return "\n".join(lines)


def tables(all_cases: list[Case]) -> dict[str, str]:
    cs = _by_key(all_cases)
    return {
        "published": table_published(cs),
        "nominal": table_vs_mpc(cs, [f"sp{sp}" for sp in SETPOINTS]),
        "gain": table_vs_mpc(cs, [f"sp{sp}_g{g}" for g in GAINS for sp in SETPOINTS]),
        "initial": table_vs_mpc(cs, [f"ic{y0:g}" for y0 in INITIAL]),
        "ramp": table_vs_mpc(cs, ["ramp3", "ramp10"]),
        "noise": table_noise(cs),
    }


# -- figures ------------------------------------------------------------------------------------
STYLE = {"MPC teacher": dict(color="black", ls="--", lw=1.6, zorder=5),
         "LSTMSNN": dict(color="tab:orange", lw=2.4, alpha=0.9),
         "NN-only": dict(color="tab:green", lw=1.4),
         "LSTM-only": dict(color="tab:red", lw=1.4)}


def _plot(path: Path, series: list[tuple[Trajectory, str, dict]], title: str, n: int) -> None:
    """Output with set point (top) and input (bottom), like the thesis figures, legend outside."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_y, ax_u) = plt.subplots(2, 1, figsize=(9, 5.2), sharex=True)
    drawn_sp = set()
    for traj, label, style in series:
        t = np.arange(min(n, len(traj.y)))
        sp_key = traj.y_sp[:n, 0].tobytes()
        if sp_key not in drawn_sp:  # each distinct set-point trajectory once, grey
            ax_y.plot(t, traj.y_sp[:n, 0], color="0.6", lw=3, alpha=0.5,
                      label="set point" if not drawn_sp else None, zorder=0)
            drawn_sp.add(sp_key)
        ax_y.plot(t, traj.y[:n, 0], label=label, **style)
        ax_u.step(t, traj.u[:n, 0], where="post", **style)
    ax_y.set_ylabel("moisture y")
    ax_u.set_ylabel("steam flow u")
    ax_u.set_xlabel("sample k (Ts = 1 s)")
    for ax in (ax_y, ax_u):
        ax.grid(alpha=0.3)
    ax_y.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def figures(all_cases: list[Case]) -> list[Path]:
    cs = _by_key(all_cases)
    FIG.mkdir(parents=True, exist_ok=True)
    made = []

    def draw(name: str, c: Case, title: str, n: int) -> None:
        # The teacher last, dashed on top: where the LSTMSNN follows it, the two lines coincide.
        order = [k for k in ("LSTM-only", "NN-only", "LSTMSNN", "MPC teacher") if k in c.trajs]
        _plot(FIG / name, [(c.trajs[k], k, STYLE[k]) for k in order], title, n)
        made.append(FIG / name)

    for sp, fig in ((5, "3.8"), (10, "3.9")):
        extra = ", outside the training range [-3, 3]"
        draw(f"imitation_sp{sp}.png", cs[f"sp{sp}"], f"paper_machine, set point {sp}{extra} (cf. thesis fig. {fig})",
             120)
    for g in GAINS:
        draw(f"imitation_gain{g}.png", cs[f"sp5_g{g}"], f"set point 5, plant gain x{g} (the controllers are not told)",
             200)
    draw("imitation_ramp3.png", cs["ramp3"], "ramp target 0 -> 3 (cf. thesis figs. 3.11-3.12)", 200)
    draw("imitation_ramp10.png", cs["ramp10"], "ramp target 0 -> 10: leaves the training range at 3", 1000)
    if "LSTMSNN" in cs["ic0"].trajs:
        colours = ["tab:blue", "tab:orange", "tab:green"]
        series = []
        for y0, col in zip(INITIAL, colours):
            c = cs[f"ic{y0:g}"]
            series.append((c.trajs["LSTMSNN"], f"LSTMSNN, y0 = {y0:g}", dict(color=col, lw=2.4, alpha=0.85)))
            if "MPC teacher" in c.trajs:
                series.append((c.trajs["MPC teacher"], f"MPC, y0 = {y0:g}", dict(color="black", ls="--", lw=1.2)))
        _plot(FIG / "imitation_initial_conditions.png", series,
              f"LSTMSNN from three initial conditions, SP {IC_SETPOINT:g} (cf. thesis fig. 3.10)", 70)
        made.append(FIG / "imitation_initial_conditions.png")
    return made


# -- document -----------------------------------------------------------------------------------
def write_doc(blocks: dict[str, str]) -> list[str]:
    text = DOC.read_text()
    missing = []
    for name, body in blocks.items():
        pat = re.compile(rf"(<!-- BEGIN GENERATED: {name} -->\n).*?(<!-- END GENERATED: {name} -->)", re.S)
        if not pat.search(text):
            missing.append(name)
            continue
        text = pat.sub(lambda m, body=body: m.group(1) + body + "\n" + m.group(2), text)
    DOC.write_text(text)
    return missing


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--write-doc", action="store_true", help="replace the generated blocks in docs/imitation.md")
    ap.add_argument("--no-figures", action="store_true")
    args = ap.parse_args()
    selected = {n: m for n, m in CONTROLLERS.items() if m == "mpc" or (ROOT / m).exists()}
    all_cases = run_all(selected)
    blocks = tables(all_cases)
    for name, body in blocks.items():
        print(f"\n### {name}\n\n{body}")
    OUT_JSON.parent.mkdir(parents=True, exist_ok=True)
    OUT_JSON.write_text(json.dumps({
        "plant": PLANT, "controllers": selected,
        "runs": [{"key": c.key, "label": c.label, "steps": c.steps, "gain_scale": c.gain, "y0": c.y0,
                  "output_variance": c.output_variance, "results": c.results} for c in all_cases],
    }, indent=1) + "\n")
    print(f"\nwrote {OUT_JSON.relative_to(ROOT)}")
    if not args.no_figures:
        for p in figures(all_cases):
            print(f"wrote {p.relative_to(ROOT)}")
    if args.write_doc:
        missing = write_doc(blocks)
        print(f"updated {DOC.relative_to(ROOT)}" + (f" (no markers for {missing})" if missing else ""))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
