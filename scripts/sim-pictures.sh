#!/usr/bin/env bash
# Re-creates crates/sim/docs/scenarios/NAME.png for every built-in scenario: the
# camera's view with that moment's LiDAR returns in class colours, beside the
# ground-truth class map with the drive (red) and the robot (yellow).
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --locked -p trav-cli
trav=./target/release/trav
for name in $("$trav" sim --list | awk '{print $1}'); do
    at=20
    [ "$name" = hill-steep ] && at=33   # on the hillside
    "$trav" sim --scenario "$name" --preview-time "$at" --preview "crates/sim/docs/scenarios/$name.png"
done
