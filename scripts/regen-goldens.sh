#!/usr/bin/env bash
# Regenerates the golden recordings of the replay tests (tests/data/golden/) when the loop's
# behaviour changes on purpose (new weights, new learner maths, a new sim), and shows what
# changed against the old ones, field by field. Needs a build (./scripts/build.sh).
#
#   ./scripts/regen-goldens.sh          # record, diff against the committed goldens, replace them
#   ./scripts/regen-goldens.sh --check  # record and diff only (exit 1 when anything changed)
#
# The golden: the TT-VLA loop (sim, inference, reward with the oracle estimator, learner) on the
# training task, two seeded episodes of 16 steps (two updates each at K = 8) after the eval's
# warm-up episode; every topic, no camera view channel (the pixels are in the observations).
set -euo pipefail
cd "$(dirname "$0")/.."
B=./build/bin
G=tests/data/golden
check_only=false
for arg in "$@"; do
  case "$arg" in
    --check) check_only=true ;;
    *) echo "regen-goldens: unknown option '$arg' (known: --check)" >&2; exit 2 ;;
  esac
done
[ -x "$B/ttvla" ] || { echo "regen-goldens: no $B/ttvla; run ./scripts/build.sh first" >&2; exit 2; }

work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
eval_args=(eval --policy vla --arms ttvla --estimator oracle --suite training --trials 2 --horizon 16 --seed 0 --out "$work/eval")
"$B/ttvla" record --out "$work/loop.mcap" --no-images --zstd-level 19 -- "$B/ttvla" "${eval_args[@]}"
"$B/ttvla" mcap verify "$work/loop.mcap"
# Complete: every observation has its sim state and progress (a sample the recorder missed when
# a service exited is a reason to record again, not a golden).
"$B/ttvla" mcap cat "$work/loop.mcap" --topics observation,sim_state,progress | python3 -c '
import collections, json, sys
n = collections.Counter(json.loads(line)["topic"] for line in sys.stdin)
if len(set(n.values())) != 1:
    sys.exit("regen-goldens: incomplete recording %s: run again" % dict(n))'

changed=0
if [ -f "$G/loop.mcap" ]; then
  echo "--- what changed against the committed golden (tests/data/golden/loop.mcap):"
  "$B/ttvla" mcap diff --show 3 "$G/loop.mcap" "$work/loop.mcap" || changed=1
else
  changed=1
fi
if $check_only; then
  [ "$changed" -eq 0 ] && echo "regen-goldens: the loop still records the goldens" || echo "regen-goldens: behaviour changed"
  exit "$changed"
fi

mkdir -p "$G"
cp "$work/loop.mcap" "$G/loop.mcap"
# What the golden depends on: exact replays need the same SIMD level (see tests/integration/test_replay.cpp).
"$B/ttvla" version --json | python3 -c '
import json, sys
v = json.load(sys.stdin)
print(json.dumps({"recording": "loop.mcap", "command": sys.argv[1], "simd_level": v["simd_level"],
                  "base_model_id": v["base_model_id"], "ttvla_version": v["version"]}, indent=1))' \
  "ttvla record --out loop.mcap --no-images --zstd-level 19 -- ttvla ${eval_args[*]/$work\/eval/OUT}" > "$G/golden.json"
echo "regen-goldens: wrote $G/loop.mcap ($(du -h "$G/loop.mcap" | cut -f1)) and $G/golden.json"
