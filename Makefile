# repro: every target works on a fresh clone by itself (targets that need the
# virtual environment create it first).
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
export MUJOCO_GL ?= disable

.PHONY: setup test test-fast test-slow lint bench bench-sweep demo view reproduce beyond calibrate ablation sweep clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev,ray,web]'
	touch $(STAMP)

# The paper's skill only (plain and with reuse): the comparisons beyond the paper turned off.
PAPER_SKILL_ONLY := --set 'reproduce.methods=["paper", "paper_reuse"]' --set reproduce.compare_selection=false

## setup: create .venv and install repro with its dev extras (idempotent)
setup: $(STAMP)

# pytest-xdist processes of make test and test-fast (loadgroup: the tests of one xdist_group,
# e.g. those of the module's Ray instance, run on one process)
TEST_JOBS ?= 2

## test: the default test suite, what CI runs (slow checks excluded), on TEST_JOBS processes
test: $(STAMP)
	$(BIN)/python -m pytest -q -n $(TEST_JOBS) --dist loadgroup

## test-fast: the unit tests only, while editing (no integration or slow checks)
test-fast: $(STAMP)
	$(BIN)/python -m pytest -q -n $(TEST_JOBS) --dist loadgroup -m 'not integration and not slow'

## test-slow: only the long checks
test-slow: $(STAMP)
	$(BIN)/python -m pytest -q -m slow

## lint: ruff and mypy
lint: $(STAMP)
	$(BIN)/ruff check repro dmc_dart tests
	$(BIN)/ruff format --check repro dmc_dart tests
	$(BIN)/mypy

## bench: simulator speed (fast engine vs dm_control loop) and recording cost
bench: $(STAMP)
	$(BIN)/repro bench

## demo: the main job on the built-in default (configs/quick.toml, 3 seeds, the paper's skill plain and with reuse): learn, fit, figures, report
demo: $(STAMP)
	$(BIN)/repro reproduce --config quick --seeds 3 --out reports/demo --force \
		$(PAPER_SKILL_ONLY) --set 'reproduce.structure_rules=[]'
	@echo "open reports/demo/REPORT.md; recordings kept in recordings/demo/"

## reproduce: the paper's section 6 (configs/paper.toml, 5 seeds: the paper's skill, plain and with reuse; the chart structure also from scratch), into reports/paper/
reproduce: $(STAMP)
	$(BIN)/repro reproduce --config paper --seeds 5 --out reports/paper --force \
		$(PAPER_SKILL_ONLY) --set 'reproduce.structure_rules=["scratch"]'

## beyond: the same study plus the other skill methods, active task selection and the chart structure under the previous-task rule (repro reproduce --config paper as it stands), into reports/beyond/
beyond: $(STAMP)
	$(BIN)/repro reproduce --config paper --seeds 5 --out reports/beyond --force

## calibrate: updates from scratch for several sigma_g (the paper's 22 is the target)
calibrate: $(STAMP)
	$(BIN)/repro calibrate --config paper --param power.sigma_g --values 0.25,0.3,0.35,0.4,0.5

## ablation: the study once per design choice, into reports/ablation/
ablation: $(STAMP)
	$(BIN)/repro ablation --config paper --seeds 5 --out reports/ablation

## sweep: the exploration widths and the importance sampler, on Ray, into reports/sweep-exploration/ (the paper's skill only: the comparisons of other methods and active selection are off)
sweep: $(STAMP)
	$(BIN)/repro sweep --config paper --grid power.sigma_w=2.5,5,10 --grid power.n_best=5,10 \
		$(PAPER_SKILL_ONLY) \
		--seeds 4 --out reports/sweep-exploration --force

## bench-sweep: the same 4-cell x 2-seed quick sweep on ray, process and inline; cluster estimate
bench-sweep: $(STAMP)
	$(BIN)/python -m repro.study.bench_sweep

DEMO_REC := recordings/demo/train-s0.mcap

$(DEMO_REC):
	$(MAKE) demo

## view: a Rerun view of the demo's first training recording, with its fitted skill
view: $(STAMP) $(DEMO_REC)
	$(BIN)/repro fit $(DEMO_REC) --out recordings/demo/skill.skops --force
	$(BIN)/repro view $(DEMO_REC) --skill recordings/demo/skill.skops --out recordings/demo/view.rrd --force

clean:
	rm -rf build dist *.egg-info .pytest_cache .ruff_cache .mypy_cache
