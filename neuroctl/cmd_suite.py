"""neuroctl suite run: train and evaluate an algorithm on every plant of a suite, locally or on Ray."""

from __future__ import annotations

import argparse

HELP = "train and evaluate lstmsnn or ddpg on every plant of a suite (process pool or Ray); resumable"
DESCRIPTION = """\
Run one algorithm on every plant of a suite file (written by 'neuroctl plants generate'), each
plant one independent, seeded job:

  lstmsnn  three MPC-teacher data sets (jump, sine, sine_and_jump; --samples each), the LSTMSNN
           trained on them and exported to ONNX
  ddpg     DDPG with settings derived from the plant (no preset: see 'neuroctl train ddpg')

Each exported model then runs in the runtime's ControllerCore against the MPC teacher from rest
at every set point of the suite.  Goals: OE <= 0.002 x output span (both), MSE <= 1.05 x the
MPC's (lstmsnn).  Under OUT/ALGO/: PLANT.result.json per plant (a finished plant is skipped when
the suite is run again with the same seed and budget), results.json, results.md (the table) and
plots/PLANT.png.  The same seeds give the same table whichever executor runs the jobs.

executors:
  --workers N          N local processes (default 1: in this process)
  --ray local          start a local Ray instance with N CPUs (for tests), shut it down after
  --ray ADDRESS        join a running Ray cluster ('auto', or HOST:PORT); needs neuroctl[cluster]

examples:
  neuroctl suite run suites/generality/suite.yaml --algo lstmsnn --workers 2 --out out/suite
  neuroctl suite run suites/generality/suite.yaml --algo ddpg --plants fopdt_11_00 sopdt_11_01 --out out/suite
  neuroctl suite run suites/generality/suite.yaml --algo ddpg --ray auto --out out/suite
  neuroctl suite run suites/heldout/suite.yaml --algo lstmsnn --samples 3000 --epochs 2 --ray local --out out/tiny
"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("action", choices=("run",), help="run: train and evaluate every plant")
    p.add_argument("suite", metavar="SUITE.yaml", help="suite file")
    p.add_argument("--algo", required=True, choices=("lstmsnn", "ddpg"))
    p.add_argument("--out", default="out/suite", metavar="DIR", help="results folder (default out/suite)")
    p.add_argument("--workers", type=int, default=1, help="parallel jobs (default 1)")
    p.add_argument("--ray", metavar="ADDRESS", default=None, help="run the jobs on Ray: 'local', 'auto' or HOST:PORT")
    p.add_argument("--seed", type=int, default=0, help="seed of every job (default 0)")
    p.add_argument("--plants", nargs="+", metavar="NAME", help="only these plants of the suite")
    p.add_argument("--samples", type=int, default=30_000, help="lstmsnn: samples per data set (default 30000)")
    p.add_argument("--epochs", type=int, default=None, help="lstmsnn: most epochs (default 20)")
    p.add_argument("--steps", type=int, default=None, help="ddpg: environment steps (default: the derived stop rule)")
    p.add_argument("--eval-steps", type=int, default=None,
                   help="samples per evaluation run (default max(1000, 3 x open-loop settling time))")


def main(args: argparse.Namespace) -> int:
    from neuroctl.runtime.yamlconf import UserError

    for flag in ("workers", "samples", "epochs", "steps", "eval_steps"):
        v = getattr(args, flag)
        if v is not None and v < 1:
            raise UserError(f"--{flag.replace('_', '-')} must be >= 1, got {v}")
    from tqdm import tqdm

    from neuroctl.trainer.suite import Budget, load_suite, plan, run_suite, write_report

    suite = load_suite(args.suite)
    budget = Budget(samples=args.samples, epochs=args.epochs, ddpg_steps=args.steps, eval_steps=args.eval_steps)
    jobs = plan(suite, args.algo, args.out, args.seed, budget, args.plants)
    todo = [j for j in jobs if not (j.result_path.exists() and j.key() in j.result_path.read_text())]
    print(f"suite {suite.name}: {len(jobs)} plants, {len(jobs) - len(todo)} already done, "
          f"{args.algo} on {'Ray ' + args.ray if args.ray else f'{args.workers} worker(s)'}")
    bar = tqdm(total=len(jobs), initial=len(jobs) - len(todo), unit="plant", desc=f"{args.algo} {suite.name}",
               dynamic_ncols=True)

    def done(res: dict) -> None:
        s = res["summary"]
        bar.update(1)
        bar.write(f"{res['plant']}: {'pass' if s['passed'] else 'FAIL'}  worst OE/span {s['worst_oe_over_span']:.2e}"
                  f"  MSE/MPC {s['worst_mse_ratio']:.4f}  ({res['cost']['train_wall_s']} s)")

    finished = {r["plant"]: r for r in run_suite(todo, workers=args.workers, ray_address=args.ray, on_done=done)}
    bar.close()
    from neuroctl.trainer.suite import run_job

    results = [finished.get(j.plant.name) or run_job(j) for j in jobs]   # run_job reuses the finished file
    paths = write_report(results, args.out, args.algo, suite)
    passed = sum(r["summary"]["passed"] for r in results)
    print(f"{passed} of {len(results)} plants passed; wrote {paths['json']}, {paths['md']}, "
          f"{paths['md'].parent / 'plots'}/")
    return 0
