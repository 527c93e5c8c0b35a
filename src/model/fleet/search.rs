//! The assignment of groups to robots with a charger per robot (docs/fleet.md,
//! "Method"): exhaustive over assignments where they are few, each robot solved by the
//! one-robot engine; else a greedy insertion and a relocation search on lean plans,
//! then each robot solved by the one-robot engine.

use std::collections::HashMap;
use std::time::Instant;

use super::cost::{fleet_objective, improves, paper_score, robot_score, RobotCost};
use super::engine::Work;
use super::items::FxHashMap;
use super::lean::{lean_items, Charging};
use super::orders::{inserted, places, release_place, without};
use super::pool;
use super::request::FleetRequest;
use super::robots::{solve_robot, RobotCtx};
use super::timeline::{lay_out, Booking, Item};
use super::warm::{warm_plans, WarmPlan};
use crate::model::budget::Budget;

/// Most assignments the exhaustive search enumerates.
pub const EXHAUSTIVE_ASSIGNMENTS: f64 = 4096.0;
/// Most one-robot solves the exhaustive search may need.
pub const EXHAUSTIVE_SOLVES: f64 = 256.0;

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
    /// With a warm start, the robots whose plan is not the warm start's (their groups
    /// changed, or it gave no feasible time line): the later moves start from them.
    /// `None` without a warm start.
    pub dirty: Option<Vec<bool>>,
}

/// A robot's groups and items, costed with a charger of its own.
#[derive(Debug, Clone)]
pub(crate) struct Costed1 {
    pub(crate) items: Vec<Item>,
    pub(crate) cost: RobotCost,
}

pub(crate) fn cost_items(
    req: &FleetRequest,
    ctx: &RobotCtx,
    items: Vec<Item>,
    fastest: usize,
) -> Costed1 {
    let (lines, _) = lay_out(
        req,
        std::slice::from_ref(ctx),
        std::slice::from_ref(&items),
        Booking::Private { fastest },
    );
    let cost = robot_score(req, ctx, &lines[0]);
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

/// Most lean costs [`Solver::lean_cost`] keeps (about 200 bytes each); it forgets
/// them all when it holds more.
const LEAN_MEMO_ENTRIES: usize = 100_000;

/// The best of a robot's engine plan and lean plan of `groups`.
struct Solver<'a> {
    req: &'a FleetRequest,
    ctxs: &'a [RobotCtx],
    budget: &'a Budget<'a>,
    work: &'a Work,
    fastest: usize,
    solves: u64,
    /// The warm start's plan of each robot, where there is one.
    warm: Option<Vec<WarmPlan>>,
    /// The lean costs of (robot, serving order) the search has scored: a lean plan is a
    /// function of the two, and the passes score the same ones again and again (a
    /// relocation of g scores g's robot without g once per place it tries elsewhere;
    /// a pass scores again every robot no move of the last one changed).
    /// Keyed by [k, the serving order…].
    memo: std::cell::RefCell<FxHashMap<Vec<usize>, RobotCost>>,
    /// The key being looked up, its buffer kept from one lookup to the next.
    key: std::cell::RefCell<Vec<usize>>,
}

impl Solver<'_> {
    /// The cost of the robot's lean plan of `groups` ([`Self::lean`]), memoised.
    fn lean_cost(&self, k: usize, groups: &[usize]) -> RobotCost {
        let mut key = self.key.borrow_mut();
        key.clear();
        key.push(k);
        key.extend_from_slice(groups);
        if let Some(c) = self.memo.borrow().get(&key[..]) {
            return c.clone();
        }
        let cost = self.lean(k, groups).cost;
        let mut memo = self.memo.borrow_mut();
        if memo.len() >= LEAN_MEMO_ENTRIES {
            memo.clear();
        }
        memo.insert(key.clone(), cost.clone());
        cost
    }

    fn lean(&self, k: usize, groups: &[usize]) -> Costed1 {
        lean_of(self.req, &self.ctxs[k], groups, self.fastest)
    }

    /// The robot solved by the one-robot engine by `until`, or its lean plan where
    /// that is cheaper (or the engine found none).
    fn exact(&mut self, k: usize, groups: &[usize], until: Instant) -> Costed1 {
        let (plan, tried) = exact_of(
            self.req,
            &self.ctxs[k],
            groups,
            self.fastest,
            (self.budget, until),
        );
        self.solves += u64::from(tried);
        plan
    }
}

/// The robot's lean plan of `groups` with a charger of the fastest kind, costed.
fn lean_of(req: &FleetRequest, ctx: &RobotCtx, groups: &[usize], fastest: usize) -> Costed1 {
    cost_items(
        req,
        ctx,
        lean_items(req, ctx, groups, Charging::NextGroup),
        fastest,
    )
}

