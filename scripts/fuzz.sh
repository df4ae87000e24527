#!/usr/bin/env bash
# Builds the fuzz targets (tests/fuzz: libFuzzer with AddressSanitizer and UndefinedBehaviorSanitizer,
# clang) into build-fuzz/ and runs them.
#
#   ./scripts/fuzz.sh                          # build, then the ctest label `fuzz` (each target 10 s)
#   ./scripts/fuzz.sh --long SECONDS           # build, then each target for SECONDS on one core
#   ./scripts/fuzz.sh --runs N [--parallel P]  # build, then each target until N executions, P targets
#                                              # at a time (one core each, the slowest first)
# The long runs (the campaign of docs/RELIABILITY.md) keep each target's log in
# build-fuzz/fuzz-campaign/ and end with a table: executions, per second, coverage, peak memory.
#
# A crash, hang or allocation past the limits leaves its input in build-fuzz/fuzz-findings/; once
# fixed, copy it to tests/fuzz/regressions/<target>/ so that ctest runs it from then on.
set -euo pipefail
cd "$(dirname "$0")/.."
limit=""
parallel=1
while [ $# -gt 0 ]; do
  case "$1" in
    --long) limit="-max_total_time=${2:?--long needs SECONDS}"; shift 2 ;;
    --runs) limit="-runs=${2:?--runs needs N}"; shift 2 ;;
    --parallel) parallel="${2:?--parallel needs P}"; shift 2 ;;
    *) echo "fuzz: unknown option '$1' (known: --long SECONDS, --runs N, --parallel P)" >&2; exit 2 ;;
  esac
done
flags="-fsanitize=address,undefined -fsanitize=fuzzer-no-link -fno-sanitize-recover=undefined -fno-omit-frame-pointer"
launcher=()
command -v ccache >/dev/null && launcher=(-DCMAKE_C_COMPILER_LAUNCHER=ccache -DCMAKE_CXX_COMPILER_LAUNCHER=ccache)
CC=clang CXX=clang++ cmake -S . -B build-fuzz -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DTTVLA_FUZZ=ON "${launcher[@]}" \
  -DCMAKE_C_FLAGS="$flags" -DCMAKE_CXX_FLAGS="$flags" -DCMAKE_EXE_LINKER_FLAGS="-fsanitize=address,undefined" >/dev/null
# The slowest first (executions per second in docs/RELIABILITY.md), so that P at a time end together.
targets=(yaml safetensors mcap lora_delta ledger openpi_reply topic_cdr)
ninja -C build-fuzz ttvla-fuzz-seeds "${targets[@]/#/fuzz_}"
if [ -z "$limit" ]; then
  ctest --test-dir build-fuzz -L fuzz --output-on-failure
  exit
fi
bin=build-fuzz/bin
data=build-fuzz/tests/fuzz
logs=build-fuzz/fuzz-campaign
mkdir -p build-fuzz/fuzz-findings "$logs"
"$bin/ttvla-fuzz-seeds" "$data/seeds"

# ASan keeps every distinct allocation stack for its reports; yaml-cpp's recursive parser makes new
# ones at each nesting depth, and fuzz_yaml grew by about 1 MB a thousand inputs toward the 2 GiB
# limit. Long runs keep none (a finding's own stack stays whole; rerun its input for the rest).
export ASAN_OPTIONS="${ASAN_OPTIONS:-malloc_context_size=0}"

run_target() {
  local t="$1" start end status=0
  start=$(date +%s)
  "$bin/fuzz_$t" $limit -timeout=10 -rss_limit_mb=2048 -malloc_limit_mb=1024 -print_final_stats=1 \
    -artifact_prefix=build-fuzz/fuzz-findings/"$t"- "$data/corpus/$t" "$data/seeds/$t" >"$logs/$t.log" 2>&1 || status=$?
  end=$(date +%s)
  echo "wall_s: $((end - start)) status: $status" >>"$logs/$t.log"
  echo "fuzz_$t: done in $((end - start)) s, status $status"
}

for t in "${targets[@]}"; do
  mkdir -p "$data/corpus/$t"
  while [ "$(jobs -rp | wc -l)" -ge "$parallel" ]; do wait -n || true; done
  run_target "$t" &
done
wait

printf "\n%-13s %12s %8s %6s %7s %8s %7s %s\n" target executions per_s edges features corpus rss_mb result
for t in "${targets[@]}"; do
  log="$logs/$t.log"
  execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log")
  rate=$(sed -n 's/^stat::average_exec_per_sec: *//p' "$log")
  rss=$(sed -n 's/^stat::peak_rss_mb: *//p' "$log")
  last=$(grep -E "^#[0-9]+" "$log" | tail -1)
  edges=$(sed -n 's/.* cov: \([0-9]*\).*/\1/p' <<<"$last")
  features=$(sed -n 's/.* ft: \([0-9]*\).*/\1/p' <<<"$last")
  corpus=$(sed -n 's/.* corp: \([0-9]*\).*/\1/p' <<<"$last")
  result="none"
  status=$(sed -n 's/^wall_s: .* status: //p' "$log")
  [ "${status:-1}" = 0 ] || result="FAILED (status ${status:-?}; see $log)"
  grep -qE "^==[0-9]+==ERROR|^SUMMARY|ERROR: libFuzzer" "$log" && result="FINDING ($(grep -m1 -oE "ERROR: [A-Za-z]+: [a-z-]+|ERROR: libFuzzer: [a-z-]+" "$log"); see $log)"
  printf "%-13s %12s %8s %6s %7s %8s %7s %s\n" "$t" "${execs:-?}" "${rate:-?}" "${edges:-?}" "${features:-?}" "${corpus:-?}" "${rss:-?}" "$result"
done
