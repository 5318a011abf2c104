# hexftc — every target bootstraps its own virtual environment on first use.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: run test test-fast compose-test lint bench analyze reproduce clean distclean mavproxy

$(STAMP): pyproject.toml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	@touch $(STAMP)

## make run: the main job (plant + companion + circle mission with a motor failure, ending in a report)
run: $(STAMP)
	$(BIN)/hexftc run

## make analyze: the failure-set table of the seed 000 hexarotor
analyze: $(STAMP)
	$(BIN)/hexftc analyze

## make reproduce: seed 000's examples and figures, ideal vs real motors (runs/seed000/)
reproduce: $(STAMP)
	$(BIN)/hexftc reproduce seed000

## make test: the whole test suite (unit, closed-loop, end-to-end)
test: $(STAMP)
	$(BIN)/python -m pytest

## make test-fast: unit tests only (no slow or e2e markers)
test-fast: $(STAMP)
	$(BIN)/python -m pytest -m "not slow and not e2e"

## make compose-test: build the image and fly the compose stack on a Docker engine (starts
## dockerd if none runs and it may: root, docker.io installed; skipped with the reason if not).
## Base image, wheelhouse and image layers are kept for the next run. CI adds --docker-required.
COMPOSE_TEST_ARGS ?=
compose-test: $(STAMP)
	$(BIN)/python -m pytest tests/stack -m docker --docker --timeout=3000 $(COMPOSE_TEST_ARGS)

## make mavproxy: MAVProxy for tests/link/test_e2e_mavproxy.py without the GUI and map stack
## its metadata pulls (opencv, vtk, matplotlib): the text console needs only pymavlink (a
## dependency already) and pyserial. Seconds, not minutes; '.[gcs]' is the full install.
MAVPROXY_REQ := MAVProxy>=1.8.75
mavproxy: $(STAMP)
	$(BIN)/python -m pip install --quiet --no-deps '$(MAVPROXY_REQ)' 'pyserial>=3'

lint: $(STAMP)
	$(BIN)/ruff check .

bench: $(STAMP)
	@for b in benchmarks/*.py; do echo "== $$b"; $(BIN)/python $$b || exit 1; done

clean:
	rm -rf runs .pytest_cache .ruff_cache
	find . -name __pycache__ -prune -exec rm -rf {} +

distclean: clean
	rm -rf $(VENV) *.egg-info
