#!/usr/bin/env bash
# Algorithm 1 on a 500 × 500 map (n = 16, s = 2): trav's full update (encode every
# window, nearest subcluster, kernel, max-merge) against the Python reference stack's
# encoding of the same windows alone (shared/peers/reference_stack.py: PyTorch CPU,
# the paper's 3-layer z = 32 encoder and the reference implementation's larger one),
# side by side in one run. The peer does less work (no nearest search, no merge).
# Usage: scripts/bench-traversability.sh [REPEATS]   (default 5)
set -euo pipefail
cd "$(dirname "$0")/.."
repeats=${1:-5}
# shellcheck source=scripts/peers-env.sh
source scripts/peers-env.sh
"$TRAV_PYTHON" -m pip install --quiet --disable-pip-version-check -r scripts/bench-requirements.txt
cargo build --release --quiet -p trav-cli
peer=../shared/peers/reference_stack.py
[ -f "$peer" ] || { echo "reference stack not found at $peer" >&2; exit 1; }
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
"$TRAV_PYTHON" "$peer" --cells 500 --step 2 --threads 2 > "$dir/peer.json"
./target/release/trav bench --only traversability --repeats "$repeats" --json > "$dir/trav.json"
"$TRAV_PYTHON" - "$dir" <<'PY'
import json, sys
d = sys.argv[1]
peer = json.load(open(f"{d}/peer.json"))
trav = {r["name"]: r for r in json.load(open(f"{d}/trav.json"))}
for engine, key in [("VAE int8, the default", "vae-int8"), ("VAE f32", "vae")]:
    full = trav[f"traversability.full_500x500_{key}"]
    inc = trav[f"traversability.incremental_after_scan_500x500_{key}"]
    print(f"trav full update ({engine}): {full['per_s']:.3e} windows/s, median {full['median_s']:.3f} s;"
          f" incremental after a scan: median {inc['median_s'] * 1e3:.1f} ms")
    for name in ["paper_l3_d32_z32", "reference_l2_d128_z128"]:
        p = peer[name]
        print(f"  vs PyTorch {name}, encoding only: {p['windows_per_s']:.3e} windows/s "
              f"({p['encode_s']:.3f} s) -> trav {full['per_s'] / p['windows_per_s']:.1f}x")
PY
