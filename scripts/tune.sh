#!/usr/bin/env bash
# Chooses a parameter of the traversability layer on a held-out world,
# data/worlds/tuning/meadow.toml — never one of the scenarios `trav demo` reports, and
# painted with textures none of them uses. Prints, per value, the method's f0.5 at each
# checkpoint of the driven set (road, then road + meadow) as `trav eval` scores it.
# Usage: [PARAM=key] [ENCODER=vae|handcrafted] scripts/tune.sh [value ...]
# PARAM is a key of [traversability] (default epsilon: the latent distance at which a
# window's score reaches 0; values 1.5 2 3 4 5 6 8); e.g. PARAM=kernel_sigma with
# values 0.3 0.5 0.7 1.0. Other parameters keep their defaults.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --locked -q -p trav-cli
trav=target/release/trav
work=target/tune
mkdir -p "$work"
world=data/worlds/tuning/meadow.toml
if [ ! -d "$work/bag" ] || [ "$world" -nt "$work/bag" ]; then
  rm -rf "$work/bag"
  "$trav" sim --world "$world" --out "$work/bag" > /dev/null
fi
encoder=${ENCODER:-vae}
param=${PARAM:-epsilon}
values=("$@")
if [ ${#values[@]} -eq 0 ]; then
  [ "$param" = epsilon ] || { echo "give the values of $param to try" >&2; exit 2; }
  values=(1.5 2 3 4 5 6 8)
fi
# The hand-crafted features' distances are on another scale: their ε unless swept.
extra=""
if [ "$encoder" = handcrafted ] && [ "$param" != epsilon ]; then extra="epsilon = 0.75\n"; fi
run() {
  local e=$1
  local name="$encoder-$param-$e"
  printf '[map]\nfollow_robot = false\ncenter = [30.0, 20.0]\nlength = [60.0, 40.0]\n[experience]\nencoder = "%s"\n[traversability]\n%b%s = %s\n' "$encoder" "$extra" "$param" "$e" > "$work/$name.toml"
  "$trav" run "$work/bag" --config "$work/$name.toml" --out "$work/run-$name" > /dev/null
  "$trav" eval "$work/bag" --maps "$work/run-$name" --config "$work/$name.toml" --json > "$work/eval-$name.json"
}
# Two at a time: two cores.
for ((i = 0; i < ${#values[@]}; i += 2)); do
  run "${values[i]}" &
  if [ $((i + 1)) -lt ${#values[@]} ]; then run "${values[i + 1]}" & fi
  wait
done
for e in "${values[@]}"; do
  "${TRAV_PYTHON:-python3}" - "$work/eval-$encoder-$param-$e.json" "$encoder, $param $e" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))["results"][0]
cps = ", ".join(f"{' + '.join(c['driven'])}: {c['scores']['f05']:.3f}" for c in r["checkpoints"])
last = r["last"]["scores"]
print(f"{sys.argv[2]:>20}: {cps}  (end: precision {last['precision']:.3f}, recall {last['recall']:.3f})")
PY
done
