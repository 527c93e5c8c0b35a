#!/usr/bin/env python3
"""Times whole `amr-planner solve` runs of the speed targets' requests (docs/performance.md,
"The life aim"): each file RUNS times in turn, the medians of the result's solver.total_ms
and of the process's wall time.

  python3 scripts/time-solves.py [--runs 15] [--binary target/release/amr-planner] [FILE ...]

Without files it times benches/requests/*.json.
"""

import json
import statistics
import subprocess
import sys
import time
from pathlib import Path


def main(argv):
    runs, binary, files = 15, "target/release/amr-planner", []
    args = iter(argv[1:])
    for a in args:
        if a == "--runs":
            runs = int(next(args))
        elif a == "--binary":
            binary = next(args)
        else:
            files.append(Path(a))
    files = files or sorted(Path("benches/requests").glob("*.json"))
    print("| request | total_ms median (min–max) | wall median (ms) |")
    print("|---|---|---|")
    for f in files:
        total, wall = [], []
        for _ in range(runs):
            t = time.perf_counter()
            out = subprocess.run([binary, "solve", str(f)], capture_output=True, check=True)
            wall.append((time.perf_counter() - t) * 1e3)
            total.append(json.loads(out.stdout)["solver"]["total_ms"])
        print(f"| {f.name} | {statistics.median(total):.1f} ({min(total):.1f}–{max(total):.1f}) "
              f"| {statistics.median(wall):.1f} |")
    with open("/proc/loadavg") as la:
        print(f"\nload average: {' '.join(la.read().split()[:3])}")


if __name__ == "__main__":
    sys.exit(main(sys.argv))
