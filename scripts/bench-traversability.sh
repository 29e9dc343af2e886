#!/usr/bin/env bash
# Algorithm 1 on a 500 × 500 map (n = 16, s = 2): trav's full update (encode every
# window, nearest subcluster, kernel, max-merge) against the Python reference stack's
# encoding of the same windows alone (shared/peers/reference_stack.py: PyTorch CPU,
# the paper's 3-layer z = 32 encoder and the reference implementation's larger one),
# side by side in one run. The peer does less work (no nearest search, no merge).
# With a git revision as second argument, that revision's engine is built (in a
# worktree under target/) and timed in the same run, alternating with this one.
# Usage: scripts/bench-traversability.sh [REPEATS] [PREVIOUS_REV]   (default 5, none)
set -euo pipefail
cd "$(dirname "$0")/.."
repeats=${1:-5}
previous=${2:-}
# shellcheck source=scripts/peers-env.sh
source scripts/peers-env.sh
"$TRAV_PYTHON" -m pip install --quiet --disable-pip-version-check -r scripts/bench-requirements.txt
cargo build --release --quiet -p trav-cli
peer=../shared/peers/reference_stack.py
[ -f "$peer" ] || { echo "reference stack not found at $peer" >&2; exit 1; }
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
if [ -n "$previous" ]; then
  tree=target/bench-previous/tree
  rm -rf "$tree" && git worktree prune
  git worktree add --detach --quiet "$tree" "$previous"
  CARGO_TARGET_DIR=target/bench-previous/target cargo build --release --quiet -p trav-cli --manifest-path "$tree/Cargo.toml"
  git worktree remove --force "$tree"
fi
"$TRAV_PYTHON" "$peer" --cells 500 --step 2 --threads 2 > "$dir/peer.json"
# One repetition at a time, the two engines alternated: the machine's speed drifts.
for _ in $(seq "$repeats"); do
  ./target/release/trav bench --only traversability --repeats 1 --json >> "$dir/trav.jsonl"
  if [ -n "$previous" ]; then
    target/bench-previous/target/release/trav bench --only traversability --repeats 1 --json >> "$dir/previous.jsonl"
  fi
done
"$TRAV_PYTHON" - "$dir" "$previous" <<'PY'
import json, os, statistics, sys
d, previous = sys.argv[1], sys.argv[2]
peer = json.load(open(f"{d}/peer.json"))

def medians(path):
    """Each workload's median over the runs (one JSON list per run, one after another)."""
    text, runs, at = open(path).read(), [], 0
    while text[at:].strip():
        at += len(text[at:]) - len(text[at:].lstrip())
        run, at = json.JSONDecoder().raw_decode(text, at)
        runs.append(run)
    out = {}
    for r in runs[0]:
        times = [next(x for x in run if x["name"] == r["name"])["median_s"] for run in runs]
        m = statistics.median(times)
        out[r["name"]] = {"median_s": m, "per_s": r["per_s"] * r["median_s"] / m}
    return out

trav = medians(f"{d}/trav.jsonl")
old = medians(f"{d}/previous.jsonl") if os.path.exists(f"{d}/previous.jsonl") else {}
for engine, key in [("VAE int8, the default", "vae-int8"), ("VAE f32", "vae")]:
    full = trav[f"traversability.full_500x500_{key}"]
    inc = trav[f"traversability.incremental_after_scan_500x500_{key}"]
    print(f"trav full update ({engine}): {full['per_s']:.3e} windows/s, median {full['median_s']:.3f} s;"
          f" incremental after a scan: median {inc['median_s'] * 1e3:.1f} ms")
    if old:
        was, was_inc = old[f"traversability.full_500x500_{key}"], old[f"traversability.incremental_after_scan_500x500_{key}"]
        print(f"  previous engine ({previous}): full median {was['median_s']:.3f} s, incremental {was_inc['median_s'] * 1e3:.1f} ms"
              f" -> this one {was['median_s'] / full['median_s']:.2f}x / {was_inc['median_s'] / inc['median_s']:.2f}x")
    for name in ["paper_l3_d32_z32", "reference_l2_d128_z128"]:
        p = peer[name]
        print(f"  vs PyTorch {name}, encoding only: {p['windows_per_s']:.3e} windows/s "
              f"({p['encode_s']:.3f} s) -> trav {full['per_s'] / p['windows_per_s']:.1f}x")
PY
