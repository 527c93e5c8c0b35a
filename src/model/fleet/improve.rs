//! The search on the real chargers (docs/fleet.md, "Method", step 3): from the best
//! laid-out candidate, relocate single groups while one lowers the fleet objective as
//! laid out on the chargers, each changed robot re-planned by the lean rules (every
//! charge just enough for the next group, or for as many as fit); then each robot's
//! engine plan is tried in its place.

use std::time::Instant;

use super::cost::Costed;
use super::lean::{lean_items, Charging};
use super::request::FleetRequest;
use super::result::SegmentKind;
use super::robots::RobotCtx;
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
    /// Lays `items` out on the real chargers (latest fit) and costs them.
    pub fn of(req: &FleetRequest, ctxs: &[RobotCtx], items: Vec<Vec<Item>>) -> Self {
        let lines = lay_out(req, ctxs, &items, Booking::FitLatest).0;
        Self {
            items,
            costed: Costed::new(req, ctxs, lines),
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

    fn total(&self) -> f64 {
        self.costed.total_ah()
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
/// nothing or `stop` passes. Returns the improved candidate and whether `stop` cut it.
pub fn relocate(
    req: &FleetRequest,
    ctxs: &[RobotCtx],
    start: Candidate,
    budget: &Budget,
    stop: Instant,
) -> (Candidate, bool) {
    let mut best = start;
    let mut groups = groups_of(&best.items);
    let mut order: Vec<usize> = (0..req.task_groups.len()).collect();
    RobotCtx::order(req, &mut order);
    let plans = |k: usize, list: &[usize]| {
        [Charging::NextGroup, Charging::AsManyAsFit].map(|c| lean_items(req, &ctxs[k], list, c))
    };
    loop {
        let mut improved = false;
        for &g in &order {
            if budget.passed(stop) {
                return (best, true);
            }
            let Some(a) = groups.iter().position(|l| l.contains(&g)) else {
                continue;
            };
            let without: Vec<usize> = groups[a].iter().copied().filter(|&x| x != g).collect();
            let plans_a = plans(a, &without);
            'robots: for b in (0..ctxs.len()).filter(|&b| b != a && ctxs[b].allowed[g]) {
                let mut with = groups[b].clone();
                with.push(g);
                RobotCtx::order(req, &mut with);
                let plans_b = plans(b, &with);
                for pa in &plans_a {
                    for pb in &plans_b {
                        let mut items = best.items.clone();
                        items[a] = pa.clone();
                        items[b] = pb.clone();
                        let trial = Candidate::of(req, ctxs, items);
                        if trial.total() < best.total() - 1e-12 * best.total().abs() {
                            best = trial;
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

/// Tries, robot by robot, each of `alternatives[k]` in place of its items; keeps what
/// lowers the laid-out objective.
pub fn swap_in(
    req: &FleetRequest,
    ctxs: &[RobotCtx],
    mut best: Candidate,
    alternatives: &[Vec<Vec<Item>>],
) -> Candidate {
    for (k, alts) in alternatives.iter().enumerate() {
        for alt in alts {
            let mut items = best.items.clone();
            items[k] = alt.clone();
            let trial = Candidate::of(req, ctxs, items);
            if trial.total() < best.total() {
                best = trial;
            }
        }
    }
    best
}

/// The groups each robot of a candidate serves.
pub fn assignment(c: &Candidate) -> Vec<Vec<usize>> {
    groups_of(&c.items)
}
