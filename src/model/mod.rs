//! The planning domain, with no I/O: request and result types, validation,
//! degradation models, exact simulation, baseline and the MILP.
//!
//! [`solve`] is the one pure function the CLI, the worker and the tests call:
//! a normalised request in, a result (or a reasoned failure) out.

pub mod budget;
pub mod cells;
pub mod degradation;
pub mod descent;
pub mod fleet;
pub(crate) mod lp;
pub mod milp;
pub mod polish;
pub mod rainflow;
pub mod scoring;
pub mod simulate;
pub mod types;
pub mod validate;

pub use milp::{ChargeForm, MilpOptions, RectangleForm};
pub use types::*;
pub use validate::{parse_request, FieldError, ParseError};

use budget::{Budget, Observer};
use degradation::Physics;
use scoring::Scoring;
use simulate::{simulate, simulate_timed, GroupDecision, Simulation};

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
    // cell, and the reference duty of that cell's linear costs (docs/model.md §3.4).
    let paper = Physics::new(req);
    let (base_decision, adjusted) = baseline_rule(req, &paper);
    let base_sim = simulate_timed(
        req,
        &paper,
        base_decision.target_soc,
        &vec![base_decision; req.task_groups.len()],
        ChargeTiming::AfterTasks,
    );
    let scoring = Scoring::new(req, &base_sim.schedule);
    let phys = scoring.phys.clone();
    let baseline = baseline_result(req, &scoring, base_decision, adjusted, &base_sim);
    let mut out = milp::solve_milp(req, &phys, opts, budget)?;
    if opts.polish && req.decisions == DecisionMode::PerGroup {
        budget.enter(SolvePhase::Polishing);
        polish_per_group(req, &scoring, (opts, budget), &baseline, &mut out);
    }

    if req.decisions == DecisionMode::Paper {
        polish_paper(
            req,
            &scoring,
            (opts, budget),
            (base_decision, &baseline),
            &mut out,
        );
    }

    budget.enter(SolvePhase::Estimating);
    // docs/model.md §5: simulate exactly, recompute the objective, measure the approximations.
    let sim = simulate_timed(req, &phys, out.initial_soc, &out.decisions, out.timing);
    let objective = scoring.objective(req, &sim);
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
    let approximation = Approximation {
        drive_time_rel_error: drive_err,
        charge_time_rel_error: charge_err,
        product_rel_error: out.product_rel_error,
        objective_rel_error: relative(out.stats.objective_ah, objective.total_ah),
        charge_rel_error: out.charge_rel_error,
    };
    let plan_estimate = scoring.estimate(&sim, &objective);
    let life_by_model = if opts.life_by_model {
        scoring::life_by_model(
            req,
            &scoring,
            (&plan_estimate, &baseline.estimate),
            &sim,
            &base_sim,
        )
    } else {
        Vec::new()
    };
    let savings = Savings {
        objective_pct: percent_saved(baseline.objective.total_ah, objective.total_ah),
        fade_pct: percent_saved(baseline.estimate.total_fade_ah, plan_estimate.total_fade_ah),
        life_days: plan_estimate.projected_life_days - baseline.estimate.projected_life_days,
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
    let coefficients = coefficients(req, &phys, &sim.schedule);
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
        objective,
        approximation,
        estimate: plan_estimate,
        baseline,
        savings,
        coefficients,
        life_by_model,
    })
}

/// Paper mode after the MILP: the C-rate refined between the charge term's tangent cuts,
/// and under a fitted cell the guard against the baseline's decisions (docs/model.md §3.4).
fn polish_paper(
    req: &PlanRequest,
    scoring: &Scoring,
    (opts, budget): (&MilpOptions, &Budget),
    (base_decision, baseline): (GroupDecision, &BaselineResult),
    out: &mut milp::MilpOutcome,
) {
    if opts.polish && !budget.passed(budget.work_deadline()) {
        // The C-rate between the charge term's tangent cuts, on the exact objective
        // (polish.rs); the MILP's charge times follow it, so that the reported
        // reformulation errors stay those of the reported decisions.
        let v = &req.vehicle;
        let cuts = lp::tangent_points(v.c_rate.min, v.c_rate.max, opts.tangent_points);
        let first = out.decisions[0];
        if let Some(c) =
            polish::refine_paper_c_rate(req, &scoring.phys, out.initial_soc, first, &cuts)
        {
            for d in &mut out.decisions {
                d.c_rate = c;
            }
            for (t, ds) in out.charge_s.iter_mut().zip(&scoring.phys.delta_soc) {
                *t = 3600.0 * ds / c;
            }
        }
    }
    if scoring.judge.is_some() {
        // A fitted cell judges the MILP's plan against the baseline's decisions.
        let plans = [
            (out.initial_soc, out.decisions.clone()),
            (
                base_decision.target_soc,
                vec![base_decision; req.task_groups.len()],
            ),
        ];
        let polishing = opts.polish.then_some(budget);
        if let Some((s0, d, timing)) = guarded_best(req, (scoring, polishing), baseline, plans) {
            out.initial_soc = s0;
            out.decisions = d;
            out.timing = timing;
        }
    }
}

