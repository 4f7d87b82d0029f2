# `make figures` redraws every figure and table from data/ and regenerates docs/results.md,
# docs/performance.md and data/README.md's table of stored runs; `make reproduce` reruns the experiments behind the paper's artifacts into data/
# and `make studies` those of the studies beyond the paper (both resumable: finished runs are kept);
# `make test` runs the test suite and checks the notebooks' stored outputs with nbval; `make benchmarks`
# remeasures benchmarks/results/. All build .venv from environment.txt first.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
NOTEBOOKS := $(sort $(wildcard notebooks/*.ipynb))
export PYTHONHASHSEED := 0

.PHONY: setup figures reproduce studies test ray test-ray benchmarks clean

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
	$(BIN)/python -m pkpaper docs

reproduce: $(STAMP)
	$(BIN)/python -m pkpaper reproduce

studies: $(STAMP)
	$(BIN)/python -m pkpaper reproduce recipe_selection recipe_refinement recipe_replication adoption_trial recipe_long_runs recipe_fit_region pk_ablation idp_final_actors idp_early_actors calibration_cost model_knowledge lqr_baselines pendulum_validation sb3_comparison sb3_baselines mecanum_parts

# two pytest workers (pytest-xdist), one per core of the project's 2-core machine; --dist loadscope keeps each
# module, and each notebook's cells, on one worker in order, as nbval requires (nbval README, "Parallel execution")
test: $(STAMP)
	$(BIN)/python -m pytest -q -n 2 --dist loadscope tests notebooks --nbval --nbval-sanitize-with notebooks/sanitize.cfg --durations=10

ray: $(STAMP)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check --no-build-isolation -e '.[ray]'

# the optional Ray backend: installs the `ray` extra into .venv, then runs its test
test-ray: ray
	$(BIN)/python -m pytest -q tests/test_ray.py

# every timing script (about 20 min on an idle 2-core machine); then `make figures` redraws the page
BENCHMARKS := dlqr_bench env_bench pk_actor_bench pk_profile step_profile agent_bench calibration_bench ray_sweep_bench \
              reproduce_budget
benchmarks: ray
	@for script in $(BENCHMARKS); do echo "== benchmarks/$$script.py"; $(BIN)/python benchmarks/$$script.py || exit 1; done

clean:
	rm -rf $(VENV) .pytest_cache
