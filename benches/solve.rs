//! Build + solve time of one request (MILP, polishing, simulation, estimate) for N task
//! groups, in both decision modes, both calendar forms and both charge timings
//! (`after_tasks`, and `just_in_time` as the series `…-jit`), on seeded random instances
//! shaped like `examples/paper-5.json` (distances 3–19 km, windows 2–4 h, the defaults
//! of docs/model.md §1, the default grid of each calendar form).
//!
//! `cargo bench --bench solve` runs criterion (10 samples each), then prints a Markdown
//! table for docs/performance.md: the median and p90 over criterion's samples, the
//! model's size and the status and gap of one solve, and per series the exponent b of a
//! least-squares fit time ≈ a·N^b, and the ratio of each just-in-time median to its
//! after-tasks one. `cargo bench --bench solve -- per_group` runs one mode (criterion's
//! filter: a substring of `solve-MODE-CALENDAR[-jit]/N`, or its end with a trailing `$`,
//! e.g. `idle_only/10$`); the tables list what ran.

mod common;

use amr_planner::model::{solve, PlanRequest, PlanResult};
use criterion::{BenchmarkId, Criterion};
use serde_json::json;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

const SIZES: [usize; 5] = [5, 10, 50, 200, 1000];

/// The request time limit: the default 10 s, and the target's 60 s at N = 1000.
fn time_limit_s(n: usize) -> f64 {
    if n >= 1000 {
        60.0
    } else {
        10.0
    }
}

fn instance(n: usize, mode: &str, calendar: &str, timing: &str) -> PlanRequest {
    common::request(
        n,
        42 + n as u64,
        json!({
            "decisions": mode,
            "objective": {"calendar_aging": calendar, "charge_timing": timing},
            "solver": {"time_limit_s": time_limit_s(n)}
        }),
    )
}

/// The series name of a charge timing: the after-tasks series keep their names.
fn timing_suffix(timing: &str) -> &'static str {
    if timing == "just_in_time" {
        "-jit"
    } else {
        ""
    }
}

/// Per-iteration times in ms of criterion's samples of one benchmark, from its
/// `new/sample.json` (each sample's total time over its iteration count).
fn sample_ms(dir: &Path) -> Option<Vec<f64>> {
    let text = std::fs::read_to_string(dir.join("new").join("sample.json")).ok()?;
    let v: serde_json::Value = serde_json::from_str(&text).ok()?;
    let iters = v["iters"].as_array()?;
    let times = v["times"].as_array()?;
    let mut ms: Vec<f64> = iters
        .iter()
        .zip(times)
        .map(|(i, t)| t.as_f64().unwrap_or(f64::NAN) / i.as_f64().unwrap_or(f64::NAN) / 1e6)
        .collect();
    ms.sort_by(f64::total_cmp);
    Some(ms)
}

