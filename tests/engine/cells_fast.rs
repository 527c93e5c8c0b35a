//! The fast projection of the fitted cells (`Cell::project`, docs/model.md §3.4) against
//! the window-by-window run it replaces (`Cell::run`, the reference), and the run-by-run
//! stress sums against BLAST-Lite's sample-by-sample ones, on the fidelity bench's
//! requests.

use amr_planner::model::cells::anode::AnodeTable;
use amr_planner::model::cells::fits::{anode_potential, anode_potential_and_slope};
use amr_planner::model::cells::profile::{Block, Path};
use amr_planner::model::cells::sim::{Cell, Outcome, State, Stop};
use amr_planner::model::cells::{Judge, NEVER_DAYS};
use amr_planner::model::degradation::MAX_LIFE_DAYS;
use amr_planner::model::{solve, CellModel, PlanRequest, ScheduleEntry};
use serde_json::json;

/// Each fitted cell at the temperatures it is checked at.
const CELLS: [(CellModel, f64); 4] = [
    (CellModel::LfpGr250ah, 25.0),
    (CellModel::Nmc811GrsiLgmj1, 25.0),
    (CellModel::NmcLto10ah, 25.0),
    (CellModel::NmcLto10ah, 45.0),
];

fn request(body: serde_json::Value) -> PlanRequest {
    serde_json::from_value::<PlanRequest>(body)
        .expect("request parses")
        .normalized()
        .expect("request is valid")
}

/// Plans and baselines of `count` requests of each of the fidelity bench's families
/// (random: N = 3–10; baseline-feasible: N = 4–20, S_0 = S_end = 0.8), per group and in
/// paper mode, both charge timings; and paper-5's.
fn schedules(count: u64) -> Vec<(String, Vec<ScheduleEntry>)> {
    let mut out = Vec::new();
    let mut paper: serde_json::Value =
        serde_json::from_str(include_str!("../../examples/paper-5.json")).unwrap();
    paper["objective"] = json!({});
    let r = solve(&request(paper)).unwrap();
    out.push(("paper-5 plan".to_string(), r.schedule));
    out.push(("paper-5 baseline".to_string(), r.baseline.schedule));
    for i in 0..count {
        for (family, n, seed, vehicle) in [
            ("random", 3 + (i % 8) as usize, 9_000 + i, json!({})),
            (
                "feasible",
                4 + (i % 17) as usize,
                19_000 + i,
                json!({"initial_soc": 0.8, "final_soc": 0.8}),
            ),
        ] {
            let (decisions, timing) = match i % 4 {
                0 => ("per_group", "after_tasks"),
                1 => ("paper", "after_tasks"),
                2 => ("per_group", "just_in_time"),
                _ => ("paper", "just_in_time"),
            };
            let mut body = json!({"decisions": decisions, "vehicle": vehicle,
                                  "objective": {"charge_timing": timing}});
            body["task_groups"] = json!(crate::common::task_groups(n, seed));
            let r = solve(&request(body)).unwrap();
            let name = format!("{family} {i} {decisions} {timing}");
            out.push((format!("{name} plan"), r.schedule));
            out.push((format!("{name} baseline"), r.baseline.schedule));
        }
    }
    out
}

/// The run-by-run sums are BLAST-Lite's sample-by-sample ones: every window's stress on
/// the fidelity bench's schedules at capacities from a gain to well past end of life
/// (where the rescaled SOC is clipped), within 1e-12 of its EFC and 1e-9 of its rates (the
/// anode potential's table; 1e-12 without it), relative.
#[test]
fn runs_sum_as_the_samples_do() {
    let mut worst = [0.0f64; 2];
    for (name, schedule) in schedules(30) {
        let block = Block::of(&Path::of(&schedule)).unwrap();
        for (model, temperature) in CELLS {
            let fit = model.fit().unwrap();
            let cell = Cell::new(fit, &block, temperature);
            for w in 0..cell.window_count() {
                for q in [1.04, 1.0, 0.996, 0.992, 0.97, 0.9, 0.8, 0.62, 0.5] {
                    let (a, b) = (cell.exact_stress(w, q), cell.sampled_stress(w, q));
                    assert_eq!(a.days, b.days);
                    let rel = |x: f64, y: f64| (x - y).abs() / y.abs().max(1e-300);
                    let e = rel(a.efc, b.efc);
                    assert!(
                        e <= 1e-12 || (a.efc - b.efc).abs() < 1e-15,
                        "{name} {} w {w} q {q}: efc {} against {}",
                        fit.name,
                        a.efc,
                        b.efc
                    );
                    worst[0] = worst[0].max(e);
                    for k in 0..fit.terms.len() {
                        let e = rel(a.rates[k], b.rates[k]);
                        assert!(
                            e <= 1e-9,
                            "{name} {} w {w} q {q} term {k}: {} against {}",
                            fit.name,
                            a.rates[k],
                            b.rates[k]
                        );
                        worst[1] = worst[1].max(e);
                    }
                }
            }
        }
    }
    println!(
        "runs against samples: efc {:.2e}, rates {:.2e}",
        worst[0], worst[1]
    );
}

