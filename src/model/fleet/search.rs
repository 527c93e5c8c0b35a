//! The assignment of groups to robots with a charger per robot (docs/fleet.md,
//! "Method"): exhaustive over assignments where they are few, each robot solved by the
//! one-robot engine; else a greedy insertion and a relocation search on lean plans,
//! then each robot solved by the one-robot engine.

use std::collections::HashMap;
use std::time::Instant;

use super::cost::{fleet_objective, robot_cost, RobotCost};
use super::lean::{lean_items, Charging};
use super::request::FleetRequest;
use super::robots::{solve_robot, RobotCtx};
use super::timeline::{lay_out, Booking, Item};
use crate::model::budget::Budget;
use crate::model::types::Progress;

/// Most assignments the exhaustive search enumerates.
pub const EXHAUSTIVE_ASSIGNMENTS: f64 = 4096.0;
/// Most one-robot solves the exhaustive search may need.
pub const EXHAUSTIVE_SOLVES: f64 = 256.0;

/// A robot's sub-solve reports to nobody: the fleet solve reports for it.
pub(crate) fn silent(_: &Progress) {}

/// The outcome of the charger-free search: each robot's groups and items.
#[derive(Debug, Clone)]
pub struct Assigned {
    /// Each robot's items, as planned with a charger of its own.
    pub items: Vec<Vec<Item>>,
    /// `exhaustive` or `local_search`.
    pub method: &'static str,
    /// One-robot engine solves run.
    pub robot_solves: u64,
    /// Whether the deadline cut the search.
    pub cut_short: bool,
}

/// A robot's groups and items, costed with a charger of its own.
#[derive(Debug, Clone)]
struct Costed1 {
    items: Vec<Item>,
    cost: RobotCost,
}

fn cost_items(req: &FleetRequest, ctx: &RobotCtx, items: Vec<Item>, fastest: usize) -> Costed1 {
    let (lines, _) = lay_out(
        req,
        std::slice::from_ref(ctx),
        std::slice::from_ref(&items),
        Booking::Private { fastest },
    );
    let cost = robot_cost(req, ctx, &lines[0]);
    Costed1 { items, cost }
}

/// The fleet objective of per-robot costs.
fn total(req: &FleetRequest, ctxs: &[RobotCtx], costs: &[RobotCost]) -> f64 {
    fleet_objective(ctxs, req.objective.balance_weight, costs).total_ah
}

/// The index of the fastest charger (no max_c_rate counts as the fastest; ties: the
/// first listed).
pub fn fastest_charger(req: &FleetRequest) -> usize {
    let rate = |j: usize| req.chargers[j].max_c_rate.unwrap_or(f64::INFINITY);
    (0..req.chargers.len()).fold(0, |best, j| if rate(j) > rate(best) { j } else { best })
}

/// The best of a robot's engine plan and lean plan of `groups`.
struct Solver<'a> {
    req: &'a FleetRequest,
    ctxs: &'a [RobotCtx],
    budget: &'a Budget<'a>,
    fastest: usize,
    solves: u64,
}

impl Solver<'_> {
    fn lean(&self, k: usize, groups: &[usize]) -> Costed1 {
        let ctx = &self.ctxs[k];
        cost_items(
            self.req,
            ctx,
            lean_items(self.req, ctx, groups, Charging::NextGroup),
            self.fastest,
        )
    }

    /// The robot solved by the one-robot engine by `until`, or its lean plan where
    /// that is cheaper (or the engine found none).
    fn exact(&mut self, k: usize, groups: &[usize], until: Instant) -> Costed1 {
        let lean = self.lean(k, groups);
        if groups.is_empty() {
            return lean;
        }
        self.solves += 1;
        let sub = Budget::until(Instant::now(), Some(until), groups.len(), &silent);
        let solved = solve_robot(self.req, &self.ctxs[k], groups, &sub)
            .map(|items| cost_items(self.req, &self.ctxs[k], items, self.fastest));
        match solved {
            Some(s) if s.cost.objective.total_ah <= lean.cost.objective.total_ah => s,
            _ => lean,
        }
    }
}

/// Assigns the groups with a charger per robot of the fastest kind.
pub fn assign(req: &FleetRequest, ctxs: &[RobotCtx], budget: &Budget) -> Assigned {
    let mut solver = Solver {
        req,
        ctxs,
        budget,
        fastest: fastest_charger(req),
        solves: 0,
    };
    let n = req.task_groups.len();
    let choices: Vec<Vec<usize>> = (0..n)
        .map(|g| (0..ctxs.len()).filter(|&k| ctxs[k].allowed[g]).collect())
        .collect();
    let assignments: f64 = choices.iter().map(|c| c.len() as f64).product();
    let solves: f64 = (0..ctxs.len())
        .map(|k| {
            let nk = choices.iter().filter(|c| c.contains(&k)).count() as i32;
            2f64.powi(nk).min(assignments)
        })
        .sum();
    if n <= 63 && assignments <= EXHAUSTIVE_ASSIGNMENTS && solves <= EXHAUSTIVE_SOLVES {
        exhaustive(&mut solver, &choices)
    } else {
        local_search(&mut solver)
    }
}

