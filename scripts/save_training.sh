#!/usr/bin/env bash
# Copies the resumable state of training runs (runs/NAME: trainer_state.pt, policy, log, done flag)
# into models/training/NAME, which is committed, so the next session can resume them.
# Usage: scripts/save_training.sh NAME [NAME ...]   e.g. scripts/save_training.sh v1_imitate v1_ppo
set -euo pipefail
cd "$(dirname "$0")/.."
for name in "$@"; do
  mkdir -p "models/training/$name"
  for file in trainer_state.pt policy.safetensors log.csv done; do
    [ -f "runs/$name/$file" ] && cp "runs/$name/$file" "models/training/$name/"
  done
  echo "saved runs/$name -> models/training/$name"
done