/// The robot solved by the one-robot engine by `until` (a part of `budget`), or its
/// lean plan where that is cheaper (or the engine found none); and whether the engine
/// was run (not for no group).
fn exact_of(
    req: &FleetRequest,
    ctx: &RobotCtx,
    groups: &[usize],
    fastest: usize,
    (budget, until): (&Budget, Instant),
) -> (Costed1, bool) {
    let lean = lean_of(req, ctx, groups, fastest);
    if groups.is_empty() {
        return (lean, false);
    }
    let sub = Budget::until(Instant::now(), Some(until), groups.len(), budget);
    let solved =
        solve_robot(req, ctx, groups, &sub).map(|items| cost_items(req, ctx, items, fastest));
    match solved {
        Some(s) if s.cost.objective.total_ah <= lean.cost.objective.total_ah => (s, true),
        _ => (lean, true),
    }
}

/// A robot's plan at the end of the local search: its lean plan where the deadline had
/// passed, the warm start's time line, or the engine's plan and whether it ran.
enum Solved {
    Cut(Vec<Item>),
    Warm(Vec<Item>),
    Exact((Costed1, bool)),
}

/// Most groups of one robot whose serving orders the exhaustive search enumerates
/// (6! = 720 lean plans).
pub const EXHAUSTIVE_ORDER_GROUPS: usize = 6;

impl Solver<'_> {
    /// The robot's groups in the serving order with the cheapest lean plan, over every
    /// order of at most [`EXHAUSTIVE_ORDER_GROUPS`] groups (else `groups` as given).
    fn best_lean_order(&self, k: usize, groups: &[usize]) -> Vec<usize> {
        let mut best = (self.order_score(k, groups), groups.to_vec());
        if groups.len() > EXHAUSTIVE_ORDER_GROUPS {
            return best.1;
        }
        let mut perm = groups.to_vec();
        let mut c = vec![0usize; perm.len()];
        let mut i = 1;
        // Heap's algorithm: every order, one swap from the last; cut at the deadline
        // (720 lean plans of 6 groups under a fitted cell take seconds).
        let until = self.budget.work_deadline();
        while i < perm.len() && !self.budget.passed(until) {
            if c[i] < i {
                perm.swap(if i % 2 == 0 { 0 } else { c[i] }, i);
                let t = self.order_score(k, &perm);
                if t < best.0 {
                    best = (t, perm.clone());
                }
                c[i] += 1;
                i = 1;
            } else {
                c[i] = 0;
                i += 1;
            }
        }
        best.1
    }

    /// The lean plan's objective by which [`Self::best_lean_order`] ranks orders: under a
    /// fitted cell the paper's ([`paper_score`]; the order it ranks first is then costed
    /// by the cell, and kept only where that is cheaper than release order).
    fn order_score(&self, k: usize, groups: &[usize]) -> f64 {
        let ctx = &self.ctxs[k];
        if ctx.judge.is_none() {
            return self.lean(k, groups).cost.objective.total_ah;
        }
        let items = lean_items(self.req, ctx, groups, Charging::NextGroup);
        let (lines, _) = lay_out(
            self.req,
            std::slice::from_ref(ctx),
            std::slice::from_ref(&items),
            Booking::Private {
                fastest: self.fastest,
            },
        );
        paper_score(self.req, ctx, &lines[0]).objective.total_ah
    }

    /// [`Self::exact`] of the groups in release order and in their best lean order
    /// ([`Self::best_lean_order`]) where that differs: the cheaper.
    fn exact_over_orders(&mut self, k: usize, groups: &[usize], until: Instant) -> Costed1 {
        let by_release = self.exact(k, groups, until);
        let order = self.best_lean_order(k, groups);
        if order == groups || self.budget.passed(until) {
            return by_release;
        }
        let reordered = self.exact(k, &order, until);
        if reordered.cost.objective.total_ah < by_release.cost.objective.total_ah {
            reordered
        } else {
            by_release
        }
    }
}

/// Assigns the groups with a charger per robot of the fastest kind, within `budget`
/// and `work` (the local search's lean trials count as moves).
pub fn assign(req: &FleetRequest, ctxs: &[RobotCtx], budget: &Budget, work: &Work) -> Assigned {
    let mut solver = Solver {
        req,
        ctxs,
        budget,
        work,
        fastest: fastest_charger(req),
        solves: 0,
        warm: warm_plans(req, ctxs, fastest_charger(req)),
        memo: Default::default(),
        key: Default::default(),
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
                    solver.exact_over_orders(k, &groups, until)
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
        dirty: None,
    }
}

