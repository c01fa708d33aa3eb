#!/usr/bin/env python3
"""Read a DAgger run's curve.csv on the *validation* protocol and print, per
learner, its final validation success, its final label count and the labels
it needed to first reach validation success 0.85 and 0.9 (interpolated
between rounds; mean over the seeds that reached it, and how many did).

The rule runs/configs/dagger-gated.toml states: per gate, the threshold with
the fewest labels to reach 0.9 among those where at least 90% of the seeds
reach it; where none does, the highest final validation success. Standard
library only.

    python3 runs/tools/gate_selection.py runs/out/dagger-gated-validation/curve.csv
"""
import collections
import csv
import sys


def reach(curve, level):
    if curve[0][1] >= level:
        return curve[0][0]
    for (l0, s0), (l1, s1) in zip(curve, curve[1:]):
        if s0 < level <= s1:
            return l0 + (level - s0) / (s1 - s0) * (l1 - l0)
    return None


def main(path):
    runs = collections.defaultdict(lambda: collections.defaultdict(list))
    with open(path, newline="") as f:
        for r in csv.DictReader(f):
            if r["method"] == "dagger":
                runs[r["learner"]][r["seed"]].append((int(r["labels_total"]), float(r["val_success_rate"])))
    print("| learner | final validation success | final labels | labels to 0.85 (seeds) | labels to 0.9 (seeds) |")
    print("|---|---|---|---|---|")
    for name, seeds in runs.items():
        curves = list(seeds.values())
        fin = sum(c[-1][1] for c in curves) / len(curves)
        lab = sum(c[-1][0] for c in curves) / len(curves)
        cells = []
        for level in (0.85, 0.9):
            got = [x for x in (reach(c, level) for c in curves) if x is not None]
            mean = f"{sum(got) / len(got):.0f}" if got else "-"
            cells.append(f"{mean} ({len(got)}/{len(curves)})")
        print(f"| {name} | {fin:.3f} | {lab:.0f} | {cells[0]} | {cells[1]} |")


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit("usage: gate_selection.py CURVE_CSV")
    main(sys.argv[1])
