#!/usr/bin/env bash
# Two-stage PPO curriculum for a co-navigation policy on circle crossing:
#   stage 0: no humans (learn to walk off with the patient), STAGE0_STEPS steps;
#   stage 1: HUMANS humans, initialised from stage 0, STEPS steps.
# Each stage resumes from its own checkpoint, so re-running this continues where it stopped. The
# checkpoints live in runs/ (not committed); a session ends by copying them into models/training/
# (committed, see scripts/save_training.sh), and a fresh checkout starts from those.
# Usage: scripts/train_curriculum.sh MODEL [HUMANS] [STEPS]   e.g. scripts/train_curriculum.sh v1 5 4000000
set -euo pipefail
cd "$(dirname "$0")/.."
MODEL=${1:?model: v1, v2 or dsrnn}
HUMANS=${2:-5}
STEPS=${3:-4000000}
STAGE0_STEPS=${STAGE0_STEPS:-150000}
export OMP_NUM_THREADS=1
train=(.venv/bin/conav train --model "$MODEL" --scenario circle_crossing --num-envs 32 --epochs 4 --no-progress)
stage0=runs/${MODEL}_stage0
stage1=runs/${MODEL}_stage${HUMANS}
resume() { [ -f "$1/trainer_state.pt" ] && echo --resume || true; }
for stage in "$stage0" "$stage1"; do
  saved=models/training/$(basename "$stage")
  if [ ! -d "$stage" ] && [ -d "$saved" ]; then mkdir -p runs && cp -r "$saved" "$stage"; fi
done
if [ ! -f "$stage0/done" ]; then
  "${train[@]}" --humans 0 --steps "$STAGE0_STEPS" --out "$stage0" $(resume "$stage0")
  touch "$stage0/done"
fi
"${train[@]}" --humans "$HUMANS" --steps "$STEPS" --out "$stage1" --init "$stage0/policy.safetensors" $(resume "$stage1")