/// From the warm start's serving orders (or none), greedy insertion of the other groups
/// in release order, each at the robot and place in its serving order that raise the
/// fleet objective least; then passes of moves on lean plans,
/// first improvement ([`Moves`]), the two within half the time; then each robot solved by
/// the engine in its serving order.
fn local_search(solver: &mut Solver) -> Assigned {
    let (req, ctxs, budget, work) = (solver.req, solver.ctxs, solver.budget, solver.work);
    let k_count = ctxs.len();
    // From the warm start's serving orders where there is one, else from no group.
    let groups: Vec<Vec<usize>> = match &solver.warm {
        Some(w) => w.iter().map(|p| p.groups.clone()).collect(),
        None => vec![Vec::new(); k_count],
    };
    let costs: Vec<RobotCost> = (0..k_count)
        .map(|k| solver.lean_cost(k, &groups[k]))
        .collect();
    let mut order: Vec<usize> = (0..req.task_groups.len()).collect();
    RobotCtx::order(req, &mut order);
    let placed: Vec<bool> = {
        let mut p = vec![false; req.task_groups.len()];
        groups.iter().flatten().for_each(|&g| p[g] = true);
        p
    };
    let mut m = Moves {
        solver,
        groups,
        current: total(req, ctxs, &costs),
        costs,
    };
    // The insertion and the passes share half the time (and half the moves); once it
    // is gone, a group is inserted at its place by release only.
    let stop = budget.share_from_now(0.5);
    let moves_stop = work.share_from_now(0.5);
    let passed = || budget.passed(stop) || work.passed(moves_stop);
    for &g in order.iter().filter(|&&g| !placed[g]) {
        m.insert(g, passed());
    }
    // From a warm start there are no passes on lean plans: its serving orders come from
    // moves scored at the final plan's fidelity, which the lean plans (a poor guide to
    // the engine's) would undo, and every robot they touched would be solved again.
    // The moves on the chargers start from the robots the insertion changed.
    let mut cut_short = false;
    'passes: while m.solver.warm.is_none() {
        let mut improved = false;
        for &g in &order {
            if passed() {
                cut_short = true;
                break 'passes;
            }
            improved |= m.relocate(g) || m.reorder(g) || m.swap(g);
        }
        if !improved {
            break;
        }
    }
    let groups = m.groups;
    // Each robot by the engine (on two threads, `pool.rs`), each given its share of what
    // is left of the time (on two threads the later ones get more than an even share).
    let warm: Vec<Option<Vec<Item>>> = (0..k_count)
        .map(|k| solver.warm_time_line(k, &groups[k]))
        .collect();
    let fastest = solver.fastest;
    let solved = pool::solve_each(budget, k_count, |k, budget| {
        let left = budget
            .work_deadline()
            .saturating_duration_since(Instant::now());
        let until = Instant::now() + left / (k_count - k) as u32;
        if budget.passed(budget.work_deadline()) {
            Solved::Cut(lean_of(req, &ctxs[k], &groups[k], fastest).items)
        } else if let Some(warm) = &warm[k] {
            Solved::Warm(warm.clone())
        } else {
            Solved::Exact(exact_of(
                req,
                &ctxs[k],
                &groups[k],
                fastest,
                (budget, until),
            ))
        }
    });
    let mut items = Vec::with_capacity(k_count);
    for solved in solved {
        items.push(match solved {
            Solved::Cut(lean) => {
                cut_short = true;
                lean
            }
            Solved::Warm(warm) => warm,
            Solved::Exact((plan, tried)) => {
                solver.solves += u64::from(tried);
                plan.items
            }
        });
    }
    Assigned {
        items,
        method: "local_search",
        robot_solves: solver.solves,
        cut_short,
        dirty: solver.warm.as_ref().map(|w| dirty_robots(w, &groups)),
    }
}

/// The robots whose groups are not the warm start's, or that it gave no feasible time
/// line.
fn dirty_robots(warm: &[WarmPlan], groups: &[Vec<usize>]) -> Vec<bool> {
    warm.iter()
        .zip(groups)
        .map(|(w, list)| w.items.is_none() || w.groups != *list)
        .collect()
}

impl Solver<'_> {
    /// The warm start's time line of robot k where it serves `groups` as the warm start
    /// does: the robot is not solved again. Kept even where its lean plan costs less
    /// with a charger of its own: the time line was laid out on the real chargers, the
    /// lean plan was not.
    fn warm_time_line(&self, k: usize, groups: &[usize]) -> Option<Vec<Item>> {
        let warm = self.warm.as_ref()?.get(k)?;
        warm.items.clone().filter(|_| warm.groups == groups)
    }
}

