#!/usr/bin/env python3
"""Equivalence fixtures for crates/birch: scikit-learn's Birch on known datasets.

For each case writes OUT/<name>.json with the inputs (float32-representable, so the
Rust model, which takes f32 samples, sees exactly the same numbers), the parameters,
and scikit-learn's results: subcluster_centers_, the training labels_ (nearest
subcluster of every sample after fitting) and predict() on separate queries.

Usage: birch_fixtures.py OUT_DIR
"""
import json
import os
import sys

import numpy as np
import sklearn
from sklearn.cluster import Birch


def f32(a):
    return np.asarray(a, dtype=np.float32).astype(np.float64)


def blobs(rng, n, dim, k, spread, noise):
    centers = rng.normal(0, spread, (k, dim))
    return f32(centers[rng.integers(0, k, n)] + rng.normal(0, noise, (n, dim))), centers


def cases():
    rng = np.random.default_rng(20251213)
    out = []
    for dim, n, k, spread, noise, params in [
        (2, 600, 5, 4.0, 0.5, [(0.3, 50), (0.8, 5)]),
        (8, 800, 8, 3.0, 0.4, [(0.5, 50), (1.5, 10)]),
        (32, 1000, 20, 3.0, 0.3, [(1.5, 50), (2.0, 20), (1.25, 3)]),
    ]:
        x, centers = blobs(rng, n, dim, k, spread, noise)
        q = f32(np.concatenate([
            centers[rng.integers(0, k, 250)] + rng.normal(0, noise, (250, dim)),
            rng.normal(0, spread * 3, (50, dim)),
        ]))
        for threshold, bf in params:
            out.append((f"blobs{dim}d_t{threshold}_b{bf}", x, q, threshold, bf))
    u = f32(rng.random((500, 8)))
    out.append(("uniform8d_t0.3_b8", u, f32(rng.random((300, 8))), 0.3, 8))
    out.append(("uniform8d_t0.6_b50", u, f32(rng.random((300, 8))), 0.6, 50))
    base = f32(rng.normal(0, 1, (3, 4)))
    dup = base[rng.integers(0, 3, 200)]
    out.append(("duplicates4d_t0.1_b3", dup, f32(np.concatenate([base, rng.normal(0, 1, (50, 4))])), 0.1, 3))
    out.append(("single5d_t0.5_b50", f32(rng.normal(0, 1, (1, 5))), f32(rng.normal(0, 1, (20, 5))), 0.5, 50))
    # Points 2 apart: a pair merges with radius exactly 1.0 (== threshold merges,
    # 0.999 does not). Small integers keep every operation exact in any order.
    grid = np.array([[2.0 * i, 2.0 * j] for i in range(8) for j in range(8)])
    grid = grid[rng.permutation(len(grid))]
    qg = f32(rng.integers(-1, 16, (100, 2)) + 0.5)
    for t in (1.0, 0.999):
        out.append((f"at_threshold2d_t{t}_b4", grid, qg, t, 4))
    line = np.array([[float(i), 0.0, 0.0] for i in range(40)])
    out.append(("at_threshold_line3d_t0.5_b50", line, f32(line[::3] + 0.25), 0.5, 50))
    return out


def main():
    out_dir = sys.argv[1]
    os.makedirs(out_dir, exist_ok=True)
    for name, x, q, threshold, bf in cases():
        model = Birch(threshold=threshold, branching_factor=bf, n_clusters=None).fit(x)
        doc = {
            "name": name,
            "sklearn": sklearn.__version__,
            "threshold": threshold,
            "branching_factor": bf,
            "dim": int(x.shape[1]),
            "samples": [[float(np.float32(v)) for v in row] for row in x],
            "centers": model.subcluster_centers_.tolist(),
            "labels": model.labels_.tolist(),
            "queries": [[float(np.float32(v)) for v in row] for row in q],
            "predict": model.predict(q).tolist(),
        }
        with open(os.path.join(out_dir, name + ".json"), "w") as f:
            json.dump(doc, f, separators=(",", ":"))
        print(f"{name}: {len(x)} samples -> {len(doc['centers'])} subclusters")


if __name__ == "__main__":
    main()
