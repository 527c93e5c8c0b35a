//! Charger-aware moves of the search on the real chargers (docs/fleet.md, "Method",
//! step 3): each charge at its robot's fastest C-rate or to the least SOC its next
//! drives need ([`charge_moves`]), and SOC charged ahead, in a charger's idle time,
//! instead of in a later charge that queues ([`charge_ahead`]). Each variant is laid
//! out on the real chargers and costed; it is kept when it lowers the objective.

use std::time::Instant;

use super::cost::improves;
use super::engine::Work;
use super::improve::{Candidate, Scores};
use super::request::FleetRequest;
use super::robots::{short_of, RobotCtx, SOC_EPS};
use super::timeline::Item;

/// One variant of `best`: one of `work`'s moves, `edit` applied to a copy of its items,
/// laid out on the real chargers and costed; kept in `best` when it lowers the
/// objective. Returns whether it was kept.
fn keep_if_better(
    req: &FleetRequest,
    ctxs: &[RobotCtx],
    (best, scores): (&mut Candidate, &mut Scores),
    work: &Work,
    edit: impl FnOnce(&mut Vec<Vec<Item>>),
) -> bool {
    work.spend();
    let mut items = best.items.clone();
    edit(&mut items);
    let trial = best.moved(req, ctxs, items, scores);
    let better = improves(trial.total(), best.total());
    if better {
        *best = trial;
    }
    better
}

/// The SOC a charge at item `i` of a robot's items must reach at least: enough for
/// every drive until its next charge to end not short of S_min, or, with no charge
/// after it, to end not short of S_end.
fn least_charge_to(ctx: &RobotCtx, items: &[Item], i: usize) -> f64 {
    let mut need = 0.0;
    for item in &items[i + 1..] {
        match *item {
            Item::Drive { group, .. } => need += ctx.ds[group],
            Item::Charge { .. } => return ctx.template.vehicle.reserve_soc + need,
        }
    }
    ctx.template.vehicle.reserve_soc.max(ctx.final_soc()) + need
}

/// Charger-aware moves (docs/fleet.md, "Method", step 3): each charge of the plan tried
/// at the fastest C-rate the robot's chargers give (it holds a charger for less time),
/// and to the least SOC its next drives need (for less time again), each laid out on
/// the real chargers and costed; a variant is kept when it lowers the objective. With
/// `dirty`, only the robots it marks. Each variant is one of `work`'s moves. Returns
/// the candidate and whether `stop` or the work limit cut it.
pub fn charge_moves(
    req: &FleetRequest,
    ctxs: &[RobotCtx],
    start: Candidate,
    (stop, work): (Instant, &Work),
    dirty: Option<&[bool]>,
) -> (Candidate, bool) {
    let mut best = start;
    let mut scores = Scores::default();
    for k in (0..ctxs.len()).filter(|&k| dirty.is_none_or(|d| d[k])) {
        let ctx = &ctxs[k];
        let mut i = 0;
        while i < best.items[k].len() {
            let Item::Charge {
                to_soc,
                c_rate,
                planned_start_s,
            } = best.items[k][i]
            else {
                i += 1;
                continue;
            };
            let least = least_charge_to(ctx, &best.items[k], i).min(to_soc);
            // None: no charge at all, where the robot has what its next drives need.
            let variants: Vec<Option<(f64, f64)>> =
                if short_of(soc_before(ctx, &best.items[k], i), least) {
                    vec![
                        Some((to_soc, ctx.c_max)),
                        Some((least, c_rate)),
                        Some((least, ctx.c_max)),
                    ]
                } else {
                    vec![Some((to_soc, ctx.c_max)), None]
                };
            for variant in variants {
                if Instant::now() >= stop || work.exhausted() {
                    return (best, true);
                }
                if variant == Some((to_soc, c_rate)) {
                    continue;
                }
                let kept =
                    keep_if_better(
                        req,
                        ctxs,
                        (&mut best, &mut scores),
                        work,
                        |items| match variant {
                            Some((to, c)) => {
                                items[k][i] = Item::Charge {
                                    to_soc: to,
                                    c_rate: c,
                                    planned_start_s,
                                }
                            }
                            None => {
                                items[k].remove(i);
                            }
                        },
                    );
                if kept {
                    break;
                }
            }
            i += 1;
        }
    }
    (best, false)
}

