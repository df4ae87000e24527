#!/usr/bin/env bash
# Reproduces docs/RESULTS.md's Table 1 and ablations: the 15 unseen tasks, 40 paired trials each
# (seeds 0..39), baseline vs TT-VLA with the learned and with the oracle progress estimator; then
# on Robot Pose, Table and Object the update interval K in {1, 4, 16} and GAE at K = 8 (K = 8 with
# the progress-difference advantage is the learned run's TT-VLA arm), and the TTRL baseline
# there (majority-vote pseudo-labels, K = 1). Every run resumes, so the
# script can be stopped and started again; the baseline arm runs once and is copied (same seeds,
# same episodes: lockstep episodes are deterministic). Usage: scripts/table1.sh [OUT] [WORKERS]
set -euo pipefail
cd "$(dirname "$0")/.."
out="${1:-out/table1}"
workers="${2:-2}"
bin=build/bin/ttvla
eval_vla() { "$bin" eval --policy vla --trials 40 --seed 0 --workers "$workers" --resume "$@"; }
# Copies the baseline records of TASKS (a jq-free filter) into DIR/episodes.jsonl if DIR has none.
seed_baseline() {
  local dir="$1" tasks="$2"
  mkdir -p "$dir"
  [ -s "$dir/episodes.jsonl" ] && return 0
  python3 - "$out/learned/episodes.jsonl" "$dir/episodes.jsonl" "$tasks" <<'PY'
import json, sys
src, dst, tasks = sys.argv[1], sys.argv[2], sys.argv[3].split(",")
with open(src) as f, open(dst, "w") as g:
    for line in f:
        r = json.loads(line)
        if r["arm"] == "baseline" and (tasks == ["unseen"] or r["task"] in tasks):
            g.write(line)
PY
}
eval_vla --arms baseline,ttvla --estimator learned --suite unseen --out "$out/learned"
seed_baseline "$out/oracle" unseen
eval_vla --arms baseline,ttvla --estimator oracle --suite unseen --out "$out/oracle"
for task in robot_pose table object; do
  for k in 1 4 16; do
    seed_baseline "$out/ablations/$task-k$k" "$task"
    eval_vla --arms baseline,ttvla --estimator learned --suite "$task" --update-interval "$k" --out "$out/ablations/$task-k$k"
  done
  seed_baseline "$out/ablations/$task-gae" "$task"
  eval_vla --arms baseline,ttvla --estimator learned --suite "$task" --advantage gae --out "$out/ablations/$task-gae"
done
# The TTRL baseline on the same tasks: majority-vote pseudo-labels instead of progress, one
# update per step.
for task in robot_pose table object; do
  seed_baseline "$out/ablations/$task-ttrl" "$task"
  eval_vla --arms baseline,ttvla --estimator learned --suite "$task" --advantage ttrl --update-interval 1 \
    --out "$out/ablations/$task-ttrl"
done
echo "results: $out/{learned,oracle}/results.md, $out/ablations/*/results.md"