/// The anode potential's table follows e^{β·U_a} within 1e-9 (relative) over [0, 1], its
/// Euler–Maclaurin sums of runs follow its values summed point by point within 1e-10, and
/// the slope it is built with is U_a's derivative.
#[test]
fn the_anode_table_follows_the_potential() {
    let beta = -3.56e3 / 298.15;
    let table = AnodeTable::shared(beta);
    let mut worst: f64 = 0.0;
    for i in 0..=200_000 {
        let s = i as f64 / 200_000.0;
        let exact = (beta * anode_potential(s)).exp();
        let e = (table.at(s).unwrap() / exact - 1.0).abs();
        worst = worst.max(e);
        let h = 1e-6;
        let slope = (anode_potential(s + h) - anode_potential(s - h)) / (2.0 * h);
        let (u, du) = anode_potential_and_slope(s);
        assert!((u - anode_potential(s)).abs() <= 1e-15, "{s}: {u}");
        assert!(
            (du - slope).abs() <= 1e-5 * slope.abs().max(1.0),
            "{s}: {du} against {slope}"
        );
    }
    assert!(worst <= 1e-9, "table off by {worst:.2e}");
    assert!(table.at(-0.01).is_none() && table.at(1.01).is_none());
    // Runs of points as a window has them: steps of 0.1–2 % of SOC (6 %/h to 12 C at
    // 60 s), up and down, anywhere in [0, 1].
    let mut sums: f64 = 0.0;
    for i in 0..20_000u64 {
        let x = (i as f64 * 0.618_033_988_749_895).fract();
        let y = (i as f64 * 0.414_213_562_373_095).fract();
        let d = (1e-3 + 0.019 * y) * if i % 2 == 0 { 1.0 } else { -1.0 };
        let count = 1 + (i % 97) as usize;
        let span = (count - 1) as f64 * d.abs();
        if span >= 1.0 {
            continue;
        }
        let lo = x * (1.0 - span);
        let v = if d > 0.0 { lo } else { lo + span };
        let Some(each) = (0..count)
            .map(|j| table.at(v + j as f64 * d))
            .sum::<Option<f64>>()
        else {
            continue;
        };
        let e = (table.sum(v, d, count).unwrap() / each - 1.0).abs();
        assert!(e <= 1e-10, "{v} {d} {count}: {e:.2e}");
        sums = sums.max(e);
    }
    // Rests: steps of nothing, or of the last bit of two fields that should be equal.
    for d in [0.0, 1e-18, -1e-17, 1e-12, 1e-9, -1e-7, 1e-6] {
        for (v, count) in [(0.5784, 96usize), (0.2, 1440), (0.93, 5000), (0.02, 300)] {
            let each: f64 = (0..count)
                .map(|j| table.at(v + j as f64 * d).unwrap())
                .sum();
            let e = (table.sum(v, d, count).unwrap() / each - 1.0).abs();
            assert!(e <= 1e-10, "{v} {d} {count}: {e:.2e}");
            sums = sums.max(e);
        }
    }
    println!("anode table: {worst:.2e}, sums {sums:.2e}");
}

/// The outcomes of the projection and of the stepper (window by window, the reference)
/// from `from` until `stop`.
fn both(cell: &mut Cell, from: State, stop: Stop) -> [Outcome; 2] {
    [cell.project(from, stop), cell.run(from, stop, false)]
}

