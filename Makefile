# `make figures` redraws every figure and table from data/; `make reproduce` reruns the experiments
# behind them into data/ (resumable: finished runs are kept); `make test` runs the test suite and
# checks the notebooks' stored outputs with nbval. All build .venv from environment.txt first.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
NOTEBOOKS := $(sort $(wildcard notebooks/*.ipynb))
export PYTHONHASHSEED := 0

.PHONY: setup figures reproduce test benchmarks clean

setup: $(STAMP)

$(STAMP): environment.txt pyproject.toml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -r environment.txt
	$(BIN)/python -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation -e .
	@touch $@

figures: $(STAMP)
	$(BIN)/jupyter nbconvert --to notebook --execute --inplace \
		--ExecutePreprocessor.timeout=1200 --ExecutePreprocessor.record_timing=False $(NOTEBOOKS)

reproduce: $(STAMP)
	$(BIN)/python -m pkpaper reproduce

test: $(STAMP)
	$(BIN)/python -m pytest -q tests notebooks --nbval --nbval-sanitize-with notebooks/sanitize.cfg

benchmarks: $(STAMP)
	$(BIN)/python benchmarks/dlqr_bench.py

clean:
	rm -rf $(VENV) .pytest_cache
