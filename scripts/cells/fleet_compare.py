#!/usr/bin/env python3
"""Checks a fleet of robots planned under fitted cells against the real `blast-lite` 1.1.1
(docs/fleet.md §3, "Cell models"): each robot's reported life equals blast-lite's on the
robot's own segments, and the plan is never worse than a comparison under the robots' models.

  python scripts/cells/fleet_compare.py BIN [--out DIR]

BIN is the release binary. The script
  1. writes one seeded fleet request (SEED): 3 robots, 2 chargers, 8 task groups over an
     8-hour shift; the fleet's `degradation` is `lfp_gr_250ah` and robot r3 carries its own,
     `nmc811_grsi_lgmj1`; new batteries; end of life at 5 % fade (LFP) and 20 % (NMC811), so
     that blast-lite reaches it within 0.5-3 years (its run time is about 0.6 ms a window);
  2. solves it with `BIN fleet-solve FILE`;
  3. for every robot of the plan builds the SOC profile here from the robot's `segments`
     (knots at each segment's end, linear within; H_k = the last segment's end; the horizon
     repeated ceil(1 day / H_k) times and sampled every 60 s, as for plans: compare.py's
     `block`), runs blast-lite's cell of the robot's model on it to its end of life (30-year
     cap) and compares the days with the robot's `life_by_model` entry of its model (which is
     its `estimate.projected_life_days`): within 2 %; and the LFP cell's days on the NMC811
     robot too (its `life_by_model` row of a model it is not planned by);
  4. checks that the plan's objective is at most each comparison's (each costed under the
     robots' own models, docs/fleet.md §4) and that every robot reports the model it was given.
Exits 1 on any failure. Cost: 4 blast runs, about 6 000 windows, a few seconds.
"""

import argparse
import json
import math
import random
import subprocess
import sys
import tempfile
from pathlib import Path

SEED = 20261224
CELLS = {"lfp_gr_250ah": "Lfp_Gr_250AhPrismatic",
         "nmc811_grsi_lgmj1": "Nmc811_GrSi_LGMJ1_4Ah_Battery"}
TOL_DAYS_REL = 0.02
CAP_DAYS = 30 * 365.25


def request():
    rng = random.Random(SEED)
    groups = [{"id": f"g{i + 1}", "distance_m": round(rng.uniform(3000, 12000)),
               "release_s": round(rng.uniform(0, 24000))} for i in range(8)]
    robots = [{"id": "r1", "vehicle": {"initial_soc": 0.7}},
              {"id": "r2", "vehicle": {"initial_soc": 0.6}},
              {"id": "r3", "vehicle": {"initial_soc": 0.8},
               "degradation": {"model": "nmc811_grsi_lgmj1", "end_of_life_fade": 0.2}}]
    return {"label": "fleet cells-compare", "horizon_s": 28800, "robots": robots,
            "chargers": [{"id": "c1"}, {"id": "c2", "max_c_rate": 1.0}],
            "task_groups": groups,
            "degradation": {"model": "lfp_gr_250ah", "end_of_life_fade": 0.05},
            "solver": {"time_limit_s": 20}}


def knots(segments):
    ts, ss = [0.0], [segments[0]["soc_start"]]
    for s in segments:
        if abs(s["start_s"] - ts[-1]) > 1e-6:
            raise ValueError(f"segment at {s['start_s']} does not start where the last ended")
        if s["end_s"] > s["start_s"]:
            ts.append(s["end_s"])
            ss.append(s["soc_end"])
    return ts, ss


def blast_days(cell, segments, eol):
    import numpy as np
    from blast import models
    ts, ss = knots(segments)
    horizon = ts[-1]
    repeats = math.ceil(86400.0 / horizon)
    t = np.arange(0.0, repeats * horizon + 1e-9, 60.0)
    soc = np.interp(np.mod(t, horizon), np.array(ts), np.array(ss))
    model = getattr(models, CELLS[cell])()
    model.simulate_battery_life({"Time_s": t, "SOC": soc, "Temperature_C": np.full_like(t, 25.0)},
                                threshold_time=30.0, threshold_capacity=1 - eol)
    return float(model.stressors["t_days"][-1]), float(model.outputs["q"][-1])


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("binary")
    ap.add_argument("--out")
    args = ap.parse_args()
    body = request()
    with tempfile.TemporaryDirectory(prefix="fleet-compare-") as tmp:
        folder = Path(args.out) if args.out else Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        path = folder / "fleet.json"
        path.write_text(json.dumps(body, indent=1))
        proc = subprocess.run([str(Path(args.binary).resolve()), "fleet-solve", str(path)],
                              capture_output=True, text=True)
        if proc.returncode != 0:
            sys.exit(f"fleet-compare: fleet-solve exited {proc.returncode}: {proc.stderr[:2000]}")
        (folder / "fleet.result.json").write_text(proc.stdout)
    result = json.loads(proc.stdout)
    failures = []
    given = {r["id"]: (r.get("degradation") or body["degradation"]) for r in body["robots"]}
    print(f"{'robot':6} {'model':18} {'judged by':18} {'days ours':>10} {'days blast':>10} "
          f"{'diff %':>7}  verdict")
    for robot in result["robots"]:
        own = given[robot["id"]]
        if robot["model"] != own["model"]:
            failures.append(f"{robot['id']}: planned under {robot['model']}, given {own['model']}")
        lives = {m["model"]: m for m in robot["life_by_model"]}
        judged = [(own["model"], own["end_of_life_fade"])]
        if own["model"] != "lfp_gr_250ah":
            judged.append(("lfp_gr_250ah", own["end_of_life_fade"]))
        for cell, eol in judged:
            ours = lives[cell]["plan_life_days"]
            days, q = blast_days(cell, robot["segments"], eol)
            if days >= CAP_DAYS - 1 or q >= 1 - eol:
                failures.append(f"{robot['id']} {cell}: SETUP: blast did not reach end of life")
            diff = (ours - days) / days
            ok = abs(diff) <= TOL_DAYS_REL
            if not ok:
                failures.append(f"{robot['id']} {cell}: ours {ours:.2f} days, blast {days:.2f}")
            print(f"{robot['id']:6} {robot['model']:18} {cell:18} {ours:10.2f} {days:10.2f} "
                  f"{100 * diff:+7.3f}  {'ok' if ok else 'FAIL'}")
        if robot["model"] == own["model"] and robot["estimate"]["projected_life_days"] != \
                lives[own["model"]]["plan_life_days"]:
            failures.append(f"{robot['id']}: estimate and life_by_model disagree")
    plan = result["objective"]["total_ah"]
    comparisons = result["comparisons"]
    for name in ("dispatcher", "charger_unaware", "threshold"):
        theirs = comparisons[name]["objective"]["total_ah"]
        verdict = "ok" if plan <= theirs else "FAIL"
        print(f"plan {plan:.6f} Ah against {name} {theirs:.6f} Ah: {verdict}")
        if plan > theirs:
            failures.append(f"the plan is worse than {name}")
    for f in failures:
        print(f"    {f}")
    print(f"fleet-compare: {'FAIL' if failures else 'ok'} ({len(failures)} failures)")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
