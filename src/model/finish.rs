//! After the MILP (docs/model.md §5): polishing its plan on the exact objective under the
//! aim, and the choice among the candidates the baseline guard admits (§3.5).

use super::budget::Budget;
use super::choose;
use super::degradation::Physics;
use super::lp;
use super::milp::{self, MilpOptions, MilpOutcome};
use super::polish::{self, How, Judging};
use super::scoring::{Scored, Scoring};
use super::simulate::{simulate, GroupDecision};
use super::types::{Aim, PlanRequest};

/// What finishing a plan works with.
pub struct Finishing<'a> {
    /// The working request (under the life aim, with the whole horizon's calendar term).
    pub req: &'a PlanRequest,
    /// The chosen model and the aim.
    pub scoring: &'a Scoring,
    /// The physics polishing's LP and DP steps work with: the aim's linear surrogate at
    /// the MILP's plan.
    pub phys: &'a Physics,
    /// The formulation's knobs.
    pub opts: &'a MilpOptions,
    /// The solve's budget.
    pub budget: &'a Budget<'a>,
    /// The baseline, scored.
    pub base: &'a Scored,
}

impl Finishing<'_> {
    /// What polishing keeps a candidate by: J exactly under the paper's physics and the
    /// life aim, the working physics' exact objective otherwise (a fitted cell's J is
    /// then minimised by the descent, `descent.rs`).
    fn judging(&self) -> Judging<'_> {
        match (self.scoring.aim, &self.scoring.judge) {
            (Aim::Life, None) => Judging::Life {
                phys: &self.scoring.phys,
                aim: &self.scoring.life,
            },
            _ => Judging::Working,
        }
    }

    /// Paper mode after the MILP: the C-rate refined between the charge term's tangent
    /// cuts on the aim's exact objective, then the choice between that plan and the
    /// baseline's decisions (docs/model.md §3.5).
    pub fn paper(&self, base_decision: GroupDecision, out: &mut MilpOutcome) {
        let (req, scoring, opts, budget) = (self.req, self.scoring, self.opts, self.budget);
        let n = req.task_groups.len();
        if opts.polish && !budget.passed(budget.work_deadline()) {
            // The C-rate between the charge term's tangent cuts, on the exact objective
            // (polish.rs); the MILP's charge times follow it, so that the reported
            // reformulation errors stay those of the reported decisions.
            let v = &req.vehicle;
            let cuts = lp::tangent_points(v.c_rate.min, v.c_rate.max, opts.tangent_points);
            let s0 = out.initial_soc;
            let exact = |d: GroupDecision| {
                let sim = simulate(req, &scoring.phys, s0, &vec![d; n]);
                scoring.objective(req, &sim).total_ah
            };
            if let Some(c) = polish::refine_paper_c_rate(req, exact, out.decisions[0], &cuts) {
                for d in &mut out.decisions {
                    d.c_rate = c;
                }
                for (t, ds) in out.charge_s.iter_mut().zip(&scoring.phys.delta_soc) {
                    *t = 3600.0 * ds / c;
                }
            }
        }
        let plans = [
            (out.initial_soc, out.decisions.clone()),
            (base_decision.target_soc, vec![base_decision; n]),
        ];
        let polishing = opts.polish.then_some(budget);
        if let Some((s0, d, timing)) = choose::best(req, (scoring, polishing), self.base, plans) {
            out.initial_soc = s0;
            out.decisions = d;
            out.timing = timing;
        }
    }

    /// Polishes the MILP's per-group plan on the exact objective (docs/model.md §5.3) and
    /// keeps, of it and the other candidates, the one the aim prefers among those the
    /// guard admits.
    pub fn per_group(&self, base_decision: GroupDecision, out: &mut MilpOutcome) {
        let (req, scoring, phys, opts, budget) =
            (self.req, self.scoring, self.phys, self.opts, self.budget);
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
        // On a short plan, the MILP's plan polished on its own surrogate (per charge
        // event, no moves) is one more candidate; then the exact (rainflow) polish from
        // the better of the two. On the bench's longer plans (N = 20 … 500, both calendar
        // forms) that candidate never won, and it cost a fifth of the solve
        // (docs/performance.md).
        let surrogate = if req.task_groups.len() <= polish::SHORT_PLAN {
            let how = How {
                moves: polish::Moves::Off,
                count: polish::Count::PerEvent,
                judging: Judging::Working,
            };
            polish::polish(req, phys, &soc_lo, milp_plan.clone(), stop, how)
        } else {
            polish::Polished::unchanged(milp_plan.clone())
        };
        let start = if exact_of(&surrogate.decisions) < exact_of(&milp_plan) {
            surrogate.decisions.clone()
        } else {
            milp_plan.clone()
        };
        let how = How {
            moves: if opts.exact_moves {
                polish::Moves::Escape
            } else {
                polish::Moves::Off
            },
            count: polish::Count::Rainflow,
            judging: self.judging(),
        };
        let polished = polish::polish(req, phys, &soc_lo, start, stop, how);
        out.polish_ms += polishing.elapsed().as_secs_f64() * 1e3;
        out.polish_rounds += polished.rounds + surrogate.rounds;
        out.polish_cut_short |= polished.cut_short || surrogate.cut_short;
        // docs/model.md §5.3: never worse, on the exact objective, than the MILP's own
        // plan, the polished warm start (the MILP's reference plan) or the baseline
        // (§6: its rule from the robot's own start). Each candidate is costed once; the
        // first of equals wins.
        let candidates = [
            Some(polished.decisions),
            Some(milp_plan),
            Some(surrogate.decisions),
            out.reference.take(),
            Some(vec![base_decision; req.task_groups.len()]),
        ];
        let plans = candidates
            .into_iter()
            .flatten()
            .map(|plan| (initial_soc, plan));
        let pick = choose::best(req, (scoring, Some(budget)), self.base, plans);
        if let Some((_, plan, timing)) = pick {
            out.decisions = plan;
            out.timing = timing;
        }
    }
}
