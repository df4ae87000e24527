#!/usr/bin/env bash
# Builds the fuzz targets (tests/fuzz: libFuzzer with AddressSanitizer and UndefinedBehaviorSanitizer,
# clang) into build-fuzz/ and runs them.
#
#   ./scripts/fuzz.sh                 # build, then the ctest label `fuzz` (each target 10 s)
#   ./scripts/fuzz.sh --long SECONDS  # build, then each target for SECONDS on one core, printing
#                                     # its executions and coverage (the campaign of docs/RELIABILITY.md)
#
# A crash, hang or allocation past the limits leaves its input in build-fuzz/fuzz-findings/; once
# fixed, copy it to tests/fuzz/regressions/<target>/ so that ctest runs it from then on.
set -euo pipefail
cd "$(dirname "$0")/.."
long=0
case "${1:-}" in
  --long) long="${2:?--long needs SECONDS}" ;;
  "") ;;
  *) echo "fuzz: unknown option '$1' (known: --long SECONDS)" >&2; exit 2 ;;
esac
flags="-fsanitize=address,undefined -fsanitize=fuzzer-no-link -fno-sanitize-recover=undefined -fno-omit-frame-pointer"
CC=clang CXX=clang++ cmake -S . -B build-fuzz -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DTTVLA_FUZZ=ON \
  -DCMAKE_C_FLAGS="$flags" -DCMAKE_CXX_FLAGS="$flags" -DCMAKE_EXE_LINKER_FLAGS="-fsanitize=address,undefined" >/dev/null
targets=(topic_cdr lora_delta safetensors mcap yaml ledger openpi_reply)
ninja -C build-fuzz ttvla-fuzz-seeds "${targets[@]/#/fuzz_}"
if [ "$long" -eq 0 ]; then
  ctest --test-dir build-fuzz -L fuzz --output-on-failure
  exit
fi
bin=build-fuzz/bin
data=build-fuzz/tests/fuzz
mkdir -p build-fuzz/fuzz-findings
"$bin/ttvla-fuzz-seeds" "$data/seeds"
for t in "${targets[@]}"; do
  mkdir -p "$data/corpus/$t"
  echo "== fuzz_$t ($long s)"
  "$bin/fuzz_$t" -max_total_time="$long" -timeout=10 -rss_limit_mb=2048 -malloc_limit_mb=1024 -print_final_stats=1 \
    -artifact_prefix=build-fuzz/fuzz-findings/"$t"- "$data/corpus/$t" "$data/seeds/$t" 2>&1 |
    grep -E "^#[0-9]+ +DONE|stat::number_of_executed_units|stat::peak_rss|ERROR|SUMMARY|cov:" | tail -4 ||
    echo "fuzz_$t: a finding; its input is in build-fuzz/fuzz-findings/"
done
