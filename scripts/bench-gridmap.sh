#!/usr/bin/env bash
# Sliding-window patch reads: trav against NumPy, side by side in one run.
# Usage: scripts/bench-gridmap.sh [CELLS]   (default 1000)
set -euo pipefail
cd "$(dirname "$0")/.."
cells=${1:-1000}
# shellcheck source=scripts/peers-env.sh
source scripts/peers-env.sh
py=$TRAV_PYTHON
cargo build --release --quiet -p trav-cli
for round in 1 2 3; do
  ours=$(./target/release/trav bench --json --only gridmap --cells "$cells" | "$py" -c 'import json,sys; print([r for r in json.load(sys.stdin) if "sliding" in r["name"]][0]["per_s"])')
  peer=$("$py" scripts/peers/gridmap_windows.py --cells "$cells" | "$py" -c 'import json,sys; print(json.load(sys.stdin)["per_s"])')
  "$py" -c "print(f'round $round: trav {float($ours):.3e} window cells/s, numpy {float($peer):.3e}, ratio {float($ours)/float($peer):.1f}x')"
done
