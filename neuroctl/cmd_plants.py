"""neuroctl plants: the shipped plant descriptions at a glance."""

from __future__ import annotations

import argparse

HELP = "list the plant descriptions (sizes, bounds, ranges), or generate seeded families of plants"
DESCRIPTION = """\
List the plants in runtime/plants/ (or describe YAML files given by path).

Every command that takes --plant accepts one of these names or a path to your own YAML file;
the format is documented in docs/plants.md.

'neuroctl plants generate' draws plants from a documented family instead (docs/plants.md,
"Plant families"): fopdt, sopdt (dead time 0-8 samples, gains over a decade of either sign, fast
and slow), mimo_well, mimo_ill (2x2, well- and ill-conditioned), or mix (each family in turn).
It writes one YAML per plant and a suite.yaml listing them with the set points to test them at
(the input range is sized so that the top set point drives an input to its bound), for
'neuroctl suite run'.  The same --seed writes the same files.

examples:
  neuroctl plants
  neuroctl plants --json
  neuroctl plants my_plant.yaml
  neuroctl plants generate --family fopdt --count 4 --seed 1 --out out/fopdt
  neuroctl plants generate --family mix --count 24 --seed 11 --out suites/generality
"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("plants", nargs="*", metavar="PLANT", help="names or YAML paths (default: all shipped plants)")
    p.add_argument("--json", action="store_true", help="print a JSON list instead of a table")
    g = p.add_argument_group("generate (neuroctl plants generate ...)")
    g.add_argument("--family", help="fopdt, sopdt, mimo_well, mimo_ill or mix")
    g.add_argument("--count", type=int, default=4, help="how many plants (default 4)")
    g.add_argument("--seed", type=int, default=0, help="seed of the draw (default 0)")
    g.add_argument("--out", metavar="DIR", help="folder for the plant YAMLs and suite.yaml")
    g.add_argument("--name", help="suite name recorded in suite.yaml (default: the folder's name)")
    g.add_argument("--held-out", action="store_true",
                   help="mark the plants held out: never to be tuned on, only to check on")


def _fmt(v) -> str:
    return "[" + ", ".join(f"{x:g}" for x in v) + "]"


def generate(args: argparse.Namespace) -> int:
    import shlex
    from pathlib import Path

    from neuroctl.runtime.yamlconf import UserError
    from neuroctl.sim_bridge.families import FAMILIES, MIX, generate, write_plants

    if args.plants[1:]:
        raise UserError(f"generate takes no plant names, got {' '.join(args.plants[1:])}")
    if args.family not in (*FAMILIES, MIX):
        raise UserError(f"--family: got {args.family!r}, expected one of {', '.join((*FAMILIES, MIX))}")
    if args.count < 1:
        raise UserError(f"--count: got {args.count}, expected >= 1")
    if not args.out:
        raise UserError("generate needs --out DIR")
    cmd = ["neuroctl", "plants", "generate", "--family", args.family, "--count", str(args.count),
           "--seed", str(args.seed), "--out", args.out]
    if args.name:
        cmd += ["--name", args.name]
    if args.held_out:
        cmd.append("--held-out")
    plants = generate(args.family, args.count, args.seed)
    suite = write_plants(plants, args.out, args.name or Path(args.out).name, shlex.join(cmd), args.held_out)
    for p in plants:
        print(f"{p.name}: {p.notes}")
    print(f"wrote {len(plants)} plants and {suite}")
    return 0


def main(args: argparse.Namespace) -> int:
    import json

    if args.plants[:1] == ["generate"]:
        return generate(args)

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
