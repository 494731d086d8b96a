#!/usr/bin/env bash
# ThreadSanitizer over ipress's threaded code (issue #20; tests/tsan/README.md): builds the library
# and the threaded tests with clang-14 and -fsanitize=thread in BUILD_DIR, then runs them with
# libomp's Archer tool, which makes OpenMP's barriers, tasks and reductions visible to TSan.
# Usage: tests/tsan/run.sh [BUILD_DIR (build-tsan)] [JOBS]
set -euo pipefail
cd "$(dirname "$0")/../.."
build=${1:-build-tsan}
jobs=${2:-$(nproc)}
# The suites with threads: every kernel's thread-count determinism test and its parallel loops,
# the worker pool, the optimiser's threaded update, ResNet-18's conv stack, the simulated cell,
# collect and evaluate with several workers (MuJoCo and OSMesa per worker thread), and the
# pipeline runner's child slots (std::thread per child process).
tests=(kernels_gemm_test kernels_gemm_avx512_test kernels_gemm_bf16_test kernels_conv_test kernels_attention_test
       kernels_norm_test kernels_pool_test kernels_softmax_test core_ops_conv_test core_ops_linalg_test
       core_ops_elementwise_test core_ops_softmax_test core_ops_norm_test base_threads_test base_worker_pool_test
       optim_adam_threads_test nn_resnet_test sim_cell_test runs_collect_test eval_rollouts_test
       pipeline_runner_test)
existing=()
for t in "${tests[@]}"; do
  [ -f "tests/unit/$t.cpp" ] && existing+=("$t")
done
cmake -S . -B "$build" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_C_COMPILER=clang-14 -DCMAKE_CXX_COMPILER=clang++-14 \
      -DIPRESS_TSAN=ON -DIPRESS_BUILD_TESTS=ON -DIPRESS_BUILD_BENCH=OFF -DIPRESS_BUILD_APPS=ON >/dev/null
cmake --build "$build" -j "$jobs" --target "${existing[@]}"
archer=$(ls /usr/lib/llvm-14/lib/libarcher.so)
export OMP_TOOL_LIBRARIES="$archer"
# ignore_noninstrumented_modules: accesses from uninstrumented libraries (libhdf5, MuJoCo, OSMesa,
# OpenCV) are not reported; their own locking is invisible to TSan, so reporting them would be
# noise. halt_on_error: the first race fails the run.
export TSAN_OPTIONS="ignore_noninstrumented_modules=1 halt_on_error=1 second_deadlock_stack=1 suppressions=$PWD/tests/tsan/tsan.supp ${TSAN_OPTIONS:-}"
export OMP_WAIT_POLICY=PASSIVE
status=0
for t in "${existing[@]}"; do
  start=$(date +%s)
  if "$build/tests/$t" --gtest_brief=1 > "$build/tsan_$t.log" 2>&1; then
    echo "tsan: $t clean ($(( $(date +%s) - start )) s)"
  else
    echo "tsan: $t FAILED ($(( $(date +%s) - start )) s; $build/tsan_$t.log):"
    grep -m1 -A25 "WARNING: ThreadSanitizer\|FAILED" "$build/tsan_$t.log" || tail -20 "$build/tsan_$t.log"
    status=1
  fi
done
exit $status
