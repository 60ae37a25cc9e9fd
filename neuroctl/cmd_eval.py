"""neuroctl eval: closed-loop runs of a controller (the MPC teacher or an ONNX model) on a plant."""

from __future__ import annotations

import argparse

HELP = "closed-loop evaluation at constant set points: MSE, offset error, input range, bound violations"
DESCRIPTION = """\
Run a controller in closed loop on the simulated plant, once per set point, each run from rest
at --y0 for --steps samples, and report per run (one value per output where it says so):

  mse               mean over the run of (y - y_sp)^2, start-up transient included
  oe                offset error: mean abs(y - y_sp) over the last 100 samples
  u_min, u_max      extremes of the commanded input
  bound_violations  samples whose input left its bounds or moved faster than the rate limit

The controller is either the MPC teacher (--model mpc) or an exported model (--model
PATH.onnx, with PATH.manifest.json beside it), run through the runtime's controller core
exactly as on the edge: same features, same bounds and rate limits, same fallback.

Mismatch and noise: --gain-scale multiplies the plant's gain (the controller is not told), and
--output-noise / --input-noise add Gaussian noise of that variance (seeded by --seed).

A multi-output set point (or --y0) is a comma-separated tuple, one value per output, e.g. 2.5,2
on the distillation column.  Each value must lie in the plant's output range.

examples:
  neuroctl eval --plant paper_machine --model mpc --setpoint 2 5 10
  neuroctl eval --plant paper_machine --model mpc --setpoint 2 5 10 --gain-scale 1.2 --json
  neuroctl eval --plant paper_machine --model exported_models/paper_machine_lstmsnn.onnx --setpoint 2 5 10 \\
      --plot pm.png
  neuroctl eval --plant distillation --model mpc --setpoint 2.5,2 3,3 4,4.5 --steps 2000
  neuroctl eval --plant siso --model exported_models/siso_ddpg.onnx --setpoint 5 --output-noise 0.1 --seed 1

--json prints {"plant", "model", "steps", "runs": [{"setpoint", "mse", "oe", "u_min", "u_max",
"bound_violations"}, ...]}; without it a table.
"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--plant", required=True, help="shipped plant name (see 'neuroctl plants') or a plant YAML path")
    p.add_argument("--model", required=True, metavar="{mpc|PATH.onnx}",
                   help="'mpc' for the MPC teacher, or an exported ONNX model with its manifest beside it")
    p.add_argument("--setpoint", required=True, nargs="+", metavar="SP",
                   help="one or more constant set points, one run each; MIMO: comma tuple, e.g. 2.5,2")
    p.add_argument("--steps", type=int, default=1000, help="samples per run (default 1000)")
    p.add_argument("--gain-scale", type=str, default=None, metavar="G",
                   help="plant gain factor (one value, or one per input as a comma tuple); default: the plant's")
    p.add_argument("--y0", type=str, default=None, metavar="Y",
                   help="start at rest at this output (comma tuple for MIMO); default 0 (the plant's y0)")
    p.add_argument("--output-noise", type=float, default=None, metavar="VAR", help="output noise variance")
    p.add_argument("--input-noise", type=float, default=None, metavar="VAR", help="input noise variance")
    p.add_argument("--seed", type=int, default=0, help="noise seed (default 0)")
    p.add_argument("--plot", metavar="FILE.png", default=None, help="draw every run's output and input")
    p.add_argument("--json", action="store_true", help="print the report as JSON")


def parse_tuple(text: str, n: int, what: str, per: str = "output") -> list[float]:
    """'2' or '2,2.5' -> exactly n floats, one per output (or per input)."""
    from neuroctl.runtime.yamlconf import UserError

    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise UserError(f"{what} {text!r} is not a number or a comma-separated tuple of numbers") from None
    if len(values) != n:
        raise UserError(f"{what} {text!r} has {len(values)} value(s); this plant has {n} "
                        f"{per}(s): give {n}, comma-separated")
    if not all(v == v and abs(v) != float("inf") for v in values):
        raise UserError(f"{what} {text!r} must be finite")
    return values


def check_in_range(values: list[float], spec, what: str) -> None:
    from neuroctl.runtime.yamlconf import UserError

    for i, v in enumerate(values):
        lo, hi = float(spec.y_min[i]), float(spec.y_max[i])
        if not lo <= v <= hi:
            raise UserError(f"{what} {v:g} for output {spec.outputs[i]!r} is outside {spec.name}'s output range "
                            f"[{lo:g}, {hi:g}]")


def main(args: argparse.Namespace) -> int:
    import json

    from neuroctl.runtime.plant_spec import load_plant_spec
    from neuroctl.runtime.yamlconf import UserError
    from neuroctl.sim_bridge.closed_loop import (
        plot_trajectories,
        report,
        run_closed_loop,
        run_metrics,
        setpoint_schedule,
    )
    from neuroctl.sim_bridge.plant import Plant

    spec = load_plant_spec(args.plant)
    if args.steps < 1:
        raise UserError(f"--steps must be at least 1, got {args.steps}")
    setpoints = [parse_tuple(sp, spec.n_y, "set point") for sp in args.setpoint]
    for sp in setpoints:
        check_in_range(sp, spec, "set point")
    y0 = None
    if args.y0 is not None:
        y0 = parse_tuple(args.y0, spec.n_y, "--y0")
        check_in_range(y0, spec, "--y0")
    gain = None if args.gain_scale is None else parse_tuple(
        args.gain_scale, spec.n_u if "," in args.gain_scale else 1, "--gain-scale", "input")
    if gain is not None and any(g <= 0 for g in gain):
        raise UserError(f"--gain-scale must be positive, got {args.gain_scale}")
    for name, var in (("--output-noise", args.output_noise), ("--input-noise", args.input_noise)):
        if var is not None and var < 0:
            raise UserError(f"{name} is a variance and must be >= 0, got {var:g}")

    from neuroctl.trainer.controllers import make_controller

    controller = make_controller(args.model, spec)
    runs, trajs = [], []
    for sp in setpoints:
        # A fresh plant per run with the same seed: each run sees the same noise sequence.
        plant = Plant(spec, seed=args.seed, gain_scale=gain, output_variance=args.output_noise,
                      input_variance=args.input_noise)
        traj = run_closed_loop(plant, controller, setpoint_schedule(sp, args.steps, spec.n_y), y0=y0)
        trajs.append(traj)
        runs.append(run_metrics(traj, spec.u_min, spec.u_max, spec.du_max))
    rep = report(spec.name, args.model, args.steps, runs)
    if args.plot:
        labels = ["SP " + ",".join(f"{v:g}" for v in sp) for sp in setpoints]
        title = f"{spec.name} / {args.model}" + (f" / gain x{args.gain_scale}" if args.gain_scale else "")
        plot_trajectories(trajs, labels, args.plot, title=title, ts=spec.ts, output_names=list(spec.outputs),
                          input_names=list(spec.inputs))
    if args.json:
        print(json.dumps(rep))
    else:
        from neuroctl.sim_bridge.closed_loop import format_table

        print(format_table(rep))
        if args.plot:
            print(f"plot: {args.plot}")
    return 0
