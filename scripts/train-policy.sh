#!/usr/bin/env bash
# Reproduces models/compact_vla.safetensors: scripted-expert demonstrations of the training
# setting with DART noise (two sets, 350 episodes each), then behaviour cloning, both cores.
# About 12 minutes of collection and 25 of training on a 2-core machine (measured). Usage:
#   scripts/train-policy.sh [WORK_DIR]      (default: out/train-policy; weights land in WORK_DIR)
set -euo pipefail
cd "$(dirname "$0")/.."
work="${1:-out/train-policy}"
mkdir -p "$work"
bin=build/bin/ttvla
"$bin" collect --suite training --episodes 350 --seed 1000000 --frame-size 128x96 --action-noise 0.003 --out "$work/demos-a" &
"$bin" collect --suite training --episodes 350 --seed 2000000 --frame-size 128x96 --action-noise 0.002 --out "$work/demos-b"
wait
"$bin" train policy --data "$work/demos-a" "$work/demos-b" --out "$work/compact_vla.safetensors" --epochs 4 --max-idle-steps -1 --seed 0
echo "weights: $work/compact_vla.safetensors (copy it and its .train.json, .log.csv, .loss.png to models/)"
