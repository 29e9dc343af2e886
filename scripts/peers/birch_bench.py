#!/usr/bin/env python3
"""Peer for `trav bench`'s BIRCH figures: scikit-learn's Birch on the same data.

Writes the data it times (float32, little-endian, row-major) to OUT so that
`trav bench --birch-data OUT` times trav on exactly the same vectors:
  OUT/samples.f32  20 000 x 32: reference_stack.py's mixture of 20 blobs
  OUT/queries.f32  60 000 x 32: the same mixture
  OUT/meta.json    shapes, thresholds and scikit-learn's timings (medians)
Prints meta.json.
"""
import argparse
import json
import os
import time

import numpy as np
import sklearn
from sklearn.cluster import Birch

# Thresholds of the runs: the reference stack's 0.5 (nearly one subcluster per
# sample), and two that give about 10 000 and about 1 000 subclusters on this data.
INSERT_THRESHOLDS = [0.5, 1.35, 1.67]
NEAREST_THRESHOLDS = [1.67, 1.35]


def median_time(f, repeats):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        f()
        times.append(time.perf_counter() - t0)
    times.sort()
    return times[len(times) // 2]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", required=True)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--n", type=int, default=20000)
    ap.add_argument("--queries", type=int, default=60000)
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    rng = np.random.default_rng(0)
    dim = 32
    centers = rng.normal(0, 3, (20, dim))
    x = (centers[rng.integers(0, 20, args.n)] + rng.normal(0, 0.3, (args.n, dim))).astype(np.float32)
    q = (centers[rng.integers(0, 20, args.queries)] + rng.normal(0, 0.3, (args.queries, dim))).astype(np.float32)
    x.astype("<f4").tofile(os.path.join(args.out, "samples.f32"))
    q.astype("<f4").tofile(os.path.join(args.out, "queries.f32"))
    x64, q64 = x.astype(np.float64), q.astype(np.float64)
    meta = {"sklearn": sklearn.__version__, "dim": dim, "samples": args.n, "queries": args.queries,
            "repeats": args.repeats, "insert": [], "nearest": []}
    models = {}
    for t in INSERT_THRESHOLDS:
        holder = {}

        def fit():
            holder["m"] = Birch(threshold=t, branching_factor=50, n_clusters=None, compute_labels=False).fit(x64)

        s = median_time(fit, args.repeats)
        models[t] = holder["m"]
        meta["insert"].append({"threshold": t, "subclusters": int(holder["m"].subcluster_centers_.shape[0]),
                               "median_s": s, "per_s": args.n / s})
    one = Birch(threshold=0.5, branching_factor=50, n_clusters=None, compute_labels=False)
    k = 300
    t0 = time.perf_counter()
    for i in range(k):
        one.partial_fit(x64[i:i + 1])
    meta["insert_one_at_a_time_per_s"] = k / (time.perf_counter() - t0)
    for t in NEAREST_THRESHOLDS:
        m = models[t]
        s = median_time(lambda: m.predict(q64), args.repeats)
        meta["nearest"].append({"threshold": t, "subclusters": int(m.subcluster_centers_.shape[0]),
                                "median_s": s, "per_s": args.queries / s})
    with open(os.path.join(args.out, "meta.json"), "w") as f:
        json.dump(meta, f, indent=1)
    print(json.dumps(meta, indent=1))


if __name__ == "__main__":
    main()
