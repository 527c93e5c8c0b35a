//! The published cell models (docs/model.md §3.4): the machinery against recurrences and
//! closed forms worked out here from the published constants, the paper-5 figures the
//! issue quotes from BLAST-Lite, the used battery's state, and plans that a fitted cell
//! never finds worse than their baseline. (scripts/cells-compare.sh runs the blast-lite
//! package itself on the same profiles.)

use amr_planner::model::cells::profile::{Block, Path};
use amr_planner::model::cells::sim::{Cell, State, Stop};
use amr_planner::model::cells::Judge;
use amr_planner::model::{solve, CellModel, PlanRequest, ScheduleEntry};
use serde_json::{json, Value};

const FITTED: [CellModel; 3] = [
    CellModel::LfpGr250ah,
    CellModel::Nmc811GrsiLgmj1,
    CellModel::NmcLto10ah,
];

fn request(body: Value) -> PlanRequest {
    serde_json::from_value::<PlanRequest>(body)
        .expect("request parses")
        .normalized()
        .expect("request is valid")
}

fn paper_5(model: &str) -> PlanRequest {
    let mut body: Value =
        serde_json::from_str(include_str!("../../examples/paper-5.json")).unwrap();
    body["degradation"] = json!({"model": model});
    request(body)
}

/// A day parked at one SOC: a single row that only idles.
fn parked(soc: f64) -> Vec<ScheduleEntry> {
    vec![ScheduleEntry {
        id: "g1".into(),
        release_s: 0.0,
        start_s: 0.0,
        delay_s: 0.0,
        drive_s: 0.0,
        charge_s: 0.0,
        charge_start_s: None,
        idle_s: 86_400.0,
        speed_mps: 1.0,
        c_rate: None,
        soc_start: soc,
        soc_after_tasks: soc,
        soc_after_charge: soc,
    }]
}

/// Parked at SOC 0.5 and 25 °C, the LG MJ1 fit ages only on the calendar clock, at
/// k = 0.0353·e^{−1030/T}·e^{57.7·0.5/T} per day^0.743 (EVERLASTING D2.3 as BLAST-Lite
/// fits it). A parked day is one window of one day, so after N days the loss is the
/// recurrence y_1 = k, y_{n+1} = y_n + k·p·(y_n/k)^{(p−1)/p}: BLAST-Lite's forward steps
/// of the power law y = k·t^p, which they track within 1 % after a year.
#[test]
fn a_parked_cell_follows_the_published_calendar_law() {
    let t = 298.15_f64;
    let k = 0.0353 * (-1030.0 / t).exp() * (57.7 * 0.5 / t).exp();
    let p = 0.743_f64;
    let mut y = k;
    for _ in 1..365 {
        y += k * p * (y / k).powf((p - 1.0) / p);
    }
    let path = Path::of(&parked(0.5));
    let block = Block::of(&path).unwrap();
    assert_eq!(block.repeats, 1.0);
    let fit = CellModel::Nmc811GrsiLgmj1.fit().unwrap();
    let mut cell = Cell::new(fit, &block, 25.0);
    assert_eq!(cell.window_count(), 1);
    let stop = Stop {
        days: 364.5,
        capacity: 0.0,
    };
    let out = cell.run(State::default(), stop, false);
    assert_eq!(out.windows, 365);
    let q = out.state.capacity(fit);
    assert!(
        ((1.0 - q) - y).abs() <= 1e-12,
        "loss {} against the recurrence {y}",
        1.0 - q
    );
    let closed = k * 365f64.powf(p);
    assert!(
        (y / closed - 1.0).abs() < 0.01,
        "{y} against k·t^p = {closed}"
    );
}

/// The service's tabulated rates (a 1/64 grid of capacities, linear between) against
/// rates computed exactly at every window, over two years of paper-5's plan and
/// baseline, for each cell: within 1e-5 of capacity, 1 % of the 0.1 % that the service
/// may differ from blast-lite (docs/model.md §3.4), even past end of life (the LG MJ1
/// cell is at 0.76 by then).
#[test]
fn tabulated_rates_follow_the_exact_ones() {
    let r = solve(&paper_5("paper")).unwrap();
    for schedule in [&r.schedule, &r.baseline.schedule] {
        let block = Block::of(&Path::of(schedule)).unwrap();
        for model in FITTED {
            let fit = model.fit().unwrap();
            let stop = Stop {
                days: 730.0,
                capacity: 0.0,
            };
            let fast = Cell::new(fit, &block, 25.0).run(State::default(), stop, false);
            let exact = Cell::new(fit, &block, 25.0).run(State::default(), stop, true);
            let (a, b) = (fast.state.capacity(fit), exact.state.capacity(fit));
            assert!((a - b).abs() < 1e-5, "{}: {a} against {b}", fit.name);
            assert_eq!(fast.windows, exact.windows);
        }
    }
}

