//! Solves that end without an optimal plan are results, not crashes (docs/model.md §7),
//! and the CLI's contract.

use std::io::Write;
use std::process::{Command, Stdio};

use amr_planner::model::{solve, PlanRequest, SolveErrorCode, SolverStatus};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::{json, Value};

fn normalized(v: Value) -> PlanRequest {
    serde_json::from_value::<PlanRequest>(v)
        .unwrap()
        .normalized()
        .unwrap()
}

#[test]
fn an_unreachable_soc_bound_is_infeasible_with_the_reason() {
    // The robot starts above max_soc and g1 uses only ΔS = 0.02: the SOC after g1
    // cannot get back under max_soc, since only driving lowers it.
    let req = normalized(json!({
        "decisions": "per_group",
        "vehicle": {"initial_soc": 0.95, "max_soc": 0.9, "final_soc": 0.5},
        "task_groups": [{"distance_m": 960, "window_s": 3600}, {"distance_m": 5000, "window_s": 3600}]
    }));
    let err = solve(&req).unwrap_err();
    assert_eq!(err.code, SolveErrorCode::Infeasible);
    assert!(err.detail.contains("g1"), "{}", err.detail);
    assert!(err.detail.contains("max_soc"), "{}", err.detail);
}

/// With the default grid (no binaries under `whole_horizon`: HiGHS is stopped inside an
/// LP and has no solution, so the plan is the polished warm start) and with the paper's
/// 2 × 4 grid (a MILP stopped during its search).
#[test]
fn a_tiny_time_limit_on_a_large_instance_returns_the_best_plan_and_its_gap() {
    let mut rng = ChaCha8Rng::seed_from_u64(1000);
    let groups: Vec<Value> = (0..1000)
        .map(|_| {
            json!({"distance_m": rng.random_range(3000.0..19000.0),
                   "window_s": rng.random_range(7200.0..14400.0)})
        })
        .collect();
    for linearization in [json!({}), json!({"soc_intervals": 2, "time_intervals": 4})] {
        let req = normalized(json!({
            "decisions": "per_group",
            "task_groups": groups,
            "linearization": linearization,
            "solver": {"time_limit_s": 0.01}
        }));
        let r = solve(&req).unwrap();
        assert_eq!(r.solver.status, SolverStatus::TimeLimit, "{linearization}");
        assert_eq!(r.schedule.len(), 1000);
        assert!(
            r.solver.mip_gap.is_finite() && r.solver.mip_gap > 0.0,
            "{:?}",
            r.solver
        );
        assert!(r.solver.best_bound_ah <= r.solver.objective_ah);
        let gap = (r.solver.objective_ah - r.solver.best_bound_ah) / r.solver.objective_ah;
        assert!((gap - r.solver.mip_gap).abs() < 1e-12);
        // The plan found is a real plan: it keeps the reserve and ends at the final SOC.
        for e in &r.schedule {
            assert!(e.soc_after_tasks >= req.vehicle.reserve_soc - 1e-9);
            assert!(e.soc_after_charge <= req.vehicle.max_soc + 1e-9);
        }
        assert!(r.schedule[999].soc_after_charge >= req.vehicle.final_soc.unwrap() - 1e-9);
    }
}

fn cli(args: &[&str], stdin: &[u8]) -> (i32, String, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_amr-planner"))
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    child.stdin.take().unwrap().write_all(stdin).unwrap();
    let out = child.wait_with_output().unwrap();
    (
        out.status.code().unwrap(),
        String::from_utf8(out.stdout).unwrap(),
        String::from_utf8(out.stderr).unwrap(),
    )
}

#[test]
fn cli_prints_the_result_and_it_equals_the_library_result() {
    let (code, out, _) = cli(&["solve", "examples/paper-5.json"], b"");
    assert_eq!(code, 0);
    let printed: Value = serde_json::from_str(&out).unwrap();
    let req =
        normalized(serde_json::from_str(include_str!("../../examples/paper-5.json")).unwrap());
    let r = solve(&req).unwrap();
    assert_eq!(
        printed["decisions"],
        serde_json::to_value(&r.decisions).unwrap()
    );
    assert_eq!(
        printed["objective"],
        serde_json::to_value(&r.objective).unwrap()
    );
    assert_eq!(
        printed["schedule"],
        serde_json::to_value(&r.schedule).unwrap()
    );
}

#[test]
fn cli_reads_stdin_and_rejects_invalid_input_with_a_problem_and_exit_2() {
    let body = json!({"task_groups": [{"distance_m": 1000, "window_s": 600},
                                      {"distance_m": 1000, "window_s": 600},
                                      {"distance_m": -4, "window_s": 600}]});
    let (code, out, err) = cli(&["solve", "-"], body.to_string().as_bytes());
    assert_eq!(code, 2);
    assert!(out.is_empty());
    let problem: Value = serde_json::from_str(&err).unwrap();
    assert_eq!(problem["status"], 422);
    assert_eq!(problem["errors"][0]["field"], "task_groups[2].distance_m");
    let (code, _, err) = cli(&["solve", "-"], b"{not json");
    assert_eq!(code, 2);
    let problem: Value = serde_json::from_str(&err).unwrap();
    assert_eq!(problem["status"], 400);
    let (code, out, _) = cli(
        &["solve", "-"],
        include_bytes!("../../examples/paper-5.json"),
    );
    assert_eq!(code, 0);
    assert!(out.contains("\"target_soc\""));
}
