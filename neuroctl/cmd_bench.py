"""neuroctl bench: every performance figure beside its floor, measured in one run."""

from __future__ import annotations

import argparse

HELP = "benchmarks: core step vs onnxruntime, policy vs MPC, SIL vs bare transport, 1 kHz loop, data generation"
DESCRIPTION = """\
Measure each thing and its floor side by side in one run and report the ratio (the machine may be
shared and noisy: absolute microseconds move with the load, ratios much less; the load average is
printed beside every figure):

  step      ControllerCore.update against a bare onnxruntime session.run of the same model
            (median and p99; goal <= 1.3)
  nn_mpc    the LSTMSNN policy's step against the MPC teacher's (OSQP, horizon 20/10, input
            bounds) on the paper machine and seeded random stable MIMO plants 2x2, 4x4, 8x8
            (untrained policies sized to the plant; goal <= 0.5 on 1x1, <= 0.05 on 8x8)
  sil       lockstep software-in-the-loop over Zenoh (two processes) and CAN (virtual bus)
            against a bare round trip of the same payload (goal >= 0.8)
  realtime  the periodic loop at 1 kHz (time_scale 0.001) against the plant bridge: deadline
            misses, jitter p50/p99/max (goal: 0 misses, p99 <= 250 us on an idle machine); run
            as a normal process, then again with SCHED_FIFO where the OS permits it
  datagen   neuroctl mpc-data against the bare OSQP loop over the same QPs (goal <= 1.5)
  training  wall time to the goal of the shipped trainings, read from their logs

--quick runs every section small (under a minute); the full run takes a few minutes.

examples:
  neuroctl bench --quick
  neuroctl bench --json > bench.json
  neuroctl bench --plot docs/figures
  neuroctl bench --only step --only nn_mpc

--json prints {"step_vs_ort", "nn_vs_mpc": {"1x1", "2x2", "4x4", "8x8"}, "sil_vs_raw": {"zenoh",
"can"}, "realtime_1khz": {"misses", "p99_jitter_us", ..., "sched_fifo": {...}}, "datagen_vs_osqp",
"training", "raw": {every section's figures}, "load_average", "quick", "host"}; without it a table.  Progress goes to
stderr.  Run it under 'nice' on a machine others use.
"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    from neuroctl.bench.suite import SECTIONS

    p.add_argument("--quick", action="store_true", help="small runs of every section (under a minute)")
    p.add_argument("--json", action="store_true", help="print the figures as JSON")
    p.add_argument("--plot", metavar="DIR", default=None, help="write the scaling plot (bench_scaling.png) here")
    p.add_argument("--only", action="append", choices=SECTIONS, default=None, metavar="SECTION",
                   help=f"run only this section (repeatable): {', '.join(SECTIONS)}")


def main(args: argparse.Namespace) -> int:
    import json
    import sys
    from pathlib import Path

    from neuroctl.bench.suite import SECTIONS, plot, run_all, table

    res = run_all(args.quick, tuple(args.only or SECTIONS), progress=lambda m: print(m, file=sys.stderr, flush=True))
    if args.plot:
        for path in plot(res, Path(args.plot)):
            print(f"wrote {path}", file=sys.stderr)
    if args.json:
        print(json.dumps(res, default=float))
    else:
        print(table(res))
    return 0
