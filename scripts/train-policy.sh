#!/usr/bin/env bash
# Reproduces models/compact_vla.safetensors: scripted-expert demonstrations of the training
# setting (1,500 episodes in four sets, two at a time on the two cores), then behaviour cloning
# with the localisation loss. Sets a and b perturb the expert with small DART noise; sets c and d
# add yaw noise, pushes (one offset for 2-4 steps) and spurious gripper flips, so that the data
# shows recoveries from the centimetre drifts a policy makes. The expert's approach closes 30%
# of the remaining xy error per step (--approach-gain 0.3), so every demonstration holds many
# frames of fine alignment, labelled in proportion to the error. About 25 minutes of collection and
# 42 of training on a 2-core machine (measured). Usage:
#   scripts/train-policy.sh [WORK_DIR]      (default: out/train-policy; weights land in WORK_DIR)
set -euo pipefail
cd "$(dirname "$0")/.."
work="${1:-out/train-policy}"
mkdir -p "$work"
bin=build/bin/ttvla
collect() { "$bin" collect --suite training --frame-size 128x96 --approach-gain 0.3 "$@"; }
collect --episodes 350 --seed 1000000 --action-noise 0.003 --out "$work/demos-a" &
collect --episodes 350 --seed 2000000 --action-noise 0.002 --out "$work/demos-b"
wait
perturbed="--action-noise 0.003 --yaw-noise 0.05 --gripper-flip 0.02 --push 0.04"
collect --episodes 400 --seed 3000000 $perturbed --out "$work/demos-c" &
collect --episodes 400 --seed 4000000 $perturbed --out "$work/demos-d"
wait
"$bin" train policy --data "$work/demos-a" "$work/demos-b" "$work/demos-c" "$work/demos-d" \
  --out "$work/compact_vla.safetensors" --epochs 10 --max-idle-steps 8 --aux-weight 1.0 --seed 0
echo "weights: $work/compact_vla.safetensors (copy it and its .train.json, .log.csv, .loss.png to models/)"
