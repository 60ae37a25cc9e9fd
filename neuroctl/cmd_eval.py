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
PATH.onnx, with PATH.manifest.json beside it, or a shipped model's name such as siso_ddpg), run
through the runtime's controller core exactly as on the edge: same features, same bounds and rate limits, same fallback.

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
    from neuroctl.plant_args import add_plant_argument, add_plant_variation_arguments

    add_plant_argument(p)
    p.add_argument("--model", required=True, metavar="{mpc|NAME|PATH.onnx}",
                   help="'mpc' for the MPC teacher, a shipped model's name (neuroctl models), or an exported "
                        "ONNX model with its manifest beside it")
    p.add_argument("--setpoint", required=True, nargs="+", metavar="SP",
                   help="one or more constant set points, one run each; MIMO: comma tuple, e.g. 2.5,2")
    p.add_argument("--steps", type=int, default=1000, help="samples per run (default 1000)")
    add_plant_variation_arguments(p)
    p.add_argument("--plot", metavar="FILE.png", default=None,
                   help="draw every run: outputs with set points (dashed), inputs as applied (zero-order hold) "
                        "with their bounds, moves Δu with the rate limit, and a zoom on the opening transient")
    p.add_argument("--json", action="store_true", help="print the report as JSON")


def main(args: argparse.Namespace) -> int:
    import json

    from neuroctl.console import say
    from neuroctl.plant_args import plant_options, setpoints_from_args
    from neuroctl.runtime.yamlconf import UserError
    from neuroctl.sim_bridge.closed_loop import (
        plot_trajectories,
        report,
        run_closed_loop,
        run_metrics,
        setpoint_schedule,
    )

    opts = plant_options(args)
    spec = opts.spec
    if args.steps < 1:
        raise UserError(f"--steps must be at least 1, got {args.steps}")
    setpoints = setpoints_from_args(args.setpoint, spec)

    from neuroctl.trainer.controllers import make_controller

    controller = make_controller(args.model, spec)
    runs, trajs = [], []
    for sp in setpoints:
        # A fresh plant per run with the same seed: each run sees the same noise sequence.
        traj = run_closed_loop(opts.plant(), controller, setpoint_schedule(sp, args.steps, spec.n_y), y0=opts.y0)
        trajs.append(traj)
        runs.append(run_metrics(traj, spec.u_min, spec.u_max, spec.du_max))
    rep = report(spec.name, args.model, args.steps, runs)
    if args.plot:
        labels = ["SP " + ",".join(f"{v:g}" for v in sp) for sp in setpoints]
        title = f"{spec.name} / {args.model}" + (f" / gain x{args.gain_scale}" if args.gain_scale else "")
        limits = getattr(controller, "limits", None)  # the runtime core's; the MPC keeps the plant's
        plot_trajectories(trajs, labels, args.plot, title=title, spec=spec,
                          limits=None if limits is None else (limits.u_min, limits.u_max, limits.du_max))
    if args.json:
        print(json.dumps(rep))
    else:
        from neuroctl.sim_bridge.closed_loop import format_table

        print(format_table(rep))
    if args.plot:
        say(args, f"plot: {args.plot}")
    return 0
