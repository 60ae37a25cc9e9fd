"""neuroctl mpc-data: closed-loop data sets of the MPC teacher, for imitation learning."""

from __future__ import annotations

import argparse

HELP = "record the MPC teacher in closed loop along a set-point profile (training data for imitation)"
DESCRIPTION = """\
Run the offset-free linear MPC teacher (trainer/mpc.py; formulation and settings in
docs/plants.md) in closed loop on the simulated plant for --samples steps, along a random
set-point sequence, and save what it did as an .npz data set:

  u       (N, n_u)  input chosen at each sample
  y       (N, n_y)  measured output at each sample (with the output noise below)
  y_sp    (N, n_y)  set point at each sample
  u_init  (n_u,)    input the plant rested on before the first sample
  meta    JSON      plant, MPC settings, profile, seed, noise, samples, neuroctl version

Set-point profiles (trainer/setpoints.py):
  jump           random levels held long enough to settle; on paper_machine the published
                 training range, |level| in [0.2, 3]; on other plants their output range
  sine           sine segments, periods 10 to 1000 samples, joined without jumps
  sine_and_jump  a jump sequence with a smaller sine on top

Levels of a jump on a plant with several outputs (--levels):
  diagonal       output 0 drawn from its range, the others within 10 % of the range of it
                 (default; the distillation column's reachable set points lie there)
  reachable      a third of the levels are steady outputs K u of inputs drawn inside 85 % of
                 the input box instead: the strong direction of an ill-conditioned plant,
                 whichever it is (docs/own-plant.md); the DAgger rollouts of a training on
                 such data draw their set points the same way

Output noise: by default a small Gaussian measurement noise of variance 1e-4 (sigma 0.01) is
added, as in the source work; --output-noise 0 records a noise-free run.  The same --seed gives
bit-identical arrays (set points and noise both follow from it).

examples:
  neuroctl mpc-data --plant paper_machine --profile jump --samples 100000 --seed 0 --out data/pm_jump.npz
  neuroctl mpc-data --plant paper_machine --profile sine --samples 100000 --seed 1 --out data/pm_sine.npz
  neuroctl mpc-data --plant siso --profile sine_and_jump --samples 20000 --output-noise 0 --out data/siso_sj.npz

Read a file with trainer.mpc_data.load_dataset(path, plant=...), which checks it.
"""

PROFILES = ("jump", "sine", "sine_and_jump")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--plant", required=True, help="shipped plant name (see 'neuroctl plants') or a plant YAML path")
    p.add_argument("--profile", required=True, choices=PROFILES, help="set-point sequence family")
    p.add_argument("--levels", default="diagonal", choices=("diagonal", "reachable"),
                   help="how a jump's levels are drawn on a plant with several outputs (default diagonal; see below)")
    p.add_argument("--samples", type=int, default=100_000, help="closed-loop samples to record (default 100000)")
    p.add_argument("--seed", type=int, default=0, help="seed of the set points and the noise (default 0)")
    p.add_argument("--out", required=True, metavar="FILE.npz", help="data-set file to write")
    p.add_argument("--output-noise", type=float, default=None, metavar="VAR",
                   help="variance of the Gaussian output (measurement) noise (default 1e-4; 0 for none)")
    g = p.add_argument_group("MPC settings (defaults: docs/plants.md)")
    g.add_argument("--horizon", type=int, default=None, help="prediction horizon N (default 20)")
    g.add_argument("--control-horizon", type=int, default=None, help="control horizon M (default 10)")
    g.add_argument("--w-y", type=float, default=None, help="weight on squared tracking error (default 1)")
    g.add_argument("--w-du", type=float, default=None, help="weight on squared input moves (default 0.1)")


def main(args: argparse.Namespace) -> int:
    import time

    from neuroctl.console import progress, say
    from neuroctl.runtime.yamlconf import UserError
    from neuroctl.trainer.mpc import MPCSettings
    from neuroctl.trainer.mpc_data import DEFAULT_OUTPUT_VARIANCE, generate, save_dataset

    overrides = {k: v for k, v in (("horizon", args.horizon), ("control_horizon", args.control_horizon),
                                   ("w_y", args.w_y), ("w_du", args.w_du)) if v is not None}
    try:
        settings = MPCSettings(**overrides)
    except ValueError as exc:  # horizons or weights out of range
        raise UserError(str(exc)) from None
    noise = DEFAULT_OUTPUT_VARIANCE if args.output_noise is None else args.output_noise
    t0 = time.perf_counter()
    data = generate(args.plant, args.profile, args.samples, args.seed, noise, settings, progress=progress(args),
                    levels=args.levels)
    elapsed = time.perf_counter() - t0
    path = save_dataset(args.out, data)
    solver = data.meta["solver"]
    say(args, f"wrote {path}: {data.samples} samples of {data.meta['plant']} ({args.profile}, seed {args.seed}) "
              f"in {elapsed:.2f} s ({elapsed / data.samples * 1e6:.1f} us/sample); "
              f"QP failures {solver['failed']}, inaccurate {solver['inaccurate']}")
    return 0
