"""Runs NREL's blast-lite on the SOC blocks that `cargo run --example cells_profiles`
exported and compares its figures with ours (docs/model.md §3.4 item 1): the capacity at
min(years_at, end of life) within 0.1 % of capacity (0.001 in q) and the years to end of
life (capped at years_cap) within 2 %. Each block repeats until a stop rule holds, as
blast-lite's simulate_battery_life repeats its input. Exits 1 when any case is off.

Usage: python blast_compare.py CASES.json
"""

import json
import sys
import time

import numpy as np
from blast.models import Lfp_Gr_250AhPrismatic, Nmc811_GrSi_LGMJ1_4Ah_Battery, Nmc_Lto_10Ah_Battery

MODELS = {
    "lfp_gr_250ah": Lfp_Gr_250AhPrismatic,
    "nmc811_grsi_lgmj1": Nmc811_GrSi_LGMJ1_4Ah_Battery,
    "nmc_lto_10ah": Nmc_Lto_10Ah_Battery,
}
Q_TOLERANCE = 0.001
YEARS_TOLERANCE = 0.02


def blast_figures(case):
    """q at min(years_at, end of life) and years to end of life, capped, from blast-lite."""
    cell = MODELS[case["cell"]]()
    soc = np.array(case["soc"], dtype=float)
    inputs = {
        "Time_s": np.array(case["time_s"], dtype=float),
        "SOC": soc,
        "Temperature_C": np.full(soc.shape, float(case["temperature_c"])),
    }
    cell.simulate_battery_life(
        inputs, threshold_time=case["years_cap"], threshold_capacity=case["q_end"]
    )
    years = np.asarray(cell.stressors["t_days"]) / 365.0
    q = np.asarray(cell.outputs["q"])
    # The first window past years_at or end of life: where a run with threshold_time =
    # years_at would have stopped.
    past = np.nonzero((years > case["years_at"]) | (q < case["q_end"]))[0]
    q_at = q[past[0]] if len(past) else q[-1]
    return float(q_at), float(min(years[-1], case["years_cap"]))


def main():
    with open(sys.argv[1]) as f:
        cases = json.load(f)["cases"]
    failures = 0
    print("| case | cell | q at min(10 y, EOL): ours / blast-lite | years to EOL: ours / blast-lite | s |")
    print("|---|---|---|---|---|")
    for case in cases:
        start = time.monotonic()
        q_at, years = blast_figures(case)
        ours = case["ours"]
        dq = abs(ours["q_at"] - q_at)
        dy = abs(ours["years"] - years) / years if years > 0 else abs(ours["years"])
        ok = dq <= Q_TOLERANCE and dy <= YEARS_TOLERANCE
        failures += not ok
        print(
            f"| {case['name']} | {case['cell']} | {ours['q_at']:.5f} / {q_at:.5f} "
            f"| {ours['years']:.3f} / {years:.3f} ({100 * dy:.2f} %) "
            f"| {time.monotonic() - start:.1f} |{'' if ok else ' OFF'}",
            flush=True,
        )
    if failures:
        print(f"{failures} of {len(cases)} cases differ from blast-lite beyond tolerance")
        sys.exit(1)
    print(f"all {len(cases)} cases within 0.1 % of capacity and 2 % of the years")


if __name__ == "__main__":
    main()
