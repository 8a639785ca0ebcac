# The two set-up commands of the README. Each creates .venv on first use.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin

.PHONY: run test benchmark

# The .pyc files are written by compileall on every core (pip writes them one by one;
# CI sets PYTHONDONTWRITEBYTECODE, so none would be written later). Files that do not
# compile are skipped, as pip skips them.
$(BIN)/dr-train: requirements-ci.txt pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --no-compile -r requirements-ci.txt
	$(BIN)/python -m compileall -q -j 0 $$($(BIN)/python -c "import sysconfig; print(sysconfig.get_paths()['purelib'])") > /dev/null || true
	$(BIN)/pip install -q --no-deps -e .
	touch $@

run: $(BIN)/dr-train          ## the main job: bar problem, D_hat, quick scale, into ./mlflow.db
	MLFLOW_DISABLE_TELEMETRY=true $(BIN)/dr-train $(ARGS)

test: $(BIN)/dr-train         ## the test suite (benchmarks excluded), each test file on one of 2 workers
	MLFLOW_DISABLE_TELEMETRY=true $(BIN)/python -m pytest -n 2 --dist loadfile $(ARGS)

benchmark: $(BIN)/dr-train
	$(BIN)/python benchmarks/bench_bar.py
