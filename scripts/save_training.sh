#!/usr/bin/env bash
# Copies the resumable state of training runs (runs/NAME: trainer_state.pt, policy, log, done flag)
# into models/training/NAME, which is committed, so the next session can resume them.
# Usage: scripts/save_training.sh NAME [NAME ...]   e.g. scripts/save_training.sh v1_imitate v1_ppo
set -euo pipefail
cd "$(dirname "$0")/.."
[ "$#" -ge 1 ] || { echo "usage: scripts/save_training.sh NAME [NAME ...]" >&2; exit 2; }
for name in "$@"; do
  if [ ! -f "runs/$name/trainer_state.pt" ]; then
    echo "save_training: runs/$name/trainer_state.pt not found: no resumable run named $name" >&2
    exit 1
  fi
  mkdir -p "models/training/$name"
  for file in trainer_state.pt policy.safetensors log.csv done; do
    [ -f "runs/$name/$file" ] && cp "runs/$name/$file" "models/training/$name/"
  done
  echo "saved runs/$name -> models/training/$name"
done
