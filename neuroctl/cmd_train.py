"""neuroctl train {imitation,ddpg}: the two ways neuroctl learns a controller."""

from __future__ import annotations

import argparse

HELP = "train a policy: 'imitation' of the MPC teacher (LSTMSNN, NN, LSTM) or 'ddpg' by interaction"
DESCRIPTION = """\
Train a controller and export it to ONNX with its manifest (docs/manifest.md).

  imitation  learn the MPC teacher's closed-loop behaviour from data sets made by 'neuroctl mpc-data'
  ddpg       learn a policy by interacting with the simulated plant (deep deterministic policy gradient)

Training uses the CPU with one thread by default, and CUDA when the workstation has it.
'neuroctl train imitation --help' and 'neuroctl train ddpg --help' explain each.

examples:
  neuroctl train imitation --arch lstmsnn --plant paper_machine --data data/pm_jump.npz \
      data/pm_sine.npz data/pm_sine_and_jump.npz --out exported_models/paper_machine_lstmsnn.onnx
  neuroctl train ddpg --plant siso --out exported_models/siso_ddpg.onnx
"""

ALGORITHMS = [("imitation", "neuroctl.cmd_train_imitation"), ("ddpg", "neuroctl.cmd_train_ddpg")]


def add_arguments(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="algorithm", metavar="ALGORITHM")
    from neuroctl.cli import add_command_parsers

    add_command_parsers(sub, ALGORITHMS, "_train_module")
    p.set_defaults(_train_parser=p)


def main(args: argparse.Namespace) -> int:
    module = getattr(args, "_train_module", None)
    if module is None:
        args._train_parser.print_help()
        return 2
    return int(module.main(args) or 0)
