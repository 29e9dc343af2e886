#!/usr/bin/env bash
# BIRCH: trav against scikit-learn on the same data, side by side in one run.
# Usage: scripts/bench-birch.sh [REPEATS]   (default 3; the median is compared)
set -euo pipefail
cd "$(dirname "$0")/.."
repeats=${1:-3}
# shellcheck source=scripts/peers-env.sh
source scripts/peers-env.sh
py=$TRAV_PYTHON
cargo build --release --quiet -p trav-cli
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
"$py" scripts/peers/birch_bench.py --out "$dir" --repeats "$repeats" > /dev/null
./target/release/trav bench --only birch --birch-data "$dir" --repeats "$repeats" --json > "$dir/trav.json"
"$py" - "$dir" <<'PY'
import json, sys
d = sys.argv[1]
meta = json.load(open(f"{d}/meta.json"))
ours = json.load(open(f"{d}/trav.json"))
def find(kind, t):
    return next(r for r in ours if r["name"].startswith(f"birch.{kind}_") and r["name"].endswith(f"_t{t}"))
print(f"scikit-learn {meta['sklearn']}, {meta['samples']} samples, {meta['queries']} queries, 32-d, medians of {meta['repeats']}")
print("| workload | subclusters (sklearn / trav) | scikit-learn /s | trav /s | ratio |")
print("|---|---|---|---|---|")
for kind, rows in (("insert", meta["insert"]), ("nearest", meta["nearest"])):
    for r in rows:
        o = find(kind, r["threshold"])
        print(f"| {kind}, threshold {r['threshold']} | {r['subclusters']} / {o['subclusters']} | "
              f"{r['per_s']:.3g} | {o['per_s']:.3g} | {o['per_s'] / r['per_s']:.1f}x |")
print(f"scikit-learn partial_fit one sample at a time: {meta['insert_one_at_a_time_per_s']:.0f} inserts/s")
PY
