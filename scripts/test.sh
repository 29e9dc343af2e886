#!/usr/bin/env bash
# The whole test suite, from a fresh Debian/Ubuntu machine with only Rust installed.
# Installs what the tests need (the Python peers: scikit-learn, NumPy), runs every
# test of the workspace, then checks BIRCH against fixtures regenerated live by the
# installed scikit-learn.
set -euo pipefail
cd "$(dirname "$0")/.."
python3 -m pip install --quiet --disable-pip-version-check -r scripts/test-requirements.txt
cargo test --workspace --locked "$@"
live=$(mktemp -d)
trap 'rm -rf "$live"' EXIT
python3 scripts/peers/birch_fixtures.py "$live" > /dev/null
TRAV_BIRCH_FIXTURES="$live" cargo test --locked -p trav-birch --test sklearn_equivalence
