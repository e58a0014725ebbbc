# Two commands for a fresh machine (see README): `make run` and `make test`.
VENV ?= .venv
PY := $(VENV)/bin/python
ENV ?= highway
PYTHON ?= python3

.PHONY: install run test test-fast bench lint demo demo-all clean

$(VENV)/.installed: pyproject.toml constraints.txt
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -c constraints.txt -e '.[dev]'
	touch $@

install: $(VENV)/.installed

## The main job: the horizon ablation (Table 7) at scale=laptop -> reports/horizon.{md,tex,csv}.
run: install
	$(PY) -m rawmpc_lit.sweep ablation=horizon

## The IDM/MOBIL expert drives a scenario: BEV strip and GIF in reports/figures/.
demo: install
	$(PY) -m rawmpc_lit.demo env=$(ENV)

## The whole test suite, slow end-to-end tests included, one test per core side by side.
test: install
	$(PY) -m pytest -n auto --dist worksteal -m "slow or not slow"

## The fast default suite only (what `pytest` runs), one test per core side by side.
test-fast: install
	$(PY) -m pytest -n auto --dist worksteal

bench: install
	$(PY) -m rawmpc_lit.bench env

lint: install
	$(PY) -m ruff check rawmpc_lit tests
	$(PY) -m ruff format --check rawmpc_lit tests

demo-all: install
	for env in highway merge exit intersection roundabout racetrack construction_zone emergency_brake; do \
		$(PY) -m rawmpc_lit.demo env=$$env || exit 1; done

clean:
	rm -rf outputs .pytest_cache .ruff_cache