/// The `q`-quantile (nearest rank) of sorted values.
fn quantile(sorted: &[f64], q: f64) -> f64 {
    sorted[((q * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len()) - 1]
}

/// Exponent b of the least-squares line log t = log a + b·log N.
fn growth_exponent(points: &[(usize, f64)]) -> f64 {
    let xy: Vec<(f64, f64)> = points
        .iter()
        .map(|&(n, t)| ((n as f64).ln(), t.ln()))
        .collect();
    let k = xy.len() as f64;
    let (mx, my) = (
        xy.iter().map(|p| p.0).sum::<f64>() / k,
        xy.iter().map(|p| p.1).sum::<f64>() / k,
    );
    let sxy: f64 = xy.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    let sxx: f64 = xy.iter().map(|p| (p.0 - mx).powi(2)).sum();
    sxy / sxx
}

/// One benchmark: its key and the result of one solve.
struct Row {
    mode: &'static str,
    calendar: &'static str,
    timing: &'static str,
    n: usize,
    result: PlanResult,
}

fn main() {
    let out = std::env::var_os("CARGO_TARGET_DIR")
        .map_or_else(|| PathBuf::from("target"), PathBuf::from)
        .join("criterion");
    let mut c = Criterion::default()
        .sample_size(10)
        .warm_up_time(Duration::from_millis(200))
        .output_directory(&out)
        .configure_from_args();
    // Criterion's positional filter, applied here too so that skipped benchmarks are
    // neither solved once nor reported from an older run's samples.
    let filter = std::env::args().skip(1).find(|a| !a.starts_with('-'));
    let mut rows = Vec::new();
    for mode in ["paper", "per_group"] {
        for calendar in ["whole_horizon", "idle_only"] {
            for timing in ["after_tasks", "just_in_time"] {
                let name = format!("solve-{mode}-{calendar}{}", timing_suffix(timing));
                let mut group = c.benchmark_group(&name);
                for n in SIZES {
                    let id = format!("{name}/{n}");
                    let selected = match filter.as_deref() {
                        None => true,
                        // The one regex form criterion's filter is used with here: an exact end.
                        Some(f) => match f.strip_suffix('$') {
                            Some(end) => id.ends_with(end),
                            None => id.contains(f),
                        },
                    };
                    if !selected {
                        continue;
                    }
                    let req = instance(n, mode, calendar, timing);
                    let t = Instant::now();
                    let result = solve(&req).expect("bench instance solves");
                    let once_ms = t.elapsed().as_secs_f64() * 1e3;
                    // Ten samples of at least one solve each, whatever a solve takes.
                    group
                        .measurement_time(Duration::from_secs_f64((12.0 * once_ms / 1e3).max(2.0)));
                    group.bench_with_input(BenchmarkId::from_parameter(n), &req, |b, req| {
                        b.iter(|| solve(req).expect("bench instance solves"))
                    });
                    rows.push(Row {
                        mode,
                        calendar,
                        timing,
                        n,
                        result,
                    });
                }
                group.finish();
            }
        }
    }
    c.final_summary();

    println!("\n| mode | calendar | timing | N | median | p90 | columns | binaries | rows | status | MIP gap | exact objective (Ah) |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|");
    let mut fits: Vec<(String, Vec<(usize, f64)>)> = Vec::new();
    let mut medians = Vec::new();
    for r in &rows {
        let dir = out
            .join(format!(
                "solve-{}-{}{}",
                r.mode,
                r.calendar,
                timing_suffix(r.timing)
            ))
            .join(r.n.to_string());
        let ms = sample_ms(&dir).expect("criterion wrote the samples");
        let (median, p90) = (quantile(&ms, 0.5), quantile(&ms, 0.9));
        medians.push(median);
        let s = &r.result.solver;
        println!(
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {:?} | {:.1e} | {:.6} |",
            r.mode,
            r.calendar,
            r.timing,
            r.n,
            human(median),
            human(p90),
            s.variables,
            s.binaries,
            s.constraints,
            s.status,
            s.mip_gap,
            r.result.objective.total_ah
        );
        let key = format!("{} / {} / {}", r.mode, r.calendar, r.timing);
        match fits.iter_mut().find(|f| f.0 == key) {
            Some(f) => f.1.push((r.n, median)),
            None => fits.push((key, vec![(r.n, median)])),
        }
    }
    println!("\n| mode | calendar | N | after_tasks median | just_in_time median | just_in_time / after_tasks | just_in_time exact objective / after_tasks |");
    println!("|---|---|---|---|---|---|---|");
    for (r, jit_median) in rows.iter().zip(&medians) {
        if r.timing != "just_in_time" {
            continue;
        }
        let twin = rows.iter().zip(&medians).find(|(a, _)| {
            a.timing == "after_tasks" && a.mode == r.mode && a.calendar == r.calendar && a.n == r.n
        });
        if let Some((a, after_median)) = twin {
            println!(
                "| {} | {} | {} | {} | {} | {:.2} | {:.4} |",
                r.mode,
                r.calendar,
                r.n,
                human(*after_median),
                human(*jit_median),
                jit_median / after_median,
                r.result.objective.total_ah / a.result.objective.total_ah
            );
        }
    }
    println!("\n| series | fit of the median, time ≈ a·N^b: b over N = 50…1000 | b over all N |");
    println!("|---|---|---|");
    for (key, points) in fits {
        let large: Vec<(usize, f64)> = points.iter().copied().filter(|p| p.0 >= 50).collect();
        println!(
            "| {key} | {:.2} | {:.2} |",
            growth_exponent(&large),
            growth_exponent(&points)
        );
    }
}

/// A duration in ms, in the unit that reads best.
fn human(ms: f64) -> String {
    if ms >= 1000.0 {
        format!("{:.2} s", ms / 1e3)
    } else if ms >= 10.0 {
        format!("{ms:.0} ms")
    } else {
        format!("{ms:.2} ms")
    }
}
