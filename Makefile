# repro: every target works on a fresh clone by itself (targets that need the
# virtual environment create it first).
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
# The installs: STAMP the package and its runtime dependencies only (what demo, reproduce and the
# other study targets need); VIEW_STAMP adds the Rerun SDK (make view); DEV_STAMP adds the dev
# tools, Ray, Playwright and Rerun (setup, the tests, lint, and the sweeps, which run on Ray).
STAMP      := $(VENV)/.installed
VIEW_STAMP := $(VENV)/.installed-view
DEV_STAMP  := $(VENV)/.installed-dev
export MUJOCO_GL ?= disable

.PHONY: help setup test test-fast test-slow lint bench bench-sweep demo view reproduce beyond calibrate ablation sweep clean results results-copy check-docs reach

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e .
	touch $(STAMP)

$(VIEW_STAMP): $(STAMP)
	$(BIN)/python -m pip install --quiet -e '.[view]'
	touch $(VIEW_STAMP)

$(DEV_STAMP): $(STAMP)
	$(BIN)/python -m pip install --quiet -e '.[dev,ray,web,view]'
	touch $(DEV_STAMP)

# the targets that need more than the runtime install (their own rules below list $(STAMP) too)
setup test test-fast test-slow lint sweep bench-sweep: $(DEV_STAMP)
view: $(VIEW_STAMP)

# The paper's skill only (plain, with reuse of PoWER's mean policies, with hindsight reuse of
# every rollout): the other comparisons beyond the paper turned off.
PAPER_SKILL_ONLY := --set 'reproduce.methods=["paper", "paper_reuse", "paper_hindsight"]' --set reproduce.compare_selection=false

## setup: create .venv and install repro with its dev tools, Ray, Playwright and Rerun (idempotent)
setup: $(STAMP)

# pytest-xdist processes of make test and test-fast (loadgroup: the tests of one xdist_group,
# e.g. those of the module's Ray instance, run on one process)
TEST_JOBS ?= 2
# The suite starts many Python processes (the CLI's, the pools', Ray's): Python may cache the
# modules it compiles (and pytest its rewritten tests) in __pycache__, so that each process after
# the first loads repro's modules instead of compiling them again, whatever the calling shell
# says (`make test PYTHONDONTWRITEBYTECODE=1` keeps the checkout free of them).
test test-fast test-slow: export PYTHONDONTWRITEBYTECODE :=

## test: the default test suite, what CI runs (slow checks excluded), on TEST_JOBS processes; prints the ten slowest steps
test: $(STAMP)
	$(BIN)/python -m pytest -q -n $(TEST_JOBS) --dist loadgroup --durations=10

## test-fast: the unit tests only, while editing (no integration or slow checks)
test-fast: $(STAMP)
	$(BIN)/python -m pytest -q -n $(TEST_JOBS) --dist loadgroup -m 'not integration and not slow'

## test-slow: only the long checks
test-slow: $(STAMP)
	$(BIN)/python -m pytest -q -m slow

## lint: ruff and mypy
lint: $(STAMP)
	$(BIN)/ruff check repro dmc_dart tests examples
	$(BIN)/ruff format --check repro dmc_dart tests examples
	$(BIN)/mypy

## bench: simulator speed (fast engine vs dm_control loop) and recording cost
bench: $(STAMP)
	$(BIN)/repro bench

## demo: the main job on the built-in default (configs/quick.toml, 3 seeds, the paper's skill plain, with reuse and with hindsight reuse): learn, fit, figures, report
demo: $(STAMP)
	$(BIN)/repro reproduce --config quick --seeds 3 --out reports/demo --force \
		$(PAPER_SKILL_ONLY) --set 'reproduce.structure_rules=[]'
	@echo "open reports/demo/REPORT.md; recordings kept in recordings/demo/"

## reproduce: the paper's section 6 (configs/paper.toml, seeds 0-19: the paper's skill, plain, with reuse and with hindsight reuse; the chart structure also from scratch), into reports/paper/
reproduce: $(STAMP)
	$(BIN)/repro reproduce --config paper --seeds 20 --out reports/paper --force \
		$(PAPER_SKILL_ONLY) --set 'reproduce.structure_rules=["scratch"]'

