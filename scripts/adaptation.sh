#!/usr/bin/env bash
# Reproduces docs/ADAPTATION.md's figures on the evaluation seeds. The positive control is
# calib_shift (the commanded xy turned 55 degrees) with the oracle estimator:
#   - baseline (the shipped policy) and deploy (the deployment-time learner at its defaults) on
#     seeds 0..399, one worker, so that the deploy learner sees the task's episodes in seed order;
#   - ttvla (the paper's per-episode learner at its settings) and the Tent-style baseline
#     (--advantage entropy) on seeds 0..199, each paired with the same baseline episodes (copied
#     in: lockstep episodes are deterministic).
# Every run resumes, so the script can be stopped and started again. The three runs are
# independent but for the copied baseline: `ttvla eval` writes each folder's report again when a
# resumed run finds every episode on record. Usage: scripts/adaptation.sh [OUT]
set -euo pipefail
cd "$(dirname "$0")/.."
out="${1:-out/adaptation}"
bin=build/bin/ttvla
control=(--policy vla --suite calib_shift --seed 0 --estimator oracle --resume)
"$bin" eval "${control[@]}" --arms baseline,deploy --trials 400 --out "$out/calib_shift"
# The baseline records of seeds 0..199 into DIR (once), so that DIR's report pairs its arm with them.
with_baseline() {
  mkdir -p "$1"
  [ -s "$1/episodes.jsonl" ] && grep -q '"arm":"baseline"' "$1/episodes.jsonl" && return 0
  python3 - "$out/calib_shift/episodes.jsonl" "$1/episodes.jsonl" <<'PY'
import json, sys
kept = [l for l in open(sys.argv[1]) if json.loads(l)["arm"] == "baseline" and json.loads(l)["seed"] < 200]
with open(sys.argv[2], "a") as f:
    f.writelines(kept)
PY
}
with_baseline "$out/calib_shift-ttvla"
"$bin" eval "${control[@]}" --arms baseline,ttvla --trials 200 --out "$out/calib_shift-ttvla"
with_baseline "$out/calib_shift-entropy"
"$bin" eval "${control[@]}" --arms baseline,ttvla --advantage entropy --trials 200 --out "$out/calib_shift-entropy"
echo "results: $out/calib_shift*/results.md (learning curves, second-half comparisons), kl.png"
