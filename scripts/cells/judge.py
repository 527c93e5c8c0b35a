#!/usr/bin/env python3
"""Judges plans against their baselines with NREL's blast-lite 1.1.1 itself, under the cell
model each plan was optimised for.

  target/cells-venv/bin/python scripts/cells/judge.py DIR [--workers 2] [--max-files N]

DIR holds JSON files {"family", "timing", "model", "index", "temperature_c", "plan": [rows],
"baseline": [rows], "plan_delay_s", "baseline_delay_s"} (the fidelity bench writes them).
Files whose model is `paper` are skipped; for the fitted cells

  lfp_gr_250ah       -> blast.models.Lfp_Gr_250AhPrismatic
  nmc811_grsi_lgmj1  -> blast.models.Nmc811_GrSi_LGMJ1_4Ah_Battery
  nmc_lto_10ah       -> blast.models.Nmc_Lto_10Ah_Battery

both schedules' SOC profiles (built by `block` in compare.py: the spec the Rust side follows)
run through blast at the file's temperature_c (25 C when absent):
  (a) "fade": q after 1 year (threshold_time = 1, no capacity threshold); the plan "fades
      more" when q_plan < q_base;
  (b) "life": years to q < 0.8 (threshold_capacity = 0.8, threshold_time = 30); the plan
      "lives shorter" when years_plan < years_base. A run that reaches the 30-year cap shows
      as ">30" and counts as 30. Skipped for nmc_lto_10ah: it barely fades at 25 C (30 years
      take 74 s per run) and is judged on (a) only.
blast-lite's simulation does not depend on its thresholds until it stops (it checks them after
each window), so (a) is read off the (b) run: q at the first window past 1 year, exactly what a
separate 1-year run returns; a separate 1-year run is made only where (b) is skipped or stops
before 1 year.

Only plans that are not later than their baseline (plan_delay_s <= baseline_delay_s + 1e-9)
count for the verdict; the others are printed too, marked "later". Output: one line per file
(verdict "ok", "FADES MORE", "LIVES SHORTER", "later", "ERROR"), then a markdown table per
(family, timing, model); its counts and means are over the plans that are not later and that
blast could judge. Exit status 1 when a file was unusable or a blast run failed (e.g. a NaN q,
which Nmc_Lto_10Ah_Battery can produce on its own), else 0.
"""

import argparse
import json
import math
import os
import sys
import time
from multiprocessing import Pool
from pathlib import Path

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

sys.dont_write_bytecode = True  # no __pycache__ next to the scripts
sys.path.insert(0, str(Path(__file__).resolve().parent))
from compare import block  # noqa: E402  (the SOC profile, the spec)

MODELS = {
    "lfp_gr_250ah": "Lfp_Gr_250AhPrismatic",
    "nmc811_grsi_lgmj1": "Nmc811_GrSi_LGMJ1_4Ah_Battery",
    "nmc_lto_10ah": "Nmc_Lto_10Ah_Battery",
}
NO_LIFE = {"nmc_lto_10ah"}  # (b) skipped: 30 years at 25 C, 74 s per run, never reaching 0.8
DEFAULT_TEMPERATURE_C = 25.0
FADE_YEARS = 1.0
EOL_CAPACITY = 0.8
EOL_CAP_YEARS = 30.0
LATER_TOL_S = 1e-9


class BlastNaN(Exception):
    pass


def simulate(cell, schedule, temperature_c, years, capacity):
    import numpy as np
    from blast import models
    model = getattr(models, MODELS[cell])()
    # A NaN is reported below; numpy's warning would only add noise.
    with np.errstate(invalid="ignore"):
        model.simulate_battery_life(block(schedule, temperature_c),
                                    threshold_time=years, threshold_capacity=capacity)
    t_days, q = model.stressors["t_days"], model.outputs["q"]
    bad = np.flatnonzero(~np.isfinite(q))
    if bad.size:
        # Seen with Nmc_Lto_10Ah_Battery: its calendar-loss power law has a negative exponent
        # (beta_p = -0.553), so its state update can take qLoss_t below 0, and the next
        # window's (qLoss_t / beta) ** ((p - 1) / p) is NaN; q stays NaN from then on.
        i = int(bad[0])
        raise BlastNaN(f"blast's q is NaN from window {i} (day {float(t_days[i]):.2f}) on"
                       + ("; states at the window before: " + ", ".join(
                           f"{k} {float(v[i - 1]):.3g}" for k, v in model.states.items())
                          if i > 0 else ""))
    return t_days, q


