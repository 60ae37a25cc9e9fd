"""neuroctl certify and the runtime's certificate gate, on tiny real models and the shipped ones."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import runtime_models as rm
import yaml
from neuroctl.runtime.certificate import certificate_path_for, check_certificate, load_certificate
from neuroctl.runtime.plant_spec import PLANTS_DIR, load_plant_spec
from neuroctl.runtime.yamlconf import ConfigError, UserError
from neuroctl.sim_bridge.certify import Job, run_matrix
from neuroctl.sim_bridge.scenarios import Settings, build_scenarios, load_settings, scenario_from_record

ROOT = Path(__file__).parents[1]
SHIPPED = ROOT / "exported_models"
SISO_YAML = PLANTS_DIR / "siso.yaml"

# Two set points, the nominal step, both gains and two link faults: 8 runs of 300 samples.
SMALL = {"seed": 3, "criteria": {"settling_max": 60},
         "matrix": {"setpoints": [3, 7], "families": ["step", "gain", "fault"], "faults": ["stall", "nan"],
                    "fault_setpoints": 1, "sil": {"zenoh": 0, "can": 0}}}


def integral():
    """du = 2 (y_sp - y): integral action, offset-free under any gain error."""
    return rm.model("cert_int", weights=((0.0, -2.0, 2.0),), bias=(0.0,), action_kind="increment")


def feedforward():
    """u = 8 y_sp: exact at the nominal gain (siso's DC gain is 1/8), an offset of |1 - g| y_sp otherwise."""
    return rm.model("cert_ff", weights=((0.0, 0.0, 8.0),), bias=(0.0,))


def scenarios_file(folder: Path, data: dict = SMALL) -> Path:
    path = folder / "scenarios.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def certify(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "neuroctl", "certify", *args], capture_output=True, text=True,
                          timeout=300, cwd=ROOT)


ZENOH = {"kind": "zenoh", "listen": ["tcp/127.0.0.1:7447"]}  # --check builds the transport, never opens it


def check(deploy: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "neuroctl", "run", "--config", str(deploy), "--check"],
                          capture_output=True, text=True, timeout=120, cwd=ROOT)


def small_matrix(tmp_path: Path, data: dict = SMALL):
    settings, explicit = load_settings(scenarios_file(tmp_path, data))
    return build_scenarios(load_plant_spec("siso"), settings, explicit)[0]


def records(results) -> list[dict]:
    return [r.record() for r in results]


def test_default_matrix_has_at_least_100_scenarios_on_every_shipped_plant():
    for plant in ("siso", "paper_machine", "distillation"):
        scenarios, plan = build_scenarios(load_plant_spec(plant), Settings())
        kinds = {s.kind for s in scenarios}
        assert len(scenarios) >= 100, plant
        assert {"step", "ramp", "change", "gain", "noise", "fault", "sil", "dead_time"} <= kinds, plant
        assert {s.transport for s in scenarios} == {"core", "zenoh", "can"}
        core = [s for s in scenarios if s.transport == "core"]
        assert len({s.seed for s in core}) == len(core)  # a seed per scenario; a SIL copy keeps its base's
        for sil in (s for s in scenarios if s.transport != "core"):
            base = next(s for s in core if sil.name.endswith(s.name))
            assert (sil.seed, sil.setpoint, sil.gain) == (base.seed, base.setpoint, base.gain)
    # siso has no dead time to take away: the -1 sample scenarios are left out, and said so
    _, plan = build_scenarios(load_plant_spec("siso"), Settings())
    assert any(s.startswith("dead_time-1") for s in plan.skipped)


def test_results_do_not_depend_on_the_workers_and_a_rerun_repeats_them(tmp_path: Path):
    # With a Zenoh SIL run: in a pool its core-level twin and the SIL run go separate ways.
    data = {**SMALL, "matrix": {**SMALL["matrix"], "sil": {"zenoh": 1, "can": 0}}}
    scenarios = small_matrix(tmp_path, data)
    assert [s.transport for s in scenarios].count("zenoh") == 1
    job = Job(str(integral()), str(SISO_YAML), 3.0)
    one = records(run_matrix(scenarios, job, workers=1))
    two = records(run_matrix(scenarios, job, workers=2))
    assert one == two and [r["name"] for r in one] == [s.name for s in scenarios]
    assert next(r for r in two if r["name"].startswith("sil_zenoh"))["sil"]["max_abs_diff"] == 0.0
    core = [s for s in scenarios if s.transport == "core"]
    assert records(run_matrix(core, job, workers=1)) == [r for r in one if not r["name"].startswith("sil_")]
    assert all(r["passed"] for r in one), [r for r in one if not r["passed"]]


