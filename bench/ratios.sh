#!/usr/bin/env bash
# Every ratio row of issue #22's table as same-run ratios, ipress / PyTorch, in alternating rounds
# (ipress's benchmark, then the PyTorch peer, row by row). Dev-time only; bench/RESULTS.md
# "Performance against PyTorch".
#   bench/ratios.sh [ROUNDS]          (default 2; BUILD=build, ROWS="row ..." to pick rows)
# Needs the bench binaries (cmake --build build) and Debian's PyTorch with OpenBLAS
# (IPRESS_WITH_PYTHON=1 scripts/install-deps.sh installs python3-torch, libopenblas0-pthread).
# Both sides run with the peer's best settings here: OMP_WAIT_POLICY=PASSIVE,
# GLIBC_TUNABLES=glibc.malloc.hugetlb=1, and for PyTorch OPENBLAS_CORETYPE=SkylakeX.
# Rows ending in _medium run ipress at --matmul-precision medium (bfloat16 inputs of the matrix
# products, float32 sums) against the better of PyTorch's float32 and autocast-bfloat16 figures.
# Prints one line per row and round, then a summary: the ratio's range over the rounds.
set -euo pipefail
rounds=${1:-2}
here=$(cd "$(dirname "$0")" && pwd)
build=${BUILD:-$here/../build}
rows=${ROWS:-"ast_base_fwd_b1 ast_base_train_b4 resnet18_train_b8 fbank_3s dp_act_paper_k8_t1 dp_train_quick_b64
  ast_base_fwd_b1_medium ast_base_train_b4_medium resnet18_train_b8_medium dp_act_paper_k8_t1_medium
  dp_train_quick_b64_medium"}
export OMP_WAIT_POLICY=PASSIVE GLIBC_TUNABLES=glibc.malloc.hugetlb=1
py=/usr/bin/python3
"$py" -c 'import torch, torchaudio, torchvision' 2>/dev/null ||
  { echo "ratios.sh: PyTorch is missing (IPRESS_WITH_PYTHON=1 scripts/install-deps.sh)" >&2; exit 1; }
ls /usr/lib/x86_64-linux-gnu/openblas-pthread/libblas.so.3 > /dev/null 2>&1 ||
  { echo "ratios.sh: libopenblas0-pthread is missing: PyTorch would run the reference BLAS" >&2; exit 1; }
out=$(mktemp)
trap 'rm -f "$out"' EXIT

# row -> benchmark binary and filter (one benchmark each; its real time is the figure)
ipress_bench() {
  case $1 in
    ast_base_fwd_b1) echo "bm_ast ^BM_ast_base_forward_b1/2/" ;;
    ast_base_train_b4) echo "bm_ast ^BM_ast_base_train_step_b4/2/" ;;
    resnet18_train_b8) echo "bm_resnet ^BM_resnet_train_step/216/288/2" ;;
    fbank_3s) echo "bm_audio ^BM_fbank_3s$" ;;
    dp_act_paper_k8_t1) echo "bm_policy ^BM_act_paper/8/1/" ;;
    dp_train_quick_b64) echo "bm_diffusion ^BM_policy_train_step_b64/2/" ;;
    ast_base_fwd_b1_medium) echo "bm_ast ^BM_ast_base_forward_b1_medium/2/" ;;
    ast_base_train_b4_medium) echo "bm_ast ^BM_ast_base_train_step_b4_medium/2/" ;;
    resnet18_train_b8_medium) echo "bm_resnet ^BM_resnet_train_step_medium/216/288/2" ;;
    dp_act_paper_k8_t1_medium) echo "bm_policy ^BM_act_paper_medium/8/1/1/" ;;
    dp_train_quick_b64_medium) echo "bm_diffusion ^BM_policy_train_step_b64_medium/2/" ;;
    *) echo "ratios.sh: unknown row $1" >&2; exit 1 ;;
  esac
}

