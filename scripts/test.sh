#!/usr/bin/env bash
# The whole test suite, from a fresh Debian/Ubuntu machine with only Rust installed.
# Installs what the tests need — the independent Python peers (scikit-learn, NumPy,
# rosbags, mcap, mcap-ros2-support) in a virtual environment under target/ — runs every
# test of the workspace, then repeats the peer-equivalence tests on fixtures regenerated
# live by the installed peers. Set TRAV_PYTHON to use another interpreter instead.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ -z "${TRAV_PYTHON:-}" ]; then
  if ! command -v python3 > /dev/null && [ "$(id -u)" = 0 ]; then
    apt-get update -qq && apt-get install -y -qq python3 python3-venv > /dev/null
  fi
  venv=target/peers-venv
  if [ ! -x "$venv/bin/python" ]; then
    python3 -m venv "$venv"
  fi
  TRAV_PYTHON="$PWD/$venv/bin/python"
fi
export TRAV_PYTHON
"$TRAV_PYTHON" -m pip install --quiet --disable-pip-version-check -r scripts/test-requirements.txt
cargo test --workspace --locked "$@"
live=$(mktemp -d)
trap 'rm -rf "$live"' EXIT
"$TRAV_PYTHON" scripts/peers/birch_fixtures.py "$live/birch" > /dev/null
"$TRAV_PYTHON" scripts/peers/ros_cdr_fixtures.py "$live/cdr" > /dev/null
TRAV_BIRCH_FIXTURES="$live/birch" cargo test --workspace --locked --test sklearn_equivalence
TRAV_CDR_FIXTURES="$live/cdr" cargo test --workspace --locked --test cdr_interop --test bag_interop
