"""neuroctl train ddpg: learn a controller by interacting with the simulated plant, export it to ONNX."""

from __future__ import annotations

import argparse
import shlex
from pathlib import Path

HELP = "DDPG: learn a policy by interaction with the simulated plant (deep deterministic policy gradient)"
DESCRIPTION = """\
Train a DDPG agent on a plant (a gymnasium environment over sim_bridge's Plant: random set point
and initial output per episode, reward c inside eps else -sum|y - y_sp|, episodes ending after 5
samples on target), evaluate its greedy target actor every few thousand steps on fixed set points
from rest (as 'neuroctl eval' does), keep the best, and export it: ONNX + manifest.

Settings: by default ('--preset auto') they are derived from the plant description and a bump
test on the simulator (gain, dead time, settling time): increment actions with integral action,
a history window covering the dead time, episode length from the settling time, evaluation set
points from the reachable part of the output range (trainer/ddpg_settings.py, docs/own-plant.md).
The recorded configurations 'paper' (the papers' values), 'siso' and 'distillation' (docs/ddpg.md)
can be chosen with --preset.  Training stops at the first of --episodes, --steps, --minutes.

--set KEY=VALUE overrides one field of the configuration (repeatable; the field names are those of
trainer.ddpg.DDPGConfig, listed by an unknown key's error).  VALUE is read by the field's type:
  numbers          --set gamma=0.99   --set actor_lr=3e-4   --set du_limit=5
  true/false/none  --set batch_norm=false   --set minutes=none
  words            --set invert=full   --set action_kind=absolute
  lists (JSON)     --set hidden=[256,256]   --set signals='["y","e"]'
  set points       SISO: --set eval_setpoints=[0.5,5,9.5]   (or [[0.5],[5],[9.5]])
                   n outputs: n values each, --set eval_setpoints='[[1,1],[2.5,2]]'
A value of the wrong shape for the plant is refused in one line, before training starts.

Beside the model: NAME.train.jsonl (one line per episode and per evaluation),
NAME.learning_curve.png (total reward per episode, worst OE of the evaluations, the final and the
exported one marked) and NAME.ckpt.pt (the whole training state, written at every evaluation and
on Ctrl-C, which ends the run with the best actor so far exported; --resume goes on from it).

examples:
  neuroctl train ddpg --plant my_plant.yaml --out out/my_plant_ddpg.onnx
  neuroctl train ddpg --plant siso --seed 0 --out out/siso_ddpg.onnx
  neuroctl train ddpg --plant siso --preset siso --seed 0 --out exported_models/siso_ddpg.onnx
  neuroctl train ddpg --plant distillation --preset distillation --out exported_models/distillation_ddpg.onnx
  neuroctl train ddpg --plant siso --steps 2000 --set ou_sigma_final=0.1 --set invert=full --out out/x.onnx
  neuroctl train ddpg --plant siso --seed 0 --out out/siso.onnx --resume      # after a Ctrl-C
  neuroctl eval --plant siso --model out/siso_ddpg.onnx --setpoint 0.5 5 9.5 --json
"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--plant", required=True, help="plant name (neuroctl plants) or YAML path")
    p.add_argument("--preset", default="auto",
                   help="auto (default: derived from the plant and a bump test), or a recorded "
                        "configuration: paper, siso, distillation")
    p.add_argument("--episodes", type=int, default=None, help="stop after this many episodes (default: preset's)")
    p.add_argument("--steps", type=int, default=None, help="stop after this many environment steps")
    p.add_argument("--minutes", type=float, default=None, help="stop after this much wall-clock time")
    p.add_argument("--seed", type=int, default=0, help="seed of networks, noise, set points and plant (default 0)")
    p.add_argument("--device", default="auto", help="auto (CUDA when available), cpu or cuda")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override one hyperparameter of the preset (repeatable)")
    p.add_argument("--out", required=True, help="ONNX file to write (its manifest is written beside it)")
    # The old spelling, kept working for scripts (hidden: --quiet is the one to use).
    p.add_argument("--no-progress", dest="quiet", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--resume", action="store_true",
                   help="continue from NAME.ckpt.pt beside --out (same --plant, --preset, --seed and --set; the "
                        "budget flags may grow)")


def command_line(args: argparse.Namespace, preset: str) -> str:
    """The exact command that reproduces this run (recorded in the manifest)."""
    parts = ["neuroctl", "train", "ddpg", "--plant", args.plant, "--preset", preset, "--seed", str(args.seed)]
    for flag in ("episodes", "steps", "minutes"):
        v = getattr(args, flag)
        if v is not None:
            parts += [f"--{flag}", str(v)]
    for o in args.overrides:
        parts += ["--set", o]
    parts += ["--out", str(args.out)]
    return shlex.join(parts)


def main(args: argparse.Namespace) -> int:
    import numpy as np
    import torch

    from neuroctl.console import progress, say
    from neuroctl.runtime.plant_spec import load_plant_spec
    from neuroctl.runtime.yamlconf import UserError
    from neuroctl.trainer.ddpg import export, train

    spec = load_plant_spec(args.plant)
    preset, cfg, derivation = config_from_args(args, spec)
    device = args.device
    if device == "auto":
        device = "cuda" if torch.cuda.is_available() else "cpu"
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    log_path = out.with_name(out.stem + ".train.jsonl")
    plot_path = out.with_name(out.stem + ".learning_curve.png")
    ckpt = out.with_name(out.stem + ".ckpt.pt")
    if args.resume and not ckpt.is_file():
        raise UserError(f"--resume: no checkpoint {ckpt} (a run with --out {args.out} writes it at every evaluation)")
    try:
        result = train(cfg, spec, device=device, log_path=log_path, progress=progress(args), plot_path=plot_path,
                       checkpoint=ckpt, resume=args.resume)
    except ValueError as exc:  # a checkpoint of another configuration
        raise UserError(str(exc)) from None
    mpath = export(result, spec, out, command=command_line(args, preset), preset=preset,
                   extra_hyperparameters={"derived_from": derivation} if derivation else None)

    b = result.best
    say(args, f"ddpg {spec.name}: {result.episodes} episodes, {result.steps} steps in {result.duration_s:.0f} s "
              f"(stop: {result.stop}); best actor at step {b['step']}: worst OE {b['worst_oe']:.4g} "
              f"({'pass' if b['worst_oe'] <= cfg.oe_target else 'fail'} at {cfg.oe_target})")
    say(args, f"per set point OE: {np.round(np.array(b['oe']), 4).tolist()}")
    say(args, f"wrote {out}, {mpath}, {log_path}, {plot_path}; training state in {ckpt}")
    if result.stop == "interrupted":
        say(args, "interrupted: the best actor so far is exported; continue with the same command and --resume")
        return 130
    return 0


def config_from_args(args: argparse.Namespace, spec):
    """The configuration (derived for ``auto``, else a recorded preset) with --set and the budget flags
    applied and checked against the plant; returns (preset, config, what it was derived from)."""
    from dataclasses import replace

    from neuroctl.runtime.yamlconf import UserError
    from neuroctl.trainer.ddpg import PRESETS
    from neuroctl.trainer.ddpg_settings import check_config, derive_config

    preset, derivation = args.preset, None
    if preset == "auto":
        try:
            cfg, derivation = derive_config(spec, seed=args.seed)
        except ValueError as exc:
            raise UserError(str(exc)) from None
    elif preset in PRESETS:
        cfg = PRESETS[preset]
    else:
        raise UserError(f"unknown preset {preset!r}; known: auto, {', '.join(PRESETS)}")
    items = {}
    for o in args.overrides:
        if "=" not in o:
            raise UserError(f"--set wants KEY=VALUE, got {o!r}")
        k, v = o.split("=", 1)
        items[k.strip()] = v.strip()
    try:
        cfg = cfg.override(items)
    except KeyError as exc:
        raise UserError(f"--set: {exc.args[0]}") from None
    except ValueError as exc:
        raise UserError(f"--set: {exc}") from None
    changes = {"seed": args.seed}
    for flag, key in (("episodes", "episodes"), ("steps", "max_steps"), ("minutes", "minutes")):
        if getattr(args, flag) is not None:
            changes[key] = getattr(args, flag)
    cfg = replace(cfg, **changes)
    try:
        cfg = check_config(cfg, spec)
    except ValueError as exc:
        raise UserError(f"--preset {preset}: {exc}") from None
    return preset, cfg, derivation