/// The projection is the stepper's run, on the fidelity bench's 60 requests (plans and
/// baselines) and paper-5's, for each cell (the LTO cell also at 45 °C, where its
/// capacity hardly moves): from a new cell to end of life at 0.8 (capped at 30 years), to
/// a year (the guard's), and to a loss of 5 % (a used battery's state). Each stops after
/// the same window, crosses where the stepper does or not at all, within 1e-6 of its
/// capacity and 2e-5 of its days (measured: 3.4e-7 and 8e-6).
///
/// The bounds: a chunk's Runge–Kutta step is within ~1e-9 of the blocks it replaces where
/// the rates are smooth, the kinks of the rates' linear interpolation on their 1/64 grid
/// cost up to ~1e-7 of a chunk's increment (a chunk moves the capacity at most 1/128),
/// and the small terms of the forward step in the first chunks ~1e-6 of theirs: ~1e-7 of
/// capacity in all, a hundredth of what the grid itself may cost (1e-5, `cells.rs`) and a
/// ten-thousandth of blast-lite's tolerance (cells-compare.sh). The days at a crossing
/// move by that capacity over the capacity's slope: 4e-7 of them at end of life, 8e-6
/// where the LTO cell at 45 °C loses its 5 % over 25 years.
#[test]
fn the_projection_follows_the_stepper() {
    let mut worst = [0.0f64; 2];
    for (name, schedule) in schedules(30) {
        let block = Block::of(&Path::of(&schedule)).unwrap();
        for (model, temperature) in CELLS {
            let fit = model.fit().unwrap();
            let mut cell = Cell::new(fit, &block, temperature);
            for (days, capacity) in [
                (MAX_LIFE_DAYS, 0.8),
                (365.0, f64::NEG_INFINITY),
                (MAX_LIFE_DAYS, 0.95),
            ] {
                let [fast, slow] = both(&mut cell, State::default(), Stop { days, capacity });
                let what = format!(
                    "{name}, {} at {temperature} °C, to {days} d or {capacity}",
                    fit.name
                );
                assert_eq!(fast.windows, slow.windows, "{what}: windows");
                let dq = (fast.state.capacity(fit) - slow.state.capacity(fit)).abs();
                assert!(dq <= 1e-6, "{what}: capacity off by {dq:.2e}");
                worst[0] = worst[0].max(dq);
                match (fast.crossed, slow.crossed) {
                    (Some(a), Some(b)) => {
                        let dd = (a.days / b.days - 1.0).abs();
                        assert!(
                            dd <= 2e-5,
                            "{what}: crossed at {} against {}",
                            a.days,
                            b.days
                        );
                        worst[1] = worst[1].max(dd);
                    }
                    (None, None) => {}
                    (a, b) => panic!("{what}: crossed {a:?} against {b:?}"),
                }
            }
        }
    }
    println!(
        "projection against the stepper: capacity {:.2e}, days {:.2e}",
        worst[0], worst[1]
    );
}

/// The reported life is the uncapped one capped at 30 years. The LTO cell outlives the cap
/// on paper-5 (some 700 years at 25 °C): the uncapped life is the stepper's, run on to the
/// crossing, within 2e-5. Parked, the LTO cell never reaches end of life (its gain
/// outgrows its falling calendar loss, and nothing cycles): infinite, where the LFP cell's
/// calendar loss ends its life.
#[test]
fn the_uncapped_life_goes_past_30_years() {
    let mut paper: serde_json::Value =
        serde_json::from_str(include_str!("../../examples/paper-5.json")).unwrap();
    paper["objective"] = json!({});
    let r = solve(&request(paper)).unwrap();
    // A day parked at SOC 0.5: paper-5's first row, idle only.
    let mut row = r.schedule[0].clone();
    (row.drive_s, row.charge_s, row.idle_s) = (0.0, 0.0, 86_400.0);
    (row.charge_start_s, row.c_rate) = (None, None);
    (row.soc_start, row.soc_after_tasks, row.soc_after_charge) = (0.5, 0.5, 0.5);
    let parked = vec![row];
    let mut past = 0;
    for (model, temperature) in CELLS.into_iter().chain([(CellModel::NmcLto10ah, 60.0)]) {
        let fit = model.fit().unwrap();
        let judge = Judge::new(fit, temperature, 0.0, 0.2, &[]);
        for (schedule, is_parked) in [
            (&r.schedule, false),
            (&r.baseline.schedule, false),
            (&parked, true),
        ] {
            let uncapped = judge.life_days_uncapped(schedule);
            assert_eq!(judge.life_days(schedule), uncapped.min(MAX_LIFE_DAYS));
            if model == CellModel::NmcLto10ah && is_parked {
                assert_eq!(uncapped, f64::INFINITY, "{} at {temperature} °C", fit.name);
                continue;
            }
            if temperature == 60.0 {
                continue;
            }
            assert!(uncapped.is_finite(), "{} at {temperature} °C", fit.name);
            past += usize::from(uncapped > MAX_LIFE_DAYS);
            let block = Block::of(&Path::of(schedule)).unwrap();
            let stop = Stop {
                days: NEVER_DAYS,
                capacity: 0.8,
            };
            let slow = Cell::new(fit, &block, temperature).run(State::default(), stop, false);
            let days = slow.crossed.unwrap().days;
            assert!(
                (uncapped / days - 1.0).abs() <= 2e-5,
                "{}: {uncapped} against {days}",
                fit.name
            );
        }
    }
    assert!(
        past >= 4,
        "the LTO cell outlives the cap on paper-5 at 25 and 45 °C"
    );
}
