# Two entry points (see README): `make demo` runs the main job, `make test` the test suite.
# Both create the virtualenv .venv on first use; torch==2.13.0 (CPU build) goes in first so
# that nothing later pulls a multi-GB CUDA build.
PYTHON ?= python3
VENV := .venv
# the tests that run the built-in systems (plain Python is ~100x slower than numba there)
NUMBA_OFF_TESTS := tests/test_machine.py tests/falsify/test_chasing_cars.py \
	tests/falsify/test_automatic_transmission.py tests/falsify/test_afc.py tests/falsify/test_f16.py
BIN := $(VENV)/bin

.PHONY: setup demo test test-sides test-load typecheck lint clean

setup: $(VENV)/.installed

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q torch==2.13.0
	$(BIN)/python -m pip install -q -e '.[rl,test]'
	touch $@

demo: setup
	$(BIN)/python -m frarl.car_following.demo

test: setup
	$(BIN)/python -m pytest -q

# The suite with each machine decision forced to each side (mtlfalsify/machine.py): libm's
# or numpy's exp/pow in the per-sample path, numba or plain Python in the built-in systems,
# the per-sample update's C path or its Python update.
test-sides: setup
	MTLFALSIFY_LIBM=libm $(BIN)/python -m pytest -q -p no:cacheprovider
	MTLFALSIFY_LIBM=numpy $(BIN)/python -m pytest -q -p no:cacheprovider
	MTLFALSIFY_NUMBA=off $(BIN)/python -m pytest -q -p no:cacheprovider $(NUMBA_OFF_TESTS)
	MTLFALSIFY_NATIVE=off $(BIN)/python -m pytest -q -p no:cacheprovider tests/online

# Two suites at once on the same machine: nothing may depend on the machine being idle.
test-load: setup
	tmp=$$(mktemp -d); \
	$(BIN)/python -m pytest -q -p no:cacheprovider --basetemp=$$tmp/a & a=$$!; \
	$(BIN)/python -m pytest -q -p no:cacheprovider --basetemp=$$tmp/b; b=$$?; \
	wait $$a; a=$$?; rm -rf $$tmp; test $$a -eq 0 -a $$b -eq 0

# mypy, strict on the public surface (the modules [tool.mypy] in pyproject.toml lists);
# make lint runs it first, so CI (.ci/run) does too
typecheck: setup
	$(BIN)/python -m mypy

lint: setup typecheck
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

clean:
	rm -rf $(VENV) build *.egg-info .mypy_cache
