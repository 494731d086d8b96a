#!/usr/bin/env bash
# The main job on a fresh machine: install dependencies, build ipress, run the experiment.
# Usage: scripts/demo.sh [OUT_DIR]   (default runs/quick)
#
# When `ipress pipeline` is built this runs `ipress pipeline --preset quick --out OUT_DIR`
# (collect -> pretrain-ast -> finetune-ast -> train-policy x4 -> evaluate -> report). Until then
# it runs the stages that exist, on real simulated data: collect expert demonstrations, validate
# them, export one episode to look at and listen to, compute a spectrogram, replay the expert
# through the closed-loop evaluation, and write the Wasserstein report of that evaluation.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install-deps.sh
export OMP_WAIT_POLICY=${OMP_WAIT_POLICY:-PASSIVE}
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build build -j "$(nproc)" --target ipress_cli
ipress=build/bin/ipress
out=${1:-runs/quick}

if "$ipress" pipeline --help 2>&1 | grep -q "not built yet"; then
  echo "demo: 'ipress pipeline' is not built yet; running the stages that exist into $out"
  mkdir -p "$out"
  [ -f "$out/demos.h5" ] || "$ipress" collect --episodes 40 --out "$out/demos.h5" --seed 1
  "$ipress" inspect "$out/demos.h5"
  "$ipress" export --episode 0 "$out/demos.h5" --video "$out/demo_0.mp4" --wav "$out/demo_0.wav"
  "$ipress" spectrogram "$out/demo_0.wav" --png "$out/demo_0_spectrogram.png" --out "$out/demo_0_spectrogram.h5"
  [ -f "$out/eval_expert.h5" ] || "$ipress" evaluate --expert --rollouts 40 --seed 2 --out "$out/eval_expert.h5"
  rm -rf "$out/report"
  "$ipress" wasserstein-report --expert "$out/demos.h5" --eval "$out/eval_expert.h5" --out "$out/report"
  echo "demo: done; the report is $out/report/report.md (figure: $out/report/forces.svg)"
else
  exec "$ipress" pipeline --preset quick --out "$out"
fi
