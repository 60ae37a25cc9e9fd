"""neuroctl certify: a scenario matrix through the runtime core and the plant; the certificate the gate reads."""

from __future__ import annotations

import argparse

HELP = ("certify a model on a plant: >= 100 closed-loop scenarios (set points, mismatch, noise, link faults, SIL); "
        "the certificate 'run' needs")
DESCRIPTION = """\
Run a model through a matrix of closed-loop scenarios on the simulated plant, with the runtime's
own controller core (the code 'neuroctl run' runs: features, onnxruntime, bounds and rate limits,
fallback), judge every run against its pass criteria, and write NAME.certificate.json beside the
model.  'neuroctl run' refuses a model without a passing certificate for its plant (deploy file:
certify.required, default true).

The default matrix (about 100-120 scenarios, built from the plant description alone):
  step, ramp     set points spread over the output range, most of them off any training grid
  change         from rest at one set point to another across the range
  gain           plant gain x0.8 and x1.2 (MIMO: also one input up, the others down)
  dead_time      one sample more (and one less where the plant has a dead time) on every input
  noise          measurement, input, and both: std 1 % of the output / input span
  fault          link faults: drop (30 % of measurements lost), stall (longer than the stale
                 timeout: fallback entered and left), nan (measurements the core rejects)
  sil            two scenarios each as true SIL over Zenoh and CAN ('neuroctl sil'): they must
                 reproduce the core-level run exactly
Pass criteria (defaults in docs/certify.md; a --scenarios file overrides them): offset error
(OE) on the true output as a fraction of the output span, overshoot as a fraction of the
set-point change, settling time, 0 bound violations, fallback only where a fault explains it.

The certificate records the scenarios and criteria, every scenario's figures, the sha256 of the
model, its manifest and the plant file, and this tool's version; it is signed with a model-signing
key where one is given (--signing-key, or $NEUROCTL_SIGNING_KEY).  Each scenario has its own seed
(from --seed and its name), so the figures are the same with any --workers and with --ray.

examples:
  neuroctl certify --plant siso --model exported_models/siso_ddpg.onnx --workers 2
  neuroctl certify --plant siso --model exported_models/siso_ddpg.onnx --workers 2 --json
  neuroctl certify --plant paper_machine --model exported_models/paper_machine_nn.onnx --report out/pm_nn
  neuroctl certify --plant siso --model m.onnx --scenarios my_scenarios.yaml --ray local
  neuroctl certify --plant siso --model m.onnx --ray ray://head:10001

--json prints {"passed", "plant", "model", "certificate", "summary", "scenarios": [{"name",
"passed", "oe", "oe_frac", "overshoot", "settling", "bound_violations", "fallback_steps", ...,
"failed": [criteria]}], "wall_s", "workers"}.  Exit status 0: passed; 1: the certificate was
written and says failed; 2: a usage or file error.
"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--plant", required=True, help="shipped plant name (see 'neuroctl plants') or a plant YAML path")
    p.add_argument("--model", required=True, metavar="PATH.onnx", help="the model, its manifest beside it")
    p.add_argument("--scenarios", metavar="FILE.yaml", default=None,
                   help="scenario matrix settings, criteria and extra scenarios (docs/certify.md); default: built in")
    par = p.add_mutually_exclusive_group()
    par.add_argument("--workers", type=int, default=1, metavar="N", help="processes to run scenarios in (default 1)")
    par.add_argument("--ray", metavar="ADDRESS", default=None,
                     help="run on Ray: 'local' starts one here, else a cluster address (needs neuroctl[cluster])")
    p.add_argument("--seed", type=int, default=None, help="base seed (default: the scenarios file's, else 0)")
    p.add_argument("--certificate", metavar="PATH", default=None,
                   help="where to write the certificate (default: NAME.certificate.json beside the model)")
    p.add_argument("--signing-key", metavar="KEY", default=None,
                   help="sign the certificate with this Ed25519 key (neuroctl keygen --signing); "
                        "default: $NEUROCTL_SIGNING_KEY if set, else unsigned")
    p.add_argument("--report", metavar="DIR", default=None,
                   help="write a Markdown report with plots (worst scenario first) into DIR")
    p.add_argument("--json", action="store_true", help="print the result as JSON")


def main(args: argparse.Namespace) -> int:
    import json
    import os
    import shlex
    import sys
    import time
    from pathlib import Path

    from neuroctl.runtime.certificate import certificate_path_for
    from neuroctl.runtime.manifest import check_against_plant, load_manifest, verify_model_file
    from neuroctl.runtime.plant_spec import load_plant_spec, resolve_plant_path
    from neuroctl.runtime.yamlconf import UserError
    from neuroctl.sim_bridge import certify as engine
    from neuroctl.sim_bridge.scenarios import STALE_SAMPLES, build_scenarios, load_settings

    model = Path(args.model)
    if model.suffix != ".onnx" or not model.is_file():
        raise UserError(f"--model {args.model!r}: expected an existing .onnx file with its manifest beside it")
    if args.workers < 1:
        raise UserError(f"--workers must be at least 1, got {args.workers}")
    plant_file = resolve_plant_path(args.plant)
    spec = load_plant_spec(plant_file)
    manifest = load_manifest(model)
    check_against_plant(manifest, spec)
    verify_model_file(manifest)  # sha256 and graph framing; the workers open the session itself
    settings, explicit = load_settings(args.scenarios)
    if args.seed is not None:
        if args.seed < 0:
            raise UserError(f"--seed must be >= 0, got {args.seed}")
        settings.seed = args.seed
    scenarios, plan = build_scenarios(spec, settings, explicit, args.scenarios or "<default scenarios>")
    stale = settings.stale_timeout_s if settings.stale_timeout_s is not None else STALE_SAMPLES * spec.ts
    job = engine.Job(str(model), str(plant_file), stale)
    if args.ray is not None:
        _need_ray()
    key = args.signing_key or os.environ.get("NEUROCTL_SIGNING_KEY")
    if key:  # a bad key is found before the matrix runs, not after
        from neuroctl.runtime.trust import load_private_key

        load_private_key(key)

    bar = _progress(len(scenarios), f"certify {manifest.name} on {spec.name}")
    t0 = time.perf_counter()
    try:
        results = engine.run_matrix(scenarios, job, workers=args.workers, ray_address=args.ray, progress=bar.update)
    finally:
        bar.close()
    wall = time.perf_counter() - t0

    command = "neuroctl certify " + " ".join(shlex.quote(a) for a in sys.argv[2:]) if sys.argv[1:2] == ["certify"] \
        else f"neuroctl certify --plant {args.plant} --model {args.model}"
    settings_rec = {"seed": settings.seed, "source": settings.source, "stale_timeout_s": stale,
                    "criteria": settings.criteria, "kinds": settings.kinds, "matrix": vars(plan)}
    cert = engine.make_certificate(model=model, plant_file=plant_file, plant_name=spec.name, scenarios=scenarios,
                                   results=results, settings=settings_rec, command=command)
    if key:
        from neuroctl.runtime.certificate import sign_certificate

        cert = sign_certificate(cert, key)
    cert_path = Path(args.certificate) if args.certificate else certificate_path_for(model)
    engine.write_certificate(cert, cert_path)
    report_path = None
    if args.report:
        from neuroctl.sim_bridge.certify_report import write_report

        report_path = write_report(Path(args.report), cert, scenarios, results, spec)

    if args.json:
        out = {"passed": cert["passed"], "plant": spec.name, "model": str(model), "certificate": str(cert_path),
               "summary": cert["summary"], "scenarios": [r.record() for r in results], "wall_s": round(wall, 2),
               "workers": args.workers if args.ray is None else f"ray:{args.ray}"}
        if report_path:
            out["report"] = str(report_path)
        print(json.dumps(out))
    else:
        print(_summary(cert, results, wall, args, cert_path, report_path))
    return 0 if cert["passed"] else 1


def _need_ray() -> None:
    from neuroctl.runtime.yamlconf import UserError

    try:
        import ray  # noqa: F401
    except ModuleNotFoundError:
        raise UserError("--ray needs the 'ray' package: pip install 'neuroctl[cluster]'") from None


class _NoBar:
    def update(self, n: int = 1) -> None:
        pass

    def close(self) -> None:
        pass


def _progress(total: int, desc: str):
    try:
        from tqdm import tqdm
    except ModuleNotFoundError:
        return _NoBar()
    import sys

    return tqdm(total=total, desc=desc, unit="scenario", file=sys.stderr, disable=None, leave=False)


def _summary(cert: dict, results, wall: float, args, cert_path, report_path) -> str:
    s = cert["summary"]
    verdict = "PASSED" if cert["passed"] else "FAILED"
    lines = [f"{verdict}: {s['passed']}/{s['scenarios']} scenarios of {cert['model']['name']} on plant "
             f"'{cert['plant']['name']}' in {wall:.1f} s"
             f" ({'ray ' + args.ray if args.ray else f'{args.workers} worker(s)'})"]
    for kind, c in s["by_kind"].items():
        lines.append(f"  {kind:<10} {c['passed']:>3}/{c['total']}")
    worst = sorted(results, key=lambda r: -r.score)[:10]
    lines.append(f"{'worst scenarios':<34}{'OE/span':>9}{'overshoot':>11}{'settling':>10}{'fallback':>10}  failed")
    for r in worst:
        f = r.figures
        over = "-" if f["overshoot"] is None else f"{f['overshoot']:.3g}"
        failed = ",".join(c["criterion"] for c in r.checks if not c["ok"]) or "-"
        lines.append(f"  {r.name:<32}{f['oe_frac']:>9.3g}{over:>11}{f['settling']:>10}"
                     f"{f['fallback_steps']:>10}  {failed}")
    if s["failing"]:
        lines.append("failing: " + ", ".join(s["failing"]))
    lines.append(f"certificate: {cert_path}")
    if report_path:
        lines.append(f"report: {report_path}")
    return "\n".join(lines)
