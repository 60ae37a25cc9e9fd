"""Step overhead: ``ControllerCore.update`` against a bare ``session.run`` of the same model.

"bare" is ``session.run([out], {in: x})`` on a preallocated window, the issue's floor; "bound"
is the same session run on an IOBinding over preallocated buffers, the least onnxruntime can do
from Python (the core uses that path, so it can come out cheaper than "bare").  "core" is one
full ``update(y, y_sp, t)``: input checks, history push, the model, action kind, limits,
counters and a fresh output array.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
from neuroctl.bench.common import alternate


def build_tiny_model(folder: Path) -> Path:
    """A tiny affine policy on the siso plant (the smallest graph: pure overhead shows)."""
    from neuroctl.bench.bench_controller_step import build_models

    return build_models(folder)[0]


def measure(model: Path, steps: int) -> dict:
    from neuroctl.runtime.controller import ControllerCore

    core = ControllerCore.from_manifest(model)
    m = core.manifest
    core.reset(np.full(m.n_u, 0.5 * (m.u_min + m.u_max)))
    sess = core._sess  # the very session the core uses
    x = np.zeros((1, m.features.window, m.features.width), np.float32)
    feed, names = {m.input_name: x}, [m.output_name]
    binding = sess.io_binding()
    binding.bind_cpu_input(m.input_name, x)
    binding.bind_output(m.output_name)
    rng = np.random.default_rng(0)
    ys = rng.normal(size=(1024, m.n_y))
    sp = np.ones(m.n_y)
    k = [0]

    def step():
        i = k[0] = k[0] + 1
        core.update(ys[i & 1023], sp, float(i))

    res = alternate({"core": step, "bare": lambda: sess.run(names, feed),
                     "bound": lambda: sess.run_with_iobinding(binding)}, steps)
    return {"model": model.name, **res, "ratio": res["core"]["median_us"] / res["bare"]["median_us"],
            "ratio_p99": res["core"]["p99_us"] / res["bare"]["p99_us"],
            "ratio_vs_bound": res["core"]["median_us"] / res["bound"]["median_us"]}


def run(quick: bool) -> dict:
    steps = 5000 if quick else 40000
    with tempfile.TemporaryDirectory() as tmp:
        models = [build_tiny_model(Path(tmp))]
        out = {"tiny": measure(models[0], steps)}
    root = Path(__file__).resolve().parents[1] / "exported_models"
    ddpg = root / "siso_ddpg.onnx"
    if ddpg.exists() and not quick:
        out["siso_ddpg"] = measure(ddpg, steps)
    return out
