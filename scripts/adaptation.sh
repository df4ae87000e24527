#!/usr/bin/env bash
# Reproduces docs/ADAPTATION.md's figures on the evaluation seeds. The positive control is
# calib_shift (the commanded xy turned 55 degrees) with the oracle estimator:
#   - calib_shift:          baseline (the shipped policy) and deploy (the deployment-time learner
#                           at its defaults, step credit) on seeds 0..399, one worker, so that the
#                           deploy learner sees the task's episodes in seed order;
#   - calib_shift-to-go:    deploy with --deploy-credit to-go on the same seeds;
#   - calib_shift-ttvla:    ttvla (the paper's per-episode learner at its settings), seeds 0..199;
#   - calib_shift-entropy:  the Tent-style baseline (--advantage entropy), seeds 0..199;
#   - calib_shift-learned:  deploy with the learned progress estimator, seeds 0..199;
#   - unseen:               the 15 unseen tasks, baseline, deploy and ttvla on seeds 0..99 each,
#                           oracle estimator, two workers (each runs whole tasks, so every task's
#                           deploy learner sees its 100 episodes in seed order); its tables by
#                           scripts/adaptation-table.py;
# each of calib_shift's last four paired with the first folder's baseline episodes, copied in (lockstep
# episodes are deterministic). Every run resumes, so the script can be stopped and started again;
# a resumed run that finds every episode on record writes its folder's report again.
# Usage: scripts/adaptation.sh [OUT]
set -euo pipefail
cd "$(dirname "$0")/.."
out="${1:-out/adaptation}"
bin=build/bin/ttvla
control=(--policy vla --suite calib_shift --seed 0 --estimator oracle --resume)
"$bin" eval "${control[@]}" --arms baseline,deploy --trials 400 --out "$out/calib_shift"
# The baseline records of seeds below $2 into DIR $1 (once), so that DIR's report pairs its arm with them.
with_baseline() {
  mkdir -p "$1"
  [ -s "$1/episodes.jsonl" ] && grep -q '"arm":"baseline"' "$1/episodes.jsonl" && return 0
  python3 - "$out/calib_shift/episodes.jsonl" "$1/episodes.jsonl" "$2" <<'PY'
import json, sys
records = [json.loads(line) for line in open(sys.argv[1])]
with open(sys.argv[2], "a") as f:
    for r in records:
        if r["arm"] == "baseline" and r["seed"] < int(sys.argv[3]):
            f.write(json.dumps(r) + "\n")
PY
}
with_baseline "$out/calib_shift-to-go" 400
"$bin" eval "${control[@]}" --arms baseline,deploy --deploy-credit to-go --trials 400 --out "$out/calib_shift-to-go"
with_baseline "$out/calib_shift-ttvla" 200
"$bin" eval "${control[@]}" --arms baseline,ttvla --trials 200 --out "$out/calib_shift-ttvla"
with_baseline "$out/calib_shift-entropy" 200
"$bin" eval "${control[@]}" --arms baseline,ttvla --advantage entropy --trials 200 --out "$out/calib_shift-entropy"
with_baseline "$out/calib_shift-learned" 200
"$bin" eval --policy vla --suite calib_shift --seed 0 --estimator learned --resume --arms baseline,deploy --trials 200 \
  --out "$out/calib_shift-learned"
"$bin" eval --policy vla --suite unseen --seed 0 --trials 100 --estimator oracle --resume --arms baseline,deploy,ttvla \
  --workers 2 --out "$out/unseen"
./scripts/adaptation-table.py "$out/unseen" > "$out/unseen/paired.md"
echo "results: $out/calib_shift*/results.md and $out/unseen/results.md (learning curves, second-half comparisons), kl.png;"
echo "         $out/unseen/paired.md (per task, group and pooled, against the baseline)"