/// The lean search's state: each robot's groups in serving order and their lean costs.
struct Moves<'s, 'a> {
    solver: &'s mut Solver<'a>,
    groups: Vec<Vec<usize>>,
    costs: Vec<RobotCost>,
    current: f64,
}

impl Moves<'_, '_> {
    /// The fleet objective with robots' lists replaced (lean costs), and their costs.
    fn trial(&self, change: &[(usize, &[usize])]) -> (f64, Vec<RobotCost>) {
        self.solver.work.spend();
        let mut costs = self.costs.clone();
        for &(k, list) in change {
            costs[k] = self.solver.lean_cost(k, list);
        }
        (total(self.solver.req, self.solver.ctxs, &costs), costs)
    }

    /// Keeps the change when it lowers the objective by more than rounding.
    fn take(&mut self, change: Vec<(usize, Vec<usize>)>) -> bool {
        let view: Vec<(usize, &[usize])> = change.iter().map(|(k, l)| (*k, &l[..])).collect();
        let (t, costs) = self.trial(&view);
        if improves(t, self.current) {
            for (k, l) in change {
                self.groups[k] = l;
            }
            self.costs = costs;
            self.current = t;
            true
        } else {
            false
        }
    }

    fn robot_of(&self, g: usize) -> Option<usize> {
        self.groups.iter().position(|l| l.contains(&g))
    }

    /// Inserts `g` at the allowed robot and place that raise the objective least (with
    /// `narrow`, at its place by release only).
    fn insert(&mut self, g: usize, narrow: bool) {
        let (req, ctxs) = (self.solver.req, self.solver.ctxs);
        let mut best: Option<(f64, usize, Vec<usize>, Vec<RobotCost>)> = None;
        for k in (0..ctxs.len()).filter(|&k| ctxs[k].allowed[g]) {
            let mut at_places = places(req, &self.groups[k], g);
            if narrow {
                at_places.truncate(1);
            }
            for at in at_places {
                let l = inserted(&self.groups[k], g, at);
                let (t, costs) = self.trial(&[(k, &l)]);
                if best.as_ref().is_none_or(|b| t < b.0) {
                    best = Some((t, k, l, costs));
                }
            }
        }
        if let Some((t, k, l, costs)) = best {
            self.groups[k] = l;
            self.costs = costs;
            self.current = t;
        }
    }

    /// Moves `g` to another robot, at one of its places there; first improvement.
    fn relocate(&mut self, g: usize) -> bool {
        let (req, ctxs) = (self.solver.req, self.solver.ctxs);
        let Some(a) = self.robot_of(g) else {
            return false;
        };
        let rest = without(&self.groups[a], g);
        for b in (0..ctxs.len()).filter(|&b| b != a && ctxs[b].allowed[g]) {
            for at in places(req, &self.groups[b], g) {
                let wb = inserted(&self.groups[b], g, at);
                if self.take(vec![(a, rest.clone()), (b, wb)]) {
                    return true;
                }
            }
        }
        false
    }

    /// Moves `g` to another place in its own robot's serving order; first improvement.
    fn reorder(&mut self, g: usize) -> bool {
        let req = self.solver.req;
        let Some(a) = self.robot_of(g) else {
            return false;
        };
        let here = self.groups[a].iter().position(|&x| x == g);
        let rest = without(&self.groups[a], g);
        for at in places(req, &rest, g) {
            if Some(at) != here && self.take(vec![(a, inserted(&rest, g, at))]) {
                return true;
            }
        }
        false
    }

    /// Exchanges `g` with a group of another robot served near `g`'s release (the one
    /// at or just before its place by release there), each inserted at its place by
    /// release; first improvement.
    fn swap(&mut self, g: usize) -> bool {
        let (req, ctxs) = (self.solver.req, self.solver.ctxs);
        let Some(a) = self.robot_of(g) else {
            return false;
        };
        let rest_a = without(&self.groups[a], g);
        for b in (0..ctxs.len()).filter(|&b| b != a && ctxs[b].allowed[g]) {
            let p = release_place(req, &self.groups[b], g);
            let near: Vec<usize> = [p.checked_sub(1), Some(p)]
                .into_iter()
                .flatten()
                .filter_map(|i| self.groups[b].get(i).copied())
                .collect();
            for h in near {
                if !ctxs[a].allowed[h] {
                    continue;
                }
                let rest_b = without(&self.groups[b], h);
                let la = inserted(&rest_a, h, release_place(req, &rest_a, h));
                let lb = inserted(&rest_b, g, release_place(req, &rest_b, g));
                if self.take(vec![(a, la), (b, lb)]) {
                    return true;
                }
            }
        }
        false
    }
}
