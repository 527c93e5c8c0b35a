#!/usr/bin/env python3
"""Judges per-group plans with NREL BLAST-Lite's LFP/graphite 250 Ah cell (an independent,
fitted cell model that counts cycles by rainflow): does a plan age that cell faster than the
rule-based baseline of the same request? (docs/model.md, "Cycles counted as a cell sees
them"; the figures are in docs/model.md §3.1.)

  python3 scripts/lfp-judge.py gen DIR [--count 30] [--seed 7]
      writes DIR/req-K.json: seeded per-group requests shaped like paper-5 (N = 3-10 groups,
      3-19 km, 2-4 h windows, every other field at its default: S_0 = S_end = 0.8);
  python3 scripts/lfp-judge.py judge DIR LABEL [--years 10]
      reads DIR/LABEL-K.json (the `amr-planner solve` output of DIR/req-K.json) and prints,
      for each, the cell's capacity after `--years` under the plan's and the baseline's SOC
      profile, and the plan's and baseline's total delay; then how many plans age the cell
      faster than the baseline.

The SOC profile is the schedule's segments in their order (drive: linear down; charge:
linear up; idle: flat), sampled every 60 s, the horizon repeated to fill a day, that day
repeated for `--years` (BLAST-Lite's simulate_battery_life). `--step-s` sets the sample
spacing (default 300 s, so that 30 requests over 3 years take minutes, not hours; 60 s is how
the fitted cell models are fed, docs/model.md §3.4). The spacing changes some verdicts: the
windowed C-rate of the LFP cell depends on it (docs/model.md §13.1). Needs `pip install blast-lite`
(numpy, scipy, pandas).
"""

import json
import math
import random
import sys
from pathlib import Path


def gen(out: Path, count: int, seed: int) -> None:
    out.mkdir(parents=True, exist_ok=True)
    rng = random.Random(seed)
    for k in range(count):
        n = rng.randint(3, 10)
        groups = [
            {"distance_m": round(rng.uniform(3000, 19000), 1),
             "window_s": round(rng.uniform(7200, 14400), 1)}
            for _ in range(n)
        ]
        body = {"label": f"lfp-judge {seed}/{k}", "decisions": "per_group",
                "task_groups": groups}
        (out / f"req-{k}.json").write_text(json.dumps(body, indent=1))


def profile(schedule):
    """(times, socs) at the schedule's breakpoints, segments end to end from t = 0."""
    t, pts = 0.0, []
    for e in schedule:
        if not pts:
            pts.append((t, e["soc_start"]))
        for dur, soc in ((e["drive_s"], e["soc_after_tasks"]),
                         (e["charge_s"], e["soc_after_charge"]),
                         (e["idle_s"], e["soc_after_charge"])):
            if dur > 0:
                t += dur
                pts.append((t, soc))
    return pts


STEP_S = 300.0


def day_series(schedule):
    """The horizon repeated ceil(1 day / horizon) times, sampled every STEP_S seconds."""
    import numpy as np
    pts = profile(schedule)
    horizon = pts[-1][0]
    repeats = math.ceil(86400.0 / horizon)
    ts = np.array([p[0] for p in pts])
    ss = np.array([p[1] for p in pts])
    total = horizon * repeats
    grid = np.arange(0.0, total + 1e-9, STEP_S)
    soc = np.interp(np.mod(grid, horizon), ts, ss)
    # The last sample of each repeat wraps to its start: the horizon ends where it began
    # (per-group S_N >= S_0; a plan that ends above its start steps down between repeats).
    return grid, soc


def capacity_after(schedule, years: float, temperature_c: float) -> float:
    import numpy as np
    from blast import models
    t, soc = day_series(schedule)
    cell = models.Lfp_Gr_250AhPrismatic()
    cell.simulate_battery_life(
        {"Time_s": t, "SOC": soc, "Temperature_C": np.full_like(t, temperature_c)},
        threshold_time=years)
    return float(cell.outputs["q"][-1])


def judge(folder: Path, label: str, years: float) -> None:
    rows = []
    files = sorted(folder.glob(f"{label}-*.json"),
                   key=lambda p: int(p.stem.rsplit("-", 1)[1]))
    for f in files:
        r = json.loads(f.read_text())
        temp = 25.0
        q_plan = capacity_after(r["schedule"], years, temp)
        q_base = capacity_after(r["baseline"]["schedule"], years, temp)
        rows.append((f.stem, q_plan, q_base, r["estimate"]["total_delay_s"],
                     r["baseline"]["estimate"]["total_delay_s"],
                     r["objective"]["total_ah"], r["baseline"]["objective"]["total_ah"]))
        print(f"{f.stem}: q_plan {q_plan:.5f} q_base {q_base:.5f} "
              f"diff {100 * (q_plan - q_base):+.3f} %  delay {rows[-1][3]:.0f} s vs {rows[-1][4]:.0f} s",
              flush=True)
    faster = [r for r in rows if r[1] < r[2]]
    later = [r for r in rows if r[3] > r[4] + 1e-6]
    worst = min((100 * (r[1] - r[2]) for r in rows), default=0.0)
    mean = sum(100 * (r[1] - r[2]) for r in rows) / max(len(rows), 1)
    print(f"{label}: {len(faster)} of {len(rows)} plans age the LFP 250 Ah cell faster than "
          f"their baseline over {years:g} years (worst {worst:+.3f} % of capacity, mean "
          f"{mean:+.3f} %); {len(later)} plans have more delay than their baseline; "
          f"{sum(1 for r in rows if r[5] > r[6])} have a higher exact objective")


def main(argv):
    if len(argv) < 3 or argv[1] not in ("gen", "judge"):
        print(__doc__)
        return 2
    opts = dict(zip(argv[3::2], argv[4::2])) if argv[1] == "gen" else dict(zip(argv[4::2], argv[5::2]))
    global STEP_S
    STEP_S = float(opts.get("--step-s", STEP_S))
    if argv[1] == "gen":
        gen(Path(argv[2]), int(opts.get("--count", 30)), int(opts.get("--seed", 7)))
    else:
        judge(Path(argv[2]), argv[3], float(opts.get("--years", 10)))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
