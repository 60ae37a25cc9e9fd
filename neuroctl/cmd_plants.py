"""neuroctl plants: the shipped plant descriptions at a glance."""

from __future__ import annotations

import argparse

HELP = "list the plant descriptions: sizes, sample time, bounds, ranges"
DESCRIPTION = """\
List the plants in runtime/plants/ (or describe one YAML file given by path).

Every command that takes --plant accepts one of these names or a path to your own YAML file;
the format is documented in docs/plants.md.

example:
  neuroctl plants
  neuroctl plants --json
  neuroctl plants my_plant.yaml
"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("plants", nargs="*", metavar="PLANT", help="names or YAML paths (default: all shipped plants)")
    p.add_argument("--json", action="store_true", help="print a JSON list instead of a table")


def _fmt(v) -> str:
    return "[" + ", ".join(f"{x:g}" for x in v) + "]"


def main(args: argparse.Namespace) -> int:
    import json

    from neuroctl.runtime.plant_spec import load_plant_spec, plant_names
    from neuroctl.sim_bridge.plant import discrete_model

    rows = []
    for name in args.plants or plant_names():
        spec = load_plant_spec(name)
        a, _, _ = discrete_model(spec)
        rows.append({
            "name": spec.name, "inputs": spec.n_u, "outputs": spec.n_y, "states": a.shape[0],
            "ts": spec.ts, "model": spec.model_type, "u_min": spec.u_min.tolist(),
            "u_max": spec.u_max.tolist(), "du_max": spec.du_max.tolist(), "y_min": spec.y_min.tolist(),
            "y_max": spec.y_max.tolist(), "description": spec.description,
        })
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    head = f"{'plant':<15}{'u x y':>6}{'states':>8}{'Ts':>6}  {'input bounds':<26}{'output range':<22}model"
    print(head)
    print("-" * len(head))
    for r in rows:
        bounds = f"{_fmt(r['u_min'])}..{_fmt(r['u_max'])}"
        rng = f"{_fmt(r['y_min'])}..{_fmt(r['y_max'])}"
        print(f"{r['name']:<15}{str(r['inputs']) + 'x' + str(r['outputs']):>6}{r['states']:>8}{r['ts']:>6g}  "
              f"{bounds:<26}{rng:<22}{r['model']}")
    for r in rows:
        print(f"  {r['name']}: {r['description']}")
    return 0
