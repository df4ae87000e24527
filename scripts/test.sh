#!/usr/bin/env bash
# Builds and runs the default test suite (unit, integration, system; tests labelled `long` are
# left out: run them with `ctest --test-dir build -L long`).
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/build.sh
# The reference TypeScript MCAP reader the recording tests run (tests/mcap_reader), from npm.
if ! cmp -s tests/mcap_reader/package-lock.json tests/mcap_reader/node_modules/.ttvla-installed-lock; then
  npm ci --prefix tests/mcap_reader --no-audit --no-fund --loglevel=error
  cp tests/mcap_reader/package-lock.json tests/mcap_reader/node_modules/.ttvla-installed-lock
fi
export TTVLA_DOMAIN_BASE=${TTVLA_DOMAIN_BASE:-40}
ctest --test-dir build --output-on-failure -LE long -j2 --timeout 300
