"""neuroctl train imitation: learn the MPC teacher's policy from 'neuroctl mpc-data' sets."""

from __future__ import annotations

import argparse
import shlex

HELP = "imitate the MPC teacher with an LSTMSNN, NN-only or LSTM-only policy (ADCHEM 2018)"
DESCRIPTION = """\
Fit a policy to closed-loop MPC data (made by 'neuroctl mpc-data') and export it to ONNX with its
manifest (docs/manifest.md), a loss-curve PNG beside it.

architectures (docs/imitation.md):
  lstmsnn  LSTM branch over the last 5 samples + NN branch on the present error, combined by a
           learned linear layer; predicts the input change du (integral action) from features that
           do not depend on absolute levels, so it extrapolates beyond the training set points
  nn       the paper's memory-less NN-only baseline: [u[k-1], y[k], y_sp[k]] -> u[k]
  lstm     the paper's LSTM-only baseline: 2-layer LSTM over 5 samples of [u, y, y_sp] -> u[k]
  lstmsnn_inc
           lstmsnn whose LSTM reads per-sample increments (u[j-1]-u[j-2], y[j]-y[j-1], ...) over a
           window of 6 samples, so that it can also be exported stateful (--stateful)

--stateful (lstm, lstmsnn_inc) also writes OUT-stem.stateful.onnx: the same trained policy with
its LSTM states as graph inputs/outputs, one cell step per sample instead of rerunning the
window; it computes the same function (docs/performance.md, "Stateful export").

The last 10 % of every data set is held out for validation; training stops early when the
validation loss stops improving, and the best epoch is exported.  One CPU thread by default
(faster than two for these small networks), CUDA with --device cuda or auto on a GPU machine.

example:
  neuroctl mpc-data --plant paper_machine --profile jump --samples 100000 --seed 1 --out data/pm_jump.npz
  neuroctl train imitation --arch lstmsnn --plant paper_machine --data data/pm_*.npz \\
      --out exported_models/paper_machine_lstmsnn.onnx
  neuroctl train imitation --arch lstmsnn_inc --plant paper_machine --data data/pm_*.npz \\
      --out out/pm_lstmsnn_inc.onnx --stateful

a plant of your own, where the teacher's bounds are active (docs/own-plant.md, docs/generality.md):
  neuroctl train imitation --arch lstmsnn --plant hx.yaml --data data/hx_*.npz --epochs 20 \\
      --batch-size 128 --setpoint-history-erase 0.5 --dagger-rounds 3 --out models/hx_lstmsnn.onnx
"""

ARCH_CHOICES = ("lstmsnn", "nn", "lstm", "lstmsnn_inc")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--arch", required=True, choices=ARCH_CHOICES, help="policy architecture")
    p.add_argument("--plant", required=True, help="plant name or YAML path; the data sets must be for it")
    p.add_argument("--data", required=True, nargs="+", metavar="FILE.npz", help="one or more mpc-data sets")
    p.add_argument("--out", required=True, metavar="MODEL.onnx", help="ONNX file to write (manifest beside it)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--epochs", type=int, default=None, help="most epochs (default from the hyperparameters)")
    p.add_argument("--window", type=int, default=None,
                   help="samples per input window (default: lstm 5, nn 1, lstmsnn 5 or, for a plant with more "
                        "states, states / outputs + 1, so that the window spans the dead time)")
    p.add_argument("--window-scale", type=int, default=None, metavar="N",
                   help="multiply the default window by N (default 1; 2 for a single-output plant of one's own, "
                        "docs/own-plant.md: twice the window removed a limit cycle on a plant with long dead time)")
    p.add_argument("--batch-size", type=int, default=None, help="minibatch size (default 512)")
    p.add_argument("--lr", type=float, default=None, help="learning rate (default from the hyperparameters)")
    p.add_argument("--setpoint-history-erase", type=float, default=None, metavar="FRACTION",
                   help="train on this fraction of the windows with their past set points replaced by the "
                        "present one (default 0; 0.5 for a plant of one's own, docs/own-plant.md): the model then "
                        "acts on the error as the MPC does, also at start-up with the set point away from the output")
    p.add_argument("--dagger-rounds", type=int, default=None, metavar="N",
                   help="DAgger rounds (default 0): N times during training the model drives the simulated plant "
                        "and the MPC teacher's moves in the states it reaches join the training set "
                        "(trainer/imitation/dagger.py)")
    p.add_argument("--dagger-dither", type=float, default=None, metavar="FRACTION",
                   help="noise on the model's moves in the DAgger rollouts, its standard deviation as a fraction "
                        "of the rate limit (default 0; 0.2 for a plant of one's own, docs/own-plant.md): the "
                        "teacher then also labels fast input motion, which stops a limit cycle on long dead time")
    p.add_argument("--bound-features", action="store_true",
                   help="lstmsnn: let the model see where the input lies against its bounds (for a 2x2 plant of "
                        "one's own, docs/own-plant.md): on an ill-conditioned plant the MPC's move in the weak "
                        "direction depends on whether the other input rests on a bound")
    p.add_argument("--refine-steps", type=int, default=None, metavar="N",
                   help="lstmsnn: after imitation, N gradient steps that bring the model's closed loop onto the MPC "
                        "teacher's, the model driving a differentiable copy of the plant from the teacher's states "
                        "(default 0; trainer/imitation/refine.py): a move's error then counts by where it takes the "
                        "loop, not by its size; the best of the imitated and refined weights on validation is kept")
    p.add_argument("--device", default="auto", choices=("auto", "cpu", "cuda"),
                   help="auto: CUDA if available, else CPU (default)")
    p.add_argument("--stateful", action="store_true",
                   help="also export OUT-stem.stateful.onnx, one LSTM cell step per sample (lstm, lstmsnn_inc)")


