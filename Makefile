# The two set-up commands of the README. Each creates .venv on first use.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin

.PHONY: run test benchmark

$(BIN)/dr-train: requirements-ci.txt pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q -r requirements-ci.txt  # with .pyc: CI sets PYTHONDONTWRITEBYTECODE, so none is written later
	$(BIN)/pip install -q --no-deps -e .
	touch $@

run: $(BIN)/dr-train          ## the main job: bar problem, D_hat, quick scale, into ./mlflow.db
	MLFLOW_DISABLE_TELEMETRY=true $(BIN)/dr-train $(ARGS)

test: $(BIN)/dr-train         ## the test suite (benchmarks excluded), each test file on one of 2 workers
	MLFLOW_DISABLE_TELEMETRY=true $(BIN)/python -m pytest -n 2 --dist loadfile $(ARGS)

benchmark: $(BIN)/dr-train
	$(BIN)/python benchmarks/bench_bar.py
