#!/usr/bin/env bash
# The whole test suite, from a fresh Debian/Ubuntu machine with only Rust installed.
# Installs what the tests need — the independent Python peers (scikit-learn, NumPy,
# rosbags, mcap, mcap-ros2-support) in a virtual environment under target/ — runs every
# test of the workspace, then repeats the peer-equivalence tests on fixtures regenerated
# live by the installed peers. Set TRAV_PYTHON to use another interpreter instead.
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