def judge_schedule(job):
    """One schedule under one cell: {"q1", "years", "capped", "windows", "seconds"}."""
    key, cell, schedule, temperature_c, life = job
    start = time.perf_counter()
    out = {"windows": 0}
    try:
        q1 = None
        if life:
            t_days, q = simulate(cell, schedule, temperature_c, EOL_CAP_YEARS, EOL_CAPACITY)
            out["windows"] += len(t_days) - 1
            out["years"] = float(t_days[-1]) / 365.0
            out["capped"] = not (float(q[-1]) < EOL_CAPACITY)
            # The window at which a 1-year run stops (the same simulation up to there).
            past = [i for i, t in enumerate(t_days) if t / 365.0 > FADE_YEARS]
            if past:
                q1 = float(q[past[0]])
        if q1 is None:
            t_days, q = simulate(cell, schedule, temperature_c, FADE_YEARS, None)
            out["windows"] += len(t_days) - 1
            q1 = float(q[-1])
        out["q1"] = q1
    except BlastNaN as e:
        out["error"] = str(e)
    except Exception as e:  # reported on the file's line, not a crash of the pool
        out["error"] = f"{type(e).__name__}: {e}"
    out["seconds"] = time.perf_counter() - start
    return key, out


def load(folder, max_files):
    files, skipped, bad = [], 0, []
    for path in sorted(Path(folder).glob("*.json")):
        try:
            d = json.loads(path.read_text())
            model = d["model"]
        except (ValueError, KeyError, TypeError) as e:
            bad.append(f"{path.name}: unreadable ({e})")
            continue
        if model == "paper":
            skipped += 1
            continue
        if model not in MODELS:
            bad.append(f"{path.name}: unknown model {model!r}")
            continue
        d["file"] = path.name
        t = d.get("temperature_c")
        d["T"] = DEFAULT_TEMPERATURE_C if t is None else float(t)
        d["later"] = float(d["plan_delay_s"]) > float(d["baseline_delay_s"]) + LATER_TOL_S
        files.append(d)
    files.sort(key=lambda d: (d["family"], d["timing"], d["model"], d.get("index", 0), d["file"]))
    if max_files is not None and len(files) > max_files:
        # Spread the cut over the groups: every k-th file in the sorted order.
        step = len(files) / max_files
        files = [files[int(i * step)] for i in range(max_files)]
    return files, skipped, bad


def fmt(x, spec, capped=False):
    if not isinstance(x, (int, float)) or (isinstance(x, float) and math.isnan(x)):
        return "-"
    return (">" if capped else "") + format(x, spec)


