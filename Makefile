# DeMiAn — top-level entry points. `make run` and `make test` work on a fresh Debian 12 machine:
# they bootstrap (install packages + pinned DuckDB), configure and build as needed.
.PHONY: all bootstrap build build-bin build-asan run test test-fast test-tsan bench fuzz experiment clean

JOBS ?= $(shell nproc)
BUILD ?= build
ASAN_BUILD ?= build-asan
SAMPLE ?= out/sample
STORE ?= out/sample.duckdb

# ccache, when installed, speeds up rebuilds (and builds of several checkouts of the tree).
CCACHE := $(shell command -v ccache 2>/dev/null)
CMAKE_LAUNCHER := $(if $(CCACHE),-DCMAKE_C_COMPILER_LAUNCHER=$(CCACHE) -DCMAKE_CXX_COMPILER_LAUNCHER=$(CCACHE))

all: build

.bootstrap-stamp: scripts/bootstrap scripts/debian-packages.txt third_party/duckdb.lock
	bash scripts/bootstrap
	touch $@

bootstrap: .bootstrap-stamp

$(BUILD)/build.ninja: .bootstrap-stamp CMakeLists.txt
	cmake -S . -B $(BUILD) -G Ninja $(CMAKE_LAUNCHER) -DCMAKE_BUILD_TYPE=RelWithDebInfo

build: $(BUILD)/build.ninja
	cmake --build $(BUILD) -j $(JOBS)

# The demian binary alone (no tests, tools or benchmarks): what `make run` needs.
build-bin: $(BUILD)/build.ninja
	cmake --build $(BUILD) -j $(JOBS) --target demian

$(ASAN_BUILD)/build.ninja: .bootstrap-stamp CMakeLists.txt
	cmake -S . -B $(ASAN_BUILD) -G Ninja $(CMAKE_LAUNCHER) -DCMAKE_BUILD_TYPE=Debug -DDEMIAN_SANITIZE=ON -DDEMIAN_BUILD_BENCH=OFF

build-asan: $(ASAN_BUILD)/build.ninja
	cmake --build $(ASAN_BUILD) -j $(JOBS)

# The main job on the embedded default: a generated sample dataset, the kinematic backend.
# Builds only the binary it runs.
run: build-bin
	bash scripts/run-sample $(BUILD)/demian $(SAMPLE) $(STORE)

# Every test, built with AddressSanitizer + UndefinedBehaviorSanitizer.
test: build-asan
	bash scripts/run-tests $(ASAN_BUILD)

# The same tests on the plain build (faster while developing).
test-fast: build
	bash scripts/run-tests $(BUILD)

# The concurrent code (the serve proxy, its instructor sources, the robot client) under
# ThreadSanitizer. Not part of `make test`: a second full build.
TSAN_BUILD ?= build-tsan
test-tsan: .bootstrap-stamp
	cmake -S . -B $(TSAN_BUILD) -G Ninja $(CMAKE_LAUNCHER) -DCMAKE_BUILD_TYPE=RelWithDebInfo -DDEMIAN_TSAN=ON -DDEMIAN_BUILD_BENCH=OFF
	cmake --build $(TSAN_BUILD) -j $(JOBS) --target demian_serve_test
	TSAN_OPTIONS=halt_on_error=1 $(TSAN_BUILD)/demian_serve_test

# The paper's experiment in miniature (docs/experiment.md): sample -> annotate -> mix -> train ->
# eval under every condition -> rewards -> report. EXPERIMENT_FLAGS=--quick for a small run.
EXPERIMENT_FLAGS ?=
experiment: $(BUILD)/build.ninja
	cmake --build $(BUILD) -j $(JOBS) --target demian demian-learn
	bash scripts/experiment --build $(BUILD) $(EXPERIMENT_FLAGS)

bench: build
	bash bench/run-all $(BUILD)

fuzz: .bootstrap-stamp
	bash scripts/fuzz

clean:
	rm -rf $(BUILD) $(ASAN_BUILD) $(TSAN_BUILD) build-fuzz out
