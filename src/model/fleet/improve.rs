//! The search on the real chargers (docs/fleet.md, "Method", step 3): from the best
//! laid-out candidate, relocate single groups while one lowers the fleet objective as
//! laid out on the chargers, each changed robot re-planned by the lean rules (every
//! charge just enough for the next group, or for as many as fit); then each robot's
//! engine plan is tried in its place.

use std::time::Instant;

use super::cost::{fleet_objective, improves, robot_score, Costed, RobotCost};
use super::engine::Work;
use super::items::FxHashMap;
use super::lean::{lean_items, Charging};
use super::orders::{inserted, places, release_place, without};
use super::pool;
use super::request::FleetRequest;
use super::result::SegmentKind;
use super::robots::{solve_robot_polished, RobotCtx};
use super::search::{cost_items, fastest_charger};
use super::timeline::{lay_out, Booking, Item, Seg};
use crate::model::budget::Budget;

/// A laid-out plan and the items it came from.
#[derive(Debug, Clone)]
pub struct Candidate {
    /// Each robot's items.
    pub items: Vec<Vec<Item>>,
    /// Laid out on the chargers and costed.
    pub costed: Costed,
}

impl Candidate {
    /// Lays `items` out on the real chargers (latest fit) and scores them.
    pub fn of(req: &FleetRequest, ctxs: &[RobotCtx], items: Vec<Vec<Item>>) -> Self {
        let lines = lay_out(req, ctxs, &items, Booking::FitLatest).0;
        Self {
            items,
            costed: Costed::scored(req, ctxs, lines),
        }
    }

    /// [`Self::of`], a move away from `self`: each robot whose laid-out line is the same
    /// as in `self` keeps its score (the bookings of the others may move it, so every
    /// line is laid out again, but most stay as they were), and a line scored before
    /// takes its score from `scores`.
    pub(super) fn moved(
        &self,
        req: &FleetRequest,
        ctxs: &[RobotCtx],
        items: Vec<Vec<Item>>,
        scores: &mut Scores,
    ) -> Self {
        let costed = self.laid_out(req, ctxs, &items, scores);
        Self { items, costed }
    }

    /// What [`Self::moved`] costs, of items that may be borrowed: a trial is laid out
    /// and costed before its lists are copied, which only a kept trial needs.
    fn laid_out<L: AsRef<[Item]>>(
        &self,
        req: &FleetRequest,
        ctxs: &[RobotCtx],
        items: &[L],
        scores: &mut Scores,
    ) -> Costed {
        let lines = lay_out(req, ctxs, items, Booking::FitLatest).0;
        let costs: Vec<RobotCost> = lines
            .iter()
            .enumerate()
            .map(|(k, line)| {
                if *line == self.costed.lines[k] {
                    self.costed.costs[k].clone()
                } else {
                    scores.score(req, ctxs, k, line)
                }
            })
            .collect();
        let objective = fleet_objective(ctxs, req.objective.balance_weight, &costs);
        Costed {
            lines,
            costs,
            objective,
        }
    }

    /// The items that lay a line out again as it is: every segment where it is.
    pub fn from_lines(req: &FleetRequest, ctxs: &[RobotCtx], lines: &[Vec<Seg>]) -> Self {
        let items = lines
            .iter()
            .map(|line| {
                line.iter()
                    .filter_map(|s| match s.kind {
                        SegmentKind::Idle => None,
                        SegmentKind::Drive => Some(Item::Drive {
                            group: s.what,
                            speed_mps: s.rate,
                            planned_start_s: s.start,
                        }),
                        SegmentKind::Charge => Some(Item::Charge {
                            to_soc: s.soc1,
                            c_rate: s.rate,
                            planned_start_s: s.start,
                        }),
                    })
                    .collect()
            })
            .collect();
        Self::of(req, ctxs, items)
    }

    pub(super) fn total(&self) -> f64 {
        self.costed.total_ah()
    }
}

