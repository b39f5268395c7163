"""Planted-segment benchmark: per-class precision / recall / F1 of tsd.detect, rests and controls.

Usage: python benchmarks/tsd_planted.py [--demos 20 50 200] [--seed 0]

Cases (generator: tsd.synthetic.make_demos):

* pick-and-place family: "pick_carry_place_return" (start rest, slow departure, pick,
  carry past an obstacle, place at a fixture, return, slow final approach, end rest) with
  a shared home pose, long rests of lengths varying 0.2-4 s between demos, short rests
  (0.1-0.3 s), homes not shared, a quick final settle (0.5-1.5 cm), a gap shared within
  1 mm threaded at 0.12-0.2 m/s on the way to the placement; and the older "pick_avoid_place";
* controls without precise or agile phases: "via_transit" (home -> via points varying
  0.5, 2 and 5 cm between demos, passed at 0.1-0.2 m/s -> home), the same through one
  common waypoint passed at 0.15-0.3 m/s, "crossing" (fast straight moves from different
  directions through one point shared within 1 mm, passed at 0.1-0.2 m/s) and
  "all_transitional" (a pause at an unconverged via point).

Floors: pick-and-place family precise and agile F1 >= 0.85, start-rest and end-rest frames
flagged (precise or agile) <= 5 % each; controls <= 5 % of all frames flagged.  Exit status 1
if a floor fails.
"""

import argparse
import sys
import time

import tsd
from tsd.synthetic import flagged_fraction, make_demos, score_masks

TOLERANCE_FRAMES = 2
F1_FLOOR = 0.85
FLAGGED_CEILING = 0.05
LONG_RESTS = dict(start_rest_s=(0.2, 4.0), end_rest_s=(0.2, 4.0))
PICK_AND_PLACE = (
    ("shared home", "pick_carry_place_return", {}),
    ("long rests", "pick_carry_place_return", LONG_RESTS),
    ("short rests", "pick_carry_place_return", dict(start_rest_s=(0.1, 0.3), end_rest_s=(0.1, 0.3))),
    ("homes not shared", "pick_carry_place_return", dict(shared_home=False, **LONG_RESTS)),
    ("quick settle", "pick_carry_place_return", dict(final_approach_m=(0.005, 0.015), **LONG_RESTS)),
    ("gap at speed", "pick_carry_place_return", dict(common_waypoint=True)),
    ("pick_avoid_place", "pick_avoid_place", {}),
)
CONTROLS = (
    ("via 0.5-5 cm", "via_transit", dict(via_spread_m=(0.005, 0.02, 0.05))),
    ("common waypoint", "via_transit", dict(via_spread_m=(0.01, 0.03, 0.02), common_waypoint=True,
                                            **LONG_RESTS)),
    ("via, not shared", "via_transit", dict(via_spread_m=(0.005, 0.02, 0.05), shared_home=False)),
    ("crossing at speed", "crossing", {}),
    ("all_transitional", "all_transitional", {}),
)


def evaluate(scenario: str, options: dict, n_demos: int, seed: int) -> dict:
    """Detect on one planted set; the figures the floors are about."""
    demos = make_demos(scenario, n_demos=n_demos, seed=seed, **options)
    t0 = time.perf_counter()
    sal = tsd.detect(demos.positions, hz=demos.hz)
    seconds = time.perf_counter() - t0
    either = [p | a for p, a in zip(sal.precise, sal.agile)]
    return {"precise": score_masks(sal.precise, demos.precise_masks, TOLERANCE_FRAMES),
            "agile": score_masks(sal.agile, demos.agile_masks, TOLERANCE_FRAMES),
            "start_rest": flagged_fraction(either, demos.start_rest_masks),
            "end_rest": flagged_fraction(either, demos.end_rest_masks),
            "precise_flagged": flagged_fraction(sal.precise),
            "flagged": flagged_fraction(either), "seconds": seconds}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--demos", type=int, nargs="+", default=[20, 50, 200])
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    ok = True
    print(f"boundary tolerance {TOLERANCE_FRAMES} frames; seed {args.seed}; floors: F1 >= {F1_FLOOR}, "
          f"rests and controls flagged <= {FLAGGED_CEILING}")
    print(f"{'demos':>5s} {'case':17s} {'P prec':>6s} {'P rec':>6s} {'P F1':>6s} {'A F1':>6s} "
          f"{'start':>6s} {'end':>6s} {'precise':>7s} {'any':>6s} {'detect':>7s}  floors")
    for n in args.demos:
        for family, cases in (("pick", PICK_AND_PLACE), ("control", CONTROLS)):
            for name, scenario, options in cases:
                r = evaluate(scenario, options, n, args.seed)
                rests_ok = r["start_rest"] <= FLAGGED_CEILING and r["end_rest"] <= FLAGGED_CEILING
                if family == "pick":
                    passed = rests_ok and r["precise"]["f1"] >= F1_FLOOR and r["agile"]["f1"] >= F1_FLOOR
                else:
                    passed = rests_ok and r["flagged"] <= FLAGGED_CEILING
                ok &= passed
                p = r["precise"]
                f1_p = f"{p['f1']:6.3f}" if family == "pick" else f"{'-':>6s}"
                f1_a = f"{r['agile']['f1']:6.3f}" if family == "pick" else f"{'-':>6s}"
                print(f"{n:5d} {name:17s} {p['precision']:6.3f} {p['recall']:6.3f} {f1_p} {f1_a} "
                      f"{r['start_rest']:6.3f} {r['end_rest']:6.3f} {r['precise_flagged']:7.3f} "
                      f"{r['flagged']:6.3f} {r['seconds']:6.2f}s  {'ok' if passed else 'FAIL'}")
    print("floors:", "PASS" if ok else "FAIL")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
