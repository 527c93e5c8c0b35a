//! The warm start (docs/fleet.md §6, "Warm start"): an earlier plan's serving orders,
//! and where it gives them, its robots' time lines, as the place the search starts; and
//! which of the two searches' variants (docs/fleet.md §6, "Fast charging") that plan
//! came from.

use super::request::{FleetRequest, WarmRobot, WarmStart};
use super::result::{Segment, SegmentKind};
use super::robots::{short_of, RobotCtx, SOC_EPS};
use super::timeline::{lay_out, Booking, Item};
use super::validate::MAX_HORIZON_S;

/// One robot's part of the warm start: its groups in serving order, and its warm time
/// line as items where it gave one that is feasible on this request.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct WarmPlan {
    /// Its groups, in serving order.
    pub groups: Vec<usize>,
    /// Its drives and charges as the warm time line has them ([`warm_items`]).
    pub items: Option<Vec<Item>>,
}

/// Each robot's warm plan (a robot the warm start does not list has no group); `None`
/// without a warm start. A warm start is a place to start from, never an error: ids
/// this request does not have, groups a robot may not serve here, and a robot or group
/// listed a second time are left out (an earlier plan names groups that are done
/// since, and those groups are inserted as new ones are).
pub fn warm_plans(req: &FleetRequest, ctxs: &[RobotCtx], fastest: usize) -> Option<Vec<WarmPlan>> {
    let warm = req.warm_start.as_ref()?;
    let group_at: std::collections::HashMap<&str, usize> = req
        .task_groups
        .iter()
        .enumerate()
        .map(|(g, x)| (x.id.as_deref().unwrap_or_default(), g))
        .collect();
    let mut plans = vec![WarmPlan::default(); ctxs.len()];
    let mut placed = vec![false; req.task_groups.len()];
    for (k, w) in listed_robots(warm, ctxs) {
        let mut all: Vec<Option<usize>> = Vec::with_capacity(w.groups.len());
        for id in &w.groups {
            let g = group_at
                .get(id.as_str())
                .copied()
                .filter(|&g| ctxs[k].allowed[g] && !placed[g]);
            if let Some(g) = g {
                placed[g] = true;
            }
            all.push(g);
        }
        let groups: Vec<usize> = all.iter().flatten().copied().collect();
        // Its time line drives every group it lists: usable only if all are here.
        let items = w
            .segments
            .as_deref()
            .filter(|_| groups.len() == all.len())
            .and_then(|segs| warm_items(req, &ctxs[k], &groups, segs, fastest));
        plans[k] = WarmPlan { groups, items };
    }
    Some(plans)
}

/// The warm start's entries of the robots this request has, each with its robot's index:
/// the first entry of each (an id the request does not have, or one listed before, is
/// left out).
fn listed_robots<'a>(
    warm: &'a WarmStart,
    ctxs: &'a [RobotCtx],
) -> impl Iterator<Item = (usize, &'a WarmRobot)> {
    let robot_at: std::collections::HashMap<&str, usize> = ctxs
        .iter()
        .enumerate()
        .map(|(k, c)| (c.id.as_str(), k))
        .collect();
    let mut listed = vec![false; ctxs.len()];
    warm.robots.iter().filter_map(move |w| {
        let k = robot_at.get(w.id.as_str()).copied()?;
        (!std::mem::replace(&mut listed[k], true)).then_some((k, w))
    })
}

