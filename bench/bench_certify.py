"""neuroctl certify with 1 and N workers, side by side: wall times, their ratio, identical results.

The machine is shared, so the runs alternate (1, N, 1, N, ...) and the load average is printed
beside each; the figure to read is the ratio within a pair.  Each run is the real command line
(`neuroctl certify ... --json`) on a copy of the model, so the shipped certificate is untouched.

    .venv/bin/python bench/bench_certify.py                                  # siso_ddpg, 1 vs 2, two pairs
    .venv/bin/python bench/bench_certify.py --model exported_models/paper_machine_lstmsnn.onnx \\
        --plant paper_machine --pairs 1 --workers 2
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).parents[1]


def run(model: Path, plant: str, workers: int) -> tuple[float, dict]:
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-m", "neuroctl", "certify", "--plant", plant, "--model", str(model),
                          "--workers", str(workers), "--json"], capture_output=True, text=True, cwd=ROOT)
    wall = time.perf_counter() - t0
    if out.returncode > 1:
        sys.exit(out.stderr)
    return wall, json.loads(out.stdout)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--model", default=str(ROOT / "exported_models" / "siso_ddpg.onnx"))
    p.add_argument("--plant", default="siso")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--pairs", type=int, default=2)
    args = p.parse_args()
    src = Path(args.model)
    with tempfile.TemporaryDirectory() as tmp:
        model = Path(tmp) / src.name
        shutil.copy(src, model)
        shutil.copy(src.with_name(src.stem + ".manifest.json"), Path(tmp))
        base = None
        for pair in range(args.pairs):
            row = []
            for workers in (1, args.workers):
                load = os.getloadavg()[0]
                wall, rep = run(model, args.plant, workers)
                if base is None:
                    base = rep["scenarios"]
                same = rep["scenarios"] == base
                row.append(wall)
                print(f"pair {pair + 1}  workers {workers}: {wall:6.1f} s (engine {rep['wall_s']:.1f} s)  "
                      f"{rep['summary']['scenarios']} scenarios, passed {rep['passed']}, same per-scenario "
                      f"results {same}, load average before {load:.2f}", flush=True)
            print(f"pair {pair + 1}  ratio 1 / {args.workers} workers: {row[0] / row[1]:.2f}", flush=True)


if __name__ == "__main__":
    main()
