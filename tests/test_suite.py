"""The suite runner: suite-file checks, resuming, and the same table from a process pool and local Ray."""

import json

import pytest
import yaml
from neuroctl.runtime.plant_spec import load_plant_spec
from neuroctl.runtime.yamlconf import UserError
from neuroctl.sim_bridge.families import generate, write_plants
from neuroctl.trainer.imitation.train import default_window
from neuroctl.trainer.suite import (
    IMITATION_EPOCHS,
    IMITATION_MIMO,
    IMITATION_SISO,
    Budget,
    load_suite,
    markdown,
    plan,
    refine_steps,
    run_job,
    run_suite,
)

TINY = Budget(samples=1500, epochs=2, eval_steps=200)   # 2 epochs: one DAgger round between them


def tiny_suite(tmp_path):
    plants = generate("fopdt", 2, 4)
    for p in plants:
        p.setpoints = p.setpoints[-1:]          # the top set point: the input bound is active there
    return write_plants(plants, tmp_path / "suite", "tiny", "test")


def metrics_table(results):
    return markdown(results, "t").split("## Cost")[0]


def test_suite_file_errors_are_one_line(tmp_path):
    path = tiny_suite(tmp_path)
    data = yaml.safe_load(path.read_text())
    data["plants"][0]["setpoints"] = [[1.0, 2.0]]
    bad = tmp_path / "suite" / "bad.yaml"
    bad.write_text(yaml.safe_dump(data))
    with pytest.raises(UserError, match=r"plants\[0\]\.setpoints.*1 numbers each"):
        load_suite(bad)
    data["plants"][0] = {"plant": "missing.yaml", "setpoints": [[1.0]]}
    bad.write_text(yaml.safe_dump(data))
    with pytest.raises(UserError, match="does not exist"):
        load_suite(bad)
    with pytest.raises(UserError, match="not in suite"):
        plan(load_suite(path), "lstmsnn", tmp_path, 0, TINY, ["nope"])


def test_local_ray_gives_the_same_table_as_two_workers_and_runs_resume(tmp_path):
    pytest.importorskip("ray")
    suite = load_suite(tiny_suite(tmp_path))
    pool_jobs = plan(suite, "lstmsnn", tmp_path / "pool", 3, TINY)
    pool = run_suite(pool_jobs, workers=2)
    ray_res = run_suite(plan(suite, "lstmsnn", tmp_path / "ray", 3, TINY), workers=2, ray_address="local")
    assert [r["plant"] for r in pool] == [p.name for p in suite.plants] == [r["plant"] for r in ray_res]
    assert metrics_table(pool) == metrics_table(ray_res)
    assert [r["runs"] for r in pool] == [r["runs"] for r in ray_res]   # every sample of every trajectory
    assert all(r["summary"]["mpc_bound_active"] for r in pool)
    assert all(r["training"]["dagger_windows"] > 0 for r in pool)          # the executors agree on DAgger too
    for r, job in zip(pool, pool_jobs):     # single-output plants: the recipe's window and dither
        manifest = json.loads((job.result_path.parent / r["model"]).with_suffix(".manifest.json").read_text())
        assert manifest["features"]["window"] == 2 * default_window("lstmsnn", load_plant_spec(job.plant.path))
        assert manifest["training"]["hyperparameters"]["dagger_dither"] == IMITATION_SISO["dagger_dither"] > 0
    # Resume: the finished results are reused, not recomputed.
    stamps = [j.result_path.stat().st_mtime_ns for j in pool_jobs]
    again = run_suite(pool_jobs, workers=1)
    assert [j.result_path.stat().st_mtime_ns for j in pool_jobs] == stamps
    assert json.dumps(again[0]["summary"]) == json.dumps(pool[0]["summary"])


def test_a_2x2_plant_trains_with_bound_indicators_on_reachable_levels(tmp_path):
    """The recipe's multivariable half reaches the model: its manifest has the bound indicators
    and the teacher's bounds, the refinement ran, the recorded command has all three flags, and
    the model runs within its bounds."""
    plants = generate("mimo_ill", 1, 5)
    plants[0].setpoints = plants[0].setpoints[:1]
    job = plan(load_suite(write_plants(plants, tmp_path / "suite", "tiny", "test")), "lstmsnn", tmp_path / "out", 0,
               TINY)[0]
    result = run_job(job)
    manifest = json.loads((job.result_path.parent / result["model"]).with_suffix(".manifest.json").read_text())
    training = manifest["training"]
    assert training["hyperparameters"]["bound_features"] is True
    assert manifest["features"]["window"] == default_window("lstmsnn", load_plant_spec(job.plant.path))
    assert "bound indicators" in manifest["normalisation"]["description"]
    assert " --levels reachable " in training["command"]
    steps = refine_steps(TINY.epochs)                      # the recipe's refinement, scaled to 2 epochs
    assert 0 < steps < IMITATION_MIMO["refine_steps"] == refine_steps(IMITATION_EPOCHS)
    assert training["command"].endswith(f" --dagger-rounds 1 --bound-features --refine-steps {steps}")
    assert training["hyperparameters"]["refine_steps"] == steps
    assert training["metrics"]["refinement"]["history"]["step"][-1] == steps
    assert result["summary"]["bound_violations"] == 0


def test_eval_runs_grow_until_the_teacher_has_settled():
    """OE is read at steady state: a run too short for the MPC to settle is repeated twice as long
    (both controllers), up to EVAL_STEPS_GROWTH x; one long enough keeps its length."""
    from neuroctl.trainer.suite import EVAL_STEPS_GROWTH, OE_FRACTION, evaluate_model

    spec = load_plant_spec("siso")
    short, settled = evaluate_model("mpc", spec, [(5.0,)], 10)[0], evaluate_model("mpc", spec, [(5.0,)], 400)[0]
    assert settled["steps"] == 400 and len(settled["model_y"]) == 400
    assert 10 < short["steps"] <= EVAL_STEPS_GROWTH * 10
    assert len(short["model_y"]) == len(short["mpc_y"]) == short["steps"]
    span = float(spec.y_max[0] - spec.y_min[0])
    assert short["mpc"]["oe"][0] / span <= OE_FRACTION or short["steps"] == EVAL_STEPS_GROWTH * 10
    assert short["mse_ratio"] == 1.0


def test_sigterm_to_the_runner_stops_its_workers(tmp_path):
    import os
    import signal
    import subprocess
    import sys
    import time

    path = tiny_suite(tmp_path)
    runner = subprocess.Popen([sys.executable, "-m", "neuroctl", "suite", "run", str(path), "--algo", "ddpg",
                               "--workers", "2", "--steps", "100000", "--out", str(tmp_path / "out"), "-q"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)

    def children() -> set[int]:
        out = subprocess.run(["pgrep", "-P", str(runner.pid)], capture_output=True, text=True).stdout
        return {int(p) for p in out.split()}

    deadline = time.monotonic() + 120
    while len(children()) < 2 and time.monotonic() < deadline and runner.poll() is None:
        time.sleep(0.2)
    workers = children()
    assert len(workers) >= 2, runner.stderr.read().decode()[-2000:]
    time.sleep(2)                                   # the workers are inside their trainings
    runner.send_signal(signal.SIGTERM)
    assert runner.wait(timeout=60) == 128 + signal.SIGTERM
    deadline = time.monotonic() + 30
    alive = workers
    while alive and time.monotonic() < deadline:
        alive = {p for p in alive if os.path.exists(f"/proc/{p}") and
                 open(f"/proc/{p}/stat").read().split()[2] != "Z"}
        time.sleep(0.2)
    assert not alive                                # no orphaned training goes on
