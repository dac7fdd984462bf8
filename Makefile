# invqp — `make demo` and `make test` are the two entry points (see README.md).
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin

.PHONY: demo test lint typecheck unit bench clean sanitize

# The virtual environment with everything installed (all extras, test tools included).
# Up to date while pyproject.toml, setup.py and the compiled kernel (invqp/kernels/_kernel.c) are
# unchanged: `pip install -e` builds the kernel in place.
$(VENV): pyproject.toml setup.py invqp/kernels/_kernel.c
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

# The compiled kernels under AddressSanitizer and UndefinedBehaviorSanitizer, run by
# tests/test_kernels.py, tests/test_pair_features.py, tests/test_kernel_refusals.py,
# tests/test_policy.py and tests/test_momentum_kernel.py (docs/kernel.md). gcc builds it
# directly, not setup.py: Python's CFLAGS carry -fwrapv, which defines signed overflow and
# so hides it from UBSan. The build replaces the extension in a copy of the package in
# build/sanitize/ (the in-place extension the venv imports is not touched), which
# PYTHONPATH puts first; the check before the tests asserts that the module imported is
# that build and is instrumented (until 2026-12-17 the build went to the copy's top level,
# and the copied uninstrumented extension was the one tested); gcc's libasan is preloaded into the (uninstrumented)
# interpreter, with libstdc++ (else ASan's __cxa_throw interceptor fails on the first C++
# exception of Pinocchio or Coal). Any report aborts the run; the refusal tests' child
# processes inherit the environment.
SANITIZE_DIR := build/sanitize
SANITIZE_CFLAGS := -std=c99 -O1 -g -fno-omit-frame-pointer -fPIC -shared -Wall -Werror \
	-fsanitize=address,undefined -fno-sanitize-recover=all
SANITIZE_ENV = PYTHONPATH=$(SANITIZE_DIR) ASAN_OPTIONS=detect_leaks=0 UBSAN_OPTIONS=print_stacktrace=1 \
	LD_PRELOAD="$$(gcc -print-file-name=libasan.so) $$(gcc -print-file-name=libstdc++.so)"

sanitize: $(VENV)
	@for lib in libasan.so libstdc++.so; do test -f "$$(gcc -print-file-name=$$lib)" || \
		{ echo "make sanitize: gcc's $$lib is missing (install gcc with its libasan)" >&2; exit 1; }; done
	rm -rf $(SANITIZE_DIR)
	mkdir -p $(SANITIZE_DIR)
	cp -R invqp $(SANITIZE_DIR)/invqp
	rm -f $(SANITIZE_DIR)/invqp/kernels/*.so
	find $(SANITIZE_DIR) -name __pycache__ -type d -prune -exec rm -rf {} +
	ln -s ../../robots ../../scenes $(SANITIZE_DIR)/
	gcc $(SANITIZE_CFLAGS) \
		-I"$$($(BIN)/python -c 'import sysconfig; print(sysconfig.get_paths()["include"])')" \
		invqp/kernels/_kernel.c -o $(SANITIZE_DIR)/invqp/kernels/_kernel$$($(BIN)/python -c \
		'import sysconfig; print(sysconfig.get_config_var("EXT_SUFFIX"))')
	$(SANITIZE_ENV) $(BIN)/python -P -c "import invqp.kernels as k; f = k.compiled.__file__; \
		print('make sanitize: testing', f); assert '/$(SANITIZE_DIR)/' in f, f; \
		assert b'__asan_report' in open(f, 'rb').read(), f + ' is not instrumented'"
	$(SANITIZE_ENV) $(BIN)/pytest -p no:cacheprovider tests/test_kernels.py tests/test_pair_features.py \
		tests/test_kernel_refusals.py tests/test_policy.py tests/test_momentum_kernel.py

clean:
	rm -rf $(VENV) results .mypy_cache .pytest_cache .ruff_cache
