"""Command-line plant options shared by ``neuroctl eval``, ``neuroctl sim`` and ``neuroctl sil``.

One definition of the flags (``--plant``, ``--y0``, ``--gain-scale``, ``--output-noise``,
``--input-noise``, ``--seed``), of their checks and of the tuples they take, so the three
commands accept exactly the same values and say the same thing about a bad one.  Only the
standard library is imported at module level.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from typing import Any


def add_plant_argument(p: argparse.ArgumentParser) -> None:
    p.add_argument("--plant", required=True, help="shipped plant name (see 'neuroctl plants') or a plant YAML path")


def add_plant_variation_arguments(p: argparse.ArgumentParser) -> None:
    """Start output, gain mismatch and noise of the simulated plant."""
    p.add_argument("--gain-scale", type=str, default=None, metavar="G",
                   help="plant gain factor (one value, or one per input as a comma tuple); default: the plant's")
    p.add_argument("--y0", type=str, default=None, metavar="Y",
                   help="start at rest at this output (comma tuple for MIMO); default: the plant's y0")
    p.add_argument("--output-noise", type=float, default=None, metavar="VAR", help="output noise variance")
    p.add_argument("--input-noise", type=float, default=None, metavar="VAR", help="input noise variance")
    p.add_argument("--seed", type=int, default=0, help="noise seed (default 0)")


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


def setpoints_from_args(texts: list[str], spec) -> list[list[float]]:
    """``--setpoint`` values: one tuple per run, each in the plant's output range."""
    setpoints = [parse_tuple(sp, spec.n_y, "set point") for sp in texts]
    for sp in setpoints:
        check_in_range(sp, spec, "set point")
    return setpoints


@dataclass(frozen=True)
class PlantOptions:
    """The checked values of the plant flags; ``plant()`` builds a fresh simulated plant from them."""

    spec: Any                        # runtime.plant_spec.PlantSpec
    y0: list[float] | None
    gain: list[float] | None
    output_noise: float | None
    input_noise: float | None
    seed: int

    def plant(self):
        from neuroctl.sim_bridge.plant import Plant

        return Plant(self.spec, seed=self.seed, gain_scale=self.gain, output_variance=self.output_noise,
                     input_variance=self.input_noise)


def plant_options(args: argparse.Namespace) -> PlantOptions:
    """Load --plant and check --y0, --gain-scale and the noise variances (``UserError`` naming the flag)."""
    from neuroctl.runtime.plant_spec import load_plant_spec
    from neuroctl.runtime.yamlconf import UserError

    spec = load_plant_spec(args.plant)
    y0 = None
    if args.y0 is not None:
        y0 = parse_tuple(args.y0, spec.n_y, "--y0")
        check_in_range(y0, spec, "--y0")
    gain = None
    if args.gain_scale is not None:
        gain = parse_tuple(args.gain_scale, spec.n_u if "," in args.gain_scale else 1, "--gain-scale", "input")
        if any(g <= 0 for g in gain):
            raise UserError(f"--gain-scale must be positive, got {args.gain_scale}")
    for name, var in (("--output-noise", args.output_noise), ("--input-noise", args.input_noise)):
        if var is not None and var < 0:
            raise UserError(f"{name} is a variance and must be >= 0, got {var:g}")
    return PlantOptions(spec, y0, gain, args.output_noise, args.input_noise, args.seed)
