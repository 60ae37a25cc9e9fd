"""Seeded families of plants, for testing generality on plants nobody tuned for.

Each family draws plant descriptions (the YAML format of docs/plants.md, read back through
``runtime.plant_spec``) and the set points to test them at.  All values are deviation variables
around an operating point (the plant rests at y0 = 0 on u = 0), in engineering units:

    fopdt      first order plus dead time, discrete: K (1 - a) z^-1 / (1 - a z^-1) * z^-d,
               a = exp(-1/tau); |K| log-uniform in [0.3, 3] (a decade), either sign; tau
               log-uniform in [1.5, 50] samples (fast and slow); d in 0..8 samples
    sopdt      second order plus dead time, continuous (zoh at ts = 1): overdamped
               K / ((t1 s + 1)(t2 s + 1)) with t1 in [2, 40], t2 = t1 * [0.1, 0.6], or underdamped
               K wn^2 / (s^2 + 2 zeta wn s + wn^2) with zeta in [0.4, 0.8], 1/wn in [2, 15]; d in 0..8
    mimo_well  2x2 first-order elements, diagonally dominant (off-diagonal 10-30 % of the diagonal
               gain), condition number < 5, time constants 5-40, delays 0-3
    mimo_ill   2x2 with a common time constant 20-80 and gain U diag(s, s / kappa) V^T, kappa
               (condition number) log-uniform in [20, 150] (the distillation column has ~140)

Ranges.  SISO: output range [-0.2 S, S], S log-uniform in [1, 100]; the input range is sized so
that holding y = S takes 80-95 % of it (u_max = S / (|K| f), f in [0.8, 0.95]; mirrored for a
negative gain), so a step to the top set point saturates the input during its transient: an
active bound, which the MPC teacher respects and the learners must too.  Half the plants also
get a rate limit of 5-25 % of the input range per sample.  MIMO: inputs in [-U, U] (U in
{10, 20, 50, 100}), outputs in +-70 % of what the inputs can reach per output.

Set points.  SISO: 25 %, 60 % and 90 % of S (the last one needs the input at its bound during
the transient).  MIMO: three pairs y = K u, u drawn inside 85 % of the input box, spread apart,
the last needing at least 75 % of some input's range at steady state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

FAMILIES = ("fopdt", "sopdt", "mimo_well", "mimo_ill")
MIX = "mix"  # cycle through every family


@dataclass
class GeneratedPlant:
    name: str
    family: str
    data: dict[str, Any]                   # the plant description, as the YAML holds it
    setpoints: list[list[float]]           # set points to test, one list of n_y values each
    notes: str                             # one line: what was drawn

    def yaml_text(self) -> str:
        import yaml

        head = f"# Generated plant ({self.family}): {self.notes}\n"
        return head + yaml.safe_dump(self.data, sort_keys=False, default_flow_style=None, width=110)


def _sig(x: float, digits: int = 3) -> float:
    """Round to significant digits: generated files read like ones a person wrote."""
    if x == 0 or not math.isfinite(x):
        return float(x)
    return float(round(x, digits - 1 - int(math.floor(math.log10(abs(x))))))


def _loguniform(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))


def _siso_ranges(rng: np.random.Generator, k: float) -> tuple[dict, dict, list[list[float]], str]:
    s = _sig(_loguniform(rng, 1.0, 100.0), 2)
    f = float(rng.uniform(0.8, 0.95))
    u_top = _sig(s / (abs(k) * f), 2)          # input that holds y = s, over f
    u_other = _sig(0.2 * s / (abs(k) * f), 2)   # room for the -0.2 s end
    lo, hi = (-u_other, u_top) if k > 0 else (-u_top, u_other)
    bounds: dict[str, Any] = {"min": [lo], "max": [hi]}
    note = f"output span {s * 1.2:g}, steady input at the top {100 * s / abs(k) / u_top:.0f} % of its bound"
    if rng.random() < 0.5:
        bounds["rate"] = [_sig(float(rng.uniform(0.05, 0.25)) * (hi - lo), 2)]
        note += f", rate limit {bounds['rate'][0]:g}/sample"
    sps = [[_sig(q * s, 3)] for q in (0.25, 0.6, 0.9)]
    return bounds, {"min": [_sig(-0.2 * s, 3)], "max": [s]}, sps, note


def _base(name: str, description: str, n_u: int, n_y: int) -> dict[str, Any]:
    return {"name": name, "description": description, "ts": 1.0,
            "inputs": [f"u{j + 1}" for j in range(n_u)] if n_u > 1 else ["u"],
            "outputs": [f"y{i + 1}" for i in range(n_y)] if n_y > 1 else ["y"]}


def fopdt(name: str, rng: np.random.Generator) -> GeneratedPlant:
    k = _sig(_loguniform(rng, 0.3, 3.0) * (1 if rng.random() < 0.5 else -1), 3)
    tau = _loguniform(rng, 1.5, 50.0)
    a = _sig(math.exp(-1.0 / tau), 4)
    d = int(rng.integers(0, 9))
    bounds, yr, sps, note = _siso_ranges(rng, k)
    data = _base(name, f"first order plus dead time: K={k:g}, tau={tau:.3g}, dead time {d}", 1, 1)
    data.update(model={"type": "discrete_tf", "num": [_sig(k * (1 - a), 4)], "den": [1.0, -a], "delay": d},
                input_bounds=bounds, output_range=yr)
    return GeneratedPlant(name, "fopdt", data, sps, f"K={k:g}, tau={tau:.3g} samples, dead time {d}; {note}")


def sopdt(name: str, rng: np.random.Generator) -> GeneratedPlant:
    k = _sig(_loguniform(rng, 0.3, 3.0) * (1 if rng.random() < 0.5 else -1), 3)
    d = int(rng.integers(0, 9))
    if rng.random() < 0.5:
        t1 = _sig(_loguniform(rng, 2.0, 40.0), 3)
        t2 = _sig(t1 * float(rng.uniform(0.1, 0.6)), 3)
        den = [_sig(t1 * t2, 4), _sig(t1 + t2, 4), 1.0]
        num = [k]
        what = f"overdamped, time constants {t1:g} and {t2:g}"
    else:
        zeta = _sig(float(rng.uniform(0.4, 0.8)), 2)
        tn = _sig(_loguniform(rng, 2.0, 15.0), 3)   # 1 / wn
        den = [_sig(tn * tn, 4), _sig(2 * zeta * tn, 4), 1.0]
        num = [k]
        what = f"underdamped, zeta {zeta:g}, 1/wn {tn:g}"
    bounds, yr, sps, note = _siso_ranges(rng, k)
    data = _base(name, f"second order plus dead time: K={k:g}, {what}, dead time {d}", 1, 1)
    data.update(model={"type": "continuous_tf", "num": num, "den": den, "delay": d},
                input_bounds=bounds, output_range=yr)
    return GeneratedPlant(name, "sopdt", data, sps, f"K={k:g}, {what}, dead time {d}; {note}")


def _mimo(name: str, rng: np.random.Generator, family: str, gain: np.ndarray, taus: np.ndarray,
          delays: np.ndarray, what: str) -> GeneratedPlant:
    u_box = float(rng.choice([10.0, 20.0, 50.0, 100.0]))
    corners = np.array([[a, b] for a in (-u_box, u_box) for b in (-u_box, u_box)])
    reach = np.max(np.abs(corners @ gain.T), axis=0)
    y_half = np.array([_sig(0.7 * r, 2) for r in reach])
    # Candidate set points: steady inputs inside 85 % of the box, outputs inside the range.
    cand_u = rng.uniform(-0.85 * u_box, 0.85 * u_box, size=(4000, 2))
    cand_y = cand_u @ gain.T
    ok = np.all(np.abs(cand_y) <= 0.9 * y_half, axis=1)
    cand_u, cand_y = cand_u[ok], cand_y[ok]
    big = np.flatnonzero(np.max(np.abs(cand_u), axis=1) >= 0.75 * u_box)
    first = int(big[np.argmax(np.linalg.norm(cand_y[big] / y_half, axis=1))]) if big.size else 0
    chosen = [first]
    z = cand_y / y_half
    while len(chosen) < 3:
        dist = np.min(np.linalg.norm(z[:, None, :] - z[None, chosen, :], axis=2), axis=1)
        chosen.append(int(np.argmax(dist)))
    sps = [[_sig(float(v), 3) for v in cand_y[i]] for i in chosen[1:] + chosen[:1]]  # bound-heavy one last
    num = [[[_sig(float(gain[i, j]), 4)] for j in range(2)] for i in range(2)]
    den = [[[_sig(float(taus[i, j]), 3), 1.0] for j in range(2)] for i in range(2)]
    data = _base(name, f"2x2 {what}", 2, 2)
    data.update(model={"type": "continuous_tf", "num": num, "den": den, "delay": delays.astype(int).tolist()},
                input_bounds={"min": [-u_box, -u_box], "max": [u_box, u_box]},
                output_range={"min": (-y_half).tolist(), "max": y_half.tolist()})
    cond = float(np.linalg.cond(gain))
    return GeneratedPlant(name, family, data, sps, f"{what}, condition number {cond:.3g}, inputs +-{u_box:g}")


def mimo_well(name: str, rng: np.random.Generator) -> GeneratedPlant:
    while True:
        diag = np.array([_loguniform(rng, 0.5, 2.0) * (1 if rng.random() < 0.5 else -1) for _ in range(2)])
        off = np.array([float(rng.uniform(0.1, 0.3)) * abs(diag[1 - i]) * (1 if rng.random() < 0.5 else -1)
                        for i in range(2)])
        gain = np.array([[diag[0], off[0]], [off[1], diag[1]]])
        if np.linalg.cond(gain) < 5:
            break
    taus = np.exp(rng.uniform(math.log(5), math.log(40), size=(2, 2)))
    delays = rng.integers(0, 4, size=(2, 2))
    return _mimo(name, rng, "mimo_well", gain, taus, delays, "well-conditioned, diagonally dominant")


def mimo_ill(name: str, rng: np.random.Generator) -> GeneratedPlant:
    kappa = _loguniform(rng, 20.0, 150.0)
    s1 = _loguniform(rng, 1.0, 2.5)
    th_u, th_v = rng.uniform(0, math.pi, size=2)
    rot = lambda t: np.array([[math.cos(t), -math.sin(t)], [math.sin(t), math.cos(t)]])  # noqa: E731
    gain = rot(th_u) @ np.diag([s1, s1 / kappa]) @ rot(th_v).T
    taus = np.full((2, 2), _loguniform(rng, 20.0, 80.0))
    delays = np.full((2, 2), int(rng.integers(0, 3)))
    return _mimo(name, rng, "mimo_ill", gain, taus, delays, f"ill-conditioned (kappa drawn {kappa:.3g})")


MAKERS = {"fopdt": fopdt, "sopdt": sopdt, "mimo_well": mimo_well, "mimo_ill": mimo_ill}


def generate(family: str, count: int, seed: int, prefix: str | None = None) -> list[GeneratedPlant]:
    """``count`` plants of ``family`` (or of every family in turn for ``mix``), reproducible from ``seed``."""
    if family != MIX and family not in MAKERS:
        raise ValueError(f"unknown family {family!r}; choose one of: {', '.join((*FAMILIES, MIX))}")
    rng = np.random.default_rng(seed)
    out = []
    for i in range(count):
        fam = FAMILIES[i % len(FAMILIES)] if family == MIX else family
        name = f"{prefix or fam}_{seed}_{i:02d}" if prefix else f"{fam}_{seed}_{i:02d}"
        out.append(MAKERS[fam](name, rng))
    return out


def write_plants(plants: list[GeneratedPlant], out_dir: str | Path, suite_name: str, command: str,
                 held_out: bool = False) -> Path:
    """Write one YAML per plant and ``suite.yaml`` listing them with their set points; returns the suite."""
    import yaml
    from neuroctl.runtime.plant_spec import parse_plant_spec

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    entries = []
    for p in plants:
        path = out / f"{p.name}.yaml"
        path.write_text(p.yaml_text())
        parse_plant_spec(yaml.safe_load(path.read_text()), path)  # what we write must load
        entries.append({"plant": path.name, "family": p.family, "setpoints": p.setpoints,
                        **({"held_out": True} if held_out else {})})
    suite = {"name": suite_name, "generated_by": command, "plants": entries}
    path = out / "suite.yaml"
    path.write_text("# Plant suite: the plants (paths relative to this file) and the set points each is tested at.\n"
                    + yaml.safe_dump(suite, sort_keys=False, default_flow_style=None, width=110))
    return path
