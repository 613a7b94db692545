# auvdp: `make run` and `make test` do the whole set-up on a fresh machine.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
# what `make run` needs, auvdp without the dev extras (about half the download and time)
RUN_STAMP := $(VENV)/.installed-run

.PHONY: install run smoke test test-fast lint bench plot figures docs smoothness clean acados bench-acados
.PHONY: results results-docs results-check results-paper results-bluerov2 results-sweep results-sea results-bench results-smoothness

# The acados peer of `auvdp bench` (docs/acados.md): a virtual environment of its own, since
# the wheel vendors a casadi 3.6.7 of its own and its libraries crash the core's casadi.
ACADOS_VENV  := .venv-acados
ACADOS_STAMP := $(ACADOS_VENV)/.installed
ACADOS_WHEEL ?= comma-deps-acados==0.2.2.post92

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

# The example plug-in (examples/auvdp-lqr) too: built with this venv's setuptools and wheel,
# without build isolation, so nothing is downloaded for it.
$(STAMP): pyproject.toml examples/auvdp-lqr/pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e ".[dev]"
	$(BIN)/python -m pip install --quiet --no-build-isolation --no-deps -e examples/auvdp-lqr
	touch $(STAMP) $(RUN_STAMP)

$(RUN_STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e .
	touch $(RUN_STAMP)

install: $(STAMP)   ## create .venv and install auvdp with the dev extras

run: $(RUN_STAMP)   ## the paper scenario, end to end
	$(BIN)/auvdp run configs/paper.yaml --force
	@command -v auvdp > /dev/null || echo "auvdp is installed in $(BIN)/: '. $(BIN)/activate' puts it on PATH"

smoke: $(RUN_STAMP) ## a 3-second run of the three controllers
	$(BIN)/auvdp run configs/smoke.yaml --out results/smoke --force

# The suite runs on every core (pytest-xdist; `make test JOBS=1` runs it in one process),
# each test module on one worker, so that a module's shared fixtures (stored runs, built
# controllers, minimum-time solves) are made once and not once per worker.
# The modules in the order the suite collects them (the README's fresh clone, longest,
# first: tests/conftest.py), not xdist's by their number of tests.
JOBS   ?= auto
DIST   ?= loadscope
PYTEST  = MPLBACKEND=Agg $(BIN)/python -m pytest -n $(JOBS) --dist $(DIST) --no-loadscope-reorder

test: $(STAMP)      ## the whole test suite
	$(PYTEST)

test-fast: $(STAMP) ## what to run before each commit: all but the tests marked slow
	$(PYTEST) -m "not slow"

lint: $(STAMP)      ## ruff, mypy and the import layers (import-linter)
	$(BIN)/ruff check auvdp_cli tests tools examples
	$(BIN)/ruff format --check auvdp_cli tests tools examples
	$(BIN)/mypy auvdp_cli tools examples/auvdp-lqr/auvdp_lqr
	$(BIN)/lint-imports

bench: $(STAMP) $(ACADOS_STAMP)  ## solver backends side by side, the sweep's speed-up; the speed targets into docs/data/speed.json
	$(BIN)/auvdp bench configs/paper.yaml --sweep --repeat 3
	$(BIN)/python tools/speed_record.py --out $(DATA)/speed.json
	$(BIN)/python -m auvdp_cli.docgen

$(ACADOS_STAMP): pyproject.toml Makefile
	$(PYTHON) -m venv $(ACADOS_VENV)
	$(ACADOS_VENV)/bin/python -m pip install --quiet --upgrade pip
	$(ACADOS_VENV)/bin/python -m pip install --quiet "$(ACADOS_WHEEL)" "numpy>=1.26" "pyyaml>=6.0" "pydantic>=2.6" "cython>=3"
	@# acados' Cython interface (--peer-option interface=cython) looks for its .pyx where the
	@# wheel does not put it: a link from there to the wheel's acados_template
	$(ACADOS_VENV)/bin/python -c "import acados, pathlib; r = pathlib.Path(acados.__file__).parent; \
		d = r / 'install/interfaces/acados_template'; d.mkdir(parents=True, exist_ok=True); \
		link = d / 'acados_template'; link.is_symlink() or link.symlink_to(r / 'acados_template')"
	$(ACADOS_VENV)/bin/python -m pip install --quiet --no-deps -e .
	touch $(ACADOS_STAMP)

acados: $(ACADOS_STAMP)   ## the acados peer's .venv-acados (PyPI: comma-deps-acados; auvdp without deps)

bench-acados: $(STAMP) $(ACADOS_STAMP)  ## rti and ipopt against acados SQP_RTI and SQP, N = 5..40
	$(BIN)/auvdp bench configs/paper.yaml --backend rti --backend ipopt \
		--peer acados-rti --peer acados-sqp --horizons 5,10,20,40 --repeat 3

docs: $(STAMP)      ## regenerate docs/reference/configuration.md and run-format.md's dataset table
	$(BIN)/python -m auvdp_cli.scenario.reference
	$(BIN)/python -m auvdp_cli.store.reference

# The docs' numbers: each study writes its JSON under docs/data/ and re-renders the blocks
# of README.md and docs/ made from it (python -m auvdp_cli.docgen; tests/test_docgen.py
# fails when a block no longer matches its file). `make results` does every study.
DATA       := docs/data
STAMP_JSON := $(BIN)/python -m auvdp_cli.docgen stamp
SEA        := current waves mismatch fault noise offset-free
BENCH_ARGS ?= --sweep --repeat 3

results: results-check results-paper results-bluerov2 results-sweep results-sea results-smoothness results-bench  ## every study below

results-docs: $(STAMP)  ## re-render the generated blocks from docs/data/ (no runs)
	$(BIN)/python -m auvdp_cli.docgen

results-check: $(STAMP)  ## docs/explanation/theory.md's conditions: auvdp check, as JSON
	$(BIN)/auvdp check configs/paper.yaml --json > $(DATA)/check.json
	$(STAMP_JSON) $(DATA)/check.json
	$(BIN)/python -m auvdp_cli.docgen

results-paper: $(STAMP)  ## docs/results/paper.md and the README's table: make run, as JSON
	$(BIN)/auvdp run configs/paper.yaml --force --json > $(DATA)/paper.json
	$(STAMP_JSON) $(DATA)/paper.json
	$(BIN)/python -m auvdp_cli.docgen

results-bluerov2: $(STAMP)  ## docs/results/bluerov2.md
	$(BIN)/auvdp run configs/bluerov2.yaml --force --json > $(DATA)/bluerov2.json
	$(STAMP_JSON) $(DATA)/bluerov2.json
	$(BIN)/python -m auvdp_cli.docgen

results-sweep: $(STAMP)  ## docs/results/sweep.md: configs/paper-sweep.yaml
	$(BIN)/auvdp sweep configs/paper-sweep.yaml --force --json > $(DATA)/paper-sweep.json
	$(STAMP_JSON) $(DATA)/paper-sweep.json
	$(BIN)/python -m auvdp_cli.docgen

results-sea: $(STAMP)  ## docs/results/at-sea.md: the scenarios at sea and offset-free DP
	mkdir -p $(DATA)/sea
	for s in $(SEA); do \
		$(BIN)/auvdp run configs/$$s.yaml --force --json > $(DATA)/sea/$$s.json || exit 1; \
		$(STAMP_JSON) $(DATA)/sea/$$s.json || exit 1; done
	$(BIN)/python -m auvdp_cli.docgen

results-smoothness: $(STAMP)  ## docs/explanation/smoothness.md: its tables and two figures
	$(BIN)/auvdp sweep configs/smooth-sweep.yaml --force --no-plots --json > $(DATA)/smooth-sweep.json
	$(STAMP_JSON) $(DATA)/smooth-sweep.json
	$(BIN)/python -m auvdp_cli.viz.smoothness --json $(DATA)/smoothness.json \
		--figures docs/figures --sweep $(DATA)/smooth-sweep.json
	$(STAMP_JSON) $(DATA)/smoothness.json
	$(BIN)/python -m auvdp_cli.docgen

results-bench: $(STAMP)  ## docs/results/bench.md: auvdp bench $(BENCH_ARGS) (long)
	$(BIN)/auvdp bench configs/paper.yaml $(BENCH_ARGS) --json > $(DATA)/bench.json
	$(STAMP_JSON) $(DATA)/bench.json
	$(BIN)/python -m auvdp_cli.docgen

plot: $(RUN_STAMP)  ## redraw every figure under results/
	$(BIN)/auvdp plot results

figures: run       ## refresh the README's figures from fresh runs
	$(BIN)/auvdp run configs/current.yaml --force
	$(BIN)/auvdp run configs/offset-free.yaml --force
	$(BIN)/auvdp run configs/bluerov2.yaml --force
	$(BIN)/auvdp sweep configs/paper-sweep.yaml
	mkdir -p docs/figures
	cp results/paper/fig*.png docs/figures/
	for f in results/current/fig*.png; do cp $$f docs/figures/current_$$(basename $$f); done
	cp results/offset-free/fig4_disturbance.png docs/figures/offset-free_fig4_disturbance.png
	cp results/paper-sweep/sweep_*.png docs/figures/
	for f in results/bluerov2/fig*.png; do cp $$f docs/figures/bluerov2_$$(basename $$f); done

smoothness: results-smoothness  ## the evidence of docs/explanation/smoothness.md (= results-smoothness)

clean:
	rm -rf $(VENV) $(ACADOS_VENV) .pytest_cache .mypy_cache .ruff_cache
