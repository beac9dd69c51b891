# gbec: `make demo` runs the main job on the bundled example, `make test` runs every test.
# Both set up what is missing first (Debian packages, the .venv virtual environment).
VENV  ?= .venv
BUILD ?= build
JOBS  ?= 2
PY    := $(VENV)/bin/python
export PATH := $(abspath $(VENV))/bin:$(PATH)

.PHONY: all setup build build-cpp install demo test test-cpp test-python test-sanitize bench docs test-wheel clean

all: build

setup: $(VENV)/.setup-stamp
$(VENV)/.setup-stamp: scripts/setup.sh requirements-dev.txt
	scripts/setup.sh $(VENV)
	touch $@

# One Release build directory serves the Python extension and the C++ tests and benchmarks:
# scikit-build-core configures and builds it (pip install), so the library is compiled once.
# `make demo`/`make docs` build the extension alone; the test targets switch the C++ tests and
# benchmarks on in the same directory (DEV=ON, a target-specific value their prerequisites see),
# which adds those targets without recompiling the library.
DEV ?= OFF
install: setup
	CMAKE_BUILD_PARALLEL_LEVEL=$(JOBS) $(PY) -m pip install --quiet --no-build-isolation --no-deps \
	  -Cbuild-dir=$(BUILD)/py -Ccmake.define.GBEC_BUILD_TESTS=$(DEV) \
	  -Ccmake.define.GBEC_BUILD_BENCHMARKS=$(DEV) .

build-cpp: DEV = ON
build-cpp: install

build: DEV = ON
build: install

demo: install
	$(VENV)/bin/gbec demo

test-cpp: DEV = ON
test-cpp: install
	ctest --test-dir $(BUILD)/py --output-on-failure -j$(JOBS)

test-python: install
	$(PY) -m pytest -q tests/python

test: DEV = ON
test: test-cpp test-python

# The C++ tests under AddressSanitizer + UndefinedBehaviorSanitizer (Debug, at -O1 to keep the
# Ceres-heavy tests quick; -g1: line tables only, enough for the sanitizers' file:line stack traces and
# much quicker to compile than full debug info), in their own build directory; any report fails the run.
SANITIZE_ENV := ASAN_OPTIONS=detect_leaks=1:abort_on_error=1:strict_string_checks=1 \
  UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
test-sanitize: setup
	cmake -S . -B $(BUILD)/sanitize -G Ninja -DCMAKE_BUILD_TYPE=Debug "-DCMAKE_CXX_FLAGS_DEBUG=-g1 -O1" \
	  -DGBEC_SANITIZE=ON -DGBEC_BUILD_TESTS=ON -DGBEC_BUILD_BENCHMARKS=OFF
	$(SANITIZE_ENV) cmake --build $(BUILD)/sanitize -j$(JOBS)
	$(SANITIZE_ENV) ctest --test-dir $(BUILD)/sanitize --output-on-failure -j$(JOBS)

bench: DEV = ON
bench: build
	for f in bench/bench_*.py; do echo "== $$f"; $(PY) $$f || exit 1; done

# The documentation site (docs/_build/html), warnings as errors; then the doctest builder runs every
# {doctest} example of the pages (the gbec-run command examples ran while the pages were read).
SPHINX := $(VENV)/bin/sphinx-build -W --keep-going -q -d docs/_build/doctrees
docs: install
	rm -rf docs/_build docs/_generated docs/reference/_api
	$(SPHINX) -E -b html docs docs/_build/html
	$(SPHINX) -b doctest docs docs/_build/doctest

# The wheel and sdist, installed into a fresh virtual environment outside the repository.
test-wheel: setup
	JOBS=$(JOBS) scripts/check_wheel.sh $(VENV)

clean:
	rm -rf $(BUILD) docs/_build docs/_generated docs/reference/_api
