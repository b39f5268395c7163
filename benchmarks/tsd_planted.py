"""Planted-segment benchmark: per-class precision / recall / F1 of tsd.detect.

Usage: python benchmarks/tsd_planted.py [--demos 50] [--seed 0]

Floors (default scenario): F1 >= 0.8 for precise and agile; rests and the
all-transitional control flagged on <= 5 % of frames.  Exit status 1 if a floor fails.
"""

import argparse
import sys
import time

import tsd
from tsd.synthetic import flagged_fraction, make_demos, score_masks

TOLERANCE_FRAMES = 2


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--demos", type=int, default=50)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    ok = True
    print(f"boundary tolerance: {TOLERANCE_FRAMES} frames; {args.demos} demos; seed {args.seed}")
    print(f"{'scenario':18s} {'class':8s} {'precision':>9s} {'recall':>7s} {'F1':>6s} {'flagged':>8s}")
    for scenario in ("pick_avoid_place", "all_transitional"):
        demos = make_demos(scenario, n_demos=args.demos, seed=args.seed)
        t0 = time.perf_counter()
        sal = tsd.detect(demos.positions, hz=demos.hz)
        elapsed = time.perf_counter() - t0
        for name, pred, truth in (("precise", sal.precise, demos.precise_masks),
                                  ("agile", sal.agile, demos.agile_masks)):
            s = score_masks(pred, truth, TOLERANCE_FRAMES)
            frac = flagged_fraction(pred)
            print(f"{scenario:18s} {name:8s} {s['precision']:9.3f} {s['recall']:7.3f} {s['f1']:6.3f} {frac:8.3f}")
            if scenario == "pick_avoid_place" and s["f1"] < 0.8:
                ok = False
        either = [p | a for p, a in zip(sal.precise, sal.agile)]
        rest = flagged_fraction(either, demos.rest_masks)
        total = flagged_fraction(either)
        print(f"{scenario:18s} rests flagged {rest:.3f}; any class flagged {total:.3f}; "
              f"frames {sum(map(len, demos.positions))}; detect {elapsed:.2f} s")
        if rest > 0.05 or (scenario == "all_transitional" and total > 0.05):
            ok = False
    print("floors:", "PASS" if ok else "FAIL")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
