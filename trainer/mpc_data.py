"""Closed-loop data sets of the MPC teacher: generate, save, load and validate.

A data set is one closed-loop run of the teacher on the simulated plant along a set-point
profile (``trainer.setpoints``), recorded with the sample convention of ``sim_bridge.plant``:
row k holds the measured output y[k], the set point y_sp[k] and the input u[k] the teacher chose
from them.  ``u_init`` is the input the plant rested on before row 0 (the ``u_prev`` of row 0).

File: an ``.npz`` (uncompressed zip of ``.npy`` arrays) with ``u`` (N, n_u), ``y`` (N, n_y),
``y_sp`` (N, n_y), ``u_init`` (n_u,) and ``meta``, a JSON string (format tag, plant, MPC
settings, profile, seed, noise, samples, package version, solver counters).  The zip entries
carry a fixed timestamp, so the same command writes a byte-identical file (its sha256 can stand
in a model manifest's record of the data it was trained on).
"""

from __future__ import annotations

import io
import json
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from neuroctl.runtime.plant_spec import PlantSpec, load_plant_spec
from neuroctl.runtime.yamlconf import UserError
from neuroctl.sim_bridge.plant import Plant
from neuroctl.trainer.mpc import MPC, MPCSettings
from neuroctl.trainer.setpoints import make_profile

FORMAT = "neuroctl.mpc-data/1"
# "Small Gaussian output noise" (thesis), as a variance: sigma = 0.01, a few thousandths of the
# paper machine's training levels; enough that the data are not one deterministic trajectory.
DEFAULT_OUTPUT_VARIANCE = 1e-4
ARRAYS = ("u", "y", "y_sp", "u_init")
PROGRESS_CHUNK = 1000  # samples between progress-bar updates (a per-step update would cost ~1 us)


@dataclass
class Dataset:
    u: np.ndarray          # (N, n_u)
    y: np.ndarray          # (N, n_y)
    y_sp: np.ndarray       # (N, n_y)
    u_init: np.ndarray     # (n_u,)
    meta: dict[str, Any]
    path: str = ""

    @property
    def samples(self) -> int:
        return self.u.shape[0]

    def arrays(self) -> dict[str, np.ndarray]:
        return {"u": self.u, "y": self.y, "y_sp": self.y_sp, "u_init": self.u_init}


def _version() -> str:
    try:
        from importlib.metadata import version

        return version("neuroctl")
    except Exception:  # noqa: BLE001 - not installed (running from a source tree)
        return "unknown"


def generate(
    plant: PlantSpec | str,
    profile: str,
    samples: int,
    seed: int = 0,
    output_variance: float = DEFAULT_OUTPUT_VARIANCE,
    settings: MPCSettings | None = None,
    progress: bool = False,
    levels: str = "diagonal",
) -> Dataset:
    """One closed-loop MPC run of ``samples`` steps along a ``profile`` set-point sequence.

    The seed fixes both the set points and the measurement noise (two independent streams), so
    the arrays are bit-identical for the same arguments.  ``levels``: ``trainer.setpoints``; the
    file's meta records it unless it is the default, so older files read the same.
    """
    spec = load_plant_spec(plant) if isinstance(plant, str) else plant
    if samples < 1:
        raise UserError(f"--samples must be at least 1, got {samples}")
    if output_variance < 0:
        raise UserError(f"--output-noise is a variance and must be >= 0, got {output_variance}")
    profile_seq, noise_seq = np.random.SeedSequence(seed).spawn(2)
    y_sp = make_profile(profile, samples, np.random.default_rng(profile_seq), spec, levels)
    sim = Plant(spec, seed=int(noise_seq.generate_state(1)[0]), output_variance=output_variance,
                input_variance=0.0)
    mpc = MPC(spec, settings).setup()
    u, y, u_init = _run(sim, mpc, y_sp, progress)
    meta = {
        "format": FORMAT,
        "plant": spec.name,
        "plant_source": Path(spec.source).name,
        "n_u": spec.n_u,
        "n_y": spec.n_y,
        "ts": spec.ts,
        "inputs": list(spec.inputs),
        "outputs": list(spec.outputs),
        "samples": samples,
        "profile": profile,
        **({"levels": levels} if levels != "diagonal" else {}),
        "seed": seed,
        "output_variance": float(output_variance),
        "y0": spec.y0.tolist(),
        "mpc": mpc.describe(),
        "solver": mpc.stats(),
        "sample_convention": "row k: y[k] measured, y_sp[k], u[k] applied over [k, k+1); u_init applied before row 0",
        "neuroctl_version": _version(),
    }
    return Dataset(u=u, y=y, y_sp=y_sp, u_init=u_init, meta=meta)


def _run(sim: Plant, mpc: MPC, y_sp: np.ndarray, progress: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``sim_bridge.closed_loop.run_closed_loop``'s loop, with a progress bar (same numbers)."""
    n = y_sp.shape[0]
    ys = np.empty((n, sim.n_y))
    us = np.empty((n, sim.n_u))
    y = sim.reset()[0]
    u_init = sim.u_rest[0].copy()
    mpc.reset(u_init)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=n, unit="sample", desc="mpc-data", mininterval=0.5, dynamic_ncols=True)
    update, step, ts = mpc.update, sim.step, sim.ts
    try:
        for start in range(0, n, PROGRESS_CHUNK):
            for k in range(start, min(n, start + PROGRESS_CHUNK)):
                u = update(y, y_sp[k], k * ts)  # Ctrl-C, even inside OSQP, raises here
                ys[k] = y
                us[k] = u
                y = step(u)[0]
            if bar is not None:
                bar.update(min(n, start + PROGRESS_CHUNK) - start)
    finally:
        if bar is not None:
            bar.close()
    return us, ys, u_init


