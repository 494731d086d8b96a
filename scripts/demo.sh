#!/usr/bin/env bash
# The main job on a fresh machine: install dependencies, build ipress, run the whole experiment.
# Usage: scripts/demo.sh [OUT_DIR] [extra ipress pipeline options...]   (default OUT_DIR runs/quick)
#
# Runs `ipress pipeline --preset quick --out OUT_DIR` (about 26 min on 2 cores): collect 80 expert
# demonstrations -> pretrain-ast -> finetune-ast (the click detector and its feature cache) -> the
# generic AST's feature cache -> train-policy for the paper's four strategies -> evaluate each (40
# closed-loop rollouts) -> wasserstein-report. `--ablations` adds vision-only and oracle.
# The report is OUT_DIR/report/report.md (figure OUT_DIR/report/forces.svg); OUT_DIR/run.json has
# the per-stage wall times. Interrupted? Run the same command again: finished stages are skipped.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install-deps.sh
export OMP_WAIT_POLICY=${OMP_WAIT_POLICY:-PASSIVE}
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build build -j "$(nproc)" --target ipress_cli
out=${1:-runs/quick}
shift || true
exec build/bin/ipress pipeline --preset quick --out "$out" "$@"
