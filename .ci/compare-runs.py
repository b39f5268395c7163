#!/usr/bin/env python3
"""Compare the outputs of two runs of the pipeline (used by .ci/slurm-smoke).

    compare-runs.py REFERENCE OTHER --results results/smoke --figures figures/smoke

Both runs must have made the same files under the results and figures folders, and each file
must be the same byte for byte, except where a file records how long something took:

- JSON files are compared as data without their top-level timing fields (tsdpipe.reports.tables.TIMING_KEYS);
  every other field (episode outcomes, frame counts, curves, ...) must be equal;
- manifest.json: its config and code fields, its list of artifacts, and the size and sha256 of
  every artifact compared byte for byte here (those of the JSON files above record timings);
- not compared (SKIP): the rules' stderr logs, checkpoint.pt (the resume state, which holds
  the training's wall time; the trained weights are policy.pt, compared byte for byte), and
  tables/cost.csv (the jobs' core-hours, nothing but timings).

Exits 1 on any difference, a file missing from one run, or a run lacking the main outputs.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from pathlib import Path

from tsdpipe.reports.tables import TIMING_KEYS, without_timings  # one list of timing fields

SKIP = {"logs/": "stderr logs of the rules", "checkpoint.pt": "resume state, holds the wall time",
        "tables/cost.csv": "core-hours of the jobs: timings only"}


def sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def files(root: Path, folders: list[str]) -> set[str]:
    found = set()
    for folder in folders:
        base = root / folder
        if base.is_dir():
            found |= {str(p.relative_to(root)) for p in base.rglob("*") if p.is_file()}
    return found


def skip_reason(rel: str, results: str) -> str | None:
    inner = rel[len(results) + 1:] if rel.startswith(results + "/") else None
    if inner is not None and inner.startswith("logs/"):
        return SKIP["logs/"]
    if rel.endswith("/checkpoint.pt"):
        return SKIP["checkpoint.pt"]
    if inner == "tables/cost.csv":
        return SKIP["tables/cost.csv"]
    return None


def differences(x, y, path: str = "") -> list[str]:
    """Paths (like .rows[0].frames) where two JSON values differ."""
    if isinstance(x, dict) and isinstance(y, dict):
        return [p for k in sorted(set(x) | set(y), key=str) for p in differences(x.get(k), y.get(k), f"{path}.{k}")]
    if isinstance(x, list) and isinstance(y, list) and len(x) == len(y):
        return [p for i, (u, v) in enumerate(zip(x, y)) for p in differences(u, v, f"{path}[{i}]")]
    return [] if x == y else [path or "."]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("reference", type=Path)
    parser.add_argument("other", type=Path)
    parser.add_argument("--results", required=True)
    parser.add_argument("--figures", required=True)
    args = parser.parse_args()
    ref, other, results = args.reference, args.other, args.results.rstrip("/")

    problems: list[str] = []
    a, b = files(ref, [results, args.figures]), files(other, [results, args.figures])
    problems += [f"only in {ref}: {p}" for p in sorted(a - b)]
    problems += [f"only in {other}: {p}" for p in sorted(b - a)]
    for pattern in ("/tables/frames.csv", "/tables/success.csv", "/saliency.h5", "/policy.pt", ".hdf5"):
        if not any(p.endswith(pattern) for p in a & b):
            problems.append(f"neither run made a *{pattern}")

    byte_equal: set[str] = set()
    manifests = []
    counts = {"bytes": 0, "json": 0, "skipped": 0}
    for rel in sorted(a & b):
        reason = skip_reason(rel, results)
        if reason:
            counts["skipped"] += 1
            if reason != SKIP["logs/"]:
                print(f"    skip  {rel}  ({reason})")
            continue
        if rel.endswith("manifest.json"):
            manifests.append(rel)
            continue
        if rel.endswith(".json"):
            x = without_timings(json.loads((ref / rel).read_text()))
            y = without_timings(json.loads((other / rel).read_text()))
            diff = differences(x, y)
            same = not diff
            kind = "json"
            if diff:  # a new timing field belongs in TIMING_KEYS; anything else is a real difference
                print(f"          differing fields: {', '.join(diff[:10])}{' ...' if len(diff) > 10 else ''}")
        else:
            same = sha256(ref / rel) == sha256(other / rel)
            kind = "bytes"
            if same:
                byte_equal.add(rel)
        counts[kind] += 1
        print(f"    {'same' if same else 'DIFF'}  {kind:5s} {rel}")
        if not same:
            problems.append(f"differs ({kind}): {rel}")

    for rel in manifests:
        x, y = (json.loads((root / rel).read_text()) for root in (ref, other))
        same = {k: v for k, v in x.items() if k != "artifacts"} == {k: v for k, v in y.items() if k != "artifacts"}
        same &= set(x.get("artifacts", {})) == set(y.get("artifacts", {}))
        same &= all(x["artifacts"][p] == y["artifacts"][p] for p in x.get("artifacts", {}) if p in byte_equal)
        counts["json"] += 1
        print(f"    {'same' if same else 'DIFF'}  json  {rel}  (config, code, artifacts compared byte for byte)")
        if not same:
            problems.append(f"differs (manifest): {rel}")

    print(f"    {counts['bytes']} files compared byte for byte, {counts['json']} JSON files as data without "
          f"timings, {counts['skipped']} not compared (logs, checkpoints)")
    for problem in problems:
        print(f"MISMATCH {problem}", file=sys.stderr)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
