#!/usr/bin/env bash
# The main job on a fresh machine: install dependencies, build ipress, run the quick pipeline
# (collect -> pretrain-ast -> finetune-ast -> train-policy x4 -> evaluate -> report).
# Usage: scripts/demo.sh [OUT_DIR]   (default runs/quick)
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install-deps.sh
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build build -j "$(nproc)" --target ipress_cli
exec build/bin/ipress pipeline --preset quick --out "${1:-runs/quick}"
