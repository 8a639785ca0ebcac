# The two set-up commands of the README. Each creates .venv on first use.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin

.PHONY: run test lint docs benchmark

# uv installs the pins: parallel downloads, and .pyc files written on every core (CI sets
# PYTHONDONTWRITEBYTECODE, so none would be written later). About 2 min against pip's 4.5.
# torch alone comes from pip, which reads this machine's pip config and so takes the CPU
# wheel on disk (uv would fetch the CUDA build); compileall writes its .pyc files, and uv
# keeps it and installs its dependencies.
UV := uv==0.13.15

$(BIN)/dr-train: requirements-ci.txt pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --no-compile $(UV)
	$(BIN)/pip install -q --no-compile --no-deps "$$(grep -E '^torch==' requirements-ci.txt)"
	lib=$$($(BIN)/python -c "import sysconfig; print(sysconfig.get_paths()['purelib'])"); \
	$(BIN)/python -m compileall -q -j 0 $$lib/torch $$lib/torchgen $$lib/functorch > /dev/null || true
	$(BIN)/uv pip install -q --python $(BIN)/python --compile-bytecode -r requirements-ci.txt
	$(BIN)/pip install -q --no-deps -e .
	touch $@

run: $(BIN)/dr-train          ## the main job: bar problem, D_hat, quick scale, into ./mlflow.db
	MLFLOW_DISABLE_TELEMETRY=true $(BIN)/dr-train $(ARGS)

test: $(BIN)/dr-train         ## the test suite (benchmarks excluded), each test file on one of 2 workers
	MLFLOW_DISABLE_TELEMETRY=true $(BIN)/python -m pytest -n 2 --dist loadfile $(ARGS)

lint: $(BIN)/dr-train         ## the layers' import contracts (pyproject.toml [tool.importlinter]; docs/architecture.md)
	$(BIN)/lint-imports --no-cache

docs: $(BIN)/dr-train         ## the docs site (docs/, mkdocs.yml) into site/; --strict: a broken link or a missing page fails
	NO_MKDOCS_2_WARNING=1 DISABLE_MKDOCS_2_WARNING=true $(BIN)/mkdocs build --strict --quiet

benchmark: $(BIN)/dr-train
	$(BIN)/python benchmarks/bench_bar.py
