"""Per-step cost of ControllerCore.update against a bare onnxruntime call on the same model.

    .venv/bin/python bench/bench_controller_step.py                 # builds two test models with torch
    .venv/bin/python bench/bench_controller_step.py --model exported_models/siso_ddpg.onnx

"bare" is ``session.run([out], {in: x})`` on a preallocated window: the least any runtime could do.
"core" is one full ``update(y, y_sp, t)``: input checks, history push, the same session call,
action kind, limits, counters, a fresh output array.  The two are measured in alternating blocks
in one process, so machine load (shared cores) inflates both alike; the ratio is the figure to
watch.  Medians and 99th percentiles in microseconds.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))



def build_models(folder: Path) -> list[Path]:
    """A tiny affine policy and an LSTMSNN-sized one (2-layer LSTM 20/50 + MLP 20/40), made with torch."""
    import torch
    from neuroctl.runtime.features import FeatureSpec
    from neuroctl.runtime.plant_spec import load_plant_spec
    from neuroctl.trainer.export import ExportRecord, export_policy

    torch.set_num_threads(1)
    torch.manual_seed(0)

    class Affine(torch.nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.lin = torch.nn.Linear(3, 1)

        def forward(self, x):
            return self.lin(x[:, -1, :])

    class LstmSnn(torch.nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.l1 = torch.nn.LSTM(3, 20, batch_first=True)
            self.l2 = torch.nn.LSTM(20, 50, batch_first=True)
            self.nn = torch.nn.Sequential(torch.nn.Linear(3, 20), torch.nn.ReLU(), torch.nn.Linear(20, 40),
                                          torch.nn.ReLU())
            self.head = torch.nn.Linear(50 + 40, 1)

        def forward(self, x):
            h, _ = self.l1(x)
            h, _ = self.l2(h)
            return self.head(torch.cat([h[:, -1], self.nn(x[:, -1])], dim=1))

    plant = load_plant_spec("siso")
    fs = FeatureSpec(("u_prev", "y", "y_sp"), 5, 1, 1, plant.ts)
    rec = ExportRecord(algorithm="bench", command="bench_controller_step.py", seed=0, duration_s=0.0)
    paths = []
    for name, net in (("affine", Affine()), ("lstmsnn", LstmSnn())):
        out = folder / f"bench_{name}.onnx"
        export_policy(net, out, plant=plant, features=fs, action_kind="absolute", record=rec, normalisation="none")
        paths.append(out)
    return paths


def bench(model: Path, steps: int) -> dict:
    """``neuroctl bench``'s step measurement (bench/step.py), as (median, p99) pairs in microseconds."""
    from neuroctl.bench.step import measure

    res = measure(model, steps)
    stats = {k: (res[k]["median_us"], res[k]["p99_us"]) for k in ("bare", "core")}
    return {"model": model.name, **stats, "ratio": res["ratio"], "overhead_us": stats["core"][0] - stats["bare"][0]}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--model", type=Path, action="append", help="an exported .onnx (default: build two test models)")
    p.add_argument("--steps", type=int, default=20000)
    args = p.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        models = args.model or build_models(Path(tmp))
        print(f"{'model':<22}{'bare ort median/p99 us':>24}{'core.update median/p99 us':>28}{'ratio':>8}"
              f"{'overhead us':>13}")
        for mp in models:
            r = bench(mp, args.steps)
            print(f"{r['model']:<22}{r['bare'][0]:>14.1f} / {r['bare'][1]:<7.1f}{r['core'][0]:>17.1f} / "
                  f"{r['core'][1]:<8.1f}{r['ratio']:>8.2f}{r['overhead_us']:>13.1f}")
    print("(one intra-op thread; times inflated by whatever else shares the CPU; compare the ratio)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
