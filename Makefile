# synmandex developer commands. `make demo` and `make test` work on a fresh machine.
SHELL := /bin/bash
VENV ?= .venv
PY := $(VENV)/bin/python
BIN := $(VENV)/bin
export MUJOCO_GL ?= egl
DEMO_OUT ?= demo_out
BENCH_OUT ?= bench_out

.PHONY: env demo test lint format bench clean

env:
	@bash tools/bootstrap.sh

# Until the generation job lands, the demo runs the furthest working stages and says so.
demo: env
	@mkdir -p $(DEMO_OUT)
	@echo "synmandex demo: 'synmandex generate' is not built yet (README, Status); running the furthest working"
	@echo "stages on a built-in mug: grasp optimisation from random seeds, then MuJoCo six-direction validation."
	$(BIN)/synmandex objects render mug --out $(DEMO_OUT)/mug.png
	$(BIN)/synmandex grasp optimize --object mug --seeds 32 --out $(DEMO_OUT)/grasp/mug --json | tee $(DEMO_OUT)/grasp_report.json
	$(BIN)/synmandex sim validate $(DEMO_OUT)/grasp --protocol six-dir --json | tee $(DEMO_OUT)/sim_report.json
	$(BIN)/synmandex prior sample --object mug -n 240 --out $(DEMO_OUT)/prior/mug --json | tee $(DEMO_OUT)/prior_report.json
	@echo "demo: wrote $(DEMO_OUT)/grasp/mug (grasps.npz, summary.json), grasp_report.json, sim_report.json, mug.png,"
	@echo "      prior/mug.npz (240 human pre-grasps from the shipped prior), prior_report.json"

lint: env
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/ruff format --check src tests benchmarks
	$(BIN)/mypy

test: lint
	$(BIN)/pytest -n 2 -q

format: env
	$(BIN)/ruff format src tests benchmarks
	$(BIN)/ruff check --fix src tests benchmarks

bench: env
	@mkdir -p $(BENCH_OUT)
	@set -e; for b in benchmarks/bench_*.py; do \
	  name=$$(basename $$b .py); echo "== $$name"; \
	  $(PY) $$b | tee $(BENCH_OUT)/$$name.json; \
	done

clean:
	rm -rf $(DEMO_OUT) $(BENCH_OUT) .pytest_cache .mypy_cache .ruff_cache