# -- files ------------------------------------------------------------------------------------
def save_dataset(path: str | Path, data: Dataset) -> Path:
    """Write ``data`` as an ``.npz`` that ``np.load`` and ``load_dataset`` read (byte-reproducible)."""
    path = Path(path)
    if path.suffix != ".npz":
        raise UserError(f"data-set files end in .npz, got {str(path)!r}")
    path.parent.mkdir(parents=True, exist_ok=True)
    entries = dict(data.arrays())
    entries["meta"] = np.array(json.dumps(data.meta, sort_keys=True))
    tmp = path.with_name(path.name + ".part")
    with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_STORED, allowZip64=True) as zf:
        for name, arr in entries.items():
            buf = io.BytesIO()
            # ascontiguousarray would turn the 0-d meta string into shape (1,); load_dataset wants 0-d.
            np.lib.format.write_array(buf, np.ascontiguousarray(arr) if arr.ndim else arr, allow_pickle=False)
            # Fixed timestamp: the same data give the same bytes.
            zf.writestr(zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0)), buf.getvalue())
    tmp.replace(path)  # a crash mid-write leaves no truncated file under the real name
    return path


def load_dataset(path: str | Path, plant: PlantSpec | str | None = None) -> Dataset:
    """Read and check a data set; ``plant`` (name or spec), if given, must be the one it was made on.

    Every problem is a ``UserError`` that names the file and what is wrong with it.
    """
    path = Path(path)
    where = str(path)
    if not path.exists():
        raise UserError(f"{where}: no such data-set file")
    try:
        with np.load(path, allow_pickle=False) as npz:
            present = set(npz.files)
            missing = [k for k in (*ARRAYS, "meta") if k not in present]
            if missing:
                raise UserError(f"{where}: not a complete neuroctl data set: missing {', '.join(missing)} "
                                f"(has {', '.join(sorted(present)) or 'nothing'}); make one with 'neuroctl mpc-data'")
            arrays = {k: np.asarray(npz[k]) for k in ARRAYS}
            meta_raw = npz["meta"]
    except UserError:
        raise
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError) as exc:
        raise UserError(f"{where}: unreadable data-set file (truncated or corrupt? {exc.__class__.__name__}: {exc})") \
            from None
    meta = _parse_meta(where, meta_raw)
    spec = None
    if plant is not None:
        spec = load_plant_spec(plant) if isinstance(plant, str) else plant
        if meta.get("plant") != spec.name:
            raise UserError(f"{where}: made on plant {meta.get('plant')!r}, but plant {spec.name!r} was expected")
    n_u = spec.n_u if spec is not None else meta.get("n_u")
    n_y = spec.n_y if spec is not None else meta.get("n_y")
    _check_shapes(where, arrays, n_u, n_y)
    for k, arr in arrays.items():
        if not np.issubdtype(arr.dtype, np.floating) and not np.issubdtype(arr.dtype, np.integer):
            raise UserError(f"{where}: column {k!r} holds {arr.dtype}, expected numbers")
        bad = ~np.isfinite(arr)
        if bad.any():
            first = int(np.argwhere(bad)[0][0])
            raise UserError(f"{where}: column {k!r} has {int(bad.sum())} NaN/inf values (first at row {first})")
    if isinstance(meta.get("samples"), int) and meta["samples"] != arrays["u"].shape[0]:
        raise UserError(f"{where}: meta says {meta['samples']} samples, the arrays hold {arrays['u'].shape[0]}")
    f = {k: v.astype(float, copy=False) for k, v in arrays.items()}
    return Dataset(u=f["u"], y=f["y"], y_sp=f["y_sp"], u_init=f["u_init"], meta=meta, path=where)


def _parse_meta(where: str, raw: np.ndarray) -> dict[str, Any]:
    try:
        meta = json.loads(str(raw[()]))
    except (ValueError, TypeError, IndexError) as exc:
        raise UserError(f"{where}: 'meta' is not a JSON string ({exc})") from None
    if not isinstance(meta, dict):
        raise UserError(f"{where}: 'meta' is not a JSON object")
    if meta.get("format") != FORMAT:
        raise UserError(f"{where}: meta format {meta.get('format')!r}, expected {FORMAT!r}")
    return meta


def _check_shapes(where: str, a: dict[str, np.ndarray], n_u: Any, n_y: Any) -> None:
    u, y, y_sp, u_init = a["u"], a["y"], a["y_sp"], a["u_init"]
    for k in ("u", "y", "y_sp"):
        if a[k].ndim != 2 or a[k].shape[0] < 1:
            raise UserError(f"{where}: column {k!r} has shape {a[k].shape}, "
                            "expected (samples, width) with samples >= 1")
    if not (u.shape[0] == y.shape[0] == y_sp.shape[0]):
        raise UserError(f"{where}: columns disagree in length: "
                        f"u {u.shape[0]}, y {y.shape[0]}, y_sp {y_sp.shape[0]} rows")
    if y.shape[1] != y_sp.shape[1]:
        raise UserError(f"{where}: y has {y.shape[1]} columns but y_sp has {y_sp.shape[1]}")
    if u_init.shape != (u.shape[1],):
        raise UserError(f"{where}: u_init has shape {u_init.shape}, expected ({u.shape[1]},)")
    if isinstance(n_u, int) and u.shape[1] != n_u:
        raise UserError(f"{where}: u has {u.shape[1]} columns, the plant has {n_u} inputs")
    if isinstance(n_y, int) and y.shape[1] != n_y:
        raise UserError(f"{where}: y has {y.shape[1]} columns, the plant has {n_y} outputs")
