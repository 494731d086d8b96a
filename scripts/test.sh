#!/usr/bin/env bash
# The test command: installs dependencies, configures, builds and runs the whole ctest suite.
# Exits non-zero on any failure. Options via environment:
#   IPRESS_BUILD_DIR (default build), IPRESS_SANITIZE=ON (ASan+UBSan build, unit tests only),
#   IPRESS_JOBS (default nproc).
set -euo pipefail
cd "$(dirname "$0")/.."

scripts/install-deps.sh
# Spinning OpenMP waits stall 2-thread kernels on small VMs (bench/RESULTS.md); libgomp reads this at load.
export OMP_WAIT_POLICY=${OMP_WAIT_POLICY:-PASSIVE}
jobs=${IPRESS_JOBS:-$(nproc)}
build=${IPRESS_BUILD_DIR:-build}
sanitize=${IPRESS_SANITIZE:-OFF}
label_args=()
if [ "$sanitize" = "ON" ]; then
  build=${IPRESS_BUILD_DIR:-build-sanitize}
  label_args=(-L unit)
  export LSAN_OPTIONS=${LSAN_OPTIONS:-suppressions=$PWD/tests/lsan.supp}
fi

cmake -S . -B "$build" -DCMAKE_BUILD_TYPE=Release -DIPRESS_SANITIZE="$sanitize" \
      -DIPRESS_BUILD_TESTS=ON -DIPRESS_BUILD_BENCH=ON >/dev/null
cmake --build "$build" -j "$jobs"
cd "$build"
ctest --output-on-failure -j "$jobs" "${label_args[@]}"
