#!/usr/bin/env bash
# Reproduces docs/ADAPTATION.md's figures. The positive control: calib_shift (the commanded xy
# turned 55 degrees), 200 paired episodes per arm on the evaluation seeds 0..199, the oracle
# estimator, the three arms baseline (the shipped policy), ttvla (the paper's per-episode learner
# at its settings) and deploy (the deployment-time learner at its defaults), one worker so that
# the deploy learner sees the task's episodes in seed order. Then, with UNSEEN_TRIALS > 0, the
# 15 unseen tasks with the learned estimator (the figures of section 4 need 100). Every run
# resumes. Usage: scripts/adaptation.sh [OUT] (environment: UNSEEN_TRIALS, default 0).
set -euo pipefail
cd "$(dirname "$0")/.."
out="${1:-out/adaptation}"
bin=build/bin/ttvla
"$bin" eval --policy vla --arms baseline,ttvla,deploy --suite calib_shift --trials 200 --seed 0 \
  --estimator oracle --resume --out "$out/calib_shift"
if [ "${UNSEEN_TRIALS:-0}" -gt 0 ]; then
  "$bin" eval --policy vla --arms baseline,ttvla,deploy --suite unseen --trials "$UNSEEN_TRIALS" --seed 0 \
    --estimator learned --resume --out "$out/unseen"
fi
echo "results: $out/*/results.md (learning curves, second-half comparisons), $out/*/kl.png"
