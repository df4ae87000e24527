#!/usr/bin/env bash
# Builds the tests with a sanitizer (clang, RelWithDebInfo) into their own folder and runs them
# (docs/RELIABILITY.md, "Sanitizers"):
#
#   ./scripts/sanitize.sh asan [CTEST_ARGS...]  # build-asan/: AddressSanitizer + UndefinedBehaviorSanitizer,
#                                               # ctest -L "unit|integration"
#   ./scripts/sanitize.sh tsan [CTEST_ARGS...]  # build-tsan/: ThreadSanitizer, the DDS and learner unit
#                                               # tests and the integration tests (DDS pub/sub, nodes,
#                                               # record, replay)
#
# Extra arguments go to ctest (e.g. -R Record, --repeat until-fail:3). The services the tests start
# as processes come from the same folder, so they are sanitized too; the *_OPTIONS below reach them
# through the environment. Suppressions (third-party findings only, each explained) are in
# tests/sanitizers/. A finding fails its test: ASan and TSan exit non-zero, UBSan halts on error.
set -euo pipefail
cd "$(dirname "$0")/.."
kind="${1:-}"
shift || true
supp="$PWD/tests/sanitizers"
# -gline-tables-only: file:line in the reports at a fraction of full debug info's build time.
common="-fno-omit-frame-pointer -gline-tables-only"
case "$kind" in
  asan)
    dir=build-asan
    flags="-fsanitize=address,undefined $common"
    # Unit tests of every folder, the integration tests, and the programs they start (services
    # and the `ttvla` command; the compose check looks for the services' binaries).
    targets=(ttvla_tests_unit_common ttvla_tests_unit_openpi ttvla_tests_unit_mcap ttvla_tests_unit_sim
             ttvla_tests_unit_policy ttvla_tests_unit_learner ttvla_tests_unit_progress ttvla_tests_unit_dds
             ttvla_tests_unit_bridge ttvla_tests_unit_orchestrator ttvla_tests_unit_cli ttvla_tests_integration
             ttvla ttvla-sim ttvla-inference ttvla-reward ttvla-learner ttvla-policy-bridge ttvla-expert)
    labels="unit|integration"
    # new_delete_type_mismatch=0: Fast DDS 2.9.1 deletes a statistics object with the wrong size
    # whenever a participant goes (docs/RELIABILITY.md); ASan has no narrower suppression for it.
    export ASAN_OPTIONS="detect_leaks=1:new_delete_type_mismatch=0:${ASAN_OPTIONS:-}"
    export LSAN_OPTIONS="suppressions=$supp/lsan.supp:print_suppressions=0:${LSAN_OPTIONS:-}"
    export UBSAN_OPTIONS="halt_on_error=1:print_stacktrace=1:suppressions=$supp/ubsan.supp:${UBSAN_OPTIONS:-}"
    ;;
  tsan)
    dir=build-tsan
    flags="-fsanitize=thread $common"
    tests=(ttvla_tests_unit_dds ttvla_tests_unit_learner ttvla_tests_integration)
    targets=("${tests[@]}" ttvla ttvla-sim ttvla-inference ttvla-reward ttvla-learner)
    labels="unit|integration"  # narrowed to the tests of "${tests[@]}" below
    export TSAN_OPTIONS="suppressions=$supp/tsan.supp:second_deadlock_stack=1:${TSAN_OPTIONS:-}"
    # See tests/sanitizers/tsan_clocklock.c: on every executable's link line, so built first.
    mkdir -p "$dir"
    clang -O2 -fPIC -c "$supp/tsan_clocklock.c" -o "$dir/tsan_clocklock.o"
    link_extra="$PWD/$dir/tsan_clocklock.o -Wl,--export-dynamic-symbol=pthread_mutex_clocklock"
    ;;
  *)
    echo "usage: $0 asan|tsan [CTEST_ARGS...]" >&2
    exit 2
    ;;
esac
CC=clang CXX=clang++ cmake -S . -B "$dir" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DCMAKE_C_FLAGS="$flags" -DCMAKE_CXX_FLAGS="$flags" \
  -DCMAKE_C_FLAGS_RELWITHDEBINFO="-O2 -DNDEBUG" -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O2 -DNDEBUG" \
  -DCMAKE_EXE_LINKER_FLAGS="${flags%% *} ${link_extra:-}" -DCMAKE_SHARED_LINKER_FLAGS="${flags%% *}" >/dev/null
ninja -C "$dir" "${targets[@]}"
# The reference TypeScript MCAP reader the recording tests run (as scripts/test.sh installs it).
if ! cmp -s tests/mcap_reader/package-lock.json tests/mcap_reader/node_modules/.ttvla-installed-lock; then
  npm ci --prefix tests/mcap_reader --no-audit --no-fund --loglevel=error
  cp tests/mcap_reader/package-lock.json tests/mcap_reader/node_modules/.ttvla-installed-lock
fi
export TTVLA_DOMAIN_BASE=${TTVLA_DOMAIN_BASE:-40}
# Sanitized code runs several times slower: a longer timeout than scripts/test.sh's.
select=()
if [ -n "${tests+set}" ]; then
  # The tests of those executables only, by name (ctest labels are per folder kind, not per folder).
  select=(-R "$(ctest --test-dir "$dir" --show-only=json-v1 | python3 -c '
import json, re, sys
wanted = set(sys.argv[1:])
names = [t["name"] for t in json.load(sys.stdin)["tests"] if t.get("command") and t["command"][0].split("/")[-1] in wanted]
print("^(" + "|".join(re.escape(n) for n in names) + ")$")' "${tests[@]}")")
fi
ctest --test-dir "$dir" -L "$labels" "${select[@]}" --output-on-failure -j2 --timeout 900 "$@"
