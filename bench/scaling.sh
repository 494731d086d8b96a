#!/usr/bin/env bash
# How cost grows with work (issue #22): wall time and peak memory (max RSS) of collect,
# finetune-ast and train-policy against the number of demonstrations, at fixed short step counts,
# and of evaluate against the number of rollouts. Dev-time only; bench/RESULTS.md "Scaling",
# figure bench/scaling.svg (bench/scaling_plot.py).
#   bench/scaling.sh RUN_DIR OUT.tsv      RUN_DIR: a finished quick pipeline run (its ast_generic,
#                                         ast_click and policy_soft-sensor are the models used)
# DEMOS="20 40 80 160" and ROLLOUTS="5 10 20 40" pick the points. Quick preset settings
# (72x96 frames, 2 threads for collect/finetune, 1 for train-policy and evaluate, as the
# pipeline runs them). Writes one TSV row per run: stage, n, wall s, max RSS MB.
set -euo pipefail
run=${1:?usage: bench/scaling.sh RUN_DIR OUT.tsv}
out=${2:?usage: bench/scaling.sh RUN_DIR OUT.tsv}
demos=${DEMOS:-"20 40 80 160"}
rollouts=${ROLLOUTS:-"5 10 20 40"}
ipress=${IPRESS:-$(cd "$(dirname "$0")/.." && pwd)/build/bin/ipress}
export OMP_WAIT_POLICY=PASSIVE
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
printf 'stage\tn\twall_s\tmax_rss_mb\n' > "$out"

measure() {  # stage n command...
  local stage=$1 n=$2
  shift 2
  /usr/bin/time -f '%e %M' -o "$tmp/time" "$@" > "$tmp/log" 2>&1 || { cat "$tmp/log"; exit 1; }
  read -r wall rss_kb < "$tmp/time"
  printf '%s\t%s\t%s\t%.1f\n' "$stage" "$n" "$wall" "$(echo "$rss_kb / 1024" | bc -l)" | tee -a "$out"
}

for n in $demos; do
  d="$tmp/demos$n.h5"
  measure collect "$n" "$ipress" collect --episodes "$n" --out "$d" --seed 5 --button tactile_12mm \
    --image-size 72x96 --threads 2 --valid-fraction 0.2
  # one epoch of 20 steps (fixed training work); the probe's and validation's passes over the
  # windows grow with the data
  measure finetune-ast "$n" "$ipress" finetune-ast --data "$d" --init "$run/ast_generic.safetensors" \
    --out "$tmp/click$n.safetensors" --preset quick --epochs 1 --max-steps-per-epoch 20 --batch 8 --threads 2 \
    --seed 1 --distractor-mix 0.3
  measure train-policy "$n" "$ipress" train-policy --data "$d" --strategy soft-sensor \
    --ast "$run/ast_click.safetensors" --out "$tmp/policy$n.safetensors" --preset quick --steps 50 --batch 32 \
    --lr 0.001 --warmup-steps 10 --threads 1 --seed 1 --val-every 0 --log-every 10 --checkpoint-every 0 \
    --encoder small --keypoint-temperature 0.1 --low-dim-embed 32
  rm -f "$d" "$tmp"/click"$n"* "$tmp"/policy"$n"*
done
for n in $rollouts; do
  measure evaluate "$n" "$ipress" evaluate --policy "$run/policy_soft-sensor.safetensors" \
    --ast "$run/ast_click.safetensors" --name soft-sensor --rollouts "$n" --audio-latency-ms 50 --time-limit 15 \
    --out "$tmp/eval$n.h5" --seed 3 --threads 1 --button tactile_12mm --image-size 240x320
  rm -f "$tmp/eval$n.h5"
done
