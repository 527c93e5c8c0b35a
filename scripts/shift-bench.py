#!/usr/bin/env python3
"""The shift simulator's benchmark (docs/fleet.md §9, docs/performance.md "Shifts"): seeded
shifts of K robots, N groups and C chargers over 8 hours (benches/common/fleet.rs's sized
fleets), sigma = 0.1, each group known 30 minutes before its release, run by
`amr-planner simulate-shift --json` under every policy; prints a row per shift and the
means, the mean gap of `replan` to `hindsight`, and the shifts on which `replan` is below
each other policy. Each policy's planner wall time is read from simulate-shift's stderr.

    python3 scripts/shift-bench.py [--shifts 20] [--k 10] [--n 100] [--c 3] [--sigma 0.1]
        [--known-min 30] [--jobs 2] [--markdown]

`--jobs` runs that many shifts at once (the objectives do not depend on it: the solves are
work-limited; the planner wall times do).

Needs the release build (`make build`): target/release/amr-planner and
target/release/examples/fleet_instance.
"""
import argparse
import concurrent.futures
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


def run(req, seed):
    """simulate-shift --json on `req`: the policies, and each one's planner wall time (stderr)."""
    with tempfile.NamedTemporaryFile("w", suffix=".json") as f:
        json.dump(req, f)
        f.flush()
        out = subprocess.run([BIN, "simulate-shift", f.name, "--seed", str(seed), "--json"],
                             check=True, capture_output=True, text=True)
    policies = json.loads(out.stdout)["policies"]
    for line in out.stderr.splitlines():
        parts = line.split()
        if len(parts) == 3 and parts[0] == "planner_ms":
            policies[parts[1]]["planner_ms"] = float(parts[2])
    return policies


POLICIES = ["replan", "static", "dispatcher", "threshold", "hindsight"]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--shifts", type=int, default=20)
    ap.add_argument("--k", type=int, default=10)
    ap.add_argument("--n", type=int, default=100)
    ap.add_argument("--c", type=int, default=3)
    ap.add_argument("--sigma", type=float, default=0.1)
    ap.add_argument("--known-min", type=float, default=30.0)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--markdown", action="store_true", help="the table as docs/performance.md has it")
    args = ap.parse_args()
    rows = []
    head = ("| seed | " + " | ".join(POLICIES) + " | (replan − hindsight)/hindsight"
            + " | breaches replan/static | emergency replan/static | revisions | planner s replan/hindsight |")
    print(head if args.markdown else head.replace("|", " "))
    if args.markdown:
        print("|" + "---|" * (len(POLICIES) + 6))
    def one(seed):
        return run(scenario(args.k, args.n, args.c, seed, args.sigma, args.known_min), seed)

    with concurrent.futures.ThreadPoolExecutor(args.jobs) as pool:
        done = list(pool.map(one, range(1, args.shifts + 1)))
    for seed, p in enumerate(done, start=1):
        rows.append(p)
        r, s, h = p["replan"], p["static"], p["hindsight"]
        gap = (r["objective"]["total_ah"] - h["objective"]["total_ah"]) / h["objective"]["total_ah"]
        cells = ([str(seed)] + [f"{p[q]['objective']['total_ah']:.5f}" for q in POLICIES]
                 + [f"{100 * gap:+.1f} %", f"{r['reserve_breaches']}/{s['reserve_breaches']}",
                    f"{r['emergency_charges']}/{s['emergency_charges']}", str(r["revisions"]),
                    f"{r.get('planner_ms', 0) / 1e3:.1f}/{h.get('planner_ms', 0) / 1e3:.1f}"])
        print(("| " + " | ".join(cells) + " |") if args.markdown else "  ".join(cells), flush=True)
    print()
    for q in POLICIES:
        mean = statistics.mean(x[q]["objective"]["total_ah"] for x in rows)
        fade = statistics.mean(x[q]["fade_ah"] for x in rows)
        delay = statistics.mean(x[q]["delay_s"] for x in rows)
        br = sum(x[q]["reserve_breaches"] for x in rows)
        em = sum(x[q]["emergency_charges"] for x in rows)
        rev = statistics.mean(x[q]["revisions"] for x in rows)
        ms = statistics.mean(x[q].get("planner_ms", 0.0) for x in rows)
        print(f"{q:<11} mean objective {mean:.5f} Ah, fade {fade:.5f} Ah, delay {delay / 3600:.2f} h,"
              f" breaches {br}, emergency charges {em}, revisions {rev:.1f}, planner {ms / 1e3:.2f} s")
    gaps = [(x["replan"]["objective"]["total_ah"] - x["hindsight"]["objective"]["total_ah"])
            / x["hindsight"]["objective"]["total_ah"] for x in rows]
    print(f"mean (replan - hindsight)/hindsight {100 * statistics.mean(gaps):+.2f} % (target <= 5 %)")
    for q in ["static", "dispatcher", "threshold"]:
        below = sum(x["replan"]["objective"]["total_ah"] < x[q]["objective"]["total_ah"]
                    for x in rows)
        print(f"replan below {q:<11} on {below} of {len(rows)} shifts")
    return 0


if __name__ == "__main__":
    sys.exit(main())