def test_link_faults_enter_and_leave_the_fallback_at_the_core(tmp_path: Path):
    scenarios = small_matrix(tmp_path)
    by_name = {r.name: r for r in run_matrix(scenarios, Job(str(integral()), str(SISO_YAML), 3.0))}
    stall, nan = by_name["stall_sp3"].figures, by_name["nan_sp3"].figures
    fault = next(s.fault for s in scenarios if s.name == "stall_sp3")
    # stall: the last measurement is held for the 3-sample stale timeout, then the stale fallback
    assert stall["fallback_in_fault"] == fault.length - 3 and stall["recovered_after"] == 0
    assert stall["fallback_outside_fault"] == 0 and stall["fallback_entries"] == 1
    # NaN: every sample rejected by the core, in fallback at once, back on the model the sample after
    assert nan["rejected"] == 5 and nan["fallback_steps"] == 5 and nan["recovered_after"] == 0


def test_a_controller_without_feedback_fails_the_gain_mismatch_and_run_refuses_it(tmp_path: Path):
    model = rm.copy_model(feedforward(), tmp_path / "m")
    report = tmp_path / "report"
    out = certify("--plant", "siso", "--model", str(model), "--scenarios", str(scenarios_file(tmp_path)), "--json",
                  "--report", str(report))
    assert out.returncode == 1, out.stderr
    rep = json.loads(out.stdout)
    # The report: worst first, so the failing scenarios' figures come first; every plot is a PNG.
    plots = sorted(p.name for p in report.glob("0*.png"))
    assert len(plots) == 8 and all(name[3:].startswith("gain") for name in plots[:4]), plots
    text = (report / "report.md").read_text()
    assert "**FAILED**: 4 of 8" in text and "(margins.png)" in text and plots[0] in text
    failing = {r["name"] for r in rep["scenarios"] if not r["passed"]}
    assert not rep["passed"] and failing == {"gain0.8_sp3", "gain0.8_sp7", "gain1.2_sp3", "gain1.2_sp7"}
    gain = next(r for r in rep["scenarios"] if r["name"] == "gain0.8_sp7")
    assert gain["oe"][0] == pytest.approx(0.2 * 7, rel=1e-3) and gain["failed"] == ["oe"]
    cert = load_certificate(certificate_path_for(model))
    assert not cert.passed and set(cert.failing) == failing

    deploy = rm.write_deploy(tmp_path, model, certify={"required": True}, transport=ZENOH)
    out = check(deploy)
    assert out.returncode == 2
    line = out.stderr.strip()
    assert len(line.splitlines()) == 1 and "4 of 8 scenarios failed" in line and "gain0.8_sp7" in line, line


def test_the_gate_wants_a_passing_certificate_for_exactly_these_files(tmp_path: Path):
    model = rm.copy_model(integral(), tmp_path / "m")
    plant = tmp_path / "siso.yaml"
    shutil.copy(SISO_YAML, plant)
    deploy = rm.write_deploy(tmp_path, model, plant=str(plant), certify={"required": True}, transport=ZENOH)
    out = check(deploy)
    assert out.returncode == 2 and "certificate.json" in out.stderr and "neuroctl certify" in out.stderr

    out = certify("--plant", str(plant), "--model", str(model), "--scenarios", str(scenarios_file(tmp_path)))
    assert out.returncode == 0, out.stderr
    assert "PASSED: 8/8 scenarios" in out.stdout
    out = check(deploy)
    assert out.returncode == 0, out.stderr
    assert "passed 8/8 scenarios on plant 'siso'" in out.stdout

    plant.write_text(plant.read_text().replace("gain_scale: 1.0", "gain_scale: 1.1"))  # another plant now
    out = check(deploy)
    assert out.returncode == 2 and "plant.sha256" in out.stderr, out.stderr
    relaxed = rm.write_deploy(tmp_path, model, plant=str(plant), certify={"required": False}, transport=ZENOH)
    out = check(relaxed)
    assert out.returncode == 0 and "NOT REQUIRED" in out.stdout, out.stderr


def test_sil_scenarios_reproduce_the_core_run_over_can(tmp_path: Path):
    data = {**SMALL, "matrix": {**SMALL["matrix"], "families": ["gain"], "sil": {"zenoh": 0, "can": 1}}}
    scenarios = [s for s in small_matrix(tmp_path, data) if s.transport == "can"]
    assert len(scenarios) == 1 and scenarios[0].gain is not None
    (r,) = run_matrix(scenarios, Job(str(integral()), str(SISO_YAML), 3.0))
    assert r.passed and r.figures["sil"] == {"transport": "can", "max_abs_diff": 0.0}
    assert r.extra["lost"] == 0 and r.extra["steps_per_s"] > 0


