#!/usr/bin/env bash
# The whole test suite, from a fresh Debian/Ubuntu machine with only Rust installed.
# Installs what the tests need (Python peers, once later issues add them), then runs
# every test of the workspace.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ -f scripts/test-requirements.txt ]; then
  python3 -m pip install --quiet --disable-pip-version-check -r scripts/test-requirements.txt
fi
cargo test --workspace --locked "$@"
