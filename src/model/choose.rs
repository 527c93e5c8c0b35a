//! The plan's choice among candidates (docs/model.md §3.5, §5.3): the least objective
//! under the aim, among the candidates the baseline guard admits.

use super::budget::Budget;
use super::descent;
use super::milp;
use super::scoring::{Scored, Scoring};
use super::simulate::{simulate_timed, GroupDecision};
use super::types::{Aim, ChargeTiming, PlanRequest};

/// A candidate plan: its start SOC, its decisions and when it charges.
pub type Candidate = (f64, Vec<GroupDecision>, ChargeTiming);

/// Relative slack of the guard's "no fewer horizons to end of life" (docs/model.md §3.5).
const HORIZONS_SLACK: f64 = 1e-9;
/// Absolute slack of the guard's "no more total delay", in s (docs/model.md §3.5).
const DELAY_SLACK_S: f64 = 1.0;

/// Whether a plan of `horizons` n and `delay_s` total delay is admissible against the
/// baseline `base` under the guard (docs/model.md §3.5): n at least the baseline's
/// (relative 1e-9) and its delay at most the baseline's + 1 s.
pub fn admissible(horizons: f64, delay_s: f64, base: &Scored) -> bool {
    let enough = horizons >= base.horizons * (1.0 - HORIZONS_SLACK) || horizons == f64::INFINITY;
    enough && delay_s <= base.estimate.total_delay_s + DELAY_SLACK_S
}

/// Of `plans`, the one with the lowest exact objective under the aim (the first of
/// equals) that the baseline guard admits (`objective.baseline_guard`): one that charges
/// as the request asks before one that does not; with the guard off, the cheapest.
/// Just in time under the guard, each plan is also tried charging right after the
/// tasks, as the baseline does, so that one of them can match it. With `polishing` (the
/// budget), under a fitted cell or the life aim, the aim's exact objective is first
/// descended from the cheapest plan (`descent.rs`), and that plan joins the candidates.
pub fn best(
    req: &PlanRequest,
    (scoring, polishing): (&Scoring, Option<&Budget>),
    base: &Scored,
    plans: impl IntoIterator<Item = (f64, Vec<GroupDecision>)>,
) -> Option<Candidate> {
    let phys = &scoring.phys;
    let asked = req.objective.charge_timing;
    let guard = req.objective.baseline_guard;
    type Costed = (f64, super::simulate::Simulation, Candidate);
    let cost = |c: Candidate| -> Costed {
        let sim = simulate_timed(req, phys, c.0, &c.1, c.2);
        (scoring.objective(req, &sim).total_ah, sim, c)
    };
    let mut costed: Vec<Costed> = plans
        .into_iter()
        .map(|(s0, d)| cost((s0, d, asked)))
        .collect();
    let exact_descent = scoring.judge.is_some() || scoring.aim == Aim::Life;
    if let (Some(budget), true) = (polishing, exact_descent) {
        // Polishing on the aim's exact objective, from the cheapest candidate under it
        // (the first of equals).
        if let Some(cheapest) = costed.iter().min_by(|a, b| a.0.total_cmp(&b.0)) {
            let soc_lo = milp::soc_lower_bounds(req, phys);
            let start = cheapest.2.clone();
            let descended = cost(descent::descend(req, scoring, &soc_lo, budget, start));
            costed.insert(0, descended);
        }
    }
    if guard && asked == ChargeTiming::JustInTime {
        let after: Vec<Costed> = costed
            .iter()
            .map(|(_, _, (s0, d, _))| cost((*s0, d.clone(), ChargeTiming::AfterTasks)))
            .collect();
        costed.extend(after);
    }
    // A stable sort keeps the first of equals first.
    costed.sort_by(|a, b| a.0.total_cmp(&b.0));
    if !guard {
        return costed.into_iter().next().map(|c| c.2);
    }
    // Each candidate's n is projected only when the scan reaches it.
    let mut known: Vec<Option<bool>> = vec![None; costed.len()];
    let mut admits = |i: usize| {
        *known[i].get_or_insert_with(|| {
            let sim = &costed[i].1;
            admissible(scoring.horizons(sim), sim.total_delay_s(), base)
        })
    };
    let n = costed.len();
    let pick = (0..n)
        .find(|&i| costed[i].2 .2 == asked && admits(i))
        .or_else(|| (0..n).find(|&i| admits(i)))
        .unwrap_or(0);
    costed.into_iter().nth(pick).map(|c| c.2)
}
