//! The lean per-robot plans: the fast stand-ins for a robot's one-robot plan that the
//! assignment searches cost their moves with (docs/fleet.md, "Method"). They drive at
//! v^U and charge just in time, as slowly as the time to the next release allows: just
//! enough for the next group, or (fewer, deeper charges, fewer bookings) only when the
//! next group needs it and then for as many groups as fit below S_max; after the last
//! group, up to S_end,k.

use super::request::FleetRequest;
use super::robots::{short_of, RobotCtx};
use super::timeline::Item;

/// How much a lean plan charges at a time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Charging {
    /// Before every group, just enough for it.
    NextGroup,
    /// Only before a group the robot cannot drive, then for as many groups as fit.
    AsManyAsFit,
}

/// The lean plan of a robot's groups (in serving order) as time-line items.
pub fn lean_items(
    req: &FleetRequest,
    ctx: &RobotCtx,
    groups: &[usize],
    charging: Charging,
) -> Vec<Item> {
    if groups.is_empty() {
        return super::robots::idle_robot_items(req, ctx);
    }
    let v = &ctx.template.vehicle;
    let speed = v.speed_mps.max;
    let mut items = Vec::with_capacity(2 * groups.len() + 1);
    let mut t = ctx.available_from_s;
    let mut soc = ctx.initial_soc();
    // A charge from `soc` to `to` that ends by `by` where the C-rate range allows it.
    let charge = |items: &mut Vec<Item>, t: &mut f64, soc: &mut f64, to: f64, by: f64| {
        if !short_of(*soc, to) {
            return;
        }
        let q = to - *soc;
        let span = by - *t;
        let c = if span > 0.0 {
            (3600.0 * q / span).clamp(v.c_rate.min, ctx.c_max)
        } else {
            ctx.c_max
        };
        let d = 3600.0 * q / c;
        let start = (by - d).max(*t);
        items.push(Item::Charge {
            to_soc: to,
            c_rate: c,
            planned_start_s: start,
        });
        *t = start + d;
        *soc = to;
    };
    let first = groups[0];
    let release_of = |g: usize| req.task_groups[g].release_s.max(ctx.available_from_s);
    if !ctx.can_drive_from(soc, first) {
        charge(
            &mut items,
            &mut t,
            &mut soc,
            v.reserve_soc + ctx.ds[first],
            release_of(first),
        );
    }
    for (i, &g) in groups.iter().enumerate() {
        let start = release_of(g).max(t);
        items.push(Item::Drive {
            group: g,
            speed_mps: speed,
            planned_start_s: start,
        });
        t = start + req.task_groups[g].distance_m / speed;
        soc -= ctx.ds[g];
        let (to, by) = match groups.get(i + 1) {
            Some(&next) if charging == Charging::NextGroup || !ctx.can_drive_from(soc, next) => {
                let mut to = v.reserve_soc + ctx.ds[next];
                if charging == Charging::AsManyAsFit {
                    for &later in &groups[i + 2..] {
                        if to + ctx.ds[later] > v.max_soc {
                            break;
                        }
                        to += ctx.ds[later];
                    }
                }
                (to, release_of(next))
            }
            Some(_) => continue,
            None => (ctx.final_soc(), req.horizon_s),
        };
        charge(&mut items, &mut t, &mut soc, to, by);
    }
    items
}
