"""Stateful export: trained models, windowed and stateful, through ControllerCore in closed loop.

The claim (docs/performance.md, "Stateful export"): for an LSTM whose rows never change once read
(``lstm``, ``lstmsnn_inc``), the stateful graph computes the windowed graph's function, so the
closed loop through the runtime is the same trajectory up to float32 rounding, including across
fallback (the state keeps stepping on the rows the history is fed) and after a reset.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("onnxruntime")
pytest.importorskip("osqp")

from neuroctl.runtime.controller import ControllerCore  # noqa: E402
from neuroctl.runtime.manifest import load_manifest  # noqa: E402
from neuroctl.runtime.plant_spec import load_plant_spec  # noqa: E402
from neuroctl.runtime.yamlconf import ConfigError  # noqa: E402
from neuroctl.sim_bridge.closed_loop import run_closed_loop  # noqa: E402
from neuroctl.sim_bridge.plant import Plant  # noqa: E402

from neuroctl.cli import main as cli  # noqa: E402

PLANT = "paper_machine"


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """Both stateful-capable architectures, trained one epoch on real MPC data, in both forms."""
    tmp = tmp_path_factory.mktemp("stateful")
    data = tmp / "pm.npz"
    assert cli(["mpc-data", "--plant", PLANT, "--profile", "sine_and_jump", "--samples", "2000", "--seed", "4",
                "--out", str(data), "--quiet"]) == 0
    out = {}
    for arch in ("lstmsnn_inc", "lstm"):
        onnx = tmp / f"{arch}.onnx"
        assert cli(["train", "imitation", "--arch", arch, "--plant", PLANT, "--data", str(data), "--out", str(onnx),
                    "--epochs", "1", "--stateful"]) == 0
        out[arch] = (onnx, tmp / f"{arch}.stateful.onnx")
    return out


def _schedule(steps: int) -> np.ndarray:
    """Set-point jumps inside and outside the training band, so the LSTM states move."""
    return np.repeat([1.0, 3.0, -2.0, 5.0, 0.5], steps // 5)[:steps, None]


@pytest.mark.parametrize("arch", ["lstmsnn_inc", "lstm"])
def test_stateful_and_windowed_give_the_same_closed_loop(trained, arch):
    spec = load_plant_spec(PLANT)
    windowed, stateful = (ControllerCore.from_manifest(p, spec) for p in trained[arch])
    m = load_manifest(trained[arch][1])
    assert [s.input for s in m.state] == ["state"] and m.state_prime_steps == m.state[0].shape[1] - 1
    sp = _schedule(1000)
    a = run_closed_loop(Plant(spec, seed=1, output_variance=0.01), windowed, sp)
    b = run_closed_loop(Plant(spec, seed=1, output_variance=0.01), stateful, sp)
    assert np.ptp(a.u) > 0.2  # the loop really moved (even a one-epoch model)
    np.testing.assert_allclose(b.u, a.u, rtol=0, atol=1e-6)
    np.testing.assert_allclose(b.y, a.y, rtol=0, atol=1e-6)
    # A second run after reset starts from zero state again: the same trajectory once more.
    c = run_closed_loop(Plant(spec, seed=1, output_variance=0.01), stateful, sp)
    np.testing.assert_array_equal(c.u, b.u)


def test_state_stays_coherent_through_fallback(trained):
    spec = load_plant_spec(PLANT)
    cores = [ControllerCore.from_manifest(p, spec) for p in trained["lstmsnn_inc"]]
    plant = [Plant(spec, seed=2, output_variance=0.01) for _ in cores]
    us = [[], []]
    for i, (core, p) in enumerate(zip(cores, plant)):
        y = p.reset()[0]
        core.reset(p.u_rest[0])
        for k in range(300):
            sp = np.array([2.0 if k < 150 else 4.0])
            if 100 <= k < 110:
                u = core.fallback(float(k), "stale")          # a stale period
            elif k == 160:
                u = core.update(np.array([np.nan]), sp, float(k))  # an invalid measurement
            else:
                u = core.update(y, sp, float(k))
            us[i].append(u)
            y = p.step(u)[0]
        assert core.counters.fallback_steps == {"stale": 10, "invalid_measurement": 1}
    np.testing.assert_allclose(np.array(us[1]), np.array(us[0]), rtol=0, atol=1e-6)


def test_warm_up_leaves_no_trace(trained):
    """The loop runs every binding once before its clock starts: what follows must not see it."""
    spec = load_plant_spec(PLANT)
    runs = []
    for warm in (False, True):
        core = ControllerCore.from_manifest(trained["lstmsnn_inc"][1], spec)
        p = Plant(spec, seed=5, output_variance=0.01)
        y = p.reset()[0]
        core.reset(p.u_rest[0])
        if warm:
            core.update(y, np.array([3.0]), 0.0)  # a step first, so the state is not zero any more
            core.reset(p.u_rest[0])
            core.warm_up()                          # after the reset: nothing may follow from it
        us = []
        for k in range(200):
            u = core.update(y, np.array([3.0 if k < 100 else -1.0]), float(k))
            us.append(u)
            y = p.step(u)[0]
        runs.append(np.array(us))
    assert np.ptp(runs[0]) > 0
    np.testing.assert_array_equal(runs[1], runs[0])


def test_state_declared_in_the_manifest_must_match_the_graph(trained, tmp_path):
    import shutil

    src = trained["lstm"][1]
    onnx = tmp_path / src.name
    shutil.copy(src, onnx)
    mpath = tmp_path / src.name.replace(".onnx", ".manifest.json")
    manifest = json.loads(src.with_name(mpath.name).read_text())
    manifest["onnx"]["state"]["tensors"][0]["shape"] = [1, 3, 140]
    mpath.write_text(json.dumps(manifest))
    with pytest.raises(ConfigError, match=r"onnx.state.tensors\[0\].shape"):
        ControllerCore.from_manifest(onnx)
    del manifest["onnx"]["state"]
    mpath.write_text(json.dumps(manifest))
    with pytest.raises(ConfigError, match="state"):
        ControllerCore.from_manifest(onnx)


def test_stateful_export_refuses_the_shipped_lstmsnn(tmp_path, capsys):
    rc = cli(["train", "imitation", "--arch", "lstmsnn", "--plant", PLANT, "--data", "nothing.npz",
              "--out", str(tmp_path / "m.onnx"), "--stateful"])
    assert rc == 2 and "reruns its window every sample" in capsys.readouterr().err


def test_every_branch_of_lstmsnn_inc_in_play(tmp_path):
    """The one-epoch lstmsnn_inc may keep its combining layer at zero (the ridge start is its best
    epoch), which would leave the LSTM out of the comparison: here every weight is non-zero."""
    from neuroctl.runtime.features import FeatureSpec, windows_from_log
    from neuroctl.trainer.export import ExportRecord, export_policy
    from neuroctl.trainer.imitation import lstmsnn_inc
    from neuroctl.trainer.imitation.stateful import export_stateful
    from neuroctl.trainer.mpc import MPC

    spec = load_plant_spec(PLANT)
    torch.manual_seed(3)
    policy = lstmsnn_inc.build(1, 1)
    teacher = run_closed_loop(Plant(spec, seed=5, output_variance=0.01), MPC(spec).setup(), _schedule(600))
    fs = FeatureSpec(lstmsnn_inc.SIGNALS, lstmsnn_inc.WINDOW, 1, 1, spec.ts)
    windows = windows_from_log(fs, teacher.u, teacher.y, teacher.y_sp, teacher.u_rest)
    du = np.diff(np.vstack([teacher.u_rest[None], teacher.u]), axis=0)
    policy.fit_normalisation(windows, du)
    policy.init_linear_path(windows, du)
    with torch.no_grad():
        policy.combine.weight.normal_(0, 3.0)
    rec = ExportRecord(algorithm="test", command="test", seed=3, duration_s=0.0, arch="lstmsnn_inc")
    common = dict(plant=spec, features=fs, action_kind="increment", record=rec, normalisation="test")
    export_policy(policy, tmp_path / "w.onnx", **common)
    export_stateful(policy, tmp_path / "s.onnx", windows=windows, **common)
    sp = _schedule(800)
    a, b = (run_closed_loop(Plant(spec, seed=1, output_variance=0.01), ControllerCore.from_manifest(p, spec), sp)
            for p in (tmp_path / "w.onnx", tmp_path / "s.onnx"))
    with torch.no_grad():  # the LSTM branch moves the output: its share of du is not negligible
        x = torch.as_tensor(windows, dtype=torch.float32)
        seq, now = policy.features(x)
        h, _ = policy.lstm2(policy.lstm1(seq / policy.z_std)[0])
        lstm_part = (h[:, -1] @ policy.combine.weight[:, :h.shape[-1]].T) * policy.a_std
    assert float(lstm_part.abs().max()) > 0.05 * float(np.abs(du).max())
    np.testing.assert_allclose(b.u, a.u, rtol=0, atol=1e-6)
    np.testing.assert_allclose(b.y, a.y, rtol=0, atol=1e-6)
