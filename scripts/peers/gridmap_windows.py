#!/usr/bin/env python3
"""Peer for `trav bench`'s sliding-window figure: NumPy, as a Python user of the
method extracts every 16x16 window (step 2) of a 4-layer map today
(sliding_window_view, then a contiguous copy, as shared/peers/reference_stack.py does).

Prints one JSON object: the median time over --repeats runs and window cells/s.
"""
import argparse
import json
import time

import numpy as np


def windows(grid, n, step):
    v = np.lib.stride_tricks.sliding_window_view(grid, (n, n), axis=(0, 1))[::step, ::step]
    return np.ascontiguousarray(v.reshape(-1, grid.shape[2], n, n))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--cells", type=int, default=1000)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    grid = rng.random((args.cells, args.cells, 4), dtype=np.float32)
    windows(grid, 16, 2)  # warm up
    times = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        w = windows(grid, 16, 2)
        times.append(time.perf_counter() - t0)
    times.sort()
    median = times[len(times) // 2]
    print(json.dumps({
        "name": f"numpy.sliding_window_16x16_step2_read_4_layers_{args.cells}x{args.cells}",
        "numpy": np.__version__,
        "windows": int(w.shape[0]),
        "median_s": median,
        "per_s": w.shape[0] * 256 / median,
    }))


if __name__ == "__main__":
    main()
