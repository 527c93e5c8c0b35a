#!/usr/bin/env python3
"""Compares our Rust re-implementation of three NREL BLAST-Lite cell models (`amr-planner
cell-life`) with the real `blast-lite` 1.1.1 package, on the SOC profiles of real plans.

  python scripts/cells/compare.py BIN [--workers 2] [--out DIR] [--blast-only]

BIN is the release binary. The script
  1. writes seeded plan requests (SEED, so every run is the same): one per combination of
     `decisions` (paper, per_group) and `objective.charge_timing` (after_tasks,
     just_in_time), N = 3-6 task groups (each N once), 3000-19000 m, 7200-14400 s, every
     other field at its default; each one twice when a cell needs another temperature
     (`vehicle.temperature_c`, see below);
  2. solves each with `BIN solve FILE` and takes the plan's and the baseline's schedule;
  3. for every (schedule, cell) builds the SOC profile here, independently of the Rust one
     (`block` below: the spec), and runs blast-lite on it twice:
       (a) threshold_time = Y1 years, threshold_capacity = 1 - F   -> q  = outputs["q"][-1]
       (b) threshold_time = 30 years, threshold_capacity = 1 - F2  -> years = t_days[-1] / 365
     and runs `BIN cell-life` on the same schedule with the same thresholds;
  4. prints a table and exits 1 unless every row has |q_ours - q_blast| <= 0.001 and
     |years_ours - years_blast| <= 0.02 * years_blast (the issue's criteria). A row also
     fails ("SETUP") when blast's own run shows the thresholds no longer test what they are
     meant to: (a) must stop on Y1 (not on 1 - F) with a fade of at least 0.002 (twice the
     tolerance), (b) must stop on 1 - F2 before the 30-year cap.
`--blast-only` skips our side (to time blast-lite, or before `cell-life` exists); `--out DIR`
keeps the requests, solve results and cell-life inputs there.

The profile (the spec our Rust follows): the schedule rows' segments end to end from t = 0,
per row drive (drive_s, linear soc_start -> soc_after_tasks), charge (charge_s, linear up to
soc_after_charge), idle (idle_s, flat); a row that idles before charging (charge_start_s not
null and charge_start_s - (start_s + drive_s) > 0.5 * idle_s) is drive, idle (flat at
soc_after_tasks), charge. Zero-length segments are skipped. H = the horizon, n = ceil(86400 /
H) repeats make a block D = n * H, sampled at np.arange(0, D + 1e-9, 60) with SOC =
np.interp(t mod H, knots); constant temperature = the request's vehicle.temperature_c
(default 25 C). The block is fed once to simulate_battery_life, which repeats it itself.

Thresholds, chosen from blast-lite's run times and fades on these very schedules (measured
with `--blast-only` on a 2-core machine: 0.58-0.67 ms per simulation window, 510-1830
windows per simulated year):

  cell               T     (a) Y1, F          blast q after Y1   (b) F2   blast years to 1 - F2
  lfp_gr_250ah       25 C  1.0 year, 0.2      0.957-0.977        0.05     1.24-2.99
  nmc811_grsi_lgmj1  25 C  0.5 year, 0.2      0.907-0.925        0.20     1.42-1.91
  nmc_lto_10ah       30 C  2.0 years, 0.2     0.986-0.995        0.005    0.27-2.25

F = 0.2 (80 %, the usual end of life) is never reached within Y1: (a) is the capacity after Y1,
a fade of 2.3-4.3 % (LFP), 7.5-9.3 % (NMC811) and 0.5-1.4 % (LTO), each well above the 0.001
tolerance. (b) stops at the first window below 1 - F2, 0.27-3 years in, far from the cap.
The LTO cell runs at 30 C (its requests carry `"vehicle": {"temperature_c": 30}`), the low
end of its tested cycling range (30-60 C), and not hotter: its calendar model has a capacity
*gain* term whose rate grows much faster with temperature than the losses, so at 45 C these
plans fade only 0.5-2 % in 10 years and one baseline gains capacity (q peaks at 1.002) and
never reaches any end of life, and at 60 C every schedule gains (q up to 1.06). At 30 C q
falls monotonically (0.4-1 % the first year), so (b) uses a small F2 = 0.5 %. 30 C also checks
that our side takes the temperature from its input rather than a 25 C default.
Cost: 48 blast runs, 42 000 windows, 26 s of CPU (blast: LFP 9.8 s, NMC811 6.8 s, LTO 9.3 s),
17 s wall on 2 workers; at 2 ms per window (a 3x slower runner) about 85 s of CPU, 45 s wall.
"""

