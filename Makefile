# neuroctl: the two-command quick start and the reproducible jobs.
#
#   make demo   a runtime+sim environment (no torch), then a closed-loop SIL run of a shipped
#               model over Zenoh: prints the result table and writes out/demo_sil.png
#   make test   the full development environment, then the test suite
#
# Python and the torch build can be chosen: make test PYTHON=python3.11 TORCH_SPEC='torch>=2.2'
# (the default pins the CPU build that this project's machines carry on local disk).

PYTHON ?= python3
TORCH_SPEC ?= torch==2.13.0
DEV_VENV := .venv
DEMO_VENV := .venv-demo
RUNTIME_VENV := .venv-runtime
PIP_FLAGS ?= --disable-pip-version-check -q

.PHONY: demo test lint bench models-imitation models-ddpg models-metadata sign-models certificates check-runtime-only check-wheel clean

demo: $(DEMO_VENV)/.installed
	@mkdir -p out
	$(DEMO_VENV)/bin/neuroctl sil --plant siso --model exported_models/siso_ddpg.onnx --transport zenoh \
		--setpoint 2 5 8 --steps 300 --plot out/demo_sil.png
	@echo "plot written to out/demo_sil.png"

test: $(DEV_VENV)/.installed
	$(DEV_VENV)/bin/ruff check .
	$(DEV_VENV)/bin/pytest -q

lint: $(DEV_VENV)/.installed
	$(DEV_VENV)/bin/ruff check .

# The runtime's own tests: they import no torch, scipy or python-control (their ONNX models are
# built with onnx.helper), so they run where only the runtime is installed.
RUNTIME_TESTS := tests/test_rules.py tests/test_features.py tests/test_wire.py tests/test_can_transport.py \
	tests/test_zenoh_transport.py tests/test_transport_config.py tests/test_manifest.py tests/test_deploy.py \
	tests/test_controller.py tests/test_loop.py tests/test_loop_can.py tests/test_loop_zenoh.py \
	tests/test_cmd_run.py tests/test_keygen.py tests/test_plant_spec_errors.py tests/test_takeover.py \
	tests/test_router_tls.py

# The edge device's environment: the runtime extra (plus pytest and onnx for its tests).
# `neuroctl run --help` must work, torch, scipy and python-control must be absent, and the
# runtime's tests must pass there.
check-runtime-only: $(RUNTIME_VENV)/.installed
	$(RUNTIME_VENV)/bin/neuroctl run --help > /dev/null
	@for m in torch scipy control; do \
		if $(RUNTIME_VENV)/bin/python -c "import $$m" 2>/dev/null; then \
			echo "$$m is importable in the runtime-only environment"; exit 1; fi; done
	$(RUNTIME_VENV)/bin/python -m pytest -q -p no:cacheprovider $(RUNTIME_TESTS)
	@echo "runtime-only environment: 'neuroctl run --help' works, torch/scipy/control absent, runtime tests pass"

# The wheel as an edge user gets it: built, installed with [runtime] into a fresh venv outside the
# checkout; 'neuroctl models' and 'neuroctl run --check' on every shipped example, without torch.
check-wheel:
	PYTHON=$(PYTHON) .ci/check_wheel

bench: $(DEV_VENV)/.installed
	$(DEV_VENV)/bin/neuroctl bench
	$(DEV_VENV)/bin/python bench/bench_controller_step.py
	$(DEV_VENV)/bin/python bench/bench_mpc_data.py

models-imitation: $(DEV_VENV)/.installed
	PATH=$(CURDIR)/$(DEV_VENV)/bin:$$PATH bash exported_models/reproduce_imitation.sh

models-ddpg: $(DEV_VENV)/.installed
	PATH=$(CURDIR)/$(DEV_VENV)/bin:$$PATH bash exported_models/reproduce_ddpg.sh

# Embed each shipped model's manifest in its ONNX metadata_props (re-runnable: no change the 2nd time).
models-metadata: $(DEV_VENV)/.installed
	$(DEV_VENV)/bin/python -m neuroctl.trainer.embed_manifest exported_models/*.onnx

# Re-sign the shipped models with the demo key (examples/keys/README.md) after changing any of them.
sign-models: $(DEMO_VENV)/.installed
	NEUROCTL=$(CURDIR)/$(DEMO_VENV)/bin/neuroctl bash exported_models/sign_shipped.sh

# The shipped models' certificates (the runtime's gate needs them); re-run after any change to a
# shipped ONNX file, manifest or plant description (REPORTS=1: also out/certify/NAME/report.md).
certificates: $(DEV_VENV)/.installed
	PATH=$(CURDIR)/$(DEV_VENV)/bin:$$PATH bash exported_models/certify_shipped.sh

$(DEV_VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(DEV_VENV)
	$(DEV_VENV)/bin/pip install $(PIP_FLAGS) '$(TORCH_SPEC)'
	$(DEV_VENV)/bin/pip install $(PIP_FLAGS) -e '.[all]'
	@touch $@

$(DEMO_VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(DEMO_VENV)
	$(DEMO_VENV)/bin/pip install $(PIP_FLAGS) -e '.[runtime,sim]'
	@touch $@

$(RUNTIME_VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(RUNTIME_VENV)
	$(RUNTIME_VENV)/bin/pip install $(PIP_FLAGS) -e '.[runtime-test]'
	@touch $@

clean:
	rm -rf $(DEV_VENV) $(DEMO_VENV) $(RUNTIME_VENV) out .pytest_cache .ruff_cache