/// The figures for paper-5: the default physics projects +86 % life, NREL's LFP
/// 250 Ah fit +7 % for the same two SOC profiles. Every result lists all four models,
/// and the baseline's depth of discharge (0.39) is outside the LFP fit's tested 0.8–1.
#[test]
fn paper_5_life_by_model() {
    let r = solve(&paper_5("paper")).unwrap();
    let names: Vec<CellModel> = r.life_by_model.iter().map(|l| l.model).collect();
    assert_eq!(names, CellModel::ALL.to_vec());
    let paper = &r.life_by_model[0];
    assert_eq!(paper.plan_life_days, r.estimate.projected_life_days);
    assert!(
        (paper.life_pct - 86.0).abs() < 0.5,
        "paper {}",
        paper.life_pct
    );
    let lfp = &r.life_by_model[1];
    assert!((lfp.life_pct - 7.0).abs() < 0.5, "lfp {}", lfp.life_pct);
    assert!(lfp
        .baseline_outside_tested_range
        .iter()
        .any(|s| s.starts_with("DOD 0.39")));
    // The LTO fit was measured at 30–60 °C; paper-5 runs at 25 °C.
    assert!(r.life_by_model[3]
        .plan_outside_tested_range
        .iter()
        .any(|s| s.starts_with("temperature 25")));
    // Chosen, a fitted model gives the estimate its own life.
    let chosen = solve(&paper_5("lfp_gr_250ah")).unwrap();
    let row = &chosen.life_by_model[1];
    assert_eq!(row.plan_life_days, chosen.estimate.projected_life_days);
    assert_eq!(
        row.baseline_life_days,
        chosen.baseline.estimate.projected_life_days
    );
    assert!((row.baseline_life_days - lfp.baseline_life_days).abs() < 1e-9);
}

/// A used battery is a new cell aged on the baseline's duty until it has lost
/// `capacity_fade_ah`: its capacity is then 1 − Q_0/C_nom, and the baseline's life left
/// is the new battery's life less the days that took.
#[test]
fn a_used_battery_continues_from_the_baselines_duty() {
    let r = solve(&paper_5("paper")).unwrap();
    for model in FITTED {
        let fit = model.fit().unwrap();
        let new = Judge::new(fit, 40.0, 0.0, 0.2, &r.baseline.schedule);
        let used = Judge::new(fit, 40.0, 0.05, 0.2, &r.baseline.schedule);
        if used.state_short {
            continue;
        }
        let q = used.state.capacity(fit);
        assert!((q - 0.95).abs() < 1e-9, "{}: q = {q}", fit.name);
        let block = Block::of(&Path::of(&r.baseline.schedule)).unwrap();
        let mut cell = Cell::new(fit, &block, 40.0);
        let aged = cell
            .run(
                State::default(),
                Stop {
                    days: 1e5,
                    capacity: 0.95,
                },
                false,
            )
            .crossed
            .unwrap();
        let whole = new.life_days(&r.baseline.schedule);
        let left = used.life_days(&r.baseline.schedule);
        assert!(
            ((aged.days + left) / whole - 1.0).abs() < 0.01,
            "{}: {} + {left} against {whole}",
            fit.name,
            aged.days
        );
    }
}

/// Under each fitted model, on the fidelity bench's requests (per-group, N = 3–10 shaped
/// like paper-5, and the same in paper mode; both charge timings; both aims), the
/// baseline guard holds (docs/model.md §3.5): no plan has fewer horizons to end of life
/// than its baseline (the cell's life, not capped, over the horizon), lives shorter by
/// the reported days, or is later than the baseline by more than 1 s.
#[test]
fn a_fitted_plan_is_never_worse_than_its_baseline() {
    for model in FITTED {
        for i in 0..6u64 {
            for (decisions, timing) in [
                ("per_group", "after_tasks"),
                ("paper", "after_tasks"),
                ("per_group", "just_in_time"),
                ("paper", "just_in_time"),
            ] {
                let aim = if i % 2 == 0 { "life" } else { "horizon" };
                let n = 3 + (i % 8) as usize;
                let mut body = json!({"decisions": decisions,
                                      "objective": {"charge_timing": timing, "aim": aim},
                                      "degradation": {"model": model.name()}});
                body["task_groups"] = json!(crate::common::task_groups(n, 9_000 + i));
                let req = request(body);
                let r = solve(&req).unwrap();
                let (p, b) = (&r.estimate, &r.baseline.estimate);
                let what = format!("{} {decisions} {timing} {aim} {i}", model.name());
                assert!(
                    p.total_delay_s <= b.total_delay_s + 1.0,
                    "{what}: delay {} vs {}",
                    p.total_delay_s,
                    b.total_delay_s
                );
                let judge = Judge::new(model.fit().unwrap(), 25.0, 0.0, 0.2, &[]);
                // n = life / H_tot, H_tot the windows plus the overrun.
                let windows: f64 = req.task_groups.iter().map(|g| g.window_s).sum();
                let horizons = |schedule: &[amr_planner::model::ScheduleEntry], delay: f64| {
                    let rows: f64 = schedule.iter().map(|e| e.delay_s).sum();
                    let h = windows + (delay - rows);
                    judge.life_days_uncapped(schedule) * 86_400.0 / h
                };
                let (n_plan, n_base) = (
                    horizons(&r.schedule, p.total_delay_s),
                    horizons(&r.baseline.schedule, b.total_delay_s),
                );
                assert!(
                    n_plan >= n_base * (1.0 - 1e-9),
                    "{what}: horizons {n_plan} vs {n_base}"
                );
                assert!(
                    p.projected_life_days >= b.projected_life_days * (1.0 - 1e-9),
                    "{what}: life {} vs {}",
                    p.projected_life_days,
                    b.projected_life_days
                );
            }
        }
    }
}

