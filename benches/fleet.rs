//! Fleet plans (docs/fleet.md): the quality table over the 50 seeded random fleets of
//! the tests (savings against each comparison, and the method each took), and the
//! speed targets: the wall time and peak memory of whole `amr-planner fleet-solve` runs.
//!
//! `cargo bench --bench fleet` prints Markdown for docs/fleet.md and
//! docs/performance.md; `--quick` runs 10 fleets and the small size only.

mod common;

use amr_planner::model::fleet::robots::RobotCtx;
use amr_planner::model::fleet::{bound, solve_fleet, FleetRequest};
use amr_planner::model::validate::parse_body;
use serde_json::Value;
use std::time::Instant;

fn fleet(v: &Value) -> FleetRequest {
    parse_body::<FleetRequest>(v.to_string().as_bytes())
        .expect("parses")
        .normalized()
        .expect("valid")
}

fn quality(count: u64) {
    let names = ["dispatcher", "charger_unaware", "threshold"];
    let mut saved: Vec<Vec<f64>> = vec![Vec::new(); 3];
    let mut fallbacks = [0usize; 3];
    let mut methods = std::collections::BTreeMap::new();
    let mut ms = Vec::new();
    let mut gaps = Vec::new();
    let mut rows = Vec::new();
    // The search alone against the best comparison: the plan is the best of the
    // search's plan and the three comparisons (the first of equals kept), so it is
    // strictly below the best comparison exactly when the search's plan is.
    let mut search_gains = Vec::new();
    for seed in 0..count {
        let req = fleet(&common::fleet::random_fleet(seed));
        let started = Instant::now();
        let r = solve_fleet(&req);
        let wall_ms = started.elapsed().as_secs_f64() * 1e3;
        ms.push(r.solver.total_ms);
        // The bound's own time: the same call the solve makes, after it.
        let ctxs = RobotCtx::all(&req);
        let t = Instant::now();
        let b = bound::lower_bound(
            &req,
            &ctxs,
            (r.plan.estimate.total_delay_s, r.plan.objective.total_ah),
            t + std::time::Duration::from_secs(1),
        )
        .expect("the paper's physics has a bound");
        let bound_ms = t.elapsed().as_secs_f64() * 1e3;
        let gap = r.solver.gap.expect("a gap");
        gaps.push(gap);
        let o = &r.plan.objective;
        rows.push(format!(
            "| {seed} | {} | {} | {} | {:.4} | {:.4} | {:.4} | {:.4} | {:.4} | {:.1} % | {:.1} | {:.0} |",
            req.robots.len(),
            req.task_groups.len(),
            req.chargers.len(),
            o.total_ah,
            o.charge_ah + o.calendar_ah + o.balance_ah,
            b.fade_ah,
            o.delay_ah,
            b.delay_ah,
            100.0 * gap,
            bound_ms,
            wall_ms,
        ));
        *methods.entry(r.solver.method.clone()).or_insert(0) += 1;
        let c = &r.comparisons;
        let theirs = [
            c.dispatcher.objective.total_ah,
            c.charger_unaware.schedule.objective.total_ah,
            c.threshold.objective.total_ah,
        ];
        let best = theirs.iter().cloned().fold(f64::INFINITY, f64::min);
        if r.plan.objective.total_ah < best {
            search_gains.push(100.0 * (best - r.plan.objective.total_ah) / best);
        }
        for (i, t) in theirs.iter().enumerate() {
            saved[i].push(100.0 * (t - r.plan.objective.total_ah) / t);
            if r.plan.objective.total_ah == *t {
                fallbacks[i] += 1;
            }
        }
    }
    println!("| against | mean saving | worst saving | best saving | plans equal to it |");
    println!("|---|---|---|---|---|");
    for (i, name) in names.iter().enumerate() {
        let s = &saved[i];
        let mean = s.iter().sum::<f64>() / s.len() as f64;
        let worst = s.iter().cloned().fold(f64::INFINITY, f64::min);
        let best = s.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        println!(
            "| `{name}` | {mean:.1} % | {worst:.1} % | {best:.1} % | {} of {count} |",
            fallbacks[i]
        );
    }
    gaps.sort_by(f64::total_cmp);
    let pct = |q: f64| 100.0 * gaps[((gaps.len() - 1) as f64 * q).round() as usize];
    println!(
        "\ngap to the bound over {count} fleets: median {:.1} %, quartiles {:.1} % and {:.1} %, least {:.1} %, largest {:.1} %; {} within 10 %",
        pct(0.5),
        pct(0.25),
        pct(0.75),
        pct(0.0),
        pct(1.0),
        gaps.iter().filter(|&&g| g <= 0.1).count()
    );
    println!("\n| seed | K | N | C | objective Ah | fade + balance Ah | its bound | delay Ah | its bound | gap | bound ms | solve ms |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|");
    for row in &rows {
        println!("{row}");
    }
    let wins = search_gains.len();
    let gain_sum: f64 = search_gains.iter().sum();
    println!(
        "\nthe search alone strictly below the best comparison: {wins} of {count}; \
         mean gain {:.1} % over those, {:.1} % over all {count} (0 where it is not below)",
        if wins > 0 {
            gain_sum / wins as f64
        } else {
            0.0
        },
        gain_sum / count as f64
    );
    ms.sort_by(f64::total_cmp);
    println!(
        "\nmethods: {methods:?}; solve time median {:.0} ms, largest {:.0} ms",
        ms[ms.len() / 2],
        ms[ms.len() - 1]
    );
}

