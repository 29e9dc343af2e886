#!/usr/bin/env bash
# BIRCH: trav against scikit-learn on the same data, side by side.
# Usage: scripts/bench-birch.sh [REPEATS] [ROUNDS]
#   REPEATS (default 3): timings per workload in one process, of which the median counts;
#   ROUNDS (default 1): scikit-learn then trav, this many times in turn. The shared
#   machines' speed swings by 2x over minutes, so a peer timed minutes before trav can
#   make the ratio off by as much; each round's ratio compares the two timed within a
#   minute of each other, and the table gives the median round's ratio and the range.
set -euo pipefail
cd "$(dirname "$0")/.."
repeats=${1:-3}
rounds=${2:-1}
# shellcheck source=scripts/peers-env.sh
source scripts/peers-env.sh
py=$TRAV_PYTHON
cargo build --release --quiet -p trav-cli
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
for round in $(seq "$rounds"); do
  mkdir -p "$dir/$round"
  "$py" scripts/peers/birch_bench.py --out "$dir/$round" --repeats "$repeats" > /dev/null
  ./target/release/trav bench --only birch --birch-data "$dir/$round" --repeats "$repeats" --json \
    > "$dir/$round/trav.json"
done
"$py" - "$dir" "$rounds" <<'PY'
import json, statistics, sys
d, rounds = sys.argv[1], int(sys.argv[2])
runs = []
for r in range(1, rounds + 1):
    runs.append((json.load(open(f"{d}/{r}/meta.json")), json.load(open(f"{d}/{r}/trav.json"))))
meta = runs[0][0]
def find(ours, kind, t):
    return next(o for o in ours if o["name"].startswith(f"birch.{kind}_") and o["name"].endswith(f"_t{t}"))
print(f"scikit-learn {meta['sklearn']}, {meta['samples']} samples, {meta['queries']} queries, 32-d, "
      f"medians of {meta['repeats']} per process, {rounds} round(s)")
# Also the ratio of each side's best round (noise only ever slows a side down, so the
# best rounds are the least disturbed ones), beside the median round's.
print("| workload | subclusters (sklearn / trav) | scikit-learn /s | trav /s | ratio (median round) | ratio range | ratio of best rounds |")
print("|---|---|---|---|---|---|---|")
# trav's `nearest_batch` (indices and distances) and `predict` (indices, as
# scikit-learn's `predict` gives) both against scikit-learn's `predict`.
for kind, peer in (("insert", "insert"), ("nearest", "nearest"), ("predict", "nearest")):
    for i, row in enumerate(meta[peer]):
        t = row["threshold"]
        theirs = [m[peer][i]["per_s"] for m, _ in runs]
        ours = [find(o, kind, t)["per_s"] for _, o in runs]
        ratios = [a / b for a, b in zip(ours, theirs)]
        subs = find(runs[0][1], kind, t)["subclusters"]
        print(f"| {kind}, threshold {t} | {row['subclusters']} / {subs} | "
              f"{statistics.median(theirs):.3g} | {statistics.median(ours):.3g} | "
              f"{statistics.median(ratios):.1f}x | {min(ratios):.1f}-{max(ratios):.1f}x | "
              f"{max(ours) / max(theirs):.1f}x |")
one = statistics.median(m["insert_one_at_a_time_per_s"] for m, _ in runs)
print(f"scikit-learn partial_fit one sample at a time: {one:.0f} inserts/s")
PY