import argparse
import json
import math
import os
import random
import subprocess
import sys
import tempfile
import time
from multiprocessing import Pool
from pathlib import Path

SEED = 20261223
COMBOS = [("paper", "after_tasks"), ("paper", "just_in_time"),
          ("per_group", "after_tasks"), ("per_group", "just_in_time")]
# our name -> (blast-lite class, request temperature (None: the default), Y1, F, F2)
CELLS = {
    "lfp_gr_250ah": ("Lfp_Gr_250AhPrismatic", None, 1.0, 0.2, 0.05),
    "nmc811_grsi_lgmj1": ("Nmc811_GrSi_LGMJ1_4Ah_Battery", None, 0.5, 0.2, 0.2),
    "nmc_lto_10ah": ("Nmc_Lto_10Ah_Battery", 30.0, 2.0, 0.2, 0.005),
}
DEFAULT_TEMPERATURE_C = 25.0
EOL_CAP_YEARS = 30.0
TOL_Q = 0.001
TOL_YEARS_REL = 0.02
MIN_FADE = 2 * TOL_Q


def requests():
    """[(name, mode, timing, body)]: each combination once per temperature some cell needs."""
    rng = random.Random(SEED)
    sizes = [3, 4, 5, 6]
    rng.shuffle(sizes)
    temps = sorted({c[1] for c in CELLS.values()}, key=lambda t: (t is not None, t))
    out = []
    for k, ((mode, timing), n) in enumerate(zip(COMBOS, sizes), 1):
        groups = [{"distance_m": round(rng.uniform(3000, 19000)),
                   "window_s": round(rng.uniform(7200, 14400))} for _ in range(n)]
        for temp in temps:
            body = {"decisions": mode, "objective": {"charge_timing": timing},
                    "task_groups": groups}
            name = f"r{k}"
            if temp is not None:
                body["vehicle"] = {"temperature_c": temp}
                name += f"-{temp:g}C"
            out.append((name, mode, timing, temp, body))
    return out


# ---- the SOC profile, built here from the spec (independently of the Rust builder) ----

def knots(schedule):
    """(times, socs) at the profile's breakpoints, the segments end to end from t = 0."""
    t = 0.0
    ts, ss = [0.0], [schedule[0]["soc_start"]]
    for row in schedule:
        if abs(row["soc_start"] - ss[-1]) > 1e-9:
            raise ValueError(f"row {row.get('id')}: soc_start {row['soc_start']} does not "
                             f"continue the previous row's {ss[-1]}")
        cs = row.get("charge_start_s")
        idles_first = cs is not None and cs - (row["start_s"] + row["drive_s"]) > 0.5 * row["idle_s"]
        segments = [(row["drive_s"], row["soc_after_tasks"])]
        if idles_first:
            segments += [(row["idle_s"], row["soc_after_tasks"]),
                         (row["charge_s"], row["soc_after_charge"])]
        else:
            segments += [(row["charge_s"], row["soc_after_charge"]),
                         (row["idle_s"], row["soc_after_charge"])]
        for duration, soc in segments:
            if duration > 0:
                t += duration
                ts.append(t)
                ss.append(soc)
    return ts, ss


def block(schedule, temperature_c):
    """The horizon repeated ceil(1 day / H) times, sampled every 60 s: blast's input."""
    import numpy as np
    ts, ss = knots(schedule)
    horizon = ts[-1]
    repeats = math.ceil(86400.0 / horizon)
    t = np.arange(0.0, repeats * horizon + 1e-9, 60.0)
    soc = np.interp(np.mod(t, horizon), np.array(ts), np.array(ss))
    return {"Time_s": t, "SOC": soc, "Temperature_C": np.full_like(t, temperature_c)}


# ---- the two sides of one simulation -------------------------------------------------

