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

.PHONY: demo test lint bench models-imitation models-ddpg models-metadata sign-models check-runtime-only clean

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

# The edge device's environment: only the runtime extra.  `neuroctl run --help` must work and
# torch must be absent.
check-runtime-only: $(RUNTIME_VENV)/.installed
	$(RUNTIME_VENV)/bin/neuroctl run --help > /dev/null
	@if $(RUNTIME_VENV)/bin/python -c "import torch" 2>/dev/null; then \
		echo "torch is importable in the runtime-only environment"; exit 1; fi
	@echo "runtime-only environment: 'neuroctl run --help' works, torch absent"

bench: $(DEV_VENV)/.installed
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
	$(RUNTIME_VENV)/bin/pip install $(PIP_FLAGS) -e '.[runtime]'
	@touch $@

clean:
	rm -rf $(DEV_VENV) $(DEMO_VENV) $(RUNTIME_VENV) out .pytest_cache .ruff_cache
