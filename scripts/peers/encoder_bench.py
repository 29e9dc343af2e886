#!/usr/bin/env python3
"""PyTorch peer for the VAE encoder: the same architecture and weights, on the CPU.

Writes DIR/patches.f32 (random patches in trav's layout: 4x16x16 f32, channel-major,
r g b in [0,1] and absolute elevation in metres), copies the weights to
DIR/weights.safetensors, runs the encoder in PyTorch (eval mode, BatchNorm not folded —
the way a PyTorch user runs it), times it and writes DIR/torch_latents.f32 and
DIR/torch.json.  `trav bench --only encoder --encoder-data DIR` then times trav on the
same patches and weights and writes DIR/trav_latents.f32 for comparison.
"""
import argparse, json, shutil, time
import numpy as np
import torch
from torch import nn
from safetensors import safe_open


class Encoder(nn.Module):
    def __init__(self, channels, latent):
        super().__init__()
        mods, c = [], 4
        for out in channels:
            mods += [nn.Conv2d(c, out, 4, 2, 1, bias=False), nn.BatchNorm2d(out, eps=1e-5), nn.ReLU()]
            c = out
        self.conv = nn.Sequential(*mods)
        self.mu = nn.Linear(c * 4, latent)

    def forward(self, x):
        return self.mu(self.conv(x).flatten(1))


def load(path):
    with safe_open(path, "pt") as f:
        meta = f.metadata()
        arch = json.loads(meta["arch"])
        enc = Encoder(arch["channels"], arch["latent"]).eval()
        state = {}
        for i in range(3):
            state[f"conv.{3 * i}.weight"] = f.get_tensor(f"enc.conv{i}.weight")
            for part in ("weight", "bias", "running_mean", "running_var"):
                state[f"conv.{3 * i + 1}.{part}"] = f.get_tensor(f"enc.bn{i}.{part}")
        state["mu.weight"] = f.get_tensor("enc.mu.weight")
        state["mu.bias"] = f.get_tensor("enc.mu.bias")
    missing = enc.load_state_dict(state, strict=False)
    assert not missing.unexpected_keys, missing
    return enc, arch


def normalise(p):
    x = p.copy()
    x[:, :3] = (x[:, :3] - 0.5) / 0.25
    h = x[:, 3].astype(np.float64)
    x[:, 3] = ((h - h.mean(axis=(1, 2), keepdims=True)) / 0.1).astype(np.float32)
    return x


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--weights", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--patches", type=int, default=8192)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=5)
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    rng = np.random.default_rng(0)
    p = rng.random((a.patches, 4, 16, 16), dtype=np.float32)
    p[:, 3] = p[:, 3] * 0.5 + rng.uniform(-30, 30, (a.patches, 1, 1)).astype(np.float32)
    p.tofile(f"{a.out}/patches.f32")
    shutil.copy(a.weights, f"{a.out}/weights.safetensors")
    enc, arch = load(a.weights)
    times = []
    with torch.inference_mode():
        for _ in range(a.repeats + 1):
            t = time.perf_counter()
            z = enc(torch.from_numpy(normalise(p)))  # normalisation is part of the work
            times.append(time.perf_counter() - t)
    times = sorted(times[1:])
    z.numpy().astype(np.float32).tofile(f"{a.out}/torch_latents.f32")
    med = times[len(times) // 2]
    json.dump({"torch": torch.__version__, "threads": a.threads, "patches": a.patches,
               "arch": arch, "median_s": med, "per_s": a.patches / med, "repeats": a.repeats},
              open(f"{a.out}/torch.json", "w"))


if __name__ == "__main__":
    main()