/// Every assignment, each robot's groups solved once by the engine (memoised by set).
fn exhaustive(solver: &mut Solver, choices: &[Vec<usize>]) -> Assigned {
    let (req, ctxs) = (solver.req, solver.ctxs);
    let k_count = ctxs.len();
    let mut memo: HashMap<(usize, u64), Costed1> = HashMap::new();
    let mut pick = vec![0usize; choices.len()];
    let mut best: Option<(f64, Vec<u64>)> = None;
    let mut cut_short = false;
    loop {
        let mut masks = vec![0u64; k_count];
        for (g, &p) in pick.iter().enumerate() {
            masks[choices[g][p]] |= 1 << g;
        }
        let mut costs = Vec::with_capacity(k_count);
        for (k, &mask) in masks.iter().enumerate() {
            let solved = memo.entry((k, mask)).or_insert_with(|| {
                let mut groups: Vec<usize> =
                    (0..choices.len()).filter(|g| mask >> g & 1 == 1).collect();
                RobotCtx::order(req, &mut groups);
                let until = solver.budget.work_deadline();
                if solver.budget.passed(until) {
                    cut_short = true;
                    solver.lean(k, &groups)
                } else {
                    solver.exact(k, &groups, until)
                }
            });
            costs.push(solved.cost.clone());
        }
        let t = total(req, ctxs, &costs);
        if best.as_ref().is_none_or(|(b, _)| t < *b) {
            best = Some((t, masks));
        }
        // The next assignment, as an odometer over the groups' choices.
        let mut g = 0;
        while g < pick.len() {
            pick[g] += 1;
            if pick[g] < choices[g].len() {
                break;
            }
            pick[g] = 0;
            g += 1;
        }
        if g == pick.len() {
            break;
        }
    }
    let masks = best.map(|b| b.1).unwrap_or_default();
    Assigned {
        items: masks
            .iter()
            .enumerate()
            .map(|(k, m)| memo[&(k, *m)].items.clone())
            .collect(),
        method: "exhaustive",
        robot_solves: solver.solves,
        cut_short,
    }
}

/// Greedy insertion in release order, relocation of single groups while one lowers
/// the fleet objective on lean plans, then each robot solved by the engine.
fn local_search(solver: &mut Solver) -> Assigned {
    let (req, ctxs, budget) = (solver.req, solver.ctxs, solver.budget);
    let k_count = ctxs.len();
    let mut groups: Vec<Vec<usize>> = vec![Vec::new(); k_count];
    let mut costs: Vec<RobotCost> = (0..k_count).map(|k| solver.lean(k, &[]).cost).collect();
    let mut order: Vec<usize> = (0..req.task_groups.len()).collect();
    RobotCtx::order(req, &mut order);
    let with = |list: &[usize], g: usize| {
        let mut l = list.to_vec();
        l.push(g);
        RobotCtx::order(req, &mut l);
        l
    };
    for &g in &order {
        let mut best: Option<(f64, usize, RobotCost)> = None;
        for k in (0..k_count).filter(|&k| ctxs[k].allowed[g]) {
            let c = solver.lean(k, &with(&groups[k], g)).cost;
            let mut trial = costs.clone();
            trial[k] = c.clone();
            let t = total(req, ctxs, &trial);
            if best.as_ref().is_none_or(|b| t < b.0) {
                best = Some((t, k, c));
            }
        }
        if let Some((_, k, c)) = best {
            groups[k] = with(&groups[k], g);
            costs[k] = c;
        }
    }
    // Relocations, first improvement, until none improves or half the time is gone.
    let stop = budget.share_from_now(0.5);
    let mut cut_short = false;
    let mut current = total(req, ctxs, &costs);
    'passes: loop {
        let mut improved = false;
        for &g in &order {
            if budget.passed(stop) {
                cut_short = true;
                break 'passes;
            }
            let Some(a) = (0..k_count).find(|&k| groups[k].contains(&g)) else {
                continue;
            };
            let without: Vec<usize> = groups[a].iter().copied().filter(|&x| x != g).collect();
            let ca = solver.lean(a, &without).cost;
            for b in (0..k_count).filter(|&b| b != a && ctxs[b].allowed[g]) {
                let wb = with(&groups[b], g);
                let cb = solver.lean(b, &wb).cost;
                let mut trial = costs.clone();
                trial[a] = ca.clone();
                trial[b] = cb;
                let t = total(req, ctxs, &trial);
                if t < current - 1e-12 * current.abs() {
                    groups[a] = without;
                    groups[b] = wb;
                    costs = trial;
                    current = t;
                    improved = true;
                    break;
                }
            }
        }
        if !improved {
            break;
        }
    }
    // Each robot by the engine, sharing what is left of the time evenly.
    let mut items = Vec::with_capacity(k_count);
    for (k, list) in groups.iter().enumerate() {
        let left = budget
            .work_deadline()
            .saturating_duration_since(Instant::now());
        let until = Instant::now() + left / (k_count - k) as u32;
        if budget.passed(budget.work_deadline()) {
            cut_short = true;
            items.push(solver.lean(k, list).items);
        } else {
            items.push(solver.exact(k, list, until).items);
        }
    }
    Assigned {
        items,
        method: "local_search",
        robot_solves: solver.solves,
        cut_short,
    }
}