def test_a_bad_scenarios_file_is_one_line_and_exit_2(tmp_path: Path):
    bad = scenarios_file(tmp_path, {"criteria": {"oe_maxx": 0.1}})
    out = certify("--plant", "siso", "--model", str(integral()), "--scenarios", str(bad))
    assert out.returncode == 2
    assert out.stderr.strip().count("\n") == 0 and "criteria.oe_maxx" in out.stderr, out.stderr


def test_a_signed_certificate_verifies_and_tampering_breaks_it(tmp_path: Path):
    from neuroctl.runtime.certificate import verify_certificate
    from neuroctl.runtime.trust import load_public_key, write_signing_pair

    key, pub = write_signing_pair(tmp_path / "keys")
    model = rm.copy_model(integral(), tmp_path / "m")
    out = certify("--plant", "siso", "--model", str(model), "--scenarios", str(scenarios_file(tmp_path)),
                  "--signing-key", str(key))
    assert out.returncode == 0, out.stderr
    path = certificate_path_for(model)
    assert verify_certificate(load_certificate(path), [load_public_key(pub)])
    data = json.loads(path.read_text())
    data["scenarios"][0]["figures"]["oe"] = [0.0]
    path.write_text(json.dumps(data))
    with pytest.raises(ConfigError, match="changed after signing"):
        verify_certificate(load_certificate(path), [load_public_key(pub)])


def test_ray_gives_the_figures_of_the_process_pool(tmp_path: Path):
    pytest.importorskip("ray")
    scenarios = [s for s in small_matrix(tmp_path) if s.kind != "fault"]
    job = Job(str(integral()), str(SISO_YAML), 3.0)
    try:
        on_ray = records(run_matrix(scenarios, job, ray_address="local", workers=2))
    except UserError as exc:  # Ray's local node gives up after 30 s on a machine this loaded
        if "timed out during startup" in str(exc):
            pytest.skip(f"the machine is too loaded for Ray to start: {exc}")
        raise
    assert on_ray == records(run_matrix(scenarios, job, workers=2))


SHIPPED_VERDICTS = {"siso_ddpg": ("siso", True), "distillation_ddpg": ("distillation", None),
                    "paper_machine_lstmsnn": ("paper_machine", True), "paper_machine_nn": ("paper_machine", False)}


@pytest.mark.parametrize("name", sorted(SHIPPED_VERDICTS))
def test_shipped_certificates_hold_and_their_figures_rerun(name: str):
    plant, verdict = SHIPPED_VERDICTS[name]
    model = SHIPPED / f"{name}.onnx"
    path = certificate_path_for(model)
    if not path.is_file():
        pytest.skip(f"{path.name} not made yet (make certificates)")
    cert = load_certificate(path)
    if verdict is not None:
        assert cert.passed is verdict
    if cert.passed:
        check_certificate(model, model.with_name(f"{name}.manifest.json"), PLANTS_DIR / f"{plant}.yaml")
    else:
        with pytest.raises(ConfigError, match="scenarios failed"):
            check_certificate(model, model.with_name(f"{name}.manifest.json"), PLANTS_DIR / f"{plant}.yaml")
    # A small sample re-run from the recorded definitions gives the recorded figures exactly.
    entries = cert.data["scenarios"]
    sample = [next(e for e in entries if e["kind"] == k) for k in ("step", "gain", "fault")]
    sample.append(next((e for e in entries if not e["passed"]), entries[-1]))
    job = Job(str(model), str(PLANTS_DIR / f"{plant}.yaml"), cert.data["settings"]["stale_timeout_s"])
    results = run_matrix([scenario_from_record(e) for e in sample], job)
    for entry, result in zip(sample, results):
        assert result.figures == entry["figures"] and result.passed == entry["passed"], entry["name"]


def test_an_uncertified_copy_of_a_shipped_model_is_refused_and_its_certificate_admits_it(tmp_path: Path):
    shipped = SHIPPED / "siso_ddpg.onnx"
    if not certificate_path_for(shipped).is_file():
        pytest.skip("siso_ddpg.certificate.json not made yet (make certificates)")
    model = rm.copy_model(shipped, tmp_path / "m")
    data = rm.deploy_data(model, transport=ZENOH)
    del data["certify"]  # the deploy file's default: required
    deploy = tmp_path / "deploy.yaml"
    deploy.write_text(yaml.safe_dump(data))
    out = check(deploy)
    assert out.returncode == 2 and "siso_ddpg.certificate.json" in out.stderr, out.stderr
    shutil.copy(certificate_path_for(shipped), certificate_path_for(model))
    out = check(deploy)
    assert out.returncode == 0 and "certify    passed" in out.stdout, out.stderr
