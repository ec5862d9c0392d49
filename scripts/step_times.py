#!/usr/bin/python3
"""Where the device's slow steps go, from csslam_run --trajectory_dir's CONFIG_steps.csv.

  /usr/bin/python3 scripts/step_times.py DIR/CONFIG_steps.csv [...]

Per file: the steps' solve time median and p99 (nearest rank: the ceil(0.99 n)-th
fastest), the steps that relinearized the core inside their solve, and two lower
bounds of the p99: had those relinearizations cost only their dense factorization
(the summary prior's block, which no assembly avoids; per step solve -
relinearization + dense factorization), and had they cost nothing (solve -
relinearization). Standard library only.
"""
import csv
import math
import sys


def percentile(values, q):
    ordered = sorted(values)
    return ordered[max(0, math.ceil(q * len(ordered)) - 1)]


def report(path):
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        print("%s: no steps" % path)
        return
    solve = [1e3 * float(r["device_solve_time_s"]) for r in rows]
    relin = [1e3 * float(r["relinearization_time_s"]) for r in rows]
    dense = [1e3 * float(r["dense_factorization_time_s"]) for r in rows]
    inline = [i for i, r in enumerate(rows) if int(r["core_relinearizations"]) > 0]
    bound = [s - r + d for s, r, d in zip(solve, relin, dense)]
    free = [s - r for s, r in zip(solve, relin)]
    print("%s: %d steps, solve median %.2f p99 %.2f ms" %
          (path, len(rows), percentile(solve, 0.5), percentile(solve, 0.99)))
    if inline:
        print("  %d relinearized inside the solve: solve median %.2f, relinearization median "
              "%.2f, its dense factorization median %.2f max %.2f ms" %
              (len(inline), percentile([solve[i] for i in inline], 0.5),
               percentile([relin[i] for i in inline], 0.5),
               percentile([dense[i] for i in inline], 0.5), max(dense[i] for i in inline)))
    print("  p99 lower bound (relinearization = its dense factorization): %.2f ms; "
          "steps above 2 ms at that bound: %d" %
          (percentile(bound, 0.99), sum(1 for b in bound if b > 2.0)))
    print("  p99 lower bound (relinearization free): %.2f ms; steps above 2 ms: %d" %
          (percentile(free, 0.99), sum(1 for b in free if b > 2.0)))


if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    for name in sys.argv[1:]:
        report(name)