/// Polishes the MILP's per-group plan on the exact objective (docs/model.md §5.3) and
/// keeps, of it and the other candidates, the one the exact objective prefers.
fn polish_per_group(
    req: &PlanRequest,
    scoring: &Scoring,
    (opts, budget): (&MilpOptions, &Budget),
    baseline: &BaselineResult,
    out: &mut milp::MilpOutcome,
) {
    let phys = &scoring.phys;
    let polishing = std::time::Instant::now();
    let soc_lo = milp::soc_lower_bounds(req, phys);
    let stop = polish::Stop {
        at: budget.work_deadline(),
        budget,
    };
    let initial_soc = out.initial_soc;
    let exact_of = |d: &[GroupDecision]| {
        scoring
            .objective(req, &simulate(req, phys, initial_soc, d))
            .total_ah
    };
    let milp_plan = out.decisions.clone();
    // On a short plan, the MILP's plan polished on its own surrogate (per charge event,
    // no moves) is one more candidate; then the exact (rainflow) polish from the better
    // of the two. On the bench's longer plans (N = 20 … 500, both calendar forms) that
    // candidate never won, and it cost a fifth of the solve (docs/performance.md).
    let surrogate = if req.task_groups.len() <= polish::SHORT_PLAN {
        polish::polish(
            req,
            phys,
            &soc_lo,
            milp_plan.clone(),
            stop,
            polish::Moves::Off,
            polish::Count::PerEvent,
        )
    } else {
        polish::Polished::unchanged(milp_plan.clone())
    };
    let start = if exact_of(&surrogate.decisions) < exact_of(&milp_plan) {
        surrogate.decisions.clone()
    } else {
        milp_plan.clone()
    };
    let moves = if opts.exact_moves {
        polish::Moves::Escape
    } else {
        polish::Moves::Off
    };
    let polished = polish::polish(
        req,
        phys,
        &soc_lo,
        start,
        stop,
        moves,
        polish::Count::Rainflow,
    );
    out.polish_ms += polishing.elapsed().as_secs_f64() * 1e3;
    out.polish_rounds += polished.rounds + surrogate.rounds;
    out.polish_cut_short |= polished.cut_short || surrogate.cut_short;
    // docs/model.md §5.3: never worse, on the exact objective, than the MILP's own plan,
    // the polished warm start (the MILP's reference plan) or the baseline's rule driven
    // from the robot's own start. Each candidate is costed once; the first of equals wins.
    let candidates = [
        Some(polished.decisions),
        Some(milp_plan),
        Some(surrogate.decisions),
        out.reference.take(),
        baseline_rule_plan(req, phys, &soc_lo),
    ];
    let plans = candidates
        .into_iter()
        .flatten()
        .map(|plan| (initial_soc, plan));
    if let Some((_, plan, timing)) = guarded_best(req, (scoring, Some(budget)), baseline, plans) {
        out.decisions = plan;
        out.timing = timing;
    }
}

/// The guard's horizon for capacity under a fitted cell: a year, so that a plan that fades
/// less over its first horizon but more over the first year (the LTO cell's falling loss
/// law) does not pass for better (docs/model.md §3.4, step 3).
const GUARD_DAYS: f64 = 365.0;

/// A candidate plan: its start SOC, its decisions and when it charges.
type Candidate = (f64, Vec<GroupDecision>, ChargeTiming);

