//! The rectangle method of docs/model.md §4: the closed-form plane against the normal
//! equations (paper eq. 19), its error bound, and why the cell-membership
//! constraints are there.

use amr_planner::model::milp::cell_plane;
use amr_planner::model::{solve_with, MilpOptions, PlanRequest, RectangleForm};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::json;

/// Least squares over the four corners by the normal equations (XᵀX)β = Xᵀy, solved by
/// Gaussian elimination with partial pivoting.
fn normal_equations(s: [f64; 2], x: [f64; 2]) -> [f64; 3] {
    let corners = [(s[0], x[0]), (s[1], x[0]), (s[0], x[1]), (s[1], x[1])];
    let mut a = [[0.0f64; 4]; 3];
    for &(u, v) in &corners {
        let row = [1.0, u, v];
        for i in 0..3 {
            for j in 0..3 {
                a[i][j] += row[i] * row[j];
            }
            a[i][3] += row[i] * u * v;
        }
    }
    for col in 0..3 {
        let p = (col..3)
            .max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs()))
            .unwrap();
        a.swap(col, p);
        let pivot = a[col];
        for (r, row) in a.iter_mut().enumerate() {
            if r != col {
                let f = row[col] / pivot[col];
                for (x, p) in row.iter_mut().zip(pivot).skip(col) {
                    *x -= f * p;
                }
            }
        }
    }
    [a[0][3] / a[0][0], a[1][3] / a[1][1], a[2][3] / a[2][2]]
}

#[test]
fn closed_form_plane_equals_the_normal_equations() {
    let mut rng = ChaCha8Rng::seed_from_u64(19);
    for _ in 0..200 {
        let s0 = rng.random_range(0.0..0.9);
        let s1 = s0 + rng.random_range(0.01..0.5);
        let x0 = rng.random_range(0.0..20_000.0);
        let x1 = x0 + rng.random_range(10.0..20_000.0);
        let (a, b, c) = cell_plane(s0, s1, x0, x1);
        let [a2, b2, c2] = normal_equations([s0, s1], [x0, x1]);
        let scale = s1 * x1;
        assert!((a - a2).abs() <= 1e-9 * scale, "A {a} vs {a2}");
        assert!((b - b2).abs() <= 1e-9 * x1, "B {b} vs {b2}");
        assert!((c - c2).abs() <= 1e-9 * s1.max(1.0), "C {c} vs {c2}");
    }
}

#[test]
fn plane_error_in_a_cell_is_at_most_a_quarter_of_the_cell_area() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for _ in 0..100 {
        let s0 = rng.random_range(0.0..0.9);
        let ds = rng.random_range(0.01..0.5);
        let x0 = rng.random_range(0.0..20_000.0);
        let dx = rng.random_range(10.0..20_000.0);
        let (a, b, c) = cell_plane(s0, s0 + ds, x0, x0 + dx);
        let bound = (ds / 2.0) * (dx / 2.0);
        let mut worst: f64 = 0.0;
        for i in 0..=20 {
            for j in 0..=20 {
                let s = s0 + ds * i as f64 / 20.0;
                let x = x0 + dx * j as f64 / 20.0;
                let err = (a + b * s + c * x - s * x).abs();
                assert!(err <= bound * (1.0 + 1e-9), "error {err} > bound {bound}");
                worst = worst.max(err);
            }
        }
        // The bound is reached, at the corners.
        assert!((worst - bound).abs() <= 1e-9 * bound);
    }
}

/// paper-5 with the paper's 2 × 4 grid: the forms differ only where there are cells
/// to choose from.
fn paper5() -> PlanRequest {
    let mut req =
        serde_json::from_str::<PlanRequest>(include_str!("../../examples/paper-5.json")).unwrap();
    req.linearization.soc_intervals = Some(2);
    req.linearization.time_intervals = Some(4);
    req.normalized().unwrap()
}

