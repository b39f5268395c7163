"""Speed benchmark of tsd.detect and the DTW kernel.

Usage: python benchmarks/tsd_speed.py [--quick]

Prints JIT warm-up, detect time on 200 demos x 300 frames (goal <= 0.3 s),
DTW ns per band cell (goal <= 10 ns), and scaling with demos and length.
"""

import argparse
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

import tsd
from tsd.align import band_radius, dtw, resample_uniform
from tsd.synthetic import make_demos


def demo_set(n_demos, n_frames, seed=0):
    """Planted demos resampled to exactly ``n_frames`` (timing only; hz kept at 20)."""
    demos = make_demos(n_demos=n_demos, seed=seed)
    return [resample_uniform(p, n_frames) for p in demos.positions]


def best_of(fn, repeats):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def band_cells(n, m, fraction):
    r = band_radius(n, m, fraction)
    centres = np.floor(np.arange(n) * (m - 1) / (n - 1) + 0.5)
    return int(np.sum(np.minimum(m - 1, centres + r) - np.maximum(0, centres - r) + 1))


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--quick", action="store_true", help="fewer scaling points")
    args = parser.parse_args()

    # cold compile: a fresh process with an empty numba cache directory
    with tempfile.TemporaryDirectory() as cache:
        code = ("import time, tsd; from tsd.synthetic import make_demos; d = make_demos(n_demos=3).positions; "
                "t = time.perf_counter(); tsd.detect(d); print(time.perf_counter() - t)")
        out = subprocess.run([sys.executable, "-c", code], env={**os.environ, "NUMBA_CACHE_DIR": cache},
                             capture_output=True, text=True, check=True)
        print(f"JIT warm-up, cold (empty numba cache, compile everything): {float(out.stdout):.2f} s")
    t0 = time.perf_counter()
    small = demo_set(3, 60)
    tsd.detect(small)
    print(f"JIT warm-up, first detect call in this process (numba cache load): {time.perf_counter() - t0:.2f} s")

    demos = demo_set(200, 300)
    elapsed = best_of(lambda: tsd.detect(demos), 3)
    print(f"tsd.detect, 200 demos x 300 frames: {elapsed:.3f} s (best of 3; goal <= 0.3 s)")

    rng = np.random.default_rng(0)
    x, y = rng.normal(size=(300, 3)), rng.normal(size=(330, 3))
    frac = tsd.TSDConfig().band_fraction
    dtw(x, y, band_fraction=frac)
    reps = 300
    per_call = best_of(lambda: [dtw(x, y, band_fraction=frac) for _ in range(reps)], 3) / reps
    cells = band_cells(300, 330, frac)
    print(f"DTW 300 x 330, band fraction {frac}: {cells} cells, {per_call * 1e6:.0f} us/call, "
          f"{per_call / cells * 1e9:.2f} ns per band cell incl. path (goal <= 10 ns)")

    print("\nscaling (best of 2, seconds)")
    print(f"{'demos':>6s} {'frames':>6s} {'detect_s':>9s} {'s/demo':>8s}")
    demo_counts = (25, 100, 400) if args.quick else (25, 50, 100, 200, 400)
    lengths = (100, 400, 800) if args.quick else (100, 200, 400, 800)
    for n in demo_counts:
        d = demo_set(n, 300)
        t = best_of(lambda: tsd.detect(d), 2)
        print(f"{n:6d} {300:6d} {t:9.3f} {t / n:8.4f}")
    for length in lengths:
        d = demo_set(100, length)
        t = best_of(lambda: tsd.detect(d), 2)
        print(f"{100:6d} {length:6d} {t:9.3f} {t / 100:8.4f}")


if __name__ == "__main__":
    main()
