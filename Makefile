# guidedog: `make run` sets up and runs the main job, `make test` sets up and passes the tests.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: setup codegen gaits run figures test test-slow bench campaign campaign-noqp clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[dev]'
	touch $(STAMP)

setup: $(STAMP)

codegen: $(STAMP)
	$(BIN)/python -m codegen

gaits: $(STAMP)
	$(BIN)/python -m codegen.gaits $(GAITS_ARGS)

run: codegen
	$(BIN)/python -m runtime.summary
	$(BIN)/python -m runtime.simulate

figures: codegen
	$(BIN)/python -m runtime.figures $(FIGURES_ARGS)

# the suite on two processes (pytest-xdist; one test file per process at a time, so a module's
# fixtures are built once), each with one BLAS thread so that the two do not compete for the cores
TEST_JOBS ?= 2
test: codegen
	OPENBLAS_NUM_THREADS=1 $(BIN)/python -m pytest -q -n $(TEST_JOBS) --dist loadfile

test-slow: codegen
	$(BIN)/python -m pytest -q -m slow

bench: codegen
	$(BIN)/python tests/bench.py

# the slow robustness campaign (README "Robustness campaign"; ~60-100 min on 2 cores, not CI): 1000 runs of the
# obstacles scenario (50 s each), and the same seeds without the QP; interrupt and rerun to resume
CAMPAIGN_RUNS ?= 1000
campaign: codegen
	$(BIN)/python -m runtime.campaign --runs $(CAMPAIGN_RUNS) --seed 0 --out out/campaign $(CAMPAIGN_ARGS)

campaign-noqp: codegen
	$(BIN)/python -m runtime.campaign --runs $(CAMPAIGN_RUNS) --seed 0 --no-qp --out out/campaign-noqp $(CAMPAIGN_ARGS)

clean:
	rm -f generated/*.c generated/*.o generated/*.so generated/*.so.tmp generated/manifest.json
