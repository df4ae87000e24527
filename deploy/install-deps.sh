#!/usr/bin/env bash
# Installs every Debian 12 package ttvla needs to build, test and run. Idempotent; run as root
# (or with sudo available). Used by the README's commands, .ci/run and deploy/Dockerfile.
#   --bench  also the PyTorch peer of `ttvla bench policy` (python3-torch with OpenBLAS; ~1 GB).
set -euo pipefail

PACKAGES=(
  build-essential cmake ninja-build pkg-config git ca-certificates
  # DDS: Fast DDS 2.9, its code generator (Java) and the CLI (shm clean, discovery server)
  libfastrtps-dev libfastcdr-dev fastddsgen fastdds-tools default-jre-headless
  # another vendor's DDS for the interop tests (tests/interop): Cyclone's idlc and C library
  cyclonedds-dev cyclonedds-tools
  # numeric, physics, assets, rendering
  libeigen3-dev libode-dev libassimp-dev libosmesa6-dev libopencv-dev
  # plumbing
  libyaml-cpp-dev libspdlog-dev nlohmann-json3-dev libcli11-dev libzstd-dev zstd libisal-dev
  # the openpi policy bridge: msgpack and a websocket client (header-only, on Boost.Asio)
  libmsgpack-cxx-dev libwebsocketpp-dev libboost-dev
  # tests and benchmarks
  libgtest-dev libgmock-dev libbenchmark-dev python3 zlib1g-dev
  # the stand-in openpi policy server of the bridge's tests (tests/policy_server)
  python3-websockets python3-msgpack python3-numpy
  # deployment: the compose file is validated in the tests (docker itself is not needed); network
  # namespaces for the multi-host test; certificates for DDS Security
  docker-compose python3-yaml iproute2 openssl
)

# The MCAP cross-check (tests/mcap_reader) runs the reference TypeScript reader on Node.js; a
# machine without node gets Debian's.
if ! command -v node >/dev/null 2>&1 || ! command -v npm >/dev/null 2>&1; then
  PACKAGES+=(nodejs npm)
fi

for arg in "$@"; do
  case "$arg" in
    --bench) PACKAGES+=(python3-torch libopenblas0-pthread) ;;
    *) echo "install-deps: unknown option '$arg' (known: --bench)" >&2; exit 2 ;;
  esac
done

SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi

missing=()
for p in "${PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all ${#PACKAGES[@]} packages present"
  exit 0
fi
echo "install-deps: installing ${#missing[@]} packages: ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -q
$SUDO apt-get install -y -q --no-install-recommends "${missing[@]}"
