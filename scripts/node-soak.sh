#!/usr/bin/env bash
# `trav node` live at real time for MINUTES (default 10): `trav play --loop` feeds it a
# simulated 60 s park drive again and again (stamps shifted, so time runs on), the
# node's resident memory is sampled every 10 s, and its own latency figures (arrival
# of the last scan a map includes → map handed to DDS) are read from its summary.
#   usage: scripts/node-soak.sh [MINUTES] [OUT_DIR]     (UPDATE_EVERY=1: a map per scan)
# Needs net.core.rmem_max ≥ 4 MiB: RustDDS's receive buffers are capped by it (raised when run as root).
set -euo pipefail
cd "$(dirname "$0")/.."
minutes=${1:-10}
out=${2:-target/node-soak}
every=${UPDATE_EVERY:-10}
if [ "$(cat /proc/sys/net/core/rmem_max)" -lt $((4 << 20)) ] && [ "$(id -u)" = 0 ]; then
  sysctl -q -w net.core.rmem_max=67108864 net.core.rmem_default=33554432
fi
cargo build --release --locked -p trav-cli
trav=target/release/trav
mkdir -p "$out"
[ -d "$out/bag" ] || "$trav" sim --scenario park --duration 60 --out "$out/bag"
loops=$(( (minutes * 60 + 59) / 60 ))
cat > "$out/node.toml" <<TOML
[topics]
clouds = ["/lidar/points"]
[fusion]
cameras = [{ name = "/camera/image_raw" }]
[output]
update_every = $every
[node]
input_reliability = "reliable"
TOML
domain=$((150 + $$ % 50))
rm -f "$out/experience.birch"
"$trav" node --config "$out/node.toml" --domain "$domain" --experience "$out/experience.birch" \
  --json > "$out/summary.json" 2> "$out/node.log" &
node=$!
( while kill -0 "$node" 2> /dev/null; do
    echo "$(date +%s) $(awk '/VmRSS/{print $2}' "/proc/$node/status" 2> /dev/null || echo 0)"
    sleep 10
  done ) > "$out/rss.txt" &
sleep 2
"$trav" play "$out/bag" --domain "$domain" --loop "$loops" --wait 15 \
  --topics /tf,/tf_static,/lidar/points,/camera/image_raw,/camera/camera_info > "$out/play.log" 2>&1
sleep 1
kill -INT "$node"
wait "$node"
python3 - "$out" "$every" <<'PY'
import json, sys
out, every = sys.argv[1], int(sys.argv[2])
s = json.load(open(f"{out}/summary.json"))
rss = [(int(t), int(k)) for t, k in (l.split() for l in open(f"{out}/rss.txt")) if int(k) > 0]
t0 = rss[0][0]
warm = [k for t, k in rss if t - t0 >= 60] or [k for _, k in rss]
drops = sum(t["dropped"] for t in s["topics"])
errors = sum(t["errors"] for t in s["topics"])
clouds = next(t["received"] for t in s["topics"] if t["topic"] == "/lidar/points")
r = {
    "update_every": every,
    "seconds": round(s["seconds"], 1),
    "clouds_received": clouds,
    "clouds_fused": s["clouds_fused"],
    "maps_published": s["maps_published"],
    "dropped": drops,
    "errors": errors,
    "publish_failures": s.get("publish_failures"),
    "latency_ms": s["latency"],
    "rss_mib_after_1_min": round(warm[0] / 1024, 1),
    "rss_mib_end": round(warm[-1] / 1024, 1),
    "rss_mib_max": round(max(warm) / 1024, 1),
    "subclusters": s["subclusters"],
}
json.dump(r, open(f"{out}/soak.json", "w"), indent=2)
print(json.dumps(r, indent=2))
PY
