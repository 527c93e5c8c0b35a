//! The planning domain, with no I/O: request and result types, validation,
//! degradation models, exact simulation, baseline and the MILP.
//!
//! [`solve`] is the one pure function the CLI, the worker and the tests call:
//! a normalised request in, a result (or a reasoned failure) out.

pub mod aim;
mod baseline;
pub mod budget;
pub mod cells;
mod choose;
pub mod degradation;
pub mod descent;
mod finish;
pub mod fleet;
pub(crate) mod lp;
pub mod milp;
pub mod polish;
pub mod rainflow;
pub mod robot;
pub mod scoring;
pub mod shift;
pub mod simulate;
pub mod types;
pub mod validate;

pub use milp::{ChargeForm, MilpOptions, RectangleForm};
pub use types::*;
pub use validate::{parse_request, FieldError, ParseError};

use budget::{Budget, Observer};
use degradation::Physics;
use finish::Finishing;
use scoring::Scoring;
use simulate::{simulate_timed, Simulation};

/// Solves a normalised request (see [`PlanRequest::normalized`]) with the default
/// formulation, within `solver.time_limit_s`.
pub fn solve(req: &PlanRequest) -> Result<PlanResult, SolveError> {
    solve_with(req, &MilpOptions::default())
}

/// [`solve`], telling `observer` where the solve is as it goes (the worker shows it on
/// `GET /plans/{id}`).
pub fn solve_observed(req: &PlanRequest, observer: Observer) -> Result<PlanResult, SolveError> {
    let budget = Budget::new(req.solver.time_limit_s, req.task_groups.len(), observer);
    solve_within(req, &MilpOptions::default(), &budget)
}

/// Solves a normalised request with explicit formulation knobs (benchmarks and tests).
pub fn solve_with(req: &PlanRequest, opts: &MilpOptions) -> Result<PlanResult, SolveError> {
    let budget = Budget::unobserved(req.solver.time_limit_s, req.task_groups.len());
    solve_within(req, opts, &budget)
}

/// Solves a normalised request within `budget`: every phase works against its one
/// deadline (docs/model.md §10, "Time limit"), and the exact post-processing of the
/// plan found by then always runs.
pub fn solve_within(
    req: &PlanRequest,
    opts: &MilpOptions,
    budget: &Budget,
) -> Result<PlanResult, SolveError> {
    budget.enter(SolvePhase::Building);
    // The baseline first: it is the robot's past duty for a used battery under a fitted
    // cell, the reference duty of that cell's linear costs (docs/model.md §3.4) and the
    // first reference of the life aim's surrogate (§3.5).
    let paper = Physics::new(req);
    let (base_decision, adjusted) = baseline::rule(req, &paper);
    let base_sim = baseline::simulate(req, &paper, base_decision);
    let scoring = Scoring::new(req, &base_sim.schedule);
    let base_scored = scoring.score(req, &base_sim);
    let baseline = baseline::result(base_decision, adjusted, &base_sim, &base_scored);
    // Under the life aim the calendar form has no effect (docs/model.md §3.5): the MILP
    // and polishing price the whole horizon, as J does.
    let work = working_request(req);
    let milp_phys = scoring.surrogate(&base_sim);
    let mut out = milp::solve_milp(&work, &milp_phys, opts, budget)?;
    // The surrogate updated once, at the MILP's plan.
    let polish_phys = match req.objective.aim {
        Aim::Horizon => milp_phys.clone(),
        Aim::Life => scoring.surrogate(&simulate_timed(
            req,
            &paper,
            out.initial_soc,
            &out.decisions,
            out.timing,
        )),
    };
    let finishing = Finishing {
        req: &work,
        scoring: &scoring,
        phys: &polish_phys,
        opts,
        budget,
        base: &base_scored,
    };
    match req.decisions {
        DecisionMode::PerGroup if opts.polish => {
            budget.enter(SolvePhase::Polishing);
            finishing.per_group(base_decision, &mut out);
        }
        DecisionMode::PerGroup => {}
        DecisionMode::Paper => finishing.paper(base_decision, &mut out),
    }

    budget.enter(SolvePhase::Estimating);
    // docs/model.md §5: simulate exactly, recompute the objective, measure the approximations.
    let sim = simulate_timed(req, &paper, out.initial_soc, &out.decisions, out.timing);
    let scored = scoring.score(req, &sim);
    let approximation = approximation(&out, &sim, &scored.objective);
    let life_by_model = if opts.life_by_model {
        scoring::life_by_model(
            req,
            &scoring,
            (&scored.estimate, &baseline.estimate),
            &sim,
            &base_sim,
        )
    } else {
        Vec::new()
    };
    let (plan_days, base_days) = (
        scored.estimate.projected_life_days,
        baseline.estimate.projected_life_days,
    );
    let savings = Savings {
        objective_pct: percent_saved(baseline.objective.total_ah, scored.objective.total_ah),
        fade_pct: percent_saved(
            baseline.estimate.total_fade_ah,
            scored.estimate.total_fade_ah,
        ),
        life_days: plan_days - base_days,
        life_pct: Savings::life_pct_of(plan_days, base_days),
    };
    let decisions = match req.decisions {
        DecisionMode::Paper => {
            let d = out.decisions[0];
            Decisions {
                target_soc: Some(d.target_soc),
                speed_mps: Some(d.speed_mps),
                c_rate: Some(d.c_rate),
            }
        }
        DecisionMode::PerGroup => Decisions {
            target_soc: None,
            speed_mps: None,
            c_rate: None,
        },
    };
    let coefficients = coefficients(req, &milp_phys, &sim.schedule);
    let mut solver = out.stats;
    solver.polish_ms = out.polish_ms;
    solver.polish_rounds = out.polish_rounds as u64;
    if out.polish_cut_short {
        solver.stopped_by = StoppedBy::DeadlineInPolish;
    }
    solver.total_ms = budget.started().elapsed().as_secs_f64() * 1e3;
    Ok(PlanResult {
        solver,
        decisions,
        schedule: sim.schedule,
        objective: scored.objective,
        approximation,
        estimate: scored.estimate,
        baseline,
        savings,
        coefficients,
        life_by_model,
    })
}

