#!/usr/bin/env bash
# The camera-coverage ablation of docs/results.md: park, hill-steep and lake as built in,
# but with six cameras around the robot (robot.camera_headings every 60°) instead of
# the one forward camera, through `trav demo` (first seed). Writes target/rig-demo/.
# The held-out check beside it: the same rig on data/worlds/tuning/ with `--tuning`
# (writes target/rig-tuning-demo/).
# Usage: scripts/rig-ablation.sh [--tuning] [trav demo options…]
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --locked -q -p trav-cli
if [ "${1:-}" = --tuning ]; then
  shift
  worlds=target/rig-tuning-worlds
  rm -rf "$worlds" && mkdir -p "$worlds"
  for w in data/worlds/tuning/*.toml; do
    sed "s#\.\./\.\./textures/#$PWD/data/textures/#g" "$w" > "$worlds/$(basename "$w")"
    printf '\n[robot]\ncamera_headings = [0.0, 60.0, 120.0, 180.0, 240.0, 300.0]\n' >> "$worlds/$(basename "$w")"
  done
  exec target/release/trav demo --world "$worlds" --seeds 1 --out target/rig-tuning-demo "$@"
fi
worlds=target/rig-worlds
rm -rf "$worlds"
mkdir -p "$worlds/base"
textures="$PWD/data/textures/"
# The copies live elsewhere, so their relative texture paths become absolute; hill-steep
# builds on hill, which goes beside them (not a scenario of its own here).
sed "s#\.\./textures/#$textures#g" data/worlds/hill.toml > "$worlds/base/hill.toml"
for w in park hill-steep lake; do
  sed -e "s#\.\./textures/#$textures#g" -e 's#^base = "hill.toml"#base = "base/hill.toml"#' \
    "data/worlds/$w.toml" > "$worlds/$w.toml"
  printf '\n[robot]\ncamera_headings = [0.0, 60.0, 120.0, 180.0, 240.0, 300.0]\n' >> "$worlds/$w.toml"
done
target/release/trav demo --world "$worlds" --seeds 1 --out target/rig-demo "$@"