/// The paper's full MILP with the rectangle method on S̄·Δt_{N+1}. By default paper
/// mode fixes S̄ at its provably optimal lower bound, and the dominance bounds prove
/// that no paper-5 group can end late, either of which leaves no product to approximate.
/// The centre planes everywhere (no zero-edge planes), so that both forms use the same planes.
fn with(form: RectangleForm) -> MilpOptions {
    MilpOptions {
        rectangles: form,
        fix_paper_soc: false,
        dominance_bounds: false,
        zero_edge: false,
        ..MilpOptions::default()
    }
}

#[test]
fn dropping_cell_membership_changes_the_optimum() {
    let req = paper5();
    let hull = solve_with(&req, &with(RectangleForm::ConvexHull)).unwrap();
    let big_m = solve_with(&req, &with(RectangleForm::BigM { membership: true })).unwrap();
    let loose = solve_with(&req, &with(RectangleForm::BigM { membership: false })).unwrap();
    // With membership, both forms of the disjunction give the same optimum.
    let (h, m) = (hull.solver.objective_ah, big_m.solver.objective_ah);
    assert!((h - m).abs() <= 1e-6 * h, "hull {h} vs big-M {m}");
    // Without it, the solver picks whichever plane is lowest, far from S̄·Δt: the MILP
    // value drops below anything the true products allow and the plan's exact
    // objective no longer matches the MILP's.
    let l = loose.solver.objective_ah;
    assert!(l < h - 0.05 * h, "without membership {l} vs {h}");
    assert!(l < loose.objective.total_ah - 0.05 * loose.objective.total_ah);
    let (le, he) = (
        loose.approximation.objective_rel_error,
        hull.approximation.objective_rel_error,
    );
    assert!(
        le > 5.0 * he,
        "objective error without membership {le} vs {he}"
    );
}

#[test]
fn per_group_forms_agree_with_membership() {
    let mut v: serde_json::Value =
        serde_json::from_str(include_str!("../../examples/paper-5.json")).unwrap();
    v["decisions"] = json!("per_group");
    v["task_groups"] = json!(v["task_groups"].as_array().unwrap()[..3]);
    // The paper's grid: the forms differ only where there are cells to choose from.
    v["linearization"] = json!({"soc_intervals": 2, "time_intervals": 4});
    let req = serde_json::from_value::<PlanRequest>(v)
        .unwrap()
        .normalized()
        .unwrap();
    let hull = solve_with(&req, &with(RectangleForm::ConvexHull)).unwrap();
    let big_m = solve_with(&req, &with(RectangleForm::BigM { membership: true })).unwrap();
    let loose = solve_with(&req, &with(RectangleForm::BigM { membership: false })).unwrap();
    let (h, m) = (hull.solver.objective_ah, big_m.solver.objective_ah);
    assert!((h - m).abs() <= 2e-4 * h, "hull {h} vs big-M {m}");
    assert!(loose.solver.objective_ah < h - 0.05 * h);
}

#[test]
fn zero_edge_plane_is_exact_at_zero_time_and_within_half_a_cell_elsewhere() {
    use amr_planner::model::milp::zero_edge_plane;
    let mut rng = ChaCha8Rng::seed_from_u64(23);
    for _ in 0..100 {
        let s0 = rng.random_range(0.0..0.9);
        let ds = rng.random_range(0.01..0.5);
        let tau = rng.random_range(10.0..20_000.0);
        let (a, b, c) = zero_edge_plane(s0, s0 + ds);
        let bound = (ds / 2.0) * tau;
        for i in 0..=20 {
            let s = s0 + ds * i as f64 / 20.0;
            assert_eq!(a + b * s, 0.0, "not exact at X = 0");
            for j in 0..=20 {
                let x = tau * j as f64 / 20.0;
                let err = (a + b * s + c * x - s * x).abs();
                assert!(err <= bound * (1.0 + 1e-9), "error {err} > bound {bound}");
            }
        }
    }
}