/// A warm time line of robot `ctx` as the items that drive `groups` (in order) and
/// charge as it did: each drive at its speed, each charge to its `soc_end` at its
/// C-rate, each planned to start where it started. `None` unless it starts at the
/// robot's initial SOC, its drives drive `groups` in order, and it is a feasible plan
/// of this robot (docs/fleet.md §2), laid out with a charger of its own: speeds and
/// C-rates within the robot's bounds (a C-rate some charger it may use gives; to
/// rounding, [`within_rates`]), at most
/// one charge between two drives, each charge a rise, the SOC within
/// [S_min, S_max] throughout (to rounding) and at the end not short of S_end. Where it
/// charges is chosen again on this request's chargers.
pub fn warm_items(
    req: &FleetRequest,
    ctx: &RobotCtx,
    groups: &[usize],
    segs: &[Segment],
    fastest: usize,
) -> Option<Vec<Item>> {
    let v = &ctx.template.vehicle;
    // A time line from another state of the battery is another plan; one with times
    // outside any plan's (validation checks only that they are finite) is none.
    let starts_here = segs
        .first()
        .is_none_or(|s| (s.soc_start - ctx.initial_soc()).abs() <= SOC_EPS);
    let in_time = segs
        .iter()
        .all(|s| (0.0..=2.0 * MAX_HORIZON_S).contains(&s.start_s));
    if !starts_here || !in_time {
        return None;
    }
    let mut drives = groups.iter();
    let mut items = Vec::with_capacity(segs.len());
    for s in segs {
        let item = match s.kind {
            SegmentKind::Idle => continue,
            SegmentKind::Drive => Item::Drive {
                group: drives
                    .next()
                    .copied()
                    .filter(|&g| s.group.as_deref() == req.task_groups[g].id.as_deref())?,
                speed_mps: s
                    .speed_mps
                    .filter(|x| (v.speed_mps.min..=v.speed_mps.max).contains(x))?,
                planned_start_s: s.start_s,
            },
            SegmentKind::Charge => {
                if matches!(items.last(), Some(Item::Charge { .. })) {
                    return None;
                }
                Item::Charge {
                    to_soc: s.soc_end,
                    c_rate: s
                        .c_rate
                        .and_then(|c| within_rates(c, v.c_rate.min, ctx.c_max))?,
                    planned_start_s: s.start_s,
                }
            }
        };
        items.push(item);
    }
    if drives.next().is_some() {
        return None;
    }
    let (lines, _) = lay_out(
        req,
        std::slice::from_ref(ctx),
        std::slice::from_ref(&items),
        Booking::Private { fastest },
    );
    let (lo, hi) = (v.reserve_soc - SOC_EPS, v.max_soc + SOC_EPS);
    let within = |x: f64| (lo..=hi).contains(&x);
    let feasible = lines[0].iter().all(|s| {
        within(s.soc0) && within(s.soc1) && (s.kind != SegmentKind::Charge || s.soc1 > s.soc0)
    }) && lines[0]
        .last()
        .is_none_or(|s| !short_of(s.soc1, ctx.final_soc()));
    feasible.then_some(items)
}

/// The relative rounding within which a warm time line's C-rate is taken as a bound of
/// the robot's range ([`within_rates`], [`at_fastest`]).
pub const C_RATE_EPS: f64 = 1e-9;

/// A warm time line's C-rate `c` as a rate of the range `lo..=hi`: `c` within it to
/// [`C_RATE_EPS`] (relative), clamped into it; `None` outside.
pub fn within_rates(c: f64, lo: f64, hi: f64) -> Option<f64> {
    let inside = c >= lo * (1.0 - C_RATE_EPS) && c <= hi * (1.0 + C_RATE_EPS);
    inside.then(|| c.clamp(lo, hi))
}

/// Whether C-rate `c` is robot `ctx`'s fastest, c_max (to [`C_RATE_EPS`]): a charge the
/// search with every c^L raised to c_max could make, and [`warm_items`] accepts from
/// such a time line.
pub fn at_fastest(c: f64, ctx: &RobotCtx) -> bool {
    within_rates(c, ctx.c_max, ctx.c_max).is_some()
}

/// Whether the warm start gives serving orders alone: none of the entries of the robots
/// this request has carries a time line (a shift's revision starts so: docs/fleet.md §9).
/// Then every robot with a group is solved again anyway, and the solve searches in both
/// variants, as from scratch (docs/fleet.md §6, "Warm start"). `false` without a warm
/// start.
pub fn orders_only(req: &FleetRequest, ctxs: &[RobotCtx]) -> bool {
    req.warm_start
        .as_ref()
        .is_some_and(|warm| listed_robots(warm, ctxs).all(|(_, w)| w.segments.is_none()))
}

/// Whether the warm start's plan came from the fast-charging search (docs/fleet.md §6,
/// "Warm start"): its time lines have at least one charge, and every charge is at its
/// robot's fastest C-rate ([`at_fastest`]). The time lines read are those
/// [`warm_plans`] reads: the first entry of each robot this request has (the others are
/// left out there too); a charge with no C-rate is not at the fastest. `false` without
/// a warm start, or one without time lines (serving orders alone say nothing of rates).
pub fn from_fast_charging(req: &FleetRequest, ctxs: &[RobotCtx]) -> bool {
    let Some(warm) = req.warm_start.as_ref() else {
        return false;
    };
    let mut charges = 0usize;
    for (k, w) in listed_robots(warm, ctxs) {
        for s in w.segments.iter().flatten() {
            if s.kind != SegmentKind::Charge {
                continue;
            }
            if !s.c_rate.is_some_and(|c| at_fastest(c, &ctxs[k])) {
                return false;
            }
            charges += 1;
        }
    }
    charges > 0
}
