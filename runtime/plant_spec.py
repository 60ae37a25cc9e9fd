"""Plant descriptions: YAML files in ``runtime/plants/`` read into a validated ``PlantSpec``.

The format is documented in ``docs/plants.md``.  Three model types are accepted:

- ``discrete_tf``: a SISO (or MIMO, as nested lists) discrete transfer function in descending
  powers of z, python-control's convention, plus ``delay`` whole samples of input delay;
- ``continuous_tf``: a transfer-function matrix in s, discretised with python-control's
  ``c2d`` (zero-order hold) at ``ts``;
- ``state_space``: matrices ``A, B, C`` (and optionally ``D``), discrete unless ``continuous``.

Validation happens here, once, so that the ``Plant`` can trust what it is given.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from neuroctl.runtime.yamlconf import ConfigError, Section, load_yaml

PLANTS_DIR = Path(__file__).parent / "plants"
MODEL_TYPES = ("discrete_tf", "continuous_tf", "state_space")
TOP_KEYS = (
    "name", "description", "ts", "inputs", "outputs", "model", "input_bounds", "output_range",
    "noise", "gain_scale", "y0", "units",
)
TIME_UNITS = ("s", "min", "h")


@dataclass(frozen=True)
class TransferElement:
    """One SISO element of a transfer-function matrix (input j -> output i)."""

    num: tuple[float, ...]
    den: tuple[float, ...]
    delay: int = 0


@dataclass(frozen=True)
class PlantSpec:
    """Everything a plant description says, checked for consistency."""

    name: str
    description: str
    ts: float
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    model_type: str
    # For transfer functions: elements[i][j]; for state space: the matrices.
    elements: tuple[tuple[TransferElement, ...], ...] | None
    matrices: dict[str, np.ndarray] | None
    continuous: bool
    u_min: np.ndarray
    u_max: np.ndarray
    du_max: np.ndarray
    y_min: np.ndarray
    y_max: np.ndarray
    output_variance: np.ndarray
    input_variance: np.ndarray
    gain_scale: np.ndarray
    y0: np.ndarray
    source: str = field(default="")
    # Engineering units per signal, for labels only ("" where the description gives none).
    input_units: tuple[str, ...] = ()
    output_units: tuple[str, ...] = ()
    # What ts, the model's time constants and the runtime's process time are counted in.
    time_unit: str = "s"

    @property
    def n_u(self) -> int:
        return len(self.inputs)

    @property
    def n_y(self) -> int:
        return len(self.outputs)


def plant_names() -> list[str]:
    return sorted(p.stem for p in PLANTS_DIR.glob("*.yaml"))


def resolve_plant_path(name_or_path: str | Path, *, base: str | Path | None = None,
                       file: str | Path = "<command line>", key: str = "plant") -> Path:
    """The YAML file of a plant: a path (a ``Path``, or text ending in .yaml/.yml or holding a
    '/'), relative to ``base`` (default: the working directory), else a shipped plant's name.

    A file in the working directory never shadows a shipped plant of the same name.  Errors are
    ``ConfigError`` naming ``file`` and ``key`` (where the value was read: the command line, a
    deploy file, ...).
    """
    text = str(name_or_path)
    if isinstance(name_or_path, Path) or text.endswith((".yaml", ".yml")) or "/" in text:
        candidate = Path(text).expanduser()
        if base is not None and not candidate.is_absolute():
            candidate = Path(os.path.normpath(Path(base) / candidate))
        if not candidate.is_file():
            raise ConfigError(file, key, text, f"a plant YAML file (looked for {candidate})")
        return candidate
    path = PLANTS_DIR / f"{text}.yaml"
    if not path.is_file():
        raise ConfigError(file, key, text,
                          "a shipped plant (" + ", ".join(plant_names()) + ") or a path to a plant YAML file")
    return path


def load_plant_spec(name_or_path: str | Path, **where: Any) -> PlantSpec:
    """Resolve (``resolve_plant_path``; ``where``: its base, file and key) and read a plant description."""
    path = resolve_plant_path(name_or_path, **where)
    return parse_plant_spec(load_yaml(path), path)


def parse_plant_spec(data: dict[str, Any], file: str | Path) -> PlantSpec:
    top = Section(data, file)
    top.unknown_keys(TOP_KEYS)
    name = top.get_str("name")
    ts = top.get_float("ts", positive=True)
    inputs = _names(top, "inputs")
    outputs = _names(top, "outputs")
    n_u, n_y = len(inputs), len(outputs)

    model = top.section("model")
    model_type = model.get_str("type", choices=MODEL_TYPES)
    elements, matrices, continuous = None, None, model_type == "continuous_tf"
    if model_type == "state_space":
        model.unknown_keys(("type", "A", "B", "C", "D", "continuous"))
        continuous = model.get_bool("continuous", False)
        matrices = _state_space(model, n_u, n_y)
    else:
        model.unknown_keys(("type", "num", "den", "delay"))
        elements = _transfer_matrix(model, n_u, n_y, continuous)

    bounds = top.section("input_bounds")
    bounds.unknown_keys(("min", "max", "rate"))
    u_min = np.array(bounds.get_vector("min", n_u))
    u_max = np.array(bounds.get_vector("max", n_u))
    for j in range(n_u):
        if u_min[j] >= u_max[j]:
            raise bounds.error("min", u_min.tolist(), f"each min < max (max is {u_max.tolist()})")
    du_max = np.array(bounds.get_vector("rate", n_u, (u_max - u_min).tolist()))
    if np.any(du_max <= 0):
        raise bounds.error("rate", du_max.tolist(), "positive largest moves per sample")

    yr = top.section("output_range")
    yr.unknown_keys(("min", "max"))
    y_min = np.array(yr.get_vector("min", n_y))
    y_max = np.array(yr.get_vector("max", n_y))
    for i in range(n_y):
        if y_min[i] >= y_max[i]:
            raise yr.error("min", y_min.tolist(), f"each min < max (max is {y_max.tolist()})")

    noise = top.section("noise", {})
    noise.unknown_keys(("output_variance", "input_variance"))
    out_var = np.array(noise.get_vector("output_variance", n_y, 0.0))
    in_var = np.array(noise.get_vector("input_variance", n_u, 0.0))
    if np.any(out_var < 0) or np.any(in_var < 0):
        raise noise.error("output_variance", out_var.tolist(), "variances >= 0")

    gain = np.array(top.get_vector("gain_scale", n_u, 1.0))
    if np.any(gain <= 0):
        raise top.error("gain_scale", gain.tolist(), "positive gain factors")
    y0 = np.array(top.get_vector("y0", n_y, 0.0))
    units = top.section("units", {})
    units.unknown_keys(("inputs", "outputs", "time"))
    input_units = _units(units, "inputs", n_u)
    output_units = _units(units, "outputs", n_y)
    time_unit = units.get_str("time", "s", choices=TIME_UNITS)

    return PlantSpec(
        name=name, description=top.get_str("description", ""), ts=ts, inputs=inputs,
        outputs=outputs, model_type=model_type, elements=elements, matrices=matrices,
        continuous=continuous, u_min=u_min, u_max=u_max, du_max=du_max, y_min=y_min, y_max=y_max,
        output_variance=out_var, input_variance=in_var, gain_scale=gain, y0=y0, source=str(file),
        input_units=input_units, output_units=output_units, time_unit=time_unit,
    )


def _names(top: Section, key: str) -> tuple[str, ...]:
    value = top.raw(key)
    if not isinstance(value, list) or not value or not all(isinstance(v, str) for v in value):
        raise top.error(key, value, "a non-empty list of signal names")
    return tuple(value)


def _units(units: Section, key: str, n: int) -> tuple[str, ...]:
    if not units.has(key):
        return ("",) * n
    value = units.raw(key)
    if not isinstance(value, list) or len(value) != n or not all(isinstance(v, str) for v in value):
        raise units.error(key, value, f"a list of {n} unit strings, one per signal (\"\" for none)")
    return tuple(value)


def _poly(section: Section, key: str, value: Any) -> tuple[float, ...]:
    if not isinstance(value, list) or not value:
        raise section.error(key, value, "a non-empty list of polynomial coefficients")
    coeffs = []
    for c in value:
        if isinstance(c, bool) or not isinstance(c, (int, float)) or not np.isfinite(c):
            raise section.error(key, value, "finite polynomial coefficients")
        coeffs.append(float(c))
    return tuple(coeffs)


def _transfer_matrix(model: Section, n_u: int, n_y: int, continuous: bool) -> tuple:
    num, den = model.raw("num"), model.raw("den")
    delay = model.raw("delay", 0)
    siso = n_u == 1 and n_y == 1 and isinstance(num, list) and num and not isinstance(num[0], list)
    if siso:
        num, den, delay = [[num]], [[den]], [[delay]]
    elif not isinstance(delay, list):
        delay = [[delay] * n_u for _ in range(n_y)]
    for key, value in (("num", num), ("den", den), ("delay", delay)):
        if (not isinstance(value, list) or len(value) != n_y
                or any(not isinstance(row, list) or len(row) != n_u for row in value)):
            raise model.error(key, value, f"a {n_y}x{n_u} matrix (outputs x inputs), one entry per element")
    rows = []
    for i in range(n_y):
        row = []
        for j in range(n_u):
            n = _poly(model, f"num[{i}][{j}]", num[i][j])
            d = _poly(model, f"den[{i}][{j}]", den[i][j])
            d_trim = np.trim_zeros(np.array(d), "f")
            n_trim = np.trim_zeros(np.array(n), "f")
            if d_trim.size == 0:
                raise model.error(f"den[{i}][{j}]", list(d), "a non-zero denominator")
            if n_trim.size > d_trim.size:
                raise model.error(f"num[{i}][{j}]", list(n), "a proper transfer function (num degree <= den degree)")
            dl = delay[i][j]
            if isinstance(dl, bool) or not isinstance(dl, int) or dl < 0:
                raise model.error(f"delay[{i}][{j}]", dl, "a whole number of samples >= 0")
            # A sampled controller reads y[k] before it applies u[k]: an element with direct
            # feedthrough (equal degrees) would make that an algebraic loop.  Discretised by
            # zero-order hold a continuous element keeps its feedthrough, unless delayed.
            if n_trim.size == d_trim.size and (not continuous or dl == 0):
                kind = "discrete" if not continuous else "continuous (or delay >= 1)"
                raise model.error(
                    f"num[{i}][{j}]", list(n),
                    f"a strictly proper {kind} transfer function (num degree < den degree); "
                    "add a sample of delay if the plant responds within the same sample",
                )
            _check_poles(model, f"den[{i}][{j}]", list(d), np.roots(d_trim), continuous)
            row.append(TransferElement(tuple(n_trim.tolist() or [0.0]), tuple(d_trim.tolist()), dl))
        rows.append(tuple(row))
    return tuple(rows)


def _state_space(model: Section, n_u: int, n_y: int) -> dict[str, np.ndarray]:
    mats = {}
    for key in ("A", "B", "C", "D"):
        if key == "D" and not model.has("D"):
            continue
        value = model.raw(key)
        try:
            arr = np.array(value, dtype=float)
        except (TypeError, ValueError):
            raise model.error(key, value, "a matrix of numbers (list of rows)") from None
        if arr.ndim != 2 or not np.all(np.isfinite(arr)):
            raise model.error(key, value, "a matrix of finite numbers (list of rows)")
        mats[key] = arr
    n_x = mats["A"].shape[0]
    expect = {"A": (n_x, n_x), "B": (n_x, n_u), "C": (n_y, n_x), "D": (n_y, n_u)}
    for key, arr in mats.items():
        if arr.shape != expect[key]:
            raise model.error(key, arr.tolist(), f"shape {expect[key]} (states={n_x}, inputs={n_u}, outputs={n_y})")
    if "D" in mats and np.any(mats["D"] != 0):
        raise model.error("D", mats["D"].tolist(), "zeros: a sampled loop needs a strictly proper plant")
    _check_poles(model, "A", mats["A"].tolist(), np.linalg.eigvals(mats["A"]), model.get_bool("continuous", False))
    return mats


# Margin inside the stability boundary: a pole on it (an integrator) leaves the MPC teacher's
# open-loop observer without a steady state, so the boundary itself is refused.
_POLE_MARGIN = 1e-9


def _check_poles(model: Section, key: str, value: Any, poles: np.ndarray, continuous: bool) -> None:
    """Refuse an unstable (or marginally stable) element: the MPC teacher and its open-loop
    observer need an asymptotically stable model (trainer/mpc.py); so does a resting state."""
    if poles.size == 0 or not np.all(np.isfinite(poles)):
        return
    if continuous:
        worst = poles[np.argmax(poles.real)]
        if worst.real >= -_POLE_MARGIN:
            raise model.error(key, value, f"a stable plant (every pole with real part < 0); it has a pole at "
                                          f"{_fmt_pole(worst)}")
    else:
        worst = poles[np.argmax(np.abs(poles))]
        if abs(worst) >= 1 - _POLE_MARGIN:
            raise model.error(key, value, f"a stable plant (every pole inside the unit circle, |z| < 1); it has "
                                          f"a pole at z = {_fmt_pole(worst)} (|z| = {abs(worst):.4g})")


def _fmt_pole(p: complex) -> str:
    return f"{p.real:.4g}" if abs(p.imag) < 1e-12 else f"{p.real:.4g}{p.imag:+.4g}j"
