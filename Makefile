# `make demo` and `make test` set everything up on a fresh machine, then run.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo demo-paper test test-slow test-all test-lowest test-newest lint docs lerobot-env bench fit fuzz sensitivity fairness figures samples clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/pipeline demo --out out/demo

# The paper's path: its tilt family's database, the four largest |x*|, the database's timing.
demo-paper: $(STAMP)
	$(BIN)/pipeline demo --paper --out out/demo-paper

# Two workers, one per core; a file's tests stay on one worker, so its fixtures are built once.
test: $(STAMP)
	$(BIN)/python -m pytest -m "not slow" -q -n 2 --dist loadfile

# LeRobot's own reader for the export test: torch and torchvision (CPU wheels on this disk; a CUDA build
# elsewhere) in an environment of their own, so the toolkit never depends on them.
LEROBOT := .venv-lerobot
$(LEROBOT)/.installed:
	test -x $(LEROBOT)/bin/python || $(PYTHON) -m venv $(LEROBOT)
	$(LEROBOT)/bin/python -m pip install --quiet torch==2.14.1 torchvision==0.29.1 lerobot-dataset==0.4.4
	touch $@

lerobot-env: $(LEROBOT)/.installed

test-slow: $(STAMP) $(LEROBOT)/.installed
	$(BIN)/python -m pytest -m slow -q

test-all: test test-slow

# The dependency bounds, proven: the tests at the lowest versions pyproject allows (uv's lowest-direct
# resolution) and at the newest the registry offers, each in a fresh environment of its own.
test-lowest: $(STAMP)
	rm -rf .venv-lowest
	$(BIN)/uv venv --quiet .venv-lowest --python $(PYTHON)
	$(BIN)/uv pip install --quiet --python .venv-lowest/bin/python --resolution lowest-direct -e '.[dev]'
	.venv-lowest/bin/python -m pytest -m "not slow" -q -n 2 --dist loadfile
	rm -rf .venv-lowest  # rebuilt by every run: not 2 GB left behind

test-newest: $(STAMP)
	rm -rf .venv-newest
	$(BIN)/uv venv --quiet .venv-newest --python $(PYTHON)
	$(BIN)/uv pip install --quiet --python .venv-newest/bin/python --resolution highest --upgrade -e '.[dev]'
	.venv-newest/bin/python -m pytest -m "not slow" -q -n 2 --dist loadfile
	rm -rf .venv-newest

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check pipeline ingest dictionary playback tests benchmarks samples .ci docs/hooks
	$(BIN)/python -m mypy ingest dictionary playback pipeline
	PYTHONPATH=.ci $(BIN)/lint-imports

# The site: docs/*.md, the CLI reference written from the CLI, the API from the docstrings; any warning fails.
DOCS_STAMP := $(VENV)/.docs
$(DOCS_STAMP): $(STAMP)
	$(BIN)/python -m pip install --quiet -e '.[dev,docs]'
	touch $@

docs: $(DOCS_STAMP)
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict --site-dir site  # not --quiet: it hides the warnings strict counts

BENCH_STAMP := $(VENV)/.bench
$(BENCH_STAMP): $(STAMP)
	$(BIN)/python -m pip install --quiet -e '.[dev,bench]'
	touch $@

bench: $(BENCH_STAMP)
	$(BIN)/python benchmarks/bench_ik.py
	$(BIN)/python benchmarks/bench_select.py
	$(BIN)/python benchmarks/sample_sweep.py
	$(BIN)/python benchmarks/bench_batch.py
	$(BIN)/python benchmarks/bench_ingest.py
	$(BIN)/python benchmarks/bench_play.py
	$(BIN)/python benchmarks/bench_study.py
	$(BIN)/python benchmarks/bench_live.py
	$(BIN)/python benchmarks/bench_startup.py
	$(BIN)/python benchmarks/bench_warp.py
	$(BIN)/python benchmarks/bench_subset.py

fit: $(STAMP)
	$(BIN)/python benchmarks/bench_fit.py --n 40 --held-out --plot out/fit.png

fuzz: $(STAMP)
	$(BIN)/python benchmarks/fuzz.py --inputs 100000

sensitivity: $(STAMP)
	$(BIN)/python benchmarks/study_sensitivity.py

fairness: $(STAMP)
	$(BIN)/python benchmarks/study_fairness.py --operators 3 --plot out/fairness.png

figures: $(STAMP)
	$(BIN)/pipeline figures --paper --out out/figures

samples: $(STAMP)
	$(BIN)/python samples/make_samples.py

clean:
	rm -rf out site .pytest_cache
