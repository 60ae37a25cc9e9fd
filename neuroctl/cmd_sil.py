"""neuroctl sil: a model in the real runtime against the simulated plant, over a real transport."""

from __future__ import annotations

import argparse

HELP = "software-in-the-loop: the runtime and the simulated plant over Zenoh or CAN, scored like 'eval'"
DESCRIPTION = """\
Run the deployed runtime ('neuroctl run', the code an edge device runs) against the simulated
plant ('neuroctl sim's bridge) over a real transport, in lockstep, once per set point, and score
each run exactly like 'neuroctl eval': the same JSON (MSE, OE, input range, bound violations),
plus what the transport did (steps per second, messages re-published, lost and rejected).

Lockstep makes the run deterministic: the plant publishes y[k] and waits for u[k], so the
trajectory equals the in-process simulation bit for bit, and MSE/OE equal 'eval's.

  --transport zenoh  the runtime is a separate process ('neuroctl run --config <generated deploy
                     file>', listening on a free loopback port, multicast scouting off); the plant
                     bridge runs here and connects to it.
  --transport can    a python-can 'virtual' bus (in-process): the runtime's loop and the bridge
                     are two threads here, exchanging the CAN FD frames of runtime/neuroctl.dbc
                     (with --classic-can: the classic 8-byte frames of runtime/neuroctl_classic.dbc).

Each run starts the plant at rest at --y0 and the runtime on the plant's resting input, with
the set point in force from the first sample (as 'eval' does).  Everything started is stopped
at the end, on an error and on Ctrl-C.

examples:
  neuroctl sil --plant siso --model exported_models/siso_ddpg.onnx --transport zenoh --setpoint 5
  neuroctl sil --plant siso --model exported_models/siso_ddpg.onnx --transport can --setpoint 2 5 8 \\
      --steps 300 --json
  neuroctl sil --plant siso --model exported_models/siso_ddpg.onnx --transport can --classic-can --setpoint 5 --json
  neuroctl sil --plant distillation --model exported_models/distillation_ddpg.onnx --transport can \\
      --setpoint 2.5,2 --steps 1000 --plot sil.png
  neuroctl sil --plant siso --model exported_models/siso_ddpg.onnx --transport zenoh --setpoint 5 --gain-scale 1.2
  neuroctl sil --plant siso --model exported_models/siso_ddpg.onnx --transport zenoh --setpoint 5 --steps 400 \
      --du-max 5 --kill-runtime 200 --json      kill -9 the runtime mid-run: max_du shows the restart's move
  neuroctl sil --plant siso --model exported_models/siso_ddpg.onnx --transport can --setpoint 5 --steps 400 \
      --seed 1 --faults drop=0.2,dup=0.05,reorder=0.05,delay=2,nan=0.02,garbage=0.05,oversize=0.01 --json
  neuroctl keygen --link link.key && neuroctl sil --plant siso --model exported_models/siso_ddpg.onnx \
      --transport zenoh --setpoint 5 --faults spoof=0.1 --link-key link.key
  neuroctl sil --plant siso --model exported_models/siso_ddpg.onnx --transport zenoh --setpoint 5 \
      --faults stall=20@100 --json

Faults (--faults, a comma list; acting on the frames between the two ends, seeded by --seed so a
lockstep run with faults is the same run every time; docs/reliability.md has what each does):
  drop=P reorder=P dup=P nan=P garbage=P oversize=P spoof=P   (P: probability per frame)
  delay=K   every frame K ticks late          stall=K@STEP  the plant hangs K samples from STEP
With a stall the runtime runs on a clock of 0.1 s a sample (stale timeout 2 samples) so the hang
is seen; the report says when the controller fell back and when it answered again.

--json prints eval's object {"plant", "model", "steps", "runs": [...]} plus "transport":
{"type", "steps_per_s", "republished", "lost", "rejected", "runs": [per-run detail: both sides'
counters]} and, with --faults, "faults": {"spec", "seed", "injected": {kind: n},
"seen_by_receivers": {kind: n}}.
"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    from neuroctl.plant_args import add_plant_argument, add_plant_variation_arguments

    add_plant_argument(p)
    p.add_argument("--model", required=True, metavar="{NAME|PATH.onnx}",
                   help="a shipped model's name (neuroctl models) or an exported model, its manifest beside it")
    p.add_argument("--transport", required=True, choices=("zenoh", "can"), help="how the runtime and plant talk")
    p.add_argument("--classic-can", action="store_true",
                   help="CAN: classic 8-byte frames (runtime/neuroctl_classic.dbc, fd: false) instead of CAN FD")
    p.add_argument("--setpoint", required=True, nargs="+", metavar="SP",
                   help="one or more constant set points, one run each; MIMO: comma tuple, e.g. 2.5,2")
    p.add_argument("--steps", type=int, default=1000, help="samples per run (default 1000)")
    add_plant_variation_arguments(p)
    p.add_argument("--faults", default=None, metavar="SPEC",
                   help="inject faults on the link, e.g. drop=0.2,delay=2,stall=20@100 (see above); seeded by --seed")
    p.add_argument("--link-key", default=None, metavar="FILE",
                   help="authenticate every frame with this link key (32 bytes, 'neuroctl keygen --link FILE')")
    p.add_argument("--plot", metavar="FILE.png", default=None,
                   help="draw every run as 'eval --plot' does (outputs, inputs with bounds, Δu, transient zoom)")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.add_argument("--du-max", type=float, default=None, metavar="D",
                   help="tighten the runtime's rate limit to D per sample for every input (bounds.du_max)")
    p.add_argument("--kill-runtime", type=int, default=None, metavar="STEP",
                   help="zenoh: SIGKILL the runtime process before step STEP and start a new one "
                        "(a bumpless restart from the plant's readback)")
    from neuroctl.runtime.log import add_log_arguments

    add_log_arguments(p)


def main(args: argparse.Namespace) -> int:
    import json
    import signal
    from pathlib import Path

    from neuroctl.console import say
    from neuroctl.plant_args import plant_options, setpoints_from_args
    from neuroctl.runtime.yamlconf import UserError
    from neuroctl.sim_bridge.closed_loop import format_table, plot_trajectories
    from neuroctl.sim_bridge.faults import parse_faults
    from neuroctl.sim_bridge.sil import LinkOptions, run_sil
    from neuroctl.trainer.controllers import model_path

    if args.steps < 1:
        raise UserError(f"--steps must be at least 1, got {args.steps}")
    opts = plant_options(args)
    spec, y0, gain = opts.spec, opts.y0, opts.gain
    setpoints = setpoints_from_args(args.setpoint, spec)
    model = model_path(args.model)
    if model.suffix != ".onnx" or not model.is_file():
        raise UserError(f"--model {args.model!r}: expected an existing .onnx file with its manifest beside it")

    link = LinkOptions(parse_faults(args.faults) if args.faults else None,
                       Path(args.link_key) if args.link_key else None, args.seed, can_fd=not args.classic_can)
    link.key  # noqa: B018  (read now: a bad key file is one line before anything starts)
    if link.key_file is not None and args.transport == "can" and max(spec.n_u, spec.n_y) > 3:
        raise UserError(f"--link-key on CAN: a keyed frame holds 3 values, {spec.name} has n_u={spec.n_u}, "
                        f"n_y={spec.n_y} (use --transport zenoh)")
    # SIGTERM (e.g. from a test harness) unwinds like Ctrl-C, so the finally blocks stop everything.
    signal.signal(signal.SIGTERM, _raise_interrupt)
    if args.kill_runtime is not None:
        if args.transport != "zenoh":
            raise UserError("--kill-runtime needs --transport zenoh (over CAN the runtime is a thread, not a process)")
        if not 0 < args.kill_runtime < args.steps:
            raise UserError(f"--kill-runtime must be a step in 1..{args.steps - 1}, got {args.kill_runtime}")
    if args.du_max is not None and not args.du_max > 0:
        raise UserError(f"--du-max must be > 0, got {args.du_max}")
    result = run_sil(spec, args.plant, model, args.transport, setpoints, args.steps, y0, gain, seed=args.seed,
                     output_noise=args.output_noise, input_noise=args.input_noise, link=link, du_max=args.du_max,
                     kill_runtime_at=args.kill_runtime)
    rep, trajs = result.report, result.trajectories
    if args.plot:
        labels = ["SP " + ",".join(f"{v:g}" for v in sp) for sp in setpoints]
        from neuroctl.runtime.manifest import load_manifest

        m = load_manifest(model)
        plot_trajectories(trajs, labels, args.plot, title=f"SIL {spec.name} / {args.model} / {args.transport}",
                          spec=spec, limits=(m.u_min, m.u_max, m.du_max))
    if args.json:
        print(json.dumps(rep))
    else:
        print(format_table(rep))
        t = rep["transport"]
        print(f"transport {t['type']} (lockstep): {', '.join(f'{v:.0f}' for v in t['steps_per_s'])} steps/s; "
              f"y re-published {t['republished']}, messages lost {t['lost']}, rejected {t['rejected']}")
        if "faults" in rep:
            f = rep["faults"]
            print(f"faults {f['spec']} (seed {f['seed']}): injected {f['injected']}; "
                  f"seen by the receivers {f['seen_by_receivers']}")
    if args.plot:
        say(args, f"plot: {args.plot}")
    return 0




def _raise_interrupt(*_) -> None:
    raise KeyboardInterrupt
