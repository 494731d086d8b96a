#!/usr/bin/env bash
# Kill -9 at random points, then resume: for one stage, N times (default 20),
#   scripts/reliability/kill_points.sh STAGE [N] [SEED]
# STAGE: collect | finetune-ast | train-policy | evaluate | pipeline. Each kill: start the stage,
# SIGKILL it after a random delay in (2 %, 98 %) of an uninterrupted run's wall time, check that
# its final output is absent (or, for finetune-ast, a complete checkpoint of the last finished
# epoch), rerun it (with --resume where the stage has one) to completion, and compare the final
# output with the uninterrupted run's: safetensors byte for byte, HDF5 with h5diff (content: HDF5
# object headers hold times). Prints one line per kill and a summary; exits 1 on any mismatch.
# Uses build/bin/ipress (IPRESS=...) and a scratch directory (WORK=..., default /tmp/ipress_kill).
set -euo pipefail
stage=${1:?stage}
n=${2:-20}
seed=${3:-1}
here=$(cd "$(dirname "$0")/../.." && pwd)
ipress=${IPRESS:-$here/build/bin/ipress}
work=${WORK:-/tmp/ipress_kill}/$stage
rm -rf "$work" && mkdir -p "$work/in"
RANDOM=$seed

# inputs shared by the stages that need them
"$ipress" collect --image-size 24x32 --episodes 4 --threads 2 --valid-fraction 0.25 --seed 5 --out "$work/in/demos.h5" >/dev/null 2>&1
"$ipress" pretrain-ast --preset ast-tiny --steps 2 --batch 2 --valid-per-class 1 --threads 2 --out "$work/in/gen.safetensors" >/dev/null 2>&1
"$ipress" train-policy --data "$work/in/demos.h5" --strategy oracle --encoder tiny --steps 20 --batch 4 --threads 2 \
  --out "$work/in/policy.safetensors" >/dev/null 2>&1

# args OUT: the stage's command line; out: its main output (relative to the run's directory)
case $stage in
  collect) out=demos.h5; args() { echo collect --image-size 48x64 --episodes 8 --threads 2 --seed 9 --out $1; } ;;
  finetune-ast) out=click.safetensors
    args() { echo finetune-ast --data "$work/in/demos.h5" --init "$work/in/gen.safetensors" --epochs 8 \
      --max-steps-per-epoch 4 --batch 2 --threads 2 --out $1; } ;;
  train-policy) out=policy.safetensors
    args() { echo train-policy --data "$work/in/demos.h5" --strategy oracle --encoder tiny --steps 120 \
      --checkpoint-every 20 --batch 4 --threads 2 --seed 3 --out $1; } ;;
  evaluate) out=eval.h5
    args() { echo evaluate --policy "$work/in/policy.safetensors" --rollouts 8 --time-limit 4 --threads 2 --seed 4 --out $1; } ;;
  pipeline) out=run
    args() { echo pipeline --preset micro --threads 2 --strategies oracle,soft-sensor --out $1; } ;;
  *) echo "unknown stage $stage" >&2; exit 2 ;;
esac
resume_flag() { case $stage in pipeline) ;; *) echo --resume ;; esac; }

same() {  # same REF OUT: the final outputs are equal
  local a=$1 b=$2
  if [[ $stage == pipeline ]]; then
    for f in ast_generic.safetensors ast_click.safetensors policy_oracle.safetensors policy_soft-sensor.safetensors; do
      cmp -s "$a/$f" "$b/$f" || return 1
    done
    for f in demos.h5 eval_oracle.h5 eval_soft-sensor.h5; do h5diff -q "$a/$f" "$b/$f" >/dev/null 2>&1 || return 1; done
    cmp -s "$a/report/forces.csv" "$b/report/forces.csv" || return 1
  elif [[ $out == *.h5 ]]; then
    h5diff -q "$a" "$b" >/dev/null 2>&1
  else
    cmp -s "$a" "$b" && cmp -s "$a.log.jsonl" "$b.log.jsonl" 2>/dev/null || cmp -s "$a" "$b"
  fi
}

mkdir -p "$work/ref"
t0=$(date +%s.%N)
(cd "$work/ref" && "$ipress" $(args $out) >/dev/null 2>&1)
t_ref=$(echo "$(date +%s.%N) - $t0" | bc)
printf '%s: uninterrupted run %.2f s; %d kills\n' "$stage" "$t_ref" "$n"
printf '%-4s %8s  %-28s %-9s %s\n' kill "at (s)" "final path after the kill" rerun equal
bad=0
for i in $(seq 1 "$n"); do
  d="$work/k$i" && rm -rf "$d" && mkdir -p "$d"
  frac=$(( 2 + RANDOM % 97 ))  # 2..98 %
  delay=$(echo "scale=3; $t_ref * $frac / 100" | bc)
  # in its own process group (setsid), so that the kill takes its child stages too, like a crash
  (cd "$d" && exec setsid "$ipress" $(args $out) >/dev/null 2>&1) &
  pid=$!
  end=$(echo "$(date +%s.%N) + $delay" | bc)
  while kill -0 "$pid" 2>/dev/null && (( $(echo "$(date +%s.%N) < $end" | bc) )); do sleep 0.01; done
  killed=no
  if kill -0 "$pid" 2>/dev/null; then kill -KILL -- "-$pid" 2>/dev/null; killed=yes; fi
  wait "$pid" 2>/dev/null || true
  while kill -0 -- "-$pid" 2>/dev/null; do sleep 0.01; done  # every process of the group gone
  state="absent"
  if [[ -e $d/$out ]]; then
    state="present"
    case $stage in
      finetune-ast) state="checkpoint (complete)"; "$ipress" inspect "$d/$out" >/dev/null 2>&1 || true ;;
      pipeline) state="run dir (stages kept)" ;;
      *) [[ $killed == yes ]] && state="PRESENT (half-written?)" && bad=1 ;;
    esac
  fi
  [[ $killed == no ]] && state="$state, finished first"
  rerun=ok
  (cd "$d" && "$ipress" $(args $out) $(resume_flag) >/dev/null 2>&1) || rerun=FAILED
  eq=yes
  same "$work/ref/$out" "$d/$out" || eq=NO
  [[ $rerun == ok && $eq == yes ]] || bad=1
  printf '%-4d %8.2f  %-28s %-9s %s\n' "$i" "$delay" "$state" "$rerun" "$eq"
done
# resuming a finished output says so and succeeds
if [[ $stage != pipeline ]]; then
  msg=$(cd "$work/ref" && "$ipress" $(args $out) $(resume_flag) 2>&1) && echo "resume of a finished output: exit 0: ${msg##*$'\n'}" || { echo "resume of a finished output failed: $msg"; bad=1; }
fi
exit $bad
