#!/usr/bin/env bash
# Reproduces models/progress.safetensors, the learned progress estimator: 300 perturbed expert
# episodes of the training setting (yaw noise, pushes, gripper flips, 30% wander starts) and 300
# rollouts of the shipped policy (mostly failures; the expert only labels), both with the
# simulator's staged progress per frame; then `ttvla train progress`, 8 epochs. About 9 minutes
# of collection (the two sets at once) and 9 of training on a 2-core machine (measured). Usage:
#   scripts/train-progress.sh [WORK_DIR]    (default: out/train-progress; weights land in WORK_DIR)
set -euo pipefail
cd "$(dirname "$0")/.."
work="${1:-out/train-progress}"
mkdir -p "$work"
bin=build/bin/ttvla
"$bin" collect --suite training --episodes 300 --seed 5000000 --action-noise 0.003 --yaw-noise 0.05 \
  --gripper-flip 0.02 --push 0.04 --wander 0.3 --out "$work/expert" &
"$bin" collect --suite training --episodes 300 --seed 6000000 --policy vla --out "$work/vla"
wait
"$bin" train progress --data "$work/expert" "$work/vla" --out "$work/progress.safetensors" --epochs 8 --seed 0
echo "weights: $work/progress.safetensors (copy it and its .train.json, .log.csv, .loss.png to models/)"