/// The MILP's calendar cost for a new LG MJ1 cell is the fit's rate over the horizon: a
/// new cell's fade over a block is proportional to its rates (the first step is k·Δx^p,
/// and each forward step scales with k when the state does), so the linear costs
/// integrated over the baseline's horizon give back its calendar fade up to the straight
/// line through e^{57.7·SOC/T} over [0.2, 1] (within 1 %). Its charge coefficient is one
/// figure for every group and its C-rate stress is 0.
#[test]
fn the_linear_costs_are_the_fitted_rates() {
    let r = solve(&paper_5("nmc811_grsi_lgmj1")).unwrap();
    let c = &r.coefficients;
    assert_eq!(c.c_rate_stress_per_c, 0.0);
    assert!(c.charge_ah_per_soc.windows(2).all(|w| w[0] == w[1]));
    let linear: f64 = r
        .baseline
        .schedule
        .iter()
        .flat_map(|e| e.segments())
        .map(|s| {
            let hours = s.duration_s / 3600.0;
            hours * (c.calendar_ah_per_h + c.calendar_ah_per_soc_h * 0.5 * (s.soc_from + s.soc_to))
        })
        .sum();
    let fade = r.baseline.estimate.calendar_fade_ah;
    assert!(
        (linear / fade - 1.0).abs() < 0.01,
        "{linear} against {fade}"
    );
}

/// `idle_only` shapes only the MILP's linear calendar term; under a fitted cell the
/// objective's calendar term is still the cell's, which ages all the time: it equals the
/// estimate's calendar fade, and the guard holds.
#[test]
fn idle_only_shapes_only_the_milp_under_a_fitted_cell() {
    let mut body: Value =
        serde_json::from_str(include_str!("../../examples/paper-5.json")).unwrap();
    body["degradation"] = json!({"model": "nmc_lto_10ah"});
    body["objective"] = json!({"calendar_aging": "idle_only", "aim": "horizon"});
    let r = solve(&request(body)).unwrap();
    assert_eq!(r.objective.calendar_ah, r.estimate.calendar_fade_ah);
    assert!(r.estimate.projected_life_days >= r.baseline.estimate.projected_life_days);
}

/// A horizon of months is sampled coarser than every 60 s (at most 100 001 samples), and
/// one of 10^17 s still gives finite figures (schemathesis sent such a plan).
#[test]
fn long_horizons_are_sampled_within_bounds() {
    let schedule = [block_row(4.0e17)];
    let block = Block::of(&Path::of(&schedule)).unwrap();
    assert_eq!(block.t.len(), 100_001);
    assert_eq!(block.repeats, 1.0);
    let fit = CellModel::LfpGr250ah.fit().unwrap();
    let judge = Judge::new(fit, 25.0, 0.0, 0.2, &[]);
    assert!(judge.life_days(&schedule).is_finite());
    assert!(judge.horizon_fade(&schedule).calendar.is_finite());
}

fn block_row(idle_s: f64) -> ScheduleEntry {
    let mut row = parked(0.5)[0].clone();
    row.idle_s = idle_s;
    row
}

/// The LTO cell's calendar loss falls with time (p = −0.553). After a short first window a
/// forward step can overshoot below 0, where BLAST-Lite's next step is NaN; the step then
/// follows the curve k·(x + dx)^p, so every figure stays finite (docs/model.md §3.4). On the
/// bench's baseline-feasible requests just in time (where one plan's fade was NaN before).
#[test]
fn the_falling_lto_law_never_overshoots() {
    use amr_planner::model::cells::sim::power_step;
    let (k, p) = (2.0e-5_f64, -0.553_f64);
    let y0 = k * 0.1f64.powf(p);
    let y1 = y0 + power_step(y0, 1.0, k, p);
    assert!((y1 - k * 1.1f64.powf(p)).abs() < 1e-15, "{y1}");
    for i in 0..10u64 {
        let n = 4 + (i % 17) as usize;
        let mut body = json!({"decisions": "per_group",
            "vehicle": {"initial_soc": 0.8, "final_soc": 0.8},
            "objective": {"charge_timing": "just_in_time"},
            "degradation": {"model": "nmc_lto_10ah"}});
        body["task_groups"] = json!(crate::common::task_groups(n, 19_000 + i));
        let r = solve(&request(body)).unwrap();
        for e in [&r.estimate, &r.baseline.estimate] {
            assert!(
                e.total_fade_ah.is_finite() && e.projected_life_days.is_finite(),
                "request {i}: {e:?}"
            );
        }
    }
}