def mean(xs):
    return sum(xs) / len(xs) if xs else float("nan")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("dir")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--max-files", type=int, help="judge at most N fitted files (spread over "
                    "the groups) to bound the run time")
    args = ap.parse_args()
    wall0 = time.perf_counter()

    files, skipped, bad = load(args.dir, args.max_files)
    print(f"{args.dir}: {len(files)} fitted-cell files, {skipped} `paper` files skipped"
          + (f", {len(bad)} not usable" if bad else ""))
    for b in bad:
        print(f"  {b}")
    if any(d["model"] in NO_LIFE for d in files):
        print("nmc_lto_10ah: judged on (a) fade only; (b) life skipped (it barely fades at "
              "25 C: 30 years take 74 s per run)")

    jobs = []
    for i, d in enumerate(files):
        life = d["model"] not in NO_LIFE
        for kind in ("plan", "baseline"):
            jobs.append(((i, kind), d["model"], d[kind], d["T"], life))
    # The long runs first (LFP life, then NMC811 life, then the 1-year runs), so that the
    # workers finish together.
    order = {"lfp_gr_250ah": 0, "nmc811_grsi_lgmj1": 1, "nmc_lto_10ah": 2}
    jobs.sort(key=lambda j: (not j[4], order[j[1]]))
    results = {}
    sim0 = time.perf_counter()
    with Pool(args.workers) as pool:
        for key, out in pool.imap_unordered(judge_schedule, jobs, chunksize=1):
            results[key] = out
    sim_wall = time.perf_counter() - sim0

    head = (f"{'file':40} {'family':10} {'timing':12} {'model':17} {'idx':>3} {'T':>4} "
            f"{'delay plan/base s':>19} {'q1 plan':>8} {'q1 base':>8} {'dq %':>7} "
            f"{'life plan':>9} {'life base':>9} {'dlife y':>8} {'dlife %':>8}  verdict")
    print()
    print(head)
    print("-" * len(head))
    groups = {}
    not_ok = 0
    for i, d in enumerate(files):
        p, b = results[(i, "plan")], results[(i, "baseline")]
        life = d["model"] not in NO_LIFE
        errors = [f"{k}: {r['error']}" for k, r in (("plan", p), ("baseline", b)) if "error" in r]
        dq = dy = dy_pct = float("nan")
        findings = []
        if not errors:
            dq = 100.0 * (p["q1"] - b["q1"])
            if p["q1"] < b["q1"]:
                findings.append("FADES MORE")
            if life:
                dy = p["years"] - b["years"]
                dy_pct = 100.0 * dy / b["years"]
                if p["years"] < b["years"]:
                    findings.append("LIVES SHORTER")
        if errors:
            verdict = "ERROR"
        elif d["later"]:
            verdict = "later" + (f" ({', '.join(findings).lower()})" if findings else "")
        else:
            verdict = ", ".join(findings) if findings else "ok"
        not_ok += verdict != "ok"
        delays = f"{d['plan_delay_s']:.0f}/{d['baseline_delay_s']:.0f}"
        print(f"{d['file'][:40]:40} {d['family'][:10]:10} {d['timing'][:12]:12} "
              f"{d['model']:17} {d.get('index', '-'):>3} {d['T']:>4g} {delays:>19} "
              f"{fmt(p.get('q1'), '.5f'):>8} {fmt(b.get('q1'), '.5f'):>8} {fmt(dq, '+.3f'):>7} "
              f"{fmt(p.get('years'), '.3f', p.get('capped', False)):>9} "
              f"{fmt(b.get('years'), '.3f', b.get('capped', False)):>9} "
              f"{fmt(dy, '+.3f'):>8} {fmt(dy_pct, '+.2f'):>8}  {verdict}")
        for e in errors:
            print(f"    {e}")
        g = groups.setdefault((d["family"], d["timing"], d["model"]),
                              {"plans": 0, "not_later": 0, "fade": 0, "short": 0, "errors": 0,
                               "dq": [], "dy": [], "dy_pct": [], "capped": 0})
        g["plans"] += 1
        if d["later"]:
            continue
        g["not_later"] += 1
        if errors:
            g["errors"] += 1
            continue
        g["fade"] += "FADES MORE" in findings
        g["dq"].append(dq)
        if life:
            g["short"] += "LIVES SHORTER" in findings
            g["dy"].append(dy)
            g["dy_pct"].append(dy_pct)
            g["capped"] += p.get("capped", False) or b.get("capped", False)

    print()
    print("Counts and means over the plans that are not later than their baseline (and that "
          "blast could judge); dq = q_plan - q_base after 1 year (% of capacity); life = years "
          "to 80 % (30-year cap).")
    print()
    print("| family | timing | model | plans | not later | of those more fade (blast) "
          "| of those shorter life (blast) | mean dq 1 y (% cap) | mean dlife (years) "
          "| mean dlife (%) |")
    print("|---|---|---|---:|---:|---:|---:|---:|---:|---:|")
    for (family, timing, model), g in sorted(groups.items()):
        life = model not in NO_LIFE
        short = f"{g['short']}" if life else "n/a (skipped)"
        if life and g["capped"]:
            short += f" ({g['capped']} at the 30 y cap)"
        note = f" ({g['errors']} not judged: blast error)" if g["errors"] else ""
        print(f"| {family} | {timing} | {model} | {g['plans']} | {g['not_later']}{note} "
              f"| {g['fade']} | {short} | {fmt(mean(g['dq']), '+.3f')} "
              f"| {fmt(mean(g['dy']), '+.3f') if life else 'n/a'} "
              f"| {fmt(mean(g['dy_pct']), '+.2f') if life else 'n/a'} |")

    cpu = sum(r["seconds"] for r in results.values())
    windows = sum(r["windows"] for r in results.values())
    print()
    for cell in MODELS:
        keys = [(i, k) for i, d in enumerate(files) if d["model"] == cell for k in ("plan", "baseline")]
        if keys:
            s = sum(results[k]["seconds"] for k in keys)
            print(f"blast {cell}: {len(keys)} schedules, {s:.1f} s CPU ({s / len(keys):.2f} s each, "
                  f"{'fade from the life run' if cell not in NO_LIFE else '1-year runs only'})")
    print(f"{len(files)} files, {len(jobs)} schedules, {windows} blast windows, {cpu:.1f} s of "
          f"blast CPU on {args.workers} workers: {sim_wall:.1f} s; "
          f"{len(files) - not_ok} of {len(files)} ok")
    print(f"total wall time {time.perf_counter() - wall0:.1f} s")
    return 1 if any("error" in r for r in results.values()) or bad else 0


if __name__ == "__main__":
    sys.exit(main())
