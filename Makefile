# `make figures` redraws every figure and table from data/; `make reproduce` reruns the experiments
# behind the paper's artifacts into data/ and `make studies` those of the studies beyond the paper
# (both resumable: finished runs are kept); `make test` runs the test suite and
# checks the notebooks' stored outputs with nbval. All build .venv from environment.txt first.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
NOTEBOOKS := $(sort $(wildcard notebooks/*.ipynb))
export PYTHONHASHSEED := 0

.PHONY: setup figures reproduce studies test test-ray benchmarks clean

setup: $(STAMP)

$(STAMP): environment.txt pyproject.toml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -r environment.txt
	$(BIN)/python -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation -e .
	@touch $@

# one line per notebook with its wall time
figures: $(STAMP)
	@for nb in $(NOTEBOOKS); do \
		start=$$(date +%s%N); \
		$(BIN)/jupyter nbconvert --to notebook --execute --inplace --log-level=WARN \
			--ExecutePreprocessor.timeout=1200 --ExecutePreprocessor.record_timing=False "$$nb" || exit 1; \
		echo "$$nb: $$(( ($$(date +%s%N) - start) / 1000000 )) ms"; \
	done

reproduce: $(STAMP)
	$(BIN)/python -m pkpaper reproduce

studies: $(STAMP)
	$(BIN)/python -m pkpaper reproduce pk_ablation model_knowledge

test: $(STAMP)
	$(BIN)/python -m pytest -q tests notebooks --nbval --nbval-sanitize-with notebooks/sanitize.cfg

# the optional Ray backend: installs the `ray` extra into .venv, then runs its test
test-ray: $(STAMP)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check --no-build-isolation -e '.[ray]'
	$(BIN)/python -m pytest -q tests/test_ray.py

benchmarks: $(STAMP)
	$(BIN)/python benchmarks/dlqr_bench.py

clean:
	rm -rf $(VENV) .pytest_cache
