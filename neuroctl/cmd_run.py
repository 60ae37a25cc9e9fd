"""neuroctl run: the edge runtime (one ONNX controller, one transport, one loop).

Module level imports only the standard library, so ``neuroctl run --help`` works on a device
with nothing but the ``runtime`` extra; the runtime itself never imports torch, scipy,
python-control or matplotlib.
"""

from __future__ import annotations

import argparse

HELP = "run a deployed controller on the edge: model + manifest, set point / output / input over Zenoh or CAN"
DESCRIPTION = """\
Run one learned controller against a plant: read the measurement, run the model, write the input,
every sample.  Everything is described by a deploy file and checked before anything starts (the
model's sha256 and signature, its ONNX graph against its manifest, the plant, the sample time);
--check stops after that, and says what it could not check.  A model runs only with a passing
certificate for its plant beside it (NAME.certificate.json, from 'neuroctl certify';
docs/certify.md), unless the deploy file says certify.required: false, which is logged at every
start.  Ctrl-C or SIGTERM stop it cleanly; the final status record is printed as JSON.  A stop
that has not ended the process within 5 s (a library hung in its close) writes every thread's
stack to stderr and exits with status 1.

example deploy file (docs/deploy.md explains every key; examples/deploy_siso_*.yaml):

  model: exported_models/siso_ddpg.onnx   # the ONNX file; NAME.manifest.json must lie beside it
  plant: siso                             # required: refuse a model made for another plant
  trust:                                  # optional: run only models signed by these keys
    public_keys: [keys/neuroctl.pub]      #   neuroctl keygen --signing / neuroctl sign
  transport:                              # how y, u, set points and status travel
    kind: zenoh                           #   zenoh or can; see docs/deploy.md and docs/protocol.md
    prefix: neuroctl/siso
    connect: [tcp/192.168.1.10:7447]      #   a zenohd router (several devices behind one)
  bounds:                                 # optional, may only tighten the manifest's bounds
    u_min: [0.0]
    u_max: [80.0]
    du_max: [10.0]                        #   largest move per sample
  setpoint:
    min: [0.0]                            # set points outside [min, max] are rejected and counted
    max: [10.0]
    max_rate: [0.5]                       # the set point in force ramps at most 0.5 units/s
  fallback:
    mode: hold                            # hold the last input, or 'safe' with safe_u: [...]
    stale_timeout_s: 3.0                  # no measurement this long -> fallback, flagged in status
  timing:
    mode: periodic                        # a tick every ts seconds; 'lockstep': one per measurement
    ts: 1.0                               # must equal the manifest's (and the plant's) sample time
    time_scale: 1.0                       # wall seconds per process second (0.001 in tests)
  initial_u: [0.0]                        # the input applied when the controller starts
  status:
    period_s: 5.0                         # publish a status record this often

sections:
  model      the .onnx file (relative paths are relative to the deploy file)
  plant      a shipped plant name or a plant YAML path; checks name, ts, sizes and bounds (required)
  trust      public_keys: only a model whose signature (MODEL.sig.json) verifies runs
  transport  passed as is to the transport layer (zenoh or can)
  bounds     input limits, enforced at one point after the model: rate limit, then bounds
  setpoint   accepted set-point range and ramp rate; optional 'initial'
  fallback   what happens on NaN model output, invalid or stale measurements
  timing     periodic (wall clock) or lockstep (deterministic SIL), ts, time_scale, max_steps
  initial_u  the actuator's input at start-up (the first rate limit starts from it)
  status     how often the status record (mode, counters, jitter, step time) is published
  certify    required: true (default) refuses a model without a passing certificate for the plant

examples:
  neuroctl run --config deploy.yaml --check      validate everything, start nothing
  neuroctl run --config deploy.yaml              run until Ctrl-C / SIGTERM
  neuroctl run --config deploy.yaml --print-status --max-steps 100
"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", required=True, metavar="DEPLOY.yaml", help="the deploy file")
    p.add_argument("--check", action="store_true", help="validate the deploy file, model and transport, then exit")
    p.add_argument("--max-steps", type=int, default=None, metavar="N",
                   help="stop after N steps (overrides timing.max_steps)")
    p.add_argument("--print-status", action="store_true", help="also print every status record as one JSON line")
    from neuroctl.runtime.log import add_log_arguments

    add_log_arguments(p)


def main(args: argparse.Namespace) -> int:
    import json
    import threading

    from neuroctl.runtime.deploy import load_deploy, make_transport
    from neuroctl.runtime.yamlconf import UserError

    # Without a plant the model cannot run, but --check still reports everything else.
    cfg = load_deploy(args.config, require_plant=not args.check)
    if args.max_steps is not None and args.max_steps < 1:
        raise UserError(f"--max-steps must be >= 1, got {args.max_steps}")
    try:
        transport = make_transport(cfg)
    except ModuleNotFoundError as exc:
        if exc.name != "neuroctl.runtime.transport.config":
            raise
        raise UserError("this build has no transport layer (runtime/transport/config.py is missing)") from None

    if args.check:
        m = cfg.manifest
        unchecked = _unchecked(cfg)
        print(f"ok: {cfg.path}" + (f" ({len(unchecked)} things not checked, listed below)" if unchecked else ""))
        print(f"  model      {cfg.model_path} ({m.name}, {m.action_kind}, window {m.features.window}x"
              f"{m.features.width}, sha256 {m.sha256[:12]}... verified)")
        print(f"  trust      {_trust_line(cfg)}")
        print(f"  plant      {cfg.plant.name if cfg.plant else 'NOT CHECKED: no plant given'}  "
              f"n_u={m.n_u} n_y={m.n_y} ts={cfg.timing.ts} s")
        print(f"  bounds     u in [{cfg.limits.u_min.tolist()}, {cfg.limits.u_max.tolist()}], "
              f"|du| <= {cfg.limits.du_max.tolist()} per sample")
        print(f"  setpoint   [{cfg.setpoint.y_min.tolist()}, {cfg.setpoint.y_max.tolist()}], "
              f"max rate {cfg.setpoint.max_rate.tolist()} /s")
        print(f"  fallback   {cfg.fallback.mode}, stale after {cfg.fallback.stale_timeout_s} s")
        print(f"  timing     {cfg.timing.mode}, time_scale {cfg.timing.time_scale}, "
              f"max_steps {cfg.timing.max_steps}")
        describe = getattr(transport, "describe", None)
        print(f"  transport  {describe() if describe else type(transport).__name__} (not opened)")
        print(f"  certify    {_certify_line(cfg)}")
        for line in unchecked:
            print(f"  not checked: {line}")
        return 0

    from neuroctl.runtime.loop import build_loop
    from neuroctl.stopping import stop_on_signals

    printer = (lambda rec: print(json.dumps(rec), flush=True)) if args.print_status else None
    loop = build_loop(cfg, transport, on_status=printer)
    stop = threading.Event()
    stop_on_signals(stop, "neuroctl run")
    final = loop.run(max_steps=args.max_steps, stop=stop)
    if printer is None:  # with --print-status the final record was just printed as published
        print(json.dumps(final), flush=True)
    return 0


def _trust_line(cfg) -> str:
    if cfg.trust is None:
        return "no trust section: the model's origin is not checked (any model with a matching sha256 runs)"
    from neuroctl.runtime.trust import load_signature, signature_path_for

    sig = load_signature(signature_path_for(cfg.manifest.path))
    return f"signature verified: signed by {sig.signer or '?'} (key {sig.key_id})"


def _unchecked(cfg) -> list[str]:
    """What --check could not verify, one line each (empty when everything was checked)."""
    out = []
    if cfg.plant is None:
        out.append("plant: the manifest's plant name, sample time, sizes and bounds against the plant it will "
                   "drive; 'neuroctl run' refuses to start without 'plant:'")
        out.append("setpoint: the accepted set-point range against the plant's output range")
    if cfg.trust is None:
        out.append("trust: who made the model and that its manifest was not edited (add trust.public_keys)")
    return out


def _certify_line(cfg) -> str:
    cert = cfg.certify.certificate
    if not cfg.certify.required:
        return "NOT REQUIRED (certify.required: false): this model runs without a certificate check"
    if cert is None:
        return "not checked: no plant, and a certificate is only valid for one plant"
    return (f"passed {cert.n_scenarios}/{cert.n_scenarios} scenarios on plant '{cert.plant_name}' "
            f"({cert.path.name}{', signed' if cert.signed else ''}; model, manifest and plant sha256 match)")
