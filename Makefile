# Strapdown. `make demo` and `make test` work on a fresh machine: they create
# .venv, install the package (building the C core) and run.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
PIP := $(VENV)/bin/pip
STAMP := $(VENV)/.deps-stamp
BUILD_STAMP := $(VENV)/.build-stamp
# The editable install maps the Python modules it saw: a new or renamed module
# (a directory's mtime changes) needs a reinstall too.
CORE := $(wildcard src/*.c src/*.h) $(wildcard python/bind/*.cpp python/bind/*.h) CMakeLists.txt \
        python/strapdown $(wildcard python/strapdown/*/)
CC ?= gcc
CFLAGS_TEST := -std=c99 -Wall -Wextra -Werror -pedantic -O1 -g -fsanitize=address,undefined -fno-omit-frame-pointer -Isrc
CTESTS := $(wildcard tests/c/test_*.c)

.PHONY: all venv install demo test ctest pytest bench clean

all: install

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PIP) install -q --upgrade pip
	$(PIP) install -q "scikit-build-core>=0.10" "nanobind>=2.0" cmake ninja
	$(PIP) install -q --no-build-isolation -e ".[test,bench]"
	touch $@ $(BUILD_STAMP)

venv: $(STAMP)

# Rebuild the extension whenever the C core or the binding changes.
$(BUILD_STAMP): $(STAMP) $(CORE)
	$(PIP) install -q --no-build-isolation --no-deps -e .
	touch $@

install: $(BUILD_STAMP)

demo: install
	$(VENV)/bin/strapdown demo -o results

# C unit tests: every tests/c/test_*.c against the core, float and double,
# under AddressSanitizer and UBSan.
build/ctest/%-f32: tests/c/%.c $(wildcard src/*.c src/*.h tests/c/*.h)
	@mkdir -p build/ctest
	$(CC) $(CFLAGS_TEST) -o $@ $< src/*.c -lm
build/ctest/%-f64: tests/c/%.c $(wildcard src/*.c src/*.h tests/c/*.h)
	@mkdir -p build/ctest
	$(CC) $(CFLAGS_TEST) -DSD_DOUBLE -o $@ $< src/*.c -lm

CTEST_BINS := $(foreach t,$(CTESTS:tests/c/%.c=%),build/ctest/$(t)-f32 build/ctest/$(t)-f64)

ctest: $(CTEST_BINS)
	@fail=0; for b in $(CTEST_BINS); do echo "== $$b"; ./$$b || fail=1; done; exit $$fail

pytest: install
	$(PY) -m pytest -q

test: ctest pytest

# Peers measured in the same run; figures go to docs/benchmarks.md (never a timed test).
bench: install
	$(PY) bench/bench_filters.py
	$(PY) bench/bench_allan.py
	$(PY) bench/bench_broad.py
	$(MAKE) firmware-report
	$(PY) bench/bench_firmware.py

clean:
	rm -rf build results

# Feature fragments (firmware, ...) add their own targets.
-include mk/*.mk