/// Most lines [`Scores`] keeps (a line of 20 segments is about 1 kB); it forgets them
/// all when it holds more.
const SCORED_LINES: usize = 8_192;

/// The scores ([`robot_score`]) of the laid-out lines a search has met, by robot and
/// line: a relocation of g tries g's robot without g against every other robot, and
/// its line comes out the same for most of them.
#[derive(Default)]
pub struct Scores {
    memo: FxHashMap<(usize, Vec<[u64; 7]>), RobotCost>,
    /// The key of the line being looked up, its buffer kept from one lookup to the next.
    key: (usize, Vec<[u64; 7]>),
}

impl Scores {
    /// Robot k's score of `line`, memoised by the line's exact bits.
    fn score(
        &mut self,
        req: &FleetRequest,
        ctxs: &[RobotCtx],
        k: usize,
        line: &[Seg],
    ) -> RobotCost {
        self.key.0 = k;
        self.key.1.clear();
        self.key.1.extend(line.iter().map(|s| {
            [
                s.kind as u64,
                s.start.to_bits(),
                s.end.to_bits(),
                s.soc0.to_bits(),
                s.soc1.to_bits(),
                s.what as u64,
                s.rate.to_bits(),
            ]
        }));
        if let Some(c) = self.memo.get(&self.key) {
            return c.clone();
        }
        let cost = robot_score(req, &ctxs[k], line);
        if self.memo.len() >= SCORED_LINES {
            self.memo.clear();
        }
        self.memo.insert(self.key.clone(), cost.clone());
        cost
    }
}

/// Each robot's groups in the order its items drive them.
fn groups_of(items: &[Vec<Item>]) -> Vec<Vec<usize>> {
    items
        .iter()
        .map(|list| {
            list.iter()
                .filter_map(|i| match *i {
                    Item::Drive { group, .. } => Some(group),
                    Item::Charge { .. } => None,
                })
                .collect()
        })
        .collect()
}

/// Relocates single groups between robots, first improvement, until a pass changes
/// nothing or `stop` passes (a point in time, and a count of `work`'s moves, each trial
/// laid out one). Returns the improved candidate and whether `stop` cut it.
pub fn relocate(
    req: &FleetRequest,
    ctxs: &[RobotCtx],
    start: Candidate,
    (budget, work): (&Budget, &Work),
    (stop, moves_stop): (Instant, u64),
) -> (Candidate, bool) {
    let mut best = start;
    let mut groups = groups_of(&best.items);
    let mut scores = Scores::default();
    let mut order: Vec<usize> = (0..req.task_groups.len()).collect();
    RobotCtx::order(req, &mut order);
    let plans = |k: usize, list: &[usize]| {
        [Charging::NextGroup, Charging::AsManyAsFit].map(|c| lean_items(req, &ctxs[k], list, c))
    };
    loop {
        let mut improved = false;
        for &g in &order {
            if budget.passed(stop) || work.passed(moves_stop) {
                return (best, true);
            }
            let Some(a) = groups.iter().position(|l| l.contains(&g)) else {
                continue;
            };
            let without: Vec<usize> = groups[a].iter().copied().filter(|&x| x != g).collect();
            let plans_a = plans(a, &without);
            'robots: for b in (0..ctxs.len()).filter(|&b| b != a && ctxs[b].allowed[g]) {
                // At its place by release in b's serving order, which is kept.
                let with = inserted(&groups[b], g, release_place(req, &groups[b], g));
                let plans_b = plans(b, &with);
                // The two rules often give the same items: a pair tried once is not
                // tried again (it would lay the same fleet out).
                for pa in distinct(&plans_a) {
                    for pb in distinct(&plans_b) {
                        let items: Vec<&[Item]> = (0..ctxs.len())
                            .map(|k| match k {
                                _ if k == a => &pa[..],
                                _ if k == b => &pb[..],
                                _ => &best.items[k][..],
                            })
                            .collect();
                        work.spend();
                        let costed = best.laid_out(req, ctxs, &items, &mut scores);
                        if improves(costed.total_ah(), best.total()) {
                            let items = items.iter().map(|l| l.to_vec()).collect();
                            best = Candidate { items, costed };
                            groups[a] = without.clone();
                            groups[b] = with;
                            improved = true;
                            break 'robots;
                        }
                    }
                }
            }
        }
        if !improved {
            return (best, false);
        }
    }
}