def command_line(args: argparse.Namespace) -> str:
    """The exact command, rebuilt from the parsed arguments (so it is the same however it was started)."""
    parts = ["neuroctl", "train", "imitation", "--arch", args.arch, "--plant", args.plant, "--data", *args.data,
             "--out", args.out, "--seed", str(args.seed)]
    for flag, value in (("--epochs", args.epochs), ("--window", args.window), ("--window-scale", args.window_scale),
                        ("--batch-size", args.batch_size), ("--lr", args.lr),
                        ("--setpoint-history-erase", args.setpoint_history_erase),
                        ("--dagger-rounds", args.dagger_rounds), ("--dagger-dither", args.dagger_dither),
                        ("--refine-steps", args.refine_steps)):
        if value is not None:
            parts += [flag, str(value)]
    if args.bound_features:
        parts.append("--bound-features")
    parts += ["--device", args.device]
    if args.stateful:
        parts.append("--stateful")
    return shlex.join(parts)


def main(args: argparse.Namespace) -> int:
    from neuroctl.runtime.yamlconf import UserError

    for flag, value in (("--epochs", args.epochs), ("--window", args.window), ("--window-scale", args.window_scale),
                        ("--batch-size", args.batch_size)):
        if value is not None and value < 1:
            raise UserError(f"{flag} must be >= 1, got {value}")
    for flag, value in (("--dagger-rounds", args.dagger_rounds), ("--refine-steps", args.refine_steps)):
        if value is not None and value < 0:
            raise UserError(f"{flag} must be >= 0, got {value}")
    if args.dagger_dither is not None and not 0.0 <= args.dagger_dither <= 1.0:
        raise UserError(f"--dagger-dither must be a fraction of the rate limit in [0, 1], got {args.dagger_dither}")
    if args.dagger_dither and not args.dagger_rounds:
        raise UserError(f"--dagger-dither {args.dagger_dither} dithers the DAgger rollouts: give --dagger-rounds too")
    if args.lr is not None and not args.lr > 0:
        raise UserError(f"--lr must be > 0, got {args.lr}")
    erase = args.setpoint_history_erase
    if erase is not None and not 0.0 <= erase <= 1.0:
        raise UserError(f"--setpoint-history-erase must be a fraction in [0, 1], got {erase}")
    if not args.out.endswith(".onnx"):
        raise UserError(f"--out must name an .onnx file, got {args.out!r}")

    from neuroctl.console import progress, say
    from neuroctl.trainer.imitation.train import Hyperparameters, train_imitation

    hp = Hyperparameters.for_arch(args.arch, seed=args.seed, window=args.window, epochs=args.epochs,
                                  batch_size=args.batch_size, lr=args.lr, setpoint_history_erase=erase,
                                  dagger_rounds=args.dagger_rounds, window_scale=args.window_scale,
                                  dagger_dither=args.dagger_dither, bound_features=args.bound_features or None,
                                  refine_steps=args.refine_steps)
    if hp.dagger_rounds >= hp.epochs:
        raise UserError(f"--dagger-rounds {hp.dagger_rounds} needs more epochs than rounds (epochs: {hp.epochs}): "
                        "each round is followed by training on what it added")
    res = train_imitation(args.arch, args.plant, args.data, args.out, hp, args.device, command_line(args),
                          stateful=args.stateful, progress=progress(args))
    rmse = ", ".join(f"{v:.4g}" for v in res["validation_rmse_action_units"])
    say(args, f"wrote {args.out} and {res['manifest']} in {res['duration_s']:.1f} s "
          f"(best epoch {res['best_epoch']} of {res['epochs_run']}, validation RMSE {rmse})")
    if "refinement" in res:
        r = res["refinement"]
        say(args, f"closed-loop refinement: deviation from the teacher's closed loop on validation runs "
                  f"{r['validation_deviation_imitated']:.4g} imitated, {r['validation_deviation_kept']:.4g} kept "
                  f"(step {r['best_step']} of {hp.refine_steps})")
    if "stateful_manifest" in res:
        say(args, f"wrote the stateful export {res['stateful_manifest']}")
    return 0