/// A robot's SOC just before item `i`: its initial SOC, less each drive, and each
/// charge to its level.
fn soc_before(ctx: &RobotCtx, items: &[Item], i: usize) -> f64 {
    items[..i]
        .iter()
        .fold(ctx.initial_soc(), |soc, item| match *item {
            Item::Drive { group, .. } => soc - ctx.ds[group],
            Item::Charge { to_soc, .. } => to_soc,
        })
}

/// The shares of a charge ahead's room it is tried with: all of it, and half.
const AHEAD_SHARES: [f64; 2] = [1.0, 0.5];

/// Charging ahead (docs/fleet.md, "Method", step 3): a robot's later charge queues at a
/// shared charger while the chargers stand idle earlier, so SOC is moved from its next
/// charge to an earlier one: a charge of its items raised, or a new one put between two
/// drives (or before its first). The room is what keeps the SOC at most S_max and the
/// next charge a rise (all of it takes that charge away); each share of the room is
/// tried at that charge's C-rate and at the fastest its chargers give, planned to end
/// at the next drive's planned start. With `dirty`, only the robots it marks. Each
/// variant is one of `work`'s moves. Returns the candidate and whether `stop` or the
/// work limit cut it.
pub fn charge_ahead(
    req: &FleetRequest,
    ctxs: &[RobotCtx],
    start: Candidate,
    (stop, work): (Instant, &Work),
    dirty: Option<&[bool]>,
) -> (Candidate, bool) {
    let mut best = start;
    let mut scores = Scores::default();
    for k in (0..ctxs.len()).filter(|&k| dirty.is_none_or(|d| d[k])) {
        let ctx = &ctxs[k];
        let s_max = ctx.template.vehicle.max_soc;
        let mut p = 0;
        while p < best.items[k].len() {
            let list = &best.items[k];
            let before = soc_before(ctx, list, p);
            // The charge at p, or a new one before the drive at p where no charge is.
            let (base, rate, new) = match list[p] {
                Item::Charge { to_soc, c_rate, .. } => (to_soc, Some(c_rate), false),
                Item::Drive { .. } if p == 0 || matches!(list[p - 1], Item::Drive { .. }) => {
                    (before, None, true)
                }
                Item::Drive { .. } => {
                    p += 1;
                    continue;
                }
            };
            let drive_at = if new { p } else { p + 1 };
            let next = (drive_at..list.len()).find(|&i| matches!(list[i], Item::Charge { .. }));
            let (
                Some(Item::Drive {
                    planned_start_s, ..
                }),
                Some(j),
            ) = (list.get(drive_at), next)
            else {
                p += 1;
                continue;
            };
            let Item::Charge {
                to_soc: to_j,
                c_rate: rate_j,
                ..
            } = list[j]
            else {
                unreachable!("j is a charge")
            };
            let drive_start = *planned_start_s;
            let arrival = soc_before(ctx, list, j);
            let room = (s_max - base).min(to_j - arrival);
            if room <= SOC_EPS {
                p += 1;
                continue;
            }
            let own = rate.unwrap_or(rate_j);
            let rates = if own == ctx.c_max {
                vec![own]
            } else {
                vec![own, ctx.c_max]
            };
            'variants: for share in AHEAD_SHARES {
                for &c in &rates {
                    if Instant::now() >= stop || work.exhausted() {
                        return (best, true);
                    }
                    let to = base + share * room;
                    let d = 3600.0 * (to - before) / c;
                    let charge = Item::Charge {
                        to_soc: to,
                        c_rate: c,
                        planned_start_s: (drive_start - d).max(0.0),
                    };
                    let kept = keep_if_better(req, ctxs, (&mut best, &mut scores), work, |items| {
                        let line = &mut items[k];
                        if !short_of(to - (base - arrival), to_j) {
                            line.remove(j);
                        }
                        if new {
                            line.insert(p, charge);
                        } else {
                            line[p] = charge;
                        }
                    });
                    if kept {
                        break 'variants;
                    }
                }
            }
            p += 1;
        }
    }
    (best, false)
}