/// The first of two plans, and the second where it differs from the first.
fn distinct(plans: &[Vec<Item>; 2]) -> impl Iterator<Item = &Vec<Item>> {
    let second = (plans[1] != plans[0]).then_some(&plans[1]);
    std::iter::once(&plans[0]).chain(second)
}

/// Tries, robot by robot, each of `alternatives[k]` in place of its items; keeps what
/// lowers the laid-out objective.
pub fn swap_in(
    req: &FleetRequest,
    ctxs: &[RobotCtx],
    mut best: Candidate,
    alternatives: &[Vec<Vec<Item>>],
) -> Candidate {
    let mut scores = Scores::default();
    for (k, alts) in alternatives.iter().enumerate() {
        for alt in alts {
            let mut items = best.items.clone();
            items[k] = alt.clone();
            let trial = best.moved(req, ctxs, items, &mut scores);
            if trial.total() < best.total() {
                best = trial;
            }
        }
    }
    best
}

/// The groups each robot serves, in its serving order, of each robot's items.
pub fn assignment_of(items: &[Vec<Item>]) -> Vec<Vec<usize>> {
    groups_of(items)
}

/// The groups each robot of a candidate serves.
pub fn assignment(c: &Candidate) -> Vec<Vec<usize>> {
    groups_of(&c.items)
}

/// A move of the engine-scored search: robots and their new serving orders.
type Move = Vec<(usize, Vec<usize>)>;

/// The `keep` (of those ranked by `stop`) of every relocation (at the place by release), swap (each at its place by
/// release) and reorder (a group to another of its places) of `groups` that change the
/// moved robots' lean costs with a charger each the least, least first: the ranking of
/// [`engine_moves`].
fn ranked_moves(
    req: &FleetRequest,
    ctxs: &[RobotCtx],
    groups: &[Vec<usize>],
    fastest: usize,
    keep: usize,
    stop: Instant,
    dirty: Option<&[bool]>,
) -> Vec<(f64, Move)> {
    let counts = |m: &Move| dirty.is_none_or(|d| m.iter().any(|(k, _)| d[*k]));
    let score = |k: usize, list: &[usize]| {
        let items = lean_items(req, &ctxs[k], list, Charging::NextGroup);
        cost_items(req, &ctxs[k], items, fastest)
            .cost
            .objective
            .total_ah
    };
    let base: Vec<f64> = (0..ctxs.len()).map(|k| score(k, &groups[k])).collect();
    let mut moves: Vec<(f64, Move)> = Vec::new();
    // Only the best `keep` are held: sorted and cut whenever twice as many are.
    let mut push = |m: Move| {
        if !counts(&m) {
            return;
        }
        let d: f64 = m.iter().map(|(k, l)| score(*k, l) - base[*k]).sum();
        moves.push((d, m));
        if moves.len() >= 2 * keep.max(1) {
            moves.sort_by(|x, y| x.0.total_cmp(&y.0));
            moves.truncate(keep);
        }
    };
    for (a, list) in groups.iter().enumerate() {
        for (i, &g) in list.iter().enumerate() {
            // Ranking every move of a large fleet takes seconds: it too stops at `stop`.
            if Instant::now() >= stop {
                break;
            }
            let rest = without(list, g);
            for at in places(req, &rest, g).into_iter().filter(|&at| at != i) {
                push(vec![(a, inserted(&rest, g, at))]);
            }
            for b in (0..ctxs.len()).filter(|&b| b != a && ctxs[b].allowed[g]) {
                let lb = inserted(&groups[b], g, release_place(req, &groups[b], g));
                push(vec![(a, rest.clone()), (b, lb)]);
                let p = release_place(req, &groups[b], g);
                if let Some(&h) = groups[b].get(p).filter(|&&h| ctxs[a].allowed[h]) {
                    let rb = without(&groups[b], h);
                    let la = inserted(&rest, h, release_place(req, &rest, h));
                    let lb = inserted(&rb, g, release_place(req, &rb, g));
                    push(vec![(a, la), (b, lb)]);
                }
            }
        }
    }
    moves.sort_by(|x, y| x.0.total_cmp(&y.0));
    moves.truncate(keep);
    moves
}

