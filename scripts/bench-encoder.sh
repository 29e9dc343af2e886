#!/usr/bin/env bash
# Encoders: trav against PyTorch (CPU) on the same architecture, weights and patches,
# side by side in one run; also checks that both give the same latents.
# Usage: scripts/bench-encoder.sh [WEIGHTS] [REPEATS]   (default: the shipped weights, 5)
set -euo pipefail
cd "$(dirname "$0")/.."
weights=${1:-crates/encoder/weights/vae-default.safetensors}
repeats=${2:-5}
# shellcheck source=scripts/peers-env.sh
source scripts/peers-env.sh
"$TRAV_PYTHON" -m pip install --quiet --disable-pip-version-check -r scripts/bench-requirements.txt
cargo build --release --quiet -p trav-cli
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
"$TRAV_PYTHON" scripts/peers/encoder_bench.py --weights "$weights" --out "$dir" --repeats "$repeats"
./target/release/trav bench --only encoder --encoder-data "$dir" --repeats "$repeats" --json > "$dir/trav.json"
"$TRAV_PYTHON" - "$dir" <<'PY'
import json, sys
import numpy as np
d = sys.argv[1]
t = json.load(open(f"{d}/torch.json"))
ours = json.load(open(f"{d}/trav.json"))
vae = next(r for r in ours if r["name"].startswith("encoder.vae_") and "int8" not in r["name"])
int8 = next(r for r in ours if r["name"].startswith("encoder.vae_int8"))
hand = next(r for r in ours if r["name"].startswith("encoder.handcrafted"))
a = np.fromfile(f"{d}/torch_latents.f32", dtype=np.float32)
b = np.fromfile(f"{d}/trav_latents.f32", dtype=np.float32)
print(f"PyTorch {t['torch']} ({t['threads']} threads), {t['patches']} patches, arch {t['arch']}, medians of {t['repeats']}")
print("| encoder | patches/s | vs PyTorch |")
print("|---|---|---|")
print(f"| PyTorch, eval mode | {t['per_s']:.4g} | 1.0x |")
print(f"| trav VAE f32 (folded BN, im2col + GEMM) | {vae['per_s']:.4g} | {vae['per_s'] / t['per_s']:.2f}x |")
print(f"| trav VAE int8 ({int8['name'].split('_')[2]}) | {int8['per_s']:.4g} | {int8['per_s'] / t['per_s']:.2f}x |")
print(f"| trav hand-crafted | {hand['per_s']:.4g} | {hand['per_s'] / t['per_s']:.2f}x |")
print(f"latents: max |trav - PyTorch| = {np.abs(a - b).max():.2e} (max |latent| {np.abs(a).max():.2f})")
q = np.fromfile(f"{d}/trav_int8_latents.f32", dtype=np.float32).reshape(-1, t["arch"]["latent"])
ref = a.reshape(q.shape)
rel = np.linalg.norm(q - ref, axis=1).mean() / np.linalg.norm(ref, axis=1).mean()
print(f"int8 latents: mean |int8 - PyTorch| / mean |PyTorch| = {rel:.4f}")
PY
