"""What each change to the paper's LSTMSNN buys: train the variants, run them like ``neuroctl eval``.

Variants, each trained on the same three data sets with the same seed and epoch budget as the
shipped model (``Hyperparameters.for_arch("lstmsnn")``), exported through ``trainer.export`` to a
temporary folder and run in the runtime's ``ControllerCore``:

  paper      the published structure: LSTM over the raw [u_prev, y, y_sp] window + NN (20, 40,
             ReLU) on the raw present [y, y_sp], concatenated, one linear layer -> u[k]
             (absolute action), inputs/outputs standardised, plain MSE
  +incr      ours without the linear path and without loss weighting: shift-invariant features,
             bias-free branches, du[k] (increment action)
  +linear    ... plus the ridge-initialised linear path (still plain MSE)
  shipped    ... plus the loss weighting 1 + (du / rms du)^2 (exported_models/paper_machine_lstmsnn)
  linear     the shipped model's linear path alone, after its weighted ridge fit (no gradient training)
  linear-mse the linear path alone, ridge fit with plain MSE: the noise attenuation by itself

    .venv/bin/python bench/imitation_ablation.py [--data data/pm_jump.npz ...] [--write-doc]

The data default to those of exported_models/reproduce_imitation.sh.  Prints a markdown table;
--write-doc puts it into docs/imitation.md between the ``ablation`` markers, and the raw numbers
go to bench/results/imitation_ablation.json.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch
from neuroctl.runtime.features import FeatureSpec
from neuroctl.runtime.plant_spec import load_plant_spec
from neuroctl.sim_bridge.closed_loop import run_closed_loop, run_metrics, setpoint_schedule
from neuroctl.sim_bridge.plant import Plant
from neuroctl.trainer.export import ExportRecord, export_policy
from neuroctl.trainer.imitation import lstmsnn
from neuroctl.trainer.imitation.train import Hyperparameters, fit, load_runs, sample_weights, split
from torch import nn

ROOT = Path(__file__).resolve().parents[1]
DATA = [str(ROOT / "data" / f"pm_{p}.npz") for p in ("jump", "sine", "sine_and_jump")]
OUT_JSON = ROOT / "bench" / "results" / "imitation_ablation.json"
RUNS = [(sp, g) for g in (1.0, 0.8, 1.2) for sp in (2, 5, 10)]


class PaperLSTMSNN(nn.Module):
    """The published LSTMSNN as we read it: absolute levels in, absolute u out."""

    def __init__(self) -> None:
        super().__init__()
        for name in ("x_mean", "x_std", "a_mean", "a_std"):
            self.register_buffer(name, torch.zeros(3) if name.startswith("x") else torch.zeros(1))
        self.lstm1 = nn.LSTM(3, 20, batch_first=True)
        self.lstm2 = nn.LSTM(20, 50, batch_first=True)
        self.nn = nn.Sequential(nn.Linear(2, 20), nn.ReLU(), nn.Linear(20, 40), nn.ReLU())
        self.combine = nn.Linear(50 + 40, 1)

    def fit_normalisation(self, windows: np.ndarray, actions: np.ndarray) -> None:
        x = windows.reshape(-1, 3)
        self.x_mean.copy_(torch.as_tensor(x.mean(0)))
        self.x_std.copy_(torch.as_tensor(x.std(0) + 1e-6))
        self.a_mean.copy_(torch.as_tensor(actions.mean(0)))
        self.a_std.copy_(torch.as_tensor(actions.std(0) + 1e-6))

    def normalised_action(self, a: torch.Tensor) -> torch.Tensor:
        return (a - self.a_mean) / self.a_std

    def forward_normalised(self, x: torch.Tensor) -> torch.Tensor:
        z = (x - self.x_mean) / self.x_std
        h, _ = self.lstm1(z)
        h, _ = self.lstm2(h)
        return self.combine(torch.cat([h[:, -1, :], self.nn(z[:, -1, 1:3])], dim=-1))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.forward_normalised(x) * self.a_std + self.a_mean

    def describe_normalisation(self) -> str:
        return "standardised inputs and output (ablation variant)"


def train_variant(name: str, data: list[str], out_dir: Path) -> tuple[Path, float]:
    torch.set_num_threads(1)
    torch.manual_seed(0)
    spec = load_plant_spec("paper_machine")
    hp = Hyperparameters.for_arch("lstmsnn", window=5)
    if name == "paper":
        policy, kind, hp = PaperLSTMSNN(), "absolute", replace(hp, sample_weighting="none")
    else:
        policy, kind = lstmsnn.build(1, 1, hp.window), "increment"
        if name in ("+incr", "+linear", "linear-mse"):
            hp = replace(hp, sample_weighting="none")
        if name == "+incr":
            hp = replace(hp, linear_path_lr_scale=0.0)   # the linear path stays at zero
        if name in ("linear", "linear-mse"):
            hp = replace(hp, epochs=0)
    features = FeatureSpec(signals=("u_prev", "y", "y_sp"), window=hp.window, n_u=1, n_y=1)
    t0 = time.perf_counter()
    runs = load_runs(data, spec, hp.window, hp.val_fraction)
    x_t, a_t, x_v, a_v = split(runs, features, kind, hp.val_fraction)
    policy.fit_normalisation(x_t, a_t)
    rms = np.sqrt(np.mean(a_t**2, axis=0)) + 1e-9
    w_t, w_v = sample_weights(a_t, hp.sample_weighting, rms), sample_weights(a_v, hp.sample_weighting, rms)
    if hasattr(policy, "init_linear_path") and name != "+incr":
        policy.init_linear_path(x_t, a_t, w_t)
    fit(policy, x_t, a_t, x_v, a_v, hp, torch.device("cpu"), w_t, w_v, desc=name)
    seconds = time.perf_counter() - t0
    out = out_dir / f"ablation_{name.strip('+').replace('-', '_')}.onnx"
    export_policy(policy.to("cpu"), out, plant=spec, features=features, action_kind=kind,
                  record=ExportRecord(algorithm="imitation", command=f"bench/imitation_ablation.py {name}", seed=0,
                                      duration_s=seconds, arch=f"lstmsnn-{name}"),
                  normalisation=policy.describe_normalisation())
    return out, seconds


def evaluate(model: str) -> list[dict]:
    from neuroctl.trainer.controllers import make_controller

    spec = load_plant_spec("paper_machine")
    ctrl = make_controller(model, spec)
    res = []
    for sp, g in RUNS:
        traj = run_closed_loop(Plant(spec, seed=0, gain_scale=g), ctrl, setpoint_schedule(sp, 1000, 1))
        m = run_metrics(traj, spec.u_min, spec.u_max, spec.du_max)
        res.append({"setpoint": sp, "gain": g, "mse": m["mse"][0], "oe": m["oe"][0]})
    return res


def table(results: dict[str, list[dict]], seconds: dict[str, float]) -> str:
    mpc = results["MPC teacher"]
    head = ["| variant | training s |"] + [f" SP {sp}{'' if g == 1 else f', g {g}'}: MSE vs MPC / OE |"
                                          for sp, g in RUNS]
    lines = ["".join(head), "|---|---|" + "---|" * len(RUNS)]
    for name, res in results.items():
        if name == "MPC teacher":
            continue
        cells = [f"{100 * (r['mse'] / m['mse'] - 1):+.1f} % / {r['oe']:.2g}" for r, m in zip(res, mpc)]
        lines.append(f"| {name} | {seconds.get(name, float('nan')):.0f} | " + " | ".join(cells) + " |")
    lines.append("| MPC teacher (MSE) | — | " + " | ".join(f"{m['mse']:.4g}" for m in mpc) + " |")
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", nargs="+", default=DATA)
    ap.add_argument("--write-doc", action="store_true")
    args = ap.parse_args()
    results: dict[str, list[dict]] = {"MPC teacher": evaluate("mpc")}
    seconds: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name in ("paper", "+incr", "+linear", "linear", "linear-mse"):
            path, seconds[name] = train_variant(name, args.data, Path(tmp))
            results[name] = evaluate(str(path))
    shipped = ROOT / "exported_models" / "paper_machine_lstmsnn.onnx"
    results["shipped"] = evaluate(str(shipped))
    seconds["shipped"] = json.loads(shipped.with_name("paper_machine_lstmsnn.manifest.json").read_text())[
        "training"]["duration_s"]
    order = ["paper", "+incr", "+linear", "shipped", "linear", "linear-mse", "MPC teacher"]
    results = {k: results[k] for k in order}
    body = table(results, seconds)
    print(body)
    OUT_JSON.parent.mkdir(parents=True, exist_ok=True)
    OUT_JSON.write_text(json.dumps({"runs": RUNS, "results": results, "training_s": seconds}, indent=1) + "\n")
    if args.write_doc:
        import sys

        sys.path.insert(0, str(Path(__file__).parent))
        from imitation_results import write_doc

        missing = write_doc({"ablation": body})
        print("updated docs/imitation.md" + (f" (no markers for {missing})" if missing else ""))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