def run_blast(cell, schedule, temperature_c, years, capacity):
    from blast import models
    cls = getattr(models, CELLS[cell][0])
    inputs = block(schedule, temperature_c)
    model = cls()
    start = time.perf_counter()
    model.simulate_battery_life(inputs, threshold_time=years, threshold_capacity=capacity)
    return {"q": float(model.outputs["q"][-1]),
            "years": float(model.stressors["t_days"][-1]) / 365.0,
            "windows": len(model.stressors["t_days"]) - 1,
            "seconds": time.perf_counter() - start}


def run_ours(binary, path, cell, schedule, temperature_c, years, capacity):
    body = {"model": cell, "temperature_c": temperature_c, "schedule": schedule,
            "years": years, "capacity": capacity}
    Path(path).write_text(json.dumps(body))
    start = time.perf_counter()
    proc = subprocess.run([binary, "cell-life", path], capture_output=True, text=True)
    seconds = time.perf_counter() - start
    if proc.returncode != 0:
        return {"error": f"exit {proc.returncode}: {proc.stderr.strip()[:500]}"}
    try:
        out = json.loads(proc.stdout)
        return {"q": float(out["q"]), "years": float(out["years"]),
                "windows": int(out["windows"]), "seconds": seconds}
    except (ValueError, KeyError, TypeError) as e:
        return {"error": f"unreadable output ({e}): {proc.stdout.strip()[:500]}"}


def task(job):
    key, side, args = job
    try:
        result = run_blast(*args) if side == "blast" else run_ours(*args)
    except Exception as e:  # reported in the table, not a crash of the pool
        result = {"error": f"{type(e).__name__}: {e}"}
    return key, side, result


# ---- the run -------------------------------------------------------------------------

def solve(binary, folder, name, body):
    path = folder / f"{name}.json"
    path.write_text(json.dumps(body, indent=1))
    proc = subprocess.run([binary, "solve", str(path)], capture_output=True, text=True)
    if proc.returncode != 0:
        sys.exit(f"cells-compare: `{binary} solve {path}` exited {proc.returncode}: "
                 f"{proc.stderr.strip()[:2000]}")
    (folder / f"{name}.result.json").write_text(proc.stdout)
    return json.loads(proc.stdout)


