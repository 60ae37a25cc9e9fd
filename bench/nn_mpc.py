"""Learned policy against the MPC teacher, per step, on plants of growing size.

Plants: the shipped ones, then seeded random stable MIMO plants of 2x2, 4x4 and 8x8 (state
space, 2n states with real poles in [0.3, 0.95], DC gain scaled to 1, inputs in [-10, 10]).  The
MPC is the teacher (OSQP, horizon 20, control horizon 10, input and rate bounds).  The policies
are untrained (timing only) and sized to the plant, exported to ONNX and run by ControllerCore:

    lstmsnn           the shipped architecture, windowed: its LSTM reruns 5 rows every sample
    lstmsnn_stateful  lstmsnn_inc exported stateful: one LSTM cell step per sample
    nn                the memory-less NN-only baseline

Each controller closes the loop on its own copy of the plant (same seed, same set point) and each
``update`` is timed on its own, controller after controller in rounds, so all see the same load.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

RANDOM_SIZES = (2, 4, 8)
SHIPPED = ("siso", "paper_machine", "distillation")


def random_stable_plant(n: int, seed: int = 0):
    """A seeded random stable n x n discrete plant as a PlantSpec (never tuned for)."""
    from neuroctl.runtime.plant_spec import parse_plant_spec

    rng = np.random.default_rng(seed * 1000 + n)
    nx = 2 * n
    q, _ = np.linalg.qr(rng.normal(size=(nx, nx)))
    a = q @ np.diag(rng.uniform(0.3, 0.95, nx)) @ q.T
    b = rng.normal(size=(nx, n))
    c = rng.normal(size=(n, nx))
    dc = c @ np.linalg.solve(np.eye(nx) - a, b)
    b /= np.linalg.norm(dc, 2)  # DC gain of norm 1: set points of a few units are reachable
    data = {
        "name": f"random_{n}x{n}_s{seed}", "ts": 1.0,
        "inputs": [f"u{i}" for i in range(n)], "outputs": [f"y{i}" for i in range(n)],
        "model": {"type": "state_space", "A": a.tolist(), "B": b.tolist(), "C": c.tolist()},
        "input_bounds": {"min": [-10.0] * n, "max": [10.0] * n, "rate": [2.0] * n},
        "output_range": {"min": [-100.0] * n, "max": [100.0] * n},
    }
    return parse_plant_spec(data, f"<random {n}x{n} plant, seed {seed}>")


def _reachable_setpoint(spec, seed: int) -> np.ndarray:
    """y_sp = G(1) u with u inside a third of the bounds: a set point the MPC can reach."""
    from neuroctl.sim_bridge.plant import Plant

    rng = np.random.default_rng(seed)
    u = 0.5 * (spec.u_min + spec.u_max) + rng.uniform(-1, 1, spec.n_u) * (spec.u_max - spec.u_min) / 6
    p = Plant(spec, output_variance=0.0, input_variance=0.0)
    p.reset()
    y = p.reset()[0]
    for _ in range(300):
        y = p.step(u)[0]
    return np.clip(y, spec.y_min, spec.y_max)


def export_untrained(arch: str, spec, folder: Path) -> Path:
    """An untrained policy of ``arch`` sized to ``spec`` (lstmsnn_stateful: the stateful export)."""
    import torch
    from neuroctl.runtime.features import FeatureSpec, windows_from_rows
    from neuroctl.trainer.export import ExportRecord, export_policy
    from neuroctl.trainer.imitation.train import ARCHS

    torch.set_num_threads(1)
    torch.manual_seed(0)
    name = "lstmsnn_inc" if arch == "lstmsnn_stateful" else arch
    mod = ARCHS[name]
    policy = mod.build(spec.n_u, spec.n_y, mod.WINDOW)
    with torch.no_grad():  # the combining layers start at zero; give the branches some weight
        for p in policy.parameters():
            if p.dim() == 2 and not p.abs().sum() > 0:
                p.normal_(0, 0.05)
    fs = FeatureSpec(mod.SIGNALS, mod.WINDOW, spec.n_u, spec.n_y, spec.ts)
    rec = ExportRecord(algorithm="bench", command="neuroctl bench", seed=0, duration_s=0.0, arch=name)
    common = dict(plant=spec, features=fs, action_kind=mod.ACTION_KIND, record=rec, normalisation="untrained")
    out = folder / f"{spec.name}_{arch}.onnx"
    if arch == "lstmsnn_stateful":
        from neuroctl.trainer.imitation.stateful import export_stateful

        rows = np.random.default_rng(0).normal(size=(200, fs.width))
        export_stateful(policy, out, windows=windows_from_rows(rows, fs.window), **common)
    else:
        export_policy(policy, out, **common)
    return out


def _timed_loop(spec, controller, sp: np.ndarray, steps: int) -> np.ndarray:
    from neuroctl.sim_bridge.plant import Plant

    plant = Plant(spec, seed=0, output_variance=0.0, input_variance=0.0)
    y = plant.reset()[0]
    controller.reset(plant.u_rest[0])
    clock = time.perf_counter_ns
    times = np.empty(steps)
    for k in range(steps):
        t0 = clock()
        u = controller.update(y, sp, float(k))
        times[k] = clock() - t0
        y = plant.step(u)[0]
    return times[min(10, steps // 2):]  # the first samples include cache warm-up


def measure(spec, steps: int, rounds: int, folder: Path, archs=("lstmsnn", "lstmsnn_stateful", "nn")) -> dict:
    from neuroctl.runtime.controller import ControllerCore
    from neuroctl.trainer.mpc import MPC

    sp = _reachable_setpoint(spec, 1)
    ctrls = {"mpc": MPC(spec).setup()}
    for arch in archs:
        ctrls[arch] = ControllerCore.from_manifest(export_untrained(arch, spec, folder))
    times: dict[str, list] = {k: [] for k in ctrls}
    for _ in range(rounds):
        for k, c in ctrls.items():
            times[k].append(_timed_loop(spec, c, sp, steps))
    med = {k: float(np.median(np.concatenate(v))) / 1e3 for k, v in times.items()}
    p99 = {k: float(np.percentile(np.concatenate(v), 99)) / 1e3 for k, v in times.items()}
    return {"plant": spec.name, "size": f"{spec.n_u}x{spec.n_y}", "median_us": med, "p99_us": p99,
            "ratio": {k: med[k] / med["mpc"] for k in archs}}


def run(quick: bool) -> dict:
    from neuroctl.runtime.plant_spec import load_plant_spec

    steps, rounds = (300, 2) if quick else (1000, 5)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        plants = [load_plant_spec(p) for p in (("paper_machine",) if quick else SHIPPED)]
        plants += [random_stable_plant(n) for n in RANDOM_SIZES]
        archs = ("lstmsnn_stateful",) if quick else ("lstmsnn", "lstmsnn_stateful", "nn")
        for spec in plants:
            rows.append(measure(spec, steps, rounds, Path(tmp), archs))
    by_size = {}
    for r in rows:  # the JSON's 1x1 is the paper machine, nxn (n > 1) the random plants
        if r["plant"] == "paper_machine" or r["plant"].startswith("random_"):
            by_size[r["size"]] = r["ratio"]["lstmsnn_stateful"]
    return {"rows": rows, "lstmsnn_over_mpc": by_size}
