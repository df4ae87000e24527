#!/usr/bin/env bash
# Builds and runs the default test suite (unit, integration, system; tests labelled `long` are
# left out: run them with `ctest --test-dir build -L long`).
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/build.sh
export TTVLA_DOMAIN_BASE=${TTVLA_DOMAIN_BASE:-40}
ctest --test-dir build --output-on-failure -LE long -j2 --timeout 300