## reach: reachability of each throw family per release window, and the paper's protocol in the "reach" variant (configs/reach.toml, seeds 0-4) on surface and interior targets: charts, classifier switch, families, intrinsic dimension, into reports/reach/
reach: $(STAMP)
	$(BIN)/repro reach --config reach --seeds 5 --out reports/reach --recordings recordings/reach --force

## beyond: the same study plus the other skill methods, C-REPS at equal training rollouts, active task selection and the chart structure under the previous-task rule (repro reproduce --config paper as it stands, seeds 0-19), into reports/beyond/
beyond: $(STAMP)
	$(BIN)/repro reproduce --config paper --seeds 20 --out reports/beyond --force

## calibrate: updates from scratch for several sigma_g (the paper's 22 is the target) on seeds 100-119, which no study reports
calibrate: $(STAMP)
	$(BIN)/repro calibrate --config paper --param power.sigma_g --values 0.25,0.3,0.35,0.4,0.5 \
		--first-seed 100 --seeds 20

## ablation: the study once per design choice, into reports/ablation/ (replacing an earlier one)
ablation: $(STAMP)
	$(BIN)/repro ablation --config paper --seeds 5 --out reports/ablation --force

## sweep: the exploration widths and the importance sampler, on Ray, into reports/sweep-exploration/ (the paper's skill only: the comparisons of other methods and active selection are off)
sweep: $(STAMP)
	$(BIN)/repro sweep --config paper --grid power.sigma_w=2.5,5,10 --grid power.n_best=5,10 \
		$(PAPER_SKILL_ONLY) \
		--seeds 4 --out reports/sweep-exploration --force

## bench-sweep: the same 4-cell x 2-seed quick sweep on ray, process and inline; cluster estimate
bench-sweep: $(STAMP)
	$(BIN)/python -m repro.bench.sweep

DEMO_REC := recordings/demo/train-s0.mcap

$(DEMO_REC):
	$(MAKE) demo

## view: a Rerun view of the demo's first training recording, with its fitted skill
view: $(STAMP) $(DEMO_REC)
	$(BIN)/repro fit $(DEMO_REC) --out recordings/demo/skill.skops --force
	$(BIN)/repro view $(DEMO_REC) --skill recordings/demo/skill.skops --out recordings/demo/view.rrd --force

RESULTS := paper:reproduce beyond:beyond ablation:ablation reach:reach

## results: the reference outputs in results/ (make reproduce, beyond, ablation and reach, each folder with PROVENANCE.json: commit and command), then the generated docs
results: $(STAMP)
	$(MAKE) reproduce
	$(MAKE) beyond
	$(MAKE) ablation
	$(MAKE) reach
	$(MAKE) results-copy

## results-copy: the copy step of make results alone (reports/ into results/, each with PROVENANCE.json naming HEAD), then the generated docs
results-copy: $(STAMP)
	commit=$$(git rev-parse HEAD); dirty=$$(test -z "$$(git status --porcelain -- repro dmc_dart configs)" && echo false || echo true); \
	for pair in $(RESULTS); do \
		name=$${pair%%:*}; target=$${pair##*:}; \
		rm -rf results/$$name && mkdir -p results && cp -R reports/$$name results/$$name && \
		printf '{"commit": "%s", "dirty": %s, "command": "make %s", "copied_from": "reports/%s"}\n' \
			"$$commit" "$$dirty" "$$target" "$$name" > results/$$name/PROVENANCE.json || exit 1; \
	done
	$(BIN)/python -m repro.cli.docs --write

## check-docs: exits 0 only when docs/CLI.md, docs/CONFIG.md and README's generated block equal what their generators write from the code and results/
check-docs: $(STAMP)
	$(BIN)/python -m repro.cli.docs --check

## clean: remove build, packaging and tool caches (never recordings/, reports/ or results/)
clean:
	rm -rf build dist *.egg-info .pytest_cache .ruff_cache .mypy_cache

## help: every target and what it does, from the comments above them in this Makefile
help:
	@awk '/^## [a-z-]+: / { sub(/^## /, ""); name = $$0; sub(/:.*/, "", name); sub(/^[^:]*: /, ""); printf "make %-13s %s\n", name, $$0 }' $(firstword $(MAKEFILE_LIST))
