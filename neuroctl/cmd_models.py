"""neuroctl models: the models and deploy examples shipped inside the package."""

from __future__ import annotations

import argparse

HELP = "list the shipped models (plant, algorithm, action, window, sha256) and deploy examples"
DESCRIPTION = """\
List the ONNX models that ship with neuroctl (the repo's exported_models/, installed inside the
package) with what their manifests say, and the example deploy files (examples/).

A deploy file's 'model:' and the --model option of 'eval' and 'sil' accept a shipped model's name
(e.g. siso_ddpg) in place of a path, so an edge device that installed only the wheel can start at
once:

  neuroctl models
  neuroctl run --check --config "$(neuroctl models --example deploy_siso_zenoh)"
  neuroctl eval --plant siso --model siso_ddpg --setpoint 5

--json prints {"models": [{"name", "path", "plant", "algorithm", "arch", "action", "window",
"sha256", "bytes"}, ...], "examples": [PATH, ...]}.  --path NAME / --example NAME print one
model's or one example's path alone (for scripts).
"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    g = p.add_mutually_exclusive_group()
    g.add_argument("--json", action="store_true", help="print the list as JSON")
    g.add_argument("--path", metavar="NAME", help="print the path of the shipped model NAME and nothing else")
    g.add_argument("--example", metavar="NAME", help="print the path of the deploy example NAME and nothing else")


def main(args: argparse.Namespace) -> int:
    import json
    from pathlib import Path

    from neuroctl.runtime.manifest import load_manifest
    from neuroctl.runtime.shipped import shipped_examples, shipped_model_names, shipped_model_path, shipped_models
    from neuroctl.runtime.yamlconf import UserError

    if args.path is not None:
        path = shipped_model_path(args.path)
        if path is None:
            raise UserError(f"--path {args.path!r}: no shipped model of that name; shipped: "
                            + ", ".join(shipped_model_names()))
        print(path)
        return 0
    if args.example is not None:
        found = [p for p in shipped_examples() if p.stem == args.example or p.name == args.example]
        if not found:
            raise UserError(f"--example {args.example!r}: no such deploy example; shipped: "
                            + ", ".join(p.stem for p in shipped_examples()))
        print(found[0])
        return 0

    rows = []
    for path in shipped_models():
        m = load_manifest(path)
        rows.append({"name": m.name, "path": str(path), "plant": m.plant_name,
                     "algorithm": m.training.get("algorithm"), "arch": m.training.get("arch"),
                     "action": m.action_kind, "window": [m.features.window, m.features.width],
                     "sha256": m.sha256, "bytes": path.stat().st_size})
    examples = [str(p) for p in shipped_examples()]
    if args.json:
        print(json.dumps({"models": rows, "examples": examples}, indent=2))
        return 0
    head = f"{'model':<24}{'plant':<15}{'algorithm':<11}{'action':<10}{'window':>8}  {'sha256':<14}{'kB':>6}"
    print(head)
    print("-" * len(head))
    for r in rows:
        window = f"{r['window'][0]}x{r['window'][1]}"
        print(f"{r['name']:<24}{r['plant']:<15}{r['algorithm'] or '?':<11}{r['action']:<10}{window:>8}  "
              f"{r['sha256'][:12]:<14}{r['bytes'] / 1000:>6.0f}")
    if rows:
        print(f"in {Path(rows[0]['path']).parent}")
    print("deploy examples:" if examples else "deploy examples: none in this build")
    for e in examples:
        print(f"  {e}")
    return 0