def fmt(x, spec):
    return format(x, spec) if isinstance(x, (int, float)) else "-"


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("binary")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", help="keep the requests, results and cell-life inputs here")
    ap.add_argument("--blast-only", action="store_true", help="skip `BIN cell-life`")
    args = ap.parse_args()
    binary = str(Path(args.binary).resolve())

    with tempfile.TemporaryDirectory(prefix="cells-compare-") as tmp:
        folder = Path(args.out) if args.out else Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        rows, jobs = [], []
        for name, mode, timing, temp, body in requests():
            result = solve(binary, folder, name, body)
            temperature_c = DEFAULT_TEMPERATURE_C if temp is None else temp
            for kind, schedule in (("plan", result["schedule"]),
                                   ("baseline", result["baseline"]["schedule"])):
                for cell, (_, cell_temp, y1, f, f2) in CELLS.items():
                    if cell_temp != temp:
                        continue
                    key = len(rows)
                    rows.append({"request": name, "mode": mode, "timing": timing,
                                 "kind": kind, "cell": cell, "T": temperature_c})
                    for run, years, capacity in (("b", EOL_CAP_YEARS, 1 - f2), ("a", y1, 1 - f)):
                        sim = (cell, schedule, temperature_c, years, capacity)
                        jobs.append(((key, run), "blast", sim))
                        if not args.blast_only:
                            path = str(folder / f"cell-life-{key}{run}.json")
                            jobs.append(((key, run), "ours", (binary, path) + sim))
        # The long runs (b) first, so that the two workers finish together.
        jobs.sort(key=lambda j: (j[0][1] != "b", j[1] != "blast"))
        start = time.perf_counter()
        with Pool(args.workers) as pool:
            for (key, run), side, res in pool.imap_unordered(task, jobs):
                rows[key][f"{side}_{run}"] = res
        wall = time.perf_counter() - start

    failures = 0
    head = (f"{'request':10} {'mode':9} {'timing':12} {'schedule':8} {'cell':17} {'T':>3} "
            f"{'q ours':>8} {'q blast':>8} {'years ours':>10} {'years blast':>11} "
            f"{'windows a/b ours':>16} {'windows a/b blast':>17}  verdict")
    print(head)
    print("-" * len(head))
    for r in rows:
        ba, bb = r["blast_a"], r["blast_b"]
        oa, ob = r.get("ours_a", {}), r.get("ours_b", {})
        y1, f, f2 = CELLS[r["cell"]][2:]
        problems = []
        for label, res in (("blast a", ba), ("blast b", bb), ("ours a", oa), ("ours b", ob)):
            if "error" in res:
                problems.append(f"{label}: {res['error']}")
        if not problems:
            if not (ba["years"] > y1 and ba["q"] >= 1 - f and 1 - ba["q"] >= MIN_FADE):
                problems.append(f"SETUP: blast (a) stopped at {ba['years']:.4f} years with "
                                f"q {ba['q']:.5f}; Y1/F no longer give a time stop with a real fade")
            if not (bb["q"] < 1 - f2 and bb["years"] <= EOL_CAP_YEARS):
                problems.append(f"SETUP: blast (b) did not reach q < {1 - f2:g} within "
                                f"{EOL_CAP_YEARS:g} years (q {bb['q']:.5f} at {bb['years']:.3f})")
        if not problems and not args.blast_only:
            dq = oa["q"] - ba["q"]
            dy = ob["years"] - bb["years"]
            if abs(dq) > TOL_Q:
                problems.append(f"q: ours {oa['q']:.6f} blast {ba['q']:.6f} "
                                f"(diff {dq:+.6f} > {TOL_Q})")
            if abs(dy) > TOL_YEARS_REL * bb["years"]:
                problems.append(f"years: ours {ob['years']:.5f} blast {bb['years']:.5f} "
                                f"(diff {100 * dy / bb['years']:+.2f} % > {100 * TOL_YEARS_REL:g} %)")
        verdict = "blast only" if args.blast_only and not problems else "ok" if not problems else "FAIL"
        failures += bool(problems)
        wins_o = f"{fmt(oa.get('windows'), 'd')}/{fmt(ob.get('windows'), 'd')}"
        wins_b = f"{fmt(ba.get('windows'), 'd')}/{fmt(bb.get('windows'), 'd')}"
        print(f"{r['request']:10} {r['mode']:9} {r['timing']:12} {r['kind']:8} {r['cell']:17} "
              f"{r['T']:>3g} {fmt(oa.get('q'), '8.5f'):>8} {fmt(ba.get('q'), '8.5f'):>8} "
              f"{fmt(ob.get('years'), '10.4f'):>10} {fmt(bb.get('years'), '11.4f'):>11} "
              f"{wins_o:>16} {wins_b:>17}  {verdict}")
        for p in problems:
            print(f"    {p}")

    blast_s = {c: 0.0 for c in CELLS}
    blast_w = {c: 0 for c in CELLS}
    ours_s = 0.0
    for r in rows:
        for run in "ab":
            blast_s[r["cell"]] += r[f"blast_{run}"].get("seconds", 0.0)
            blast_w[r["cell"]] += r[f"blast_{run}"].get("windows", 0)
            ours_s += r.get(f"ours_{run}", {}).get("seconds", 0.0)
    print()
    for c in CELLS:
        ms = 1000 * blast_s[c] / max(blast_w[c], 1)
        print(f"blast {c}: {blast_s[c]:.1f} s CPU for {blast_w[c]} windows ({ms:.2f} ms per window)")
    if not args.blast_only:
        print(f"ours: {ours_s:.1f} s for {2 * len(rows)} cell-life runs")
        dqs = [abs(r["ours_a"]["q"] - r["blast_a"]["q"]) for r in rows
               if "q" in r.get("ours_a", {}) and "q" in r["blast_a"]]
        dys = [abs(r["ours_b"]["years"] - r["blast_b"]["years"]) / r["blast_b"]["years"]
               for r in rows if "years" in r.get("ours_b", {}) and r["blast_b"].get("years")]
        if dqs and dys:
            print(f"largest differences: |dq| {max(dqs):.3g}, |dyears| {100 * max(dys):.3g} % "
                  f"of blast's")
    print(f"{len(jobs)} simulations on {args.workers} workers in {wall:.1f} s; "
          f"{len(rows) - failures} of {len(rows)} rows pass"
          + ("" if args.blast_only else f" (|dq| <= {TOL_Q}, |dyears| <= "
                                         f"{100 * TOL_YEARS_REL:g} % of blast's)"))
    return 1 if failures else 0


if __name__ == "__main__":
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    sys.exit(main())
