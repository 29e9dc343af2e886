#!/usr/bin/env bash
# Chooses parameters on the held-out worlds of data/worlds/tuning/ — never on the
# scenarios `trav demo` reports, and painted with textures none of them uses. Each
# argument pair is a name and the TOML lines of a configuration; each configuration runs
# `trav demo` over every tuning world (the same bags for all), and the script prints,
# per world and checkpoint, f0.5 over every observed cell of each method beside
# "all traversable", the coverage near the drive and the time to adapt.
# Usage: [SEEDS=1] scripts/tune.sh NAME 'TOML' [NAME 'TOML' ...]
# e.g.   scripts/tune.sh default '' sigma42 $'[traversability]\nkernel_sigma = 0.42'
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --locked -q -p trav-cli
trav=target/release/trav
work=target/tune
mkdir -p "$work"
[ $# -ge 2 ] && [ $(($# % 2)) -eq 0 ] || { echo "usage: $0 NAME 'TOML' [NAME 'TOML' ...]" >&2; exit 2; }
while [ $# -gt 0 ]; do
  name=$1 toml=$2
  shift 2
  printf '%s\n' "$toml" > "$work/$name.toml"
  "$trav" demo --world data/worlds/tuning --seeds "${SEEDS:-1}" --config "$work/$name.toml" \
    --out "$work/demo" > /dev/null 2> "$work/$name.log"
  cp "$work/demo/report.json" "$work/$name.json"
  "${TRAV_PYTHON:-python3}" - "$work/$name.json" "$name" <<'PY'
import json, sys
name = sys.argv[2]
means = {}
for s in json.load(open(sys.argv[1])):
    for cp in s["summary"]:
        f = {m["method"]: m["f05_observed"]["mean"] if m["f05_observed"] else float("nan") for m in cp["methods"]}
        trivial = cp["methods"][0]["f05_trivial"]["mean"]
        for m in ("hand-crafted", "VAE", "invariant VAE"):
            means.setdefault(m, []).append(f[m])
        print(f"{name:>12} {s['scenario']:>8} {' + '.join(cp['driven']):<22} "
              f"not-trav {100 * cp['negatives_share']['mean']:5.1f} %  geo {f['geometric']:.3f}  "
              f"hand {f['hand-crafted']:.3f}  VAE {f['VAE']:.3f}  invariant {f['invariant VAE']:.3f}  all {trivial:.3f}")
    near = {m: c for m, c in s["runs"][0]["coverage_near_drive"]}
    adapt = "; ".join(f"{m}: " + ", ".join(f"{a['class']} {a['time_to_adapt_s']['mean']:.0f} s" if a["time_to_adapt_s"] else f"{a['class']} –"
                      for a in s["adaptation"] if a["method"] == m) for m in ("hand-crafted", "invariant VAE"))
    print(f"{name:>12} {s['scenario']:>8} near-drive coverage {100 * (near['invariant VAE'] or 0):.1f} %; adapts {adapt}")
print(f"{name:>12} mean over the checkpoints: " + ", ".join(f"{m} {sum(v) / len(v):.3f}" for m, v in means.items()))
PY
done
