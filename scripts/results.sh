#!/usr/bin/env bash
# Re-creates docs/results.md and its figures: `trav demo --ablation` on every built-in
# scenario, its report with the figure links pointed into docs/results/, followed by the
# hand-written discussion in docs/results-discussion.md.
set -euo pipefail
cd "$(dirname "$0")/.."
out=target/demo-results
cargo run --release --locked -q -p trav-cli -- demo --out "$out" --ablation "$@" > /dev/null
rm -rf docs/results
mkdir -p docs/results
for dir in "$out"/*/; do
  name=$(basename "$dir")
  [ -f "$dir/maps.png" ] || continue
  mkdir -p "docs/results/$name"
  cp "$dir/maps.png" "$dir/f05.png" "docs/results/$name/"
done
# The repository keeps the report without what only the plots need: the per-second
# curves of the seeds after the first (the plotted one), and the curves' per-class
# counts (the checkpoints keep theirs). target/demo-results/report.json has it all.
python3 - "$out/report.json" docs/results/report.json <<'PY'
import json, sys
report = json.load(open(sys.argv[1]))
for scenario in report:
    for k, run in enumerate(scenario["runs"]):
        for method in run["results"]:
            if k > 0:
                method["curve"] = []
            for sample in method["curve"]:
                sample.pop("by_class", None)
json.dump(report, open(sys.argv[2], "w"), separators=(",", ":"))
PY
{
  sed -E 's#\]\(([a-z-]+)/(maps|f05)\.png\)#](results/\1/\2.png)#' "$out/report.md"
  if [ -f docs/results-discussion.md ]; then
    echo
    cat docs/results-discussion.md
  fi
} > docs/results.md
echo "docs/results.md"
