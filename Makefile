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
# warnings are errors in CI only (CI=true there): a newer compiler's new
# warning must not break a user's build
ifeq ($(CI),true)
WERROR := -Werror
CMAKE_WERROR := -Ccmake.define.SD_WERROR=ON
endif
CFLAGS_TEST := -std=c99 -Wall -Wextra $(WERROR) -pedantic -O1 -g -fsanitize=address,undefined -fno-omit-frame-pointer -Isrc
CTESTS := $(wildcard tests/c/test_*.c)

.PHONY: all venv install demo test ctest pytest bench clean sysdeps lint format

# Debian/Ubuntu packages: the core's build (make demo, make install), then
# what `make test` adds: the AVR toolchain and simavr for the firmware on the
# simulated board.
CORE_PKGS := build-essential cmake pkg-config python3-venv python3-dev
TEST_PKGS := gcc-avr avr-libc binutils-avr simavr libsimavr-dev libsimavr-examples arduino-core-avr \
	arduino-builder libelf-dev chromium chromium-driver nodejs clang lld wasi-libc
CORE_STAMP := build/.sysdeps-core-stamp
SYS_STAMP := build/.sysdeps-test-stamp

all: install

$(STAMP): pyproject.toml | $(CORE_STAMP)
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PIP) install -q --upgrade pip
	$(PIP) install -q "scikit-build-core>=0.10" "nanobind>=2.0" cmake ninja
	$(PIP) install -q --no-build-isolation $(CMAKE_WERROR) -e ".[test,bench]"
	touch $@ $(BUILD_STAMP)

venv: $(STAMP)

# Rebuild the extension whenever the C core or the binding changes.
$(BUILD_STAMP): $(STAMP) $(CORE)
	$(PIP) install -q --no-build-isolation --no-deps $(CMAKE_WERROR) -e .
	touch $@

install: $(BUILD_STAMP)
	@$(MAKE) -s view-wasm-if-clang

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

pytest: install view-wasm
	$(PY) -m pytest -q

# Installs the missing system packages (apt-get as root, or through sudo);
# where neither works, one line says what to install.
define install_pkgs
	@missing=""; for p in $(1); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then \
	  command -v apt-get >/dev/null || { echo "make: missing system packages:$$missing (no apt-get here: install them with your package manager)" >&2; exit 1; }; \
	  if [ "$$(id -u)" = 0 ]; then SUDO=""; elif command -v sudo >/dev/null; then SUDO=sudo; \
	  else echo "make: missing system packages:$$missing (install them as root: apt-get install$$missing)" >&2; exit 1; fi; \
	  echo "installing system packages:$$missing"; \
	  DEBIAN_FRONTEND=noninteractive $$SUDO apt-get update -q && \
	  DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -q --no-install-recommends $$missing; \
	fi
	@mkdir -p $(dir $@) && touch $@
endef

$(CORE_STAMP):
	$(call install_pkgs,$(CORE_PKGS))

$(SYS_STAMP): | $(CORE_STAMP)
	$(call install_pkgs,$(TEST_PKGS))

sysdeps: $(SYS_STAMP)

# Style: ruff for Python, clang-format for C/C++ (both installed into .venv)
CFORMAT_SRC := $(wildcard src/*.[ch] tests/c/*.[ch] examples/strapdown_imu/*.[ch] \
	examples/strapdown_imu/*.cpp sim/hil/*.[ch] python/bind/*.cpp python/bind/*.h)
lint-py: install
	$(VENV)/bin/ruff check python tests/python bench sim

lint: lint-py
	$(VENV)/bin/clang-format --dry-run -Werror $(CFORMAT_SRC)

format: install
	$(VENV)/bin/ruff check --fix python tests/python bench sim
	$(VENV)/bin/clang-format -i $(CFORMAT_SRC)

# every test: style (ruff, clang-format), C unit tests, pytest (the simulated board included)
test: sysdeps
	$(MAKE) lint ctest pytest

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
