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
cargo test --workspace --locked "$@"
live=$(mktemp -d)
trap 'rm -rf "$live"' EXIT
"$TRAV_PYTHON" scripts/peers/birch_fixtures.py "$live/birch" > /dev/null
"$TRAV_PYTHON" scripts/peers/ros_cdr_fixtures.py "$live/cdr" > /dev/null
TRAV_BIRCH_FIXTURES="$live/birch" cargo test --workspace --locked --test sklearn_equivalence
TRAV_CDR_FIXTURES="$live/cdr" cargo test --workspace --locked --test cdr_interop --test bag_interop
# The live node over DDS (ignored by plain `cargo test`): RustDDS sends 1 KB fragments
# and leaves socket buffers at the system default, too small for 10 Hz clouds + images.
need=$((16 << 20))
if [ "$(cat /proc/sys/net/core/rmem_default)" -lt "$need" ] && [ "$(id -u)" = 0 ]; then
  [ "$(cat /proc/sys/net/core/rmem_max)" -ge $((64 << 20)) ] || sysctl -q -w net.core.rmem_max=$((64 << 20)) || true
  sysctl -q -w net.core.rmem_default=$((32 << 20)) || true
fi
if [ "$(cat /proc/sys/net/core/rmem_default)" -ge "$need" ]; then
  cargo test -p trav-cli --locked --test node_e2e -- --ignored --test-threads 1
else
  echo "NOT RUN: the trav node tests over DDS need net.core.rmem_default >= $need (run as root, or: sudo sysctl -w net.core.rmem_default=$((32 << 20)))" >&2
fi
