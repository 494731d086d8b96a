#!/usr/bin/env bash
# The test command: installs dependencies, configures, builds and runs the whole ctest suite.
# Exits non-zero on any failure. Options via environment:
#   IPRESS_BUILD_DIR (default build), IPRESS_SANITIZE=ON (ASan+UBSan build, unit tests only),
#   IPRESS_JOBS (default nproc), IPRESS_FUZZ=ON (after the suite, also builds the libFuzzer targets
#   with clang-14 in build-fuzz and runs each for IPRESS_FUZZ_SECONDS, default 20; tests/fuzz/README.md),
#   IPRESS_TSAN=ON (instead of the suite: a ThreadSanitizer build with clang-14 and libomp in
#   build-tsan, and the threaded tests under it with OpenMP's Archer tool; tests/tsan/README.md).
set -euo pipefail
cd "$(dirname "$0")/.."

fuzz=${IPRESS_FUZZ:-OFF}
tsan=${IPRESS_TSAN:-OFF}
IPRESS_WITH_FUZZ=$([ "$fuzz" = "ON" ] || [ "$tsan" = "ON" ] && echo 1 || echo 0) scripts/install-deps.sh
# Spinning OpenMP waits stall 2-thread kernels on small VMs (bench/RESULTS.md); libgomp reads this at load.
export OMP_WAIT_POLICY=${OMP_WAIT_POLICY:-PASSIVE}
# The MPI tests (tests/integration/mpi_test.cpp) start mpirun, which OpenMPI refuses as root unless told.
if [ "$(id -u)" -eq 0 ]; then
  export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
fi
jobs=${IPRESS_JOBS:-$(nproc)}
build=${IPRESS_BUILD_DIR:-build}
sanitize=${IPRESS_SANITIZE:-OFF}
label_args=()
if [ "$sanitize" = "ON" ]; then
  # The unit, golden and integration suites (the tools the integration tests run are the
  # sanitized build's); the consumer test builds against the installed package, which would need
  # the sanitizer runtime too.
  build=${IPRESS_BUILD_DIR:-build-sanitize}
  label_args=(-E consumer_find_package)
  export LSAN_OPTIONS=${LSAN_OPTIONS:-suppressions=$PWD/tests/lsan.supp}
  # A sanitizer report exits 86, so a test expecting a tool's clean failure (exit 1) cannot pass
  # on a crash.
  export ASAN_OPTIONS=${ASAN_OPTIONS:-exitcode=86:detect_leaks=1}
  export UBSAN_OPTIONS=${UBSAN_OPTIONS:-exitcode=86:print_stacktrace=1}
fi

if [ "$tsan" = "ON" ]; then
  exec tests/tsan/run.sh "${IPRESS_BUILD_DIR:-build-tsan}" "$jobs"
fi

cmake -S . -B "$build" -DCMAKE_BUILD_TYPE=Release -DIPRESS_SANITIZE="$sanitize" \
      -DIPRESS_BUILD_TESTS=ON -DIPRESS_BUILD_BENCH=ON >/dev/null
cmake --build "$build" -j "$jobs"
(cd "$build" && ctest --output-on-failure -j "$jobs" "${label_args[@]}")

if [ "$fuzz" = "ON" ]; then
  fuzz_build=${IPRESS_FUZZ_BUILD_DIR:-build-fuzz}
  cmake -S . -B "$fuzz_build" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_C_COMPILER=clang-14 \
        -DCMAKE_CXX_COMPILER=clang++-14 -DIPRESS_FUZZ=ON -DBUILD_SHARED_LIBS=OFF -DIPRESS_BUILD_TESTS=OFF \
        -DIPRESS_BUILD_BENCH=OFF -DIPRESS_BUILD_APPS=OFF -DIPRESS_FUZZ_SECONDS="${IPRESS_FUZZ_SECONDS:-20}" >/dev/null
  cmake --build "$fuzz_build" -j "$jobs"
  (cd "$fuzz_build" && ctest --output-on-failure -L fuzz)
fi
