#!/usr/bin/env python3
"""The shift simulator's benchmark (docs/fleet.md §9, docs/performance.md "Shifts"): seeded
shifts of K robots, N groups and C chargers over 8 hours (benches/common/fleet.rs's sized
fleets), sigma = 0.1, each group known 30 minutes before its release, run by
`amr-planner simulate-shift --json` under every policy; prints a row per shift and the
means, and the share of shifts on which `replan` is below each other policy.

    python3 scripts/shift-bench.py [--shifts 20] [--k 10] [--n 100] [--c 3] [--sigma 0.1]

Needs the release build (`make build`): target/release/amr-planner and
target/release/examples/fleet_instance.
"""
import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time

ROOT = __file__.rsplit("/scripts/", 1)[0]
BIN = f"{ROOT}/target/release/amr-planner"
INSTANCE = f"{ROOT}/target/release/examples/fleet_instance"


def scenario(k, n, c, seed, sigma, lead_min):
    out = subprocess.run([INSTANCE, str(k), str(n), str(c), str(seed)],
                         check=True, capture_output=True, text=True).stdout
    req = json.loads(out)
    for g in req["task_groups"]:
        g["known_at_s"] = max(0.0, g["release_s"] - 60.0 * lead_min)
    req["noise"] = {"energy_sigma": sigma}
    return req


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--shifts", type=int, default=20)
    ap.add_argument("--k", type=int, default=10)
    ap.add_argument("--n", type=int, default=100)
    ap.add_argument("--c", type=int, default=3)
    ap.add_argument("--sigma", type=float, default=0.1)
    ap.add_argument("--known-min", type=float, default=30.0)
    args = ap.parse_args()
    policies = ["replan", "static", "dispatcher", "threshold"]
    rows = []
    print("seed " + " ".join(f"{p:>11}" for p in policies)
          + "  revisions  breaches(r/s)  emergency(r/s)  planner_s")
    for seed in range(1, args.shifts + 1):
        req = scenario(args.k, args.n, args.c, seed, args.sigma, args.known_min)
        with tempfile.NamedTemporaryFile("w", suffix=".json") as f:
            json.dump(req, f)
            f.flush()
            t0 = time.time()
            out = subprocess.run([BIN, "simulate-shift", f.name, "--seed", str(seed), "--json"],
                                 check=True, capture_output=True, text=True).stdout
            wall = time.time() - t0
        p = json.loads(out)["policies"]
        rows.append(p)
        r, s = p["replan"], p["static"]
        print(f"{seed:>4} " + " ".join(f"{p[q]['objective']['total_ah']:>11.5f}" for q in policies)
              + f"  {r['revisions']:>9}  {r['reserve_breaches']:>5}/{s['reserve_breaches']:<5}"
              + f"  {r['emergency_charges']:>6}/{s['emergency_charges']:<6}  {wall:>9.1f}",
              flush=True)
    print()
    for q in policies:
        mean = statistics.mean(x[q]["objective"]["total_ah"] for x in rows)
        print(f"mean objective {q:<11} {mean:.5f} Ah")
    for q in policies[1:]:
        below = sum(x["replan"]["objective"]["total_ah"] < x[q]["objective"]["total_ah"]
                    for x in rows)
        print(f"replan below {q:<11} on {below} of {len(rows)} shifts")
    return 0


if __name__ == "__main__":
    sys.exit(main())
