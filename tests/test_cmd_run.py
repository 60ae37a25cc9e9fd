"""'neuroctl run' as an edge device meets it: help without heavy packages, --check, one-line errors."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import runtime_models as rm

ROOT = Path(__file__).resolve().parents[1]
# What an edge device with only the runtime extra lacks: importing any of them must fail loudly.
BLOCKER = """
import sys
class Block:
    packages = ("torch", "scipy", "control", "matplotlib", "onnx", "osqp", "gymnasium")
    modules = ("neuroctl.trainer", "neuroctl.sim_bridge.plant", "neuroctl.sim_bridge.closed_loop")
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in self.packages or any(name == m or name.startswith(m + ".") for m in self.modules):
            raise ImportError(f"{name} is not on an edge device")
sys.meta_path.insert(0, Block())
"""


def run_py(code: str, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", BLOCKER + code], capture_output=True, text=True, timeout=timeout,
                          cwd=ROOT)


def test_run_help_works_without_torch_scipy_or_control():
    out = run_py("import sys; from neuroctl.cmd_run import DESCRIPTION, HELP, add_arguments\n"
                 "import argparse; p = argparse.ArgumentParser(prog='neuroctl run', description=DESCRIPTION,"
                 " formatter_class=argparse.RawDescriptionHelpFormatter); add_arguments(p); p.parse_args(['--help'])")
    assert out.returncode == 0, out.stderr
    for word in ("example", "model:", "transport:", "fallback:", "timing:", "--check", "initial_u"):
        assert word in out.stdout


def test_neuroctl_run_help_exits_0():
    out = subprocess.run([sys.executable, "-m", "neuroctl", "run", "--help"], capture_output=True, text=True,
                         timeout=60, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    assert "deploy file" in out.stdout and "example" in out.stdout.lower()


def test_the_runtime_modules_import_nothing_heavy(tmp_path: Path):
    model = rm.copy_model(rm.proportional(), tmp_path)
    deploy = rm.write_deploy(tmp_path, model)
    out = run_py(
        "import runtime.controller, runtime.deploy, runtime.loop, runtime.manifest, neuroctl.cmd_run\n"
        f"cfg = runtime.deploy.load_deploy({str(deploy)!r})\n"          # plant check, sha256, onnxruntime session
        "core = runtime.controller.ControllerCore.from_manifest(cfg.model_path, cfg.plant, limits=cfg.limits)\n"
        "core.reset(cfg.initial_u); print(core.update([0.0], [0.001], 0.0).tolist())\n"
        "print(sorted(m for m in sys.modules if m.split('.')[0] in ('torch', 'scipy', 'control', 'onnx')))\n")
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["[1.0]", "[]"]


def test_bad_deploy_file_is_one_line_and_exit_2(tmp_path: Path):
    model = rm.copy_model(rm.proportional(), tmp_path)
    deploy = rm.write_deploy(tmp_path, model, bounds={"u_max": [500.0]})
    out = subprocess.run([sys.executable, "-m", "neuroctl", "run", "--config", str(deploy), "--check"],
                         capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "bounds.u_max" in lines[0] and "may only tighten" in lines[0], out.stderr


def test_check_through_the_real_cli_without_heavy_packages(tmp_path: Path):
    model = rm.copy_model(rm.proportional(), tmp_path)
    deploy = rm.write_deploy(tmp_path, model, transport={"kind": "zenoh", "listen": ["tcp/127.0.0.1:7447"]})
    out = run_py("from neuroctl.cli import main\n"
                 f"rc = main(['run', '--config', {str(deploy)!r}, '--check'])\n"
                 "print('rc', rc, sorted(m for m in sys.modules if m.split('.')[0] in ('torch', 'scipy', 'control')))")
    assert out.returncode == 0, out.stderr
    assert "sha256" in out.stdout and "verified" in out.stdout and "ZenohTransport (not opened)" in out.stdout
    assert out.stdout.strip().endswith("rc 0 []")