peer_rows() {  # the peer's rows for an ipress row: a _medium row (bfloat16 products) meets the
  # better of PyTorch in float32 and under torch.autocast(bfloat16)
  case $1 in
    dp_act_paper_k8_t1_medium) echo dp_act_paper_k8_t1 ;;  # torch 1.13 runs no bfloat16 twin of it
    dp_train_quick_b64_medium) echo dp_train_quick_b64 ;;  # (its group_norm fails under autocast)
    *_medium) echo "${1%_medium} ${1%_medium}_bf16" ;;
    *) echo "$1" ;;
  esac
}

peer_threads() {  # the thread counts the peer runs a row at (the better one counts)
  case $1 in
    fbank_3s) echo "1 2" ;;
    dp_act_paper_k8_t1) echo 1 ;;
    *) echo 2 ;;
  esac
}

ms_of_json() {  # the first benchmark's real time in ms from Google Benchmark's JSON on stdin
  "$py" -c '
import json, sys
b = [x for x in json.load(sys.stdin)["benchmarks"] if x.get("run_type", "iteration") == "iteration"][0]
scale = {"ns": 1e-6, "us": 1e-3, "ms": 1.0, "s": 1e3}[b["time_unit"]]
print("%.3f" % (b["real_time"] * scale))'
}

counter_of_json() {  # counter $1 of the first benchmark in Google Benchmark's JSON on stdin
  "$py" -c '
import json, sys
b = json.load(sys.stdin)["benchmarks"][0]
print("%.0f" % b[sys.argv[1]])' "$1"
}

gflops_of_json() { counter_of_json GFLOPS; }  # bm_peak's GFLOPS counter

for row in $rows; do ipress_bench "$row" > /dev/null; done  # an unknown row stops here, before any run

for r in $(seq 1 "$rounds"); do
  # the bound of every compute-bound row: the 2 cores' FMA peak (float32) and VDPBF16PS peak
  # (bfloat16 products, float32 sums), this round
  fma=$("$build/bench/bm_peak" --benchmark_filter='^BM_fma_peak/2/' --benchmark_format=json 2> /dev/null | gflops_of_json)
  bf16=$("$build/bench/bm_peak" --benchmark_filter='^BM_bf16_dot_peak/2/' --benchmark_format=json 2> /dev/null |
    gflops_of_json || echo "-")
  # and the batch-1 rows' memory ceiling: one thread reading far past the caches in 6 streams
  stream=$("$build/bench/bm_peak" --benchmark_filter='^BM_stream_read/6/' --benchmark_format=json 2> /dev/null |
    counter_of_json GBps || echo "-")
  echo "peak                       round $r  FMA float32 $fma GFLOP/s, bfloat16 dot $bf16 GFLOP/s (2 threads), memory read $stream GB/s (1 thread)" | tee -a "$out"
  for row in $rows; do
    read -r bin filter <<< "$(ipress_bench "$row")"
    ms=$("$build/bench/$bin" --benchmark_filter="$filter" --benchmark_format=json 2> /dev/null | ms_of_json)
    torch_ms=
    for peer in $(peer_rows "$row"); do
      for t in $(peer_threads "$peer"); do
        ms_t=$(RATIO_THREADS=$t OPENBLAS_CORETYPE=SkylakeX "$py" "$here/ratio_rows_pytorch.py" "$peer" |
          awk -v row="$peer" '$1 == "ROW" && $2 == row { print $3 }')
        torch_ms=$(awk -v a="$torch_ms" -v b="$ms_t" 'BEGIN { print (a == "" || b < a) ? b : a }')
      done
    done
    ratio=$(awk -v a="$ms" -v b="$torch_ms" 'BEGIN { printf "%.2f", a / b }')
    printf '%-26s round %d  ipress %10.3f ms  pytorch %10.3f ms  ratio %s\n' "$row" "$r" "$ms" "$torch_ms" "$ratio" | tee -a "$out"
  done
done
echo
echo "row                        ratio over $rounds round(s) (ipress / PyTorch, wall)"
for row in $rows; do
  awk -v row="$row" '$1 == row { v = $NF; if (n == 0 || v < lo) lo = v; if (n == 0 || v > hi) hi = v; n++ }
    END { printf "%-26s %.2f-%.2fx\n", row, lo, hi }' "$out"
done
