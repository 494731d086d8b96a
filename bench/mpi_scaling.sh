#!/usr/bin/env bash
# 2 MPI ranks x 1 thread against 1 process x 2 threads (and x 1 thread) on the quick preset's
# train-policy, finetune-ast and pretrain-ast, in alternating rounds (issue #21; bench/RESULTS.md
# "MPI"). Usage: bench/mpi_scaling.sh RUN_DIR [ROUNDS]
#   RUN_DIR: a finished `ipress pipeline --preset quick` run (its demos.h5, ast_generic and ast_click).
# Prints one line per measurement: workload, configuration, round, rate, and for MPI rank 0's
# allreduce figures.
set -euo pipefail
run=${1:?usage: bench/mpi_scaling.sh RUN_DIR [ROUNDS]}
rounds=${2:-2}
ipress=${IPRESS:-$(dirname "$0")/../build/bin/ipress}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
if [ "$(id -u)" -eq 0 ]; then export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1; fi
mpi="mpirun -np 2 --bind-to core"

train="train-policy --data $run/demos.h5 --strategy soft-sensor --ast $run/ast_click.safetensors --preset quick
  --steps 1500 --stop-after ${POLICY_STEPS:-100} --batch 32 --lr 0.001 --warmup-steps 100 --seed 1 --val-every 0
  --log-every 10 --checkpoint-every 0 --encoder small --keypoint-temperature 0.1 --low-dim-embed 32"
finetune="finetune-ast --data $run/demos.h5 --init $run/ast_generic.safetensors --preset quick --epochs 16
  --stop-after-epochs 1 --batch 8 --seed 1 --max-steps-per-epoch ${FT_STEPS:-60} --distractor-mix 0.3 --no-probe"
pretrain="pretrain-ast --preset ast-tiny --tstride 6 --steps ${PT_STEPS:-40} --batch 8 --lr 3e-04 --mix 0.5
  --valid-per-class 6 --seed 1"

measure() {  # name config command...
  local name=$1 config=$2
  shift 2
  local t0 t1 log="$tmp/log"
  t0=$(date +%s.%N)
  "$@" > "$log" 2>&1 || { cat "$log"; exit 1; }
  t1=$(date +%s.%N)
  local rate reduce
  case $name in
    train-policy) rate=$(grep -o '[0-9.]*/min' "$log" | tail -1) ;;
    finetune-ast) rate=$(grep -o 'windows in [0-9.]* s, [0-9.]*/min' "$log" | head -1) ;;
    pretrain-ast) rate="-" ;;  # its rate is the wall time (below)
  esac
  reduce=$(grep -o 'gradients summed.*' "$log" || true)
  echo "$name | $config | round $r | $rate | wall $(echo "$t1 - $t0" | bc) s | $reduce"
}

for r in $(seq 1 "$rounds"); do
  for w in train finetune pretrain; do
    cmd=${!w}
    name=${cmd%% *}
    out() { echo "--out $tmp/o$1.safetensors"; [ "$name" = train-policy ] || echo "--report $tmp/o$1.json"; }
    measure "$name" "1 process x 2 threads" $ipress $cmd --threads 2 $(out 1)
    measure "$name" "2 ranks x 1 thread" $mpi $ipress $cmd --threads 1 $(out 2)
    measure "$name" "1 process x 1 thread" $ipress $cmd --threads 1 $(out 3)
    rm -f "$tmp"/o*
  done
done
