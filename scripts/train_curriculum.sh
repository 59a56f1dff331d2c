#!/usr/bin/env bash
# Two-stage training of a co-navigation policy on $SCENARIO (default circle crossing, HUMANS_MIN-HUMANS
# humans, default 5-17, that react to the robot):
#   stage 1: imitation (DAgger) of the privileged `guide` teacher, IMITATION_STEPS steps;
#   stage 2: PPO from those weights, STEPS steps, every checkpoint kept for evaluation-based selection;
#            models that observe the patient see its gait velocity with the EKF's in-loop error
#            (0.2 m/s, docs/diagram.md) rather than the offline 0.05 m/s.
# Each stage resumes from its own checkpoint, so re-running this continues where it stopped. The
# checkpoints live in runs/ (not committed); a session ends by copying them into models/training/
# (committed, see scripts/save_training.sh), and a fresh checkout starts from those.
# Usage: scripts/train_curriculum.sh MODEL [STEPS]   e.g. scripts/train_curriculum.sh v1 2000000
# For v1 this is the recipe of `v1_ppo`, the V1 of sessions 3-14; the shipped `v1` is one
# contact-weighted imitation stage (its command is in models/policies/v1.md).
set -euo pipefail
cd "$(dirname "$0")/.."
MODEL=${1:?model: v1, v2 or dsrnn}
STEPS=${2:-2000000}
observation=()
if [ "$MODEL" = v2 ]; then
  # V2 learns the ward's furniture (Table 2's scene) from the map's waypoint and its offset
  # (docs/policy.md, session 5); its imitation stage was 600k steps.
  : "${SCENARIO:=ward_crossing}" "${HUMANS:=10}" "${HUMANS_MIN:=2}" "${IMITATION_STEPS:=600000}"
  observation=(--goal-input waypoint --goal-offset yes)
fi
IMITATION_STEPS=${IMITATION_STEPS:-1500000}
export OMP_NUM_THREADS=1
SCENARIO=${SCENARIO:-circle_crossing}
HUMANS=${HUMANS:-17}
HUMANS_MIN=${HUMANS_MIN:-5}
train=(.venv/bin/conav train --model "$MODEL" --scenario "$SCENARIO" --humans "$HUMANS" --humans-min "$HUMANS_MIN"
       --crowd-reacts yes --num-envs 32 --epochs 4 --no-progress "${observation[@]}")
imitate=runs/${MODEL}_imitate
ppo=runs/${MODEL}_ppo
resume() { [ -f "$1/trainer_state.pt" ] && echo --resume || true; }
noise=(); [ "$MODEL" != dsrnn ] && noise=(--patient-velocity-noise 0.2)
for stage in "$imitate" "$ppo"; do
  saved=models/training/$(basename "$stage")
  if [ ! -d "$stage" ] && [ -d "$saved" ]; then mkdir -p runs && cp -r "$saved" "$stage"; fi
done
if [ ! -f "$imitate/done" ]; then
  "${train[@]}" --imitate guide --steps "$IMITATION_STEPS" --out "$imitate" $(resume "$imitate")
  touch "$imitate/done"
fi
"${train[@]}" --steps "$STEPS" --learning-rate 1e-4 --keep-checkpoints "${noise[@]}" --out "$ppo" \
  --init "$imitate/policy.safetensors" $(resume "$ppo")