/// Moves scored at the fidelity of the final plan (docs/fleet.md, "Method", step 3):
/// the `tries` moves ([`ranked_moves`]) that raise the moved robots' lean costs least,
/// each with the moved robots re-planned by the one-robot engine in their new serving
/// orders and the fleet laid out on the real chargers; a move is kept when it lowers
/// the objective, and no later move touches its robots. Each try is one of `work`'s
/// moves. Returns the candidate, the engine solves run, and whether the deadline or
/// the work limit cut it.
pub fn engine_moves(
    req: &FleetRequest,
    ctxs: &[RobotCtx],
    start: Candidate,
    tries: usize,
    (budget, work): (&Budget, &Work),
    dirty: Option<&[bool]>,
) -> (Candidate, u64, bool) {
    let stop = budget.work_deadline();
    let fastest = fastest_charger(req);
    let groups = groups_of(&start.items);
    let mut best = start;
    let mut touched = vec![false; ctxs.len()];
    let mut solves = 0;
    let mut scores = Scores::default();
    // A robot's list recurs across moves (the robot a group leaves, for each robot it
    // may go to): each (robot, list, polish) is solved once.
    let mut solved: FxHashMap<(usize, Vec<usize>, bool), Vec<Item>> = FxHashMap::default();
    for (_, m) in ranked_moves(req, ctxs, &groups, fastest, tries, stop, dirty) {
        if Instant::now() >= stop || work.exhausted() {
            return (best, solves, true);
        }
        if m.iter().any(|(k, _)| touched[*k]) {
            continue;
        }
        work.spend();
        let mut kept = false;
        // Scored unpolished; a move that gains is solved again polished, and kept in
        // whichever form is the cheaper.
        for polish in [false, true] {
            if polish && !kept {
                break;
            }
            let mut items = best.items.clone();
            let keys: Vec<(usize, Vec<usize>, bool)> = m
                .iter()
                .map(|(k, list)| (*k, list.clone(), polish))
                .collect();
            // The move's robots not solved before, on two threads (`pool.rs`).
            let new: Vec<&(usize, Vec<usize>, bool)> = keys
                .iter()
                .filter(|key| !solved.contains_key(*key))
                .collect();
            let plans = pool::solve_each(budget, new.len(), |j, budget| {
                let (k, list, _) = new[j];
                let sub = Budget::until(Instant::now(), Some(stop), list.len(), budget);
                solve_robot_polished(req, &ctxs[*k], list, &sub, polish)
                    .unwrap_or_else(|| lean_items(req, &ctxs[*k], list, Charging::NextGroup))
            });
            for (key, plan) in new.into_iter().zip(plans) {
                solves += u64::from(!key.1.is_empty());
                solved.insert(key.clone(), plan);
            }
            for key in &keys {
                items[key.0] = solved[key].clone();
            }
            let trial = best.moved(req, ctxs, items, &mut scores);
            if improves(trial.total(), best.total()) {
                best = trial;
                kept = true;
            }
        }
        if kept {
            for (k, _) in &m {
                touched[*k] = true;
            }
        }
    }
    (best, solves, false)
}
