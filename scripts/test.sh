#!/usr/bin/env bash
# The whole test suite, from a fresh Debian/Ubuntu machine with only Rust installed.
# Installs what the tests need — the independent Python peers (scikit-learn, NumPy,
# rosbags, mcap, mcap-ros2-support) in a virtual environment under target/ — runs every
# test of the workspace, then repeats the peer-equivalence tests on fixtures regenerated
# live by the installed peers, then runs `trav node` end to end over DDS against Eclipse
# Cyclone DDS. Set TRAV_PYTHON to use another interpreter instead.
set -euo pipefail
cd "$(dirname "$0")/.."
# shellcheck source=scripts/peers-env.sh
source scripts/peers-env.sh
# Libraries, binaries and integration tests, then the doc tests; examples and benches
# are not built here (clippy --all-targets checks that they compile).
cargo test --workspace --locked --lib --bins --tests "$@"
cargo test --workspace --locked --doc
live=$(mktemp -d)
trap 'rm -rf "$live"' EXIT
"$TRAV_PYTHON" scripts/peers/birch_fixtures.py "$live/birch" > /dev/null
"$TRAV_PYTHON" scripts/peers/ros_cdr_fixtures.py "$live/cdr" > /dev/null
# `--workspace` keeps the features the suite was built with (one package alone would
# rebuild dependencies with its own); the name filters pick the peer tests.
TRAV_BIRCH_FIXTURES="$live/birch" cargo test --workspace --locked --test integration -- sklearn_equivalence
TRAV_CDR_FIXTURES="$live/cdr" cargo test --workspace --locked --test integration -- cdr_interop bag_interop
# The live node over DDS (ignored by plain `cargo test`): RustDDS asks for 8 MiB socket
# receive buffers, which Linux caps at net.core.rmem_max; a stock kernel's 208 KB loses
# most 1 MB clouds (seen: 15 of 121 arrived), 4 MiB lost none.
need=$((4 << 20))
if [ "$(cat /proc/sys/net/core/rmem_max)" -lt "$need" ] && [ "$(id -u)" = 0 ]; then
  sysctl -q -w net.core.rmem_max=$((64 << 20)) || true
  [ "$(cat /proc/sys/net/core/rmem_default)" -ge $((32 << 20)) ] || sysctl -q -w net.core.rmem_default=$((32 << 20)) || true
fi
if [ "$(cat /proc/sys/net/core/rmem_max)" -ge "$need" ]; then
  cargo test -p trav-cli --locked --test cli -- --ignored --test-threads 1 node_e2e
else
  echo "NOT RUN: the trav node tests over DDS need net.core.rmem_max >= $need (run as root, or: sudo sysctl -w net.core.rmem_max=$((64 << 20)))" >&2
fi
