# invqp — `make demo` and `make test` are the two entry points (see README.md).
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin

.PHONY: demo test lint typecheck unit bench clean

# The virtual environment with everything installed (all extras, test tools included).
# Up to date while pyproject.toml, setup.py and the compiled kernel (invqp/_kernel.c) are
# unchanged: `pip install -e` builds the kernel in place.
$(VENV): pyproject.toml setup.py invqp/_kernel.c
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[all]'
	touch $(VENV)

demo: $(VENV)
	$(BIN)/invqp compare scenes/paper_lwr4.toml --out results/paper_lwr4

lint: $(VENV)
	$(BIN)/ruff check invqp tests benchmarks examples
	$(BIN)/ruff format --check invqp tests benchmarks examples

typecheck: $(VENV)
	$(BIN)/mypy invqp

unit: $(VENV)
	$(BIN)/pytest

test: lint typecheck unit

# cycle benchmark with the floor in the same process, then docs/performance.md and its plot
# (startup.py > docs/startup.json and memory.py > docs/memory.json are run by hand: slow)
bench: $(VENV)
	$(BIN)/python benchmarks/cycle.py --json --floor > docs/cycle_benchmark.json.tmp
	mv docs/cycle_benchmark.json.tmp docs/cycle_benchmark.json
	$(BIN)/python benchmarks/breakdown.py > docs/breakdown.json.tmp
	mv docs/breakdown.json.tmp docs/breakdown.json
	$(BIN)/python benchmarks/report.py

clean:
	rm -rf $(VENV) results .mypy_cache .pytest_cache .ruff_cache