/// The request the MILP and polishing work on: `req` itself under the horizon aim; under
/// the life aim with the whole horizon's calendar term, which J prices (docs/model.md §3.5).
fn working_request(req: &PlanRequest) -> std::borrow::Cow<'_, PlanRequest> {
    if req.objective.aim == Aim::Life && req.objective.calendar_aging != CalendarForm::WholeHorizon
    {
        let mut work = req.clone();
        work.objective.calendar_aging = CalendarForm::WholeHorizon;
        std::borrow::Cow::Owned(work)
    } else {
        std::borrow::Cow::Borrowed(req)
    }
}

/// The reformulation errors of docs/model.md §5.3: the MILP's drive and charge times
/// against the simulated ones, its products and charge term, and its objective against
/// the exact one under the aim.
fn approximation(
    out: &milp::MilpOutcome,
    sim: &Simulation,
    objective: &ObjectiveBreakdown,
) -> Approximation {
    let mut drive_err: f64 = 0.0;
    let mut charge_err: f64 = 0.0;
    for (i, e) in sim.schedule.iter().enumerate() {
        let t = out.drive_s[i];
        if t > 0.0 {
            drive_err = drive_err.max((t - e.drive_s).abs() / t);
        }
        let tc = out.charge_s[i];
        if tc > 0.0 && e.charge_s > 0.0 {
            charge_err = charge_err.max((tc - e.charge_s).abs() / tc);
        }
    }
    Approximation {
        drive_time_rel_error: drive_err,
        charge_time_rel_error: charge_err,
        product_rel_error: out.product_rel_error,
        objective_rel_error: relative(out.stats.objective_ah, objective.total_ah),
        charge_rel_error: out.charge_rel_error,
    }
}

/// The coefficients of the objective, in the units their names give; the charge
/// coefficient of each group is the one of its charge event in `schedule` (its actual
/// swing and level), so that Σ_i K_i·q_i·e^{β(c_i−1)} is the plan's charge term.
pub fn coefficients(req: &PlanRequest, phys: &Physics, schedule: &[ScheduleEntry]) -> Coefficients {
    Coefficients {
        calendar_ah_per_h: phys.a_s * 3600.0,
        calendar_ah_per_soc_h: phys.b_s * 3600.0,
        charge_ah_per_soc: schedule
            .iter()
            .map(|e| phys.swing_coefficient(e.soc_after_tasks, e.soc_after_charge))
            .collect(),
        c_rate_stress_per_c: phys.beta,
        delay_ah_per_h: req.objective.delay_weight_ah_per_h,
    }
}

fn relative(approx: f64, exact: f64) -> f64 {
    if exact != 0.0 {
        (approx - exact).abs() / exact.abs()
    } else {
        approx.abs()
    }
}

fn percent_saved(baseline: f64, plan: f64) -> f64 {
    if baseline != 0.0 {
        100.0 * (baseline - plan) / baseline
    } else {
        0.0
    }
}
