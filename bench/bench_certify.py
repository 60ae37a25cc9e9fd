"""neuroctl certify with 1 and N workers, side by side: wall times, their ratio, identical results.

The machine is shared, so the runs alternate (1, N, 1, N, ...); beside each are its CPU seconds
and the cores the rest of the machine used meanwhile (Linux), and the figure to read is the ratio
within a pair where the rest was idle: on a machine whose scheduler shares the CPU by session
(autogroup), N workers get no more of it than one while another session is busy.  Each run is
the real command line (`neuroctl certify ... --json`) on a copy of the model, so the shipped
certificate is untouched.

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


def busy_cores_s() -> float | None:
    """CPU seconds the whole machine has been busy (Linux /proc/stat), or None elsewhere."""
    try:
        fields = [int(v) for v in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
    except (OSError, ValueError):
        return None
    user, nice, system, _idle, _iowait, irq, softirq, steal = (fields + [0] * 8)[:8]
    return (user + nice + system + irq + softirq + steal) / os.sysconf("SC_CLK_TCK")


def run(model: Path, plant: str, workers: int) -> tuple[float, dict, float, float | None]:
    """Wall time, the JSON, this run's CPU seconds (every process of it) and the cores the rest
    of the machine used meanwhile (what the load average cannot tell: it counts this run too)."""
    before, busy0, t0 = os.times(), busy_cores_s(), time.perf_counter()
    out = subprocess.run([sys.executable, "-m", "neuroctl", "certify", "--plant", plant, "--model", str(model),
                          "--workers", str(workers), "--json"], capture_output=True, text=True, cwd=ROOT)
    wall, busy1, after = time.perf_counter() - t0, busy_cores_s(), os.times()
    if out.returncode > 1:
        sys.exit(out.stderr)
    cpu = after.children_user + after.children_system - before.children_user - before.children_system
    others = None if busy0 is None or busy1 is None else max(0.0, (busy1 - busy0 - cpu) / wall)
    return wall, json.loads(out.stdout), cpu, others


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
                wall, rep, cpu, others = run(model, args.plant, workers)
                if base is None:
                    base = rep["scenarios"]
                same = rep["scenarios"] == base
                row.append(wall)
                busy = "" if others is None else f", other processes used {others:.2f} cores meanwhile"
                print(f"pair {pair + 1}  workers {workers}: {wall:6.1f} s (engine {rep['wall_s']:.1f} s, "
                      f"CPU {cpu:.1f} s)  {rep['summary']['scenarios']} scenarios, passed {rep['passed']}, "
                      f"same per-scenario results {same}, load average before {load:.2f}{busy}", flush=True)
            print(f"pair {pair + 1}  ratio 1 / {args.workers} workers: {row[0] / row[1]:.2f}", flush=True)


if __name__ == "__main__":
    main()