/// Of `plans`, the one with the lowest exact objective under the chosen model (the first
/// of equals). Under a fitted cell, a plan that is not later than the baseline must also
/// fade no more over its horizon, keep no less capacity after a year, and live no shorter
/// than the baseline (docs/model.md §3.4, step 3): the cheapest
/// such plan wins, one that charges as the request asks before one that does not; the
/// cheapest of all only when none is. Just in time, each plan is also tried charging
/// right after the tasks, as the baseline does, so that one of them can match it. With
/// `polishing` (the budget), a fitted cell's exact fade is first descended from the
/// cheapest plan (`descent.rs`), and that plan joins the candidates.
fn guarded_best(
    req: &PlanRequest,
    (scoring, polishing): (&Scoring, Option<&Budget>),
    baseline: &BaselineResult,
    plans: impl IntoIterator<Item = (f64, Vec<GroupDecision>)>,
) -> Option<Candidate> {
    let phys = &scoring.phys;
    let asked = req.objective.charge_timing;
    type Costed = (f64, Simulation, ObjectiveBreakdown, Candidate);
    let cost = |c: Candidate| -> Costed {
        let sim = simulate_timed(req, phys, c.0, &c.1, c.2);
        let obj = scoring.objective(req, &sim);
        (obj.total_ah, sim, obj, c)
    };
    let mut costed: Vec<Costed> = plans
        .into_iter()
        .map(|(s0, d)| cost((s0, d, asked)))
        .collect();
    if let (Some(budget), Some(_)) = (polishing, &scoring.judge) {
        // Polishing on the cell's exact fade, from the cheapest candidate under it (the
        // first of equals).
        if let Some(cheapest) = costed.iter().min_by(|a, b| a.0.total_cmp(&b.0)) {
            let soc_lo = milp::soc_lower_bounds(req, phys);
            let start = cheapest.3.clone();
            let descended = cost(descent::descend(req, scoring, &soc_lo, budget, start));
            costed.insert(0, descended);
        }
    }
    if scoring.judge.is_some() && asked == ChargeTiming::JustInTime {
        let after: Vec<Costed> = costed
            .iter()
            .map(|(_, _, _, (s0, d, _))| cost((*s0, d.clone(), ChargeTiming::AfterTasks)))
            .collect();
        costed.extend(after);
    }
    // A stable sort keeps the first of equals first.
    costed.sort_by(|a, b| a.0.total_cmp(&b.0));
    if scoring.judge.is_none() {
        return costed.into_iter().next().map(|c| c.3);
    }
    let base = &baseline.estimate;
    let year = |schedule: &[ScheduleEntry]| {
        scoring
            .judge
            .as_ref()
            .map_or(1.0, |j| j.capacity_after(schedule, GUARD_DAYS))
    };
    let base_year = year(&baseline.schedule);
    // Each candidate's life and year are projected only when the scan reaches it.
    let mut known: Vec<Option<bool>> = vec![None; costed.len()];
    let mut admissible = |i: usize| {
        *known[i].get_or_insert_with(|| {
            let (_, sim, obj, _) = &costed[i];
            if sim.total_delay_s() > base.total_delay_s + 1e-9 {
                return true;
            }
            let est = scoring.estimate(sim, obj);
            est.total_fade_ah <= base.total_fade_ah
                && est.projected_life_days >= base.projected_life_days
                && year(&sim.schedule) >= base_year
        })
    };
    let n = costed.len();
    let pick = (0..n)
        .find(|&i| costed[i].3 .2 == asked && admissible(i))
        .or_else(|| (0..n).find(|&i| admissible(i)))
        .unwrap_or(0);
    costed.into_iter().nth(pick).map(|c| c.3)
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

/// The baseline's decision (docs/model.md §6): S̄ = `baseline.target_soc` raised to
/// S_min + max ΔS_i where that is lower (and capped at S_max), v = v^U, c = c^U; and
/// whether S̄ had to move.
fn baseline_rule(req: &PlanRequest, phys: &Physics) -> (GroupDecision, bool) {
    let v = &req.vehicle;
    let max_ds = phys.delta_soc.iter().cloned().fold(0.0, f64::max);
    let mut target = req.baseline.target_soc;
    let mut adjusted = false;
    if target - max_ds < v.reserve_soc {
        target = v.reserve_soc + max_ds;
        adjusted = true;
    }
    if target > v.max_soc {
        target = v.max_soc;
        adjusted = true;
    }
    let d = GroupDecision {
        target_soc: target,
        speed_mps: v.speed_mps.max,
        c_rate: v.c_rate.max,
    };
    (d, adjusted)
}

/// The baseline's rule as a per-group plan from the robot's own start S_0 (the last
/// group charging to lo_N = max(S_min, S_end) where that is higher): a feasible plan whenever its targets
/// are within the SOC bounds `soc_lo`..S_max. Where S_0 = S̄ = S_end it is the baseline
/// itself, so the plan is never worse than the baseline there.
fn baseline_rule_plan(
    req: &PlanRequest,
    phys: &Physics,
    soc_lo: &[f64],
) -> Option<Vec<GroupDecision>> {
    let (d, _) = baseline_rule(req, phys);
    let mut plan = vec![d; req.task_groups.len()];
    if let Some(last) = plan.last_mut() {
        last.target_soc = last.target_soc.max(soc_lo.last().copied().unwrap_or(0.0));
    }
    let within = plan
        .iter()
        .zip(soc_lo)
        .all(|(d, lo)| d.target_soc >= *lo && d.target_soc <= req.vehicle.max_soc);
    within.then_some(plan)
}

/// The paper's rule-based benchmark (docs/model.md §6): S̄ = 0.8, v = v^U, c = c^U, S_0 = S̄,
/// charging right after the tasks (whatever the plan's charge timing, §2.1), evaluated
/// under the chosen model from its simulated schedule `sim`.
fn baseline_result(
    req: &PlanRequest,
    scoring: &Scoring,
    d: GroupDecision,
    adjusted: bool,
    sim: &Simulation,
) -> BaselineResult {
    let objective = scoring.objective(req, sim);
    BaselineResult {
        target_soc: d.target_soc,
        speed_mps: d.speed_mps,
        c_rate: d.c_rate,
        adjusted,
        estimate: scoring.estimate(sim, &objective),
        objective,
        schedule: sim.schedule.clone(),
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
