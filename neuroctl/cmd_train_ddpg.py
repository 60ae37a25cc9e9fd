"""neuroctl train ddpg: learn a controller by interacting with the simulated plant, export it to ONNX."""

from __future__ import annotations

import argparse
import os
import shlex
import sys
import time
from pathlib import Path

HELP = "DDPG: learn a policy by interaction with the simulated plant (deep deterministic policy gradient)"
DESCRIPTION = """\
Train a DDPG agent on a plant (a gymnasium environment over sim_bridge's Plant: random set point
and initial output per episode, reward c inside eps else -sum|y - y_sp|, 200-sample episodes
ending after 5 samples on target), evaluate its greedy target actor every few thousand steps on
fixed set points from rest (as 'neuroctl eval' does), keep the best, and export it: ONNX + manifest.

Hyperparameters start from a preset: 'paper' (the papers' values), or the plant's own preset
('siso', 'distillation') with the deviations docs/ddpg.md measures.  Any one can be overridden
with --set KEY=VALUE.  Training stops at the first of --episodes, --steps, --minutes.

Beside the model: NAME.train.jsonl (one line per episode and per evaluation) and
NAME.learning_curve.png (total reward per episode, worst OE of the evaluations).

examples:
  neuroctl train ddpg --plant siso --seed 0 --out exported_models/siso_ddpg.onnx
  neuroctl train ddpg --plant distillation --seed 0 --out exported_models/distillation_ddpg.onnx
  neuroctl train ddpg --plant siso --preset paper --minutes 5 --out out/siso_paper.onnx
  neuroctl train ddpg --plant siso --steps 2000 --set ou_sigma_final=0.1 --set invert=full --out out/x.onnx
  neuroctl eval --plant siso --model exported_models/siso_ddpg.onnx --setpoint 0.5 5 9.5 --json
"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--plant", required=True, help="plant name (neuroctl plants) or YAML path")
    p.add_argument("--preset", default=None,
                   help="hyperparameter preset: paper, siso, distillation (default: the plant's own, else paper)")
    p.add_argument("--episodes", type=int, default=None, help="stop after this many episodes (default: preset's)")
    p.add_argument("--steps", type=int, default=None, help="stop after this many environment steps")
    p.add_argument("--minutes", type=float, default=None, help="stop after this much wall-clock time")
    p.add_argument("--seed", type=int, default=0, help="seed of networks, noise, set points and plant (default 0)")
    p.add_argument("--device", default="auto", help="auto (CUDA when available), cpu or cuda")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override one hyperparameter of the preset (repeatable)")
    p.add_argument("--out", required=True, help="ONNX file to write (its manifest is written beside it)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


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
    from dataclasses import replace

    import numpy as np
    import torch

    from neuroctl.runtime.plant_spec import load_plant_spec
    from neuroctl.runtime.yamlconf import UserError
    from neuroctl.trainer.ddpg import PRESETS, train
    from neuroctl.trainer.export import ExportRecord, export_policy

    spec = load_plant_spec(args.plant)
    preset = args.preset or (spec.name if spec.name in PRESETS else "paper")
    if preset not in PRESETS:
        raise UserError(f"unknown preset {preset!r}; known: {', '.join(PRESETS)}")
    cfg = PRESETS[preset]
    items = {}
    for o in args.overrides:
        if "=" not in o:
            raise UserError(f"--set wants KEY=VALUE, got {o!r}")
        k, v = o.split("=", 1)
        items[k.strip()] = v.strip()
    try:
        cfg = cfg.override(items)
    except (KeyError, ValueError) as exc:
        raise UserError(str(exc)) from None
    changes = {"seed": args.seed}
    if args.episodes is not None:
        changes["episodes"] = args.episodes
    if args.steps is not None:
        changes["max_steps"] = args.steps
    if args.minutes is not None:
        changes["minutes"] = args.minutes
    cfg = replace(cfg, **changes)
    try:
        cfg.check()
    except ValueError as exc:
        raise UserError(str(exc)) from None

    device = args.device
    if device == "auto":
        device = "cuda" if torch.cuda.is_available() else "cpu"
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    log_path = out.with_name(out.stem + ".train.jsonl")
    plot_path = out.with_name(out.stem + ".learning_curve.png")
    load_before = os.getloadavg()
    t0 = time.time()
    result = train(cfg, spec, device=device, log_path=log_path, progress=not args.no_progress, plot_path=plot_path)
    load_after = os.getloadavg()

    b = result.best
    metrics = {
        "selection": "best greedy evaluation of the target actor (worst OE over the set points, then mean MSE)",
        "eval_setpoints": [list(s) for s in cfg.eval_setpoints], "eval_steps": cfg.eval_steps,
        "best": {k: b[k] for k in ("step", "episode", "worst_oe", "oe", "mse", "passed") if k in b},
        "final": {k: result.final[k] for k in ("step", "episode", "worst_oe", "oe", "passed")},
        "first_pass": result.first_pass, "evaluations": len(result.evals),
        "evaluations_passed": sum(e["passed"] for e in result.evals),
        "episodes": result.episodes, "env_steps": result.steps, "train_time_s": round(result.duration_s, 1),
        "host": {"cpus": os.cpu_count(), "torch_threads": torch.get_num_threads(),
                 "loadavg_start": [round(x, 2) for x in load_before], "loadavg_end": [round(x, 2) for x in load_after]},
    }
    record = ExportRecord(
        algorithm="ddpg", command=command_line(args, preset), seed=args.seed, duration_s=round(time.time() - t0, 1),
        device=device, arch=f"actor MLP {cfg.hidden[0]}-{cfg.hidden[1]} ReLU, linear output"
        + (", batch norm" if cfg.batch_norm else "") + ("" if cfg.actor_bias else ", no biases (pi(0) = 0)"),
        hyperparameters={"preset": preset, **cfg.to_dict()}, metrics=metrics,
    )
    u_min, u_max, du_max = result.limits
    norm = ("inside the graph: the window is flattened and mapped by a fixed affine layer: "
            f"signals {list(cfg.actor_signals or cfg.signals)} read; y, y_sp to [-1, 1] over the output range, "
            f"u_prev over the input range, e over the half output range times {cfg.error_scale:g}"
            + (", y-space signals premultiplied by the inverse DC gain K^-1 (static decoupler)" if cfg.decouple else "")
            + "; output = mid + half * net, with mid/half of "
            + ("the input range (absolute u)" if cfg.action_kind == "absolute" else f"+-{du_max.tolist()} (Δu)"))
    mpath = export_policy(result.actor, out, plant=spec, features=result.features, action_kind=cfg.action_kind,
                          record=record, normalisation=norm, u_min=u_min, u_max=u_max, du_max=du_max,
                          parity_samples=result.parity_windows)
    oe = np.array(b["oe"])
    print(f"ddpg {spec.name}: {result.episodes} episodes, {result.steps} steps in {result.duration_s:.0f} s; "
          f"best actor at step {b['step']}: worst OE {b['worst_oe']:.4g} "
          f"({'pass' if b['worst_oe'] <= cfg.oe_target else 'fail'} at {cfg.oe_target})", file=sys.stderr)
    print(f"per set point OE: {np.round(oe, 4).tolist()}", file=sys.stderr)
    print(f"wrote {out}, {mpath}, {log_path}, {plot_path}")
    return 0