/// Wall time and the child's peak RSS of one `fleet-solve` run.
fn timed_cli(req: &Value) -> (f64, f64, Value) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("fleet.json");
    std::fs::write(&path, req.to_string()).unwrap();
    let bin = env!("CARGO_BIN_EXE_amr-planner");
    let started = Instant::now();
    let out = std::process::Command::new(bin)
        .args(["fleet-solve", path.to_str().unwrap()])
        .output()
        .unwrap();
    let wall = started.elapsed().as_secs_f64();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: getrusage writes into the zeroed struct it is given.
    unsafe { libc::getrusage(libc::RUSAGE_CHILDREN, &mut usage) };
    let peak_mb = usage.ru_maxrss as f64 / 1024.0;
    (wall, peak_mb, serde_json::from_slice(&out.stdout).unwrap())
}

fn main() {
    let quick = std::env::args().any(|a| a == "--quick");
    quality(if quick { 10 } else { 50 });
    // (K, N, C, target s, time limit s): the request's own 30 s, or the target where
    // the search cannot finish sooner than it (K = 100, N = 1 000 is cut by its limit,
    // and its plan at 10 s is as good as at 30 s, docs/fleet.md §8).
    let sizes: &[(usize, usize, usize, f64, f64)] = if quick {
        &[(10, 100, 3, 0.5, 30.0)]
    } else {
        &[
            (10, 100, 3, 0.5, 30.0),
            (50, 1000, 10, 30.0, 30.0),
            (100, 1000, 10, 10.0, 10.0),
            (100, 1000, 10, 10.0, 30.0),
        ]
    };
    println!("\n| K | N | C | time limit | wall time | target | peak RSS | method | stopped by | saving vs best comparison | gap to the bound | bound ms |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|");
    for &(k, n, c, target, limit) in sizes {
        let mut req = common::fleet::sized_fleet(k, n, c, 1);
        req["solver"]["time_limit_s"] = serde_json::json!(limit);
        let (wall, peak, out) = timed_cli(&req);
        // The bound's own time on this request, aimed at the plan's delay as in the solve.
        let parsed = fleet(&req);
        let ctxs = RobotCtx::all(&parsed);
        let t = Instant::now();
        let delay_s = out["estimate"]["total_delay_s"].as_f64().unwrap();
        bound::lower_bound(
            &parsed,
            &ctxs,
            (delay_s, out["objective"]["total_ah"].as_f64().unwrap()),
            t + std::time::Duration::from_secs(1),
        );
        let bound_ms = t.elapsed().as_secs_f64() * 1e3;
        let plan = out["objective"]["total_ah"].as_f64().unwrap();
        let best = ["dispatcher", "charger_unaware", "threshold"]
            .iter()
            .map(|n| {
                out["comparisons"][n]["objective"]["total_ah"]
                    .as_f64()
                    .unwrap()
            })
            .fold(f64::INFINITY, f64::min);
        println!(
            "| {k} | {n} | {c} | {limit} s | {wall:.2} s | {target} s | {peak:.0} MB | {} | {} | {:.1} % | {:.1} % | {bound_ms:.1} |",
            out["solver"]["method"].as_str().unwrap(),
            out["solver"]["stopped_by"].as_str().unwrap(),
            100.0 * (best - plan) / best,
            100.0 * out["solver"]["gap"].as_f64().unwrap_or(f64::NAN)
        );
    }
    warm_starts();
}

/// The warm start's speed target (docs/fleet.md §8): the K = 10, N = 100 fleet solved
/// without one group, then whole, from that plan and from scratch.
fn warm_starts() {
    println!("\n| K | N | C | group added | from scratch | warm | target | objective from scratch | warm | robots solved warm |");
    println!("|---|---|---|---|---|---|---|---|---|---|");
    let full = common::fleet::sized_fleet(10, 100, 3, 1);
    for g in [10, 30, 50, 70, 90] {
        let (_, _, before) = timed_cli(&common::fleet::without_group(&full, g));
        let (scratch_s, _, scratch) = timed_cli(&full);
        let mut warm = full.clone();
        warm["warm_start"] = common::fleet::warm_start_of(&before);
        let (warm_s, _, after) = timed_cli(&warm);
        let total = |o: &Value| o["objective"]["total_ah"].as_f64().unwrap();
        println!(
            "| 10 | 100 | 3 | {} | {scratch_s:.3} s | {warm_s:.3} s | 0.2 s | {:.4} Ah | {:.4} Ah | {} |",
            full["task_groups"][g]["id"].as_str().unwrap(),
            total(&scratch),
            total(&after),
            after["solver"]["robot_solves"]
        );
    }
}
