"""Results of the shipped DDPG models: tables and the thesis-style figures of docs/ddpg.md.

Every run is the shipped ONNX file in the runtime's ``ControllerCore`` on ``sim_bridge``'s
``Plant`` through ``sim_bridge.closed_loop.run_closed_loop``: exactly what ``neuroctl eval`` does
(same reset from rest at y0 = 0, same limits, a fresh seeded plant per run).  Nothing here
touches torch or the trainer.

    .venv/bin/python bench/ddpg_results.py            # both models
    .venv/bin/python bench/ddpg_results.py --plant siso

writes bench/results/ddpg_results.json and docs/figures/ddpg_*.png, and prints markdown tables.

Metrics per run (one value per output): MSE over the run and OE = mean |y - y_sp| over the last
100 samples (``run_metrics``, on the measured output, as ``neuroctl eval`` reports them).  With
noise these mostly measure the noise itself, so the noise-free output (C x, recorded beside the
measurement; the controller never sees it) gives two more: ``oe_true`` = mean |C x - y_sp| and
``bias`` = |mean(C x - y_sp)| over the same samples, the offset once the noise averages out.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from neuroctl.runtime.controller import ControllerCore
from neuroctl.runtime.plant_spec import load_plant_spec
from neuroctl.sim_bridge.closed_loop import OE_TAIL, Trajectory, plot_trajectories, run_closed_loop, run_metrics
from neuroctl.sim_bridge.plant import Plant

ROOT = Path(__file__).resolve().parents[1]
FIG = ROOT / "docs" / "figures"
MODELS = {"siso": ROOT / "exported_models" / "siso_ddpg.onnx",
          "distillation": ROOT / "exported_models" / "distillation_ddpg.onnx"}


@dataclass
class Case:
    name: str
    setpoints: list            # constant set points, or one (steps, n_y) schedule per entry
    steps: int = 1000
    output_variance: float | None = None
    input_variance: float | None = None
    plot_steps: int | None = None   # draw only the first samples (the thesis shows 50 or 200)
    plot_only: list | None = None   # indices of the set points to draw (all in the table)
    figure: str | None = None
    title: str = ""


def schedule(levels: list, every: int, n_y: int) -> np.ndarray:
    """Piecewise-constant set points: each level held ``every`` samples."""
    return np.vstack([np.broadcast_to(np.asarray(v, float), (every, n_y)) for v in levels])


def siso_cases() -> list[Case]:
    goal = [0.5, 1, 2, 2.5, 3, 4, 5, 6, 7, 8, 9, 9.5]
    changes = schedule([2, 5, 8, 3, 6.5], 200, 1)
    return [
        Case("nominal", goal, figure="ddpg_siso_nominal.png", plot_steps=25, plot_only=[0, 3, 6, 9, 11],
             title="siso: learnt policy from rest (cf. thesis fig. 4.4)"),
        Case("output noise var 0.1", [1, 3, 5, 8], output_variance=0.1, plot_steps=50,
             figure="ddpg_siso_output_noise_0.1.png", title="siso: output noise variance 0.1 (cf. fig. 4.5)"),
        Case("output noise var 0.3", [1, 3, 5, 8], output_variance=0.3, plot_steps=50,
             figure="ddpg_siso_output_noise_0.3.png", title="siso: output noise variance 0.3 (cf. fig. 4.6)"),
        Case("input noise var 0.1", [1, 3, 5, 8], input_variance=0.1, plot_steps=50,
             figure="ddpg_siso_input_noise_0.1.png", title="siso: input noise variance 0.1 (cf. fig. 4.7)"),
        Case("output + input noise var 0.1", [1, 3, 5, 8], output_variance=0.1, input_variance=0.1),
        Case("set-point changes, output noise 0.1", [changes], steps=len(changes), output_variance=0.1,
             figure="ddpg_siso_changes_output_noise.png",
             title="siso: set-point changes, output noise variance 0.1 (cf. fig. 4.8)"),
        Case("set-point changes, output + input noise 0.1", [changes], steps=len(changes), output_variance=0.1,
             input_variance=0.1, figure="ddpg_siso_changes_both_noise.png",
             title="siso: set-point changes, output and input noise variance 0.1 (cf. fig. 4.9)"),
        Case("set points not trained on", [0.25, 1.7, 3.3, 4.6, 6.8, 8.4, 9.8], figure="ddpg_siso_unseen.png",
             plot_steps=50, title="siso: set points never seen in training (cf. fig. 4.10)"),
        Case("unseen set-point changes", [schedule([1.3, 4.7, 7.9, 2.2, 9.1], 200, 1)], steps=1000,
             figure="ddpg_siso_unseen_changes.png", title="siso: changes between unseen set points"),
    ]


def distillation_cases() -> list[Case]:
    goal = [[1, 1], [2.5, 2], [3, 3], [4, 4.5]]
    changes = schedule([[1, 1], [3, 3], [2.5, 2], [4, 4.5], [1.5, 1.5]], 600, 2)
    return [
        Case("nominal", goal, figure="ddpg_distillation_nominal.png", plot_steps=600,
             title="distillation: learnt policy from rest"),
        Case("output noise var 0.01", goal, output_variance=0.01, figure="ddpg_distillation_output_noise_0.01.png",
             plot_steps=600, title="distillation: output noise variance 0.01 (cf. thesis figs. 4.11, 4.12)"),
        Case("set points not trained on", [[1.2, 0.9], [1.7, 1.4], [3.3, 3.6], [4.2, 3.9]],
             figure="ddpg_distillation_unseen.png", plot_steps=600,
             title="distillation: set points never seen in training (training grid: 0.5 steps)"),
        Case("set-point changes", [changes], steps=len(changes), figure="ddpg_distillation_changes.png",
             title="distillation: set-point changes"),
        Case("set-point changes, output noise 0.01", [changes], steps=len(changes), output_variance=0.01),
    ]


def closed_loop_with_true_output(plant: Plant, core: ControllerCore, sched: np.ndarray):
    """``run_closed_loop`` (same loop, same order) that also records the noise-free output C x[k]."""
    y_true = np.empty((len(sched), plant.n_y))

    class Recorder:
        def reset(self, u0):
            self.k = 0
            core.reset(u0)

        def update(self, y, y_sp, t):
            y_true[self.k] = plant.x[0] @ plant.C.T  # the state behind the measurement y[k]
            self.k += 1
            return core.update(y, y_sp, t)

    return run_closed_loop(plant, Recorder(), sched), y_true


def run_case(core: ControllerCore, spec, case: Case, seed: int) -> tuple[list[dict], list[Trajectory]]:
    rows, trajs = [], []
    for sp in case.setpoints:
        plant = Plant(spec, seed=seed, output_variance=case.output_variance, input_variance=case.input_variance)
        sched = np.asarray(sp, float)
        if sched.ndim < 2:
            sched = np.broadcast_to(sched.reshape(-1), (case.steps, spec.n_y)).copy()
        traj, y_true = closed_loop_with_true_output(plant, core, sched)
        m = run_metrics(traj, spec.u_min, spec.u_max, spec.du_max)
        tail = y_true[-OE_TAIL:] - traj.y_sp[-OE_TAIL:]
        m["oe_true"] = np.abs(tail).mean(axis=0).tolist()
        m["bias"] = np.abs(tail.mean(axis=0)).tolist()
        if np.ndim(sp) >= 2 and np.asarray(sp).ndim == 2 and len(sp) > 1:
            m["setpoint"] = "schedule"
            # Per segment: OE over each segment's last 100 samples (settled before the next change).
            seg = []
            change = np.flatnonzero(np.any(np.diff(traj.y_sp, axis=0) != 0, axis=1)) + 1
            for a, b in zip(np.r_[0, change], np.r_[change, len(traj.y)]):
                e = traj.y[b - OE_TAIL:b] - traj.y_sp[b - OE_TAIL:b]
                et = y_true[b - OE_TAIL:b] - traj.y_sp[b - OE_TAIL:b]
                seg.append({"setpoint": traj.y_sp[a].tolist(), "oe": np.abs(e).mean(axis=0).tolist(),
                            "oe_true": np.abs(et).mean(axis=0).tolist(), "bias": np.abs(et.mean(axis=0)).tolist()})
            m["segments"] = seg
        rows.append(m)
        trajs.append(traj)
    return rows, trajs


def cut(t: Trajectory, n: int | None) -> Trajectory:
    return t if n is None else Trajectory(t.y[:n], t.u[:n], t.y_sp[:n], t.u_rest)


def fmt(v) -> str:
    return ",".join(f"{x:.3g}" for x in v)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--plant", choices=tuple(MODELS), nargs="*", default=list(MODELS))
    ap.add_argument("--seed", type=int, default=0, help="noise seed (as neuroctl eval --seed)")
    args = ap.parse_args()
    FIG.mkdir(parents=True, exist_ok=True)
    out_path = ROOT / "bench" / "results" / "ddpg_results.json"
    out_path.parent.mkdir(parents=True, exist_ok=True)
    results = json.loads(out_path.read_text()) if out_path.exists() else {}
    for name in args.plant:
        spec = load_plant_spec(name)
        core = ControllerCore.from_manifest(MODELS[name], spec)
        cases = siso_cases() if name == "siso" else distillation_cases()
        res = {"model": str(MODELS[name].relative_to(ROOT)), "seed": args.seed, "cases": []}
        print(f"\n### {name}: {MODELS[name].name}\n")
        print("| case | set point | MSE | OE | OE noise-free | bias | u range | violations |")
        print("|---|---|---|---|---|---|---|---|")
        for case in cases:
            rows, trajs = run_case(core, spec, case, args.seed)
            res["cases"].append({"name": case.name, "output_variance": case.output_variance,
                                 "input_variance": case.input_variance, "steps": case.steps, "runs": rows})
            for r in rows:
                sp = r["setpoint"] if isinstance(r["setpoint"], str) else fmt(r["setpoint"])
                urange = " ".join(f"[{a:.3g}, {b:.3g}]" for a, b in zip(r["u_min"], r["u_max"]))
                print(f"| {case.name} | {sp} | {fmt(r['mse'])} | {fmt(r['oe'])} | {fmt(r['oe_true'])} | "
                      f"{fmt(r['bias'])} | {urange} | {r['bound_violations']} |")
                for g in r.get("segments", []):
                    print(f"|  ↳ segment | {fmt(g['setpoint'])} | | {fmt(g['oe'])} | {fmt(g['oe_true'])} | "
                          f"{fmt(g['bias'])} | | |")
            if case.figure:
                labels = [("SP " + fmt(np.atleast_1d(sp))) if np.ndim(sp) < 2 else "schedule" for sp in case.setpoints]
                keep = case.plot_only if case.plot_only is not None else range(len(trajs))
                plot_trajectories([cut(trajs[i], case.plot_steps) for i in keep], [labels[i] for i in keep],
                                  str(FIG / case.figure),
                                  title=case.title, ts=spec.ts, output_names=list(spec.outputs),
                                  input_names=list(spec.inputs))
        goal = res["cases"][0]["runs"]
        res["goal"] = {"worst_oe": max(max(r["oe"]) for r in goal),
                       "inputs_in_bounds": all(r["bound_violations"] == 0 for r in goal)}
        print(f"\ngoal set points: worst OE {res['goal']['worst_oe']:.4g}, "
              f"no bound violations: {res['goal']['inputs_in_bounds']}")
        results[name] = res
    out_path.write_text(json.dumps(results, indent=1) + "\n")
    print(f"\nwrote {out_path.relative_to(ROOT)} and figures in {FIG.relative_to(ROOT)}/")


if __name__ == "__main__":
    main()
