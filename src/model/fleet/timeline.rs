//! Fleet time lines: the items a robot means to do, booked onto the chargers
//! (docs/fleet.md, "Charger booking"), and the segments that result.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

pub use super::items::{Item, Seg};
use super::request::FleetRequest;
use super::result::SegmentKind;
use super::robots::RobotCtx;

/// Two times closer than this are the same moment (s); bookings that touch do not overlap.
pub const TIME_EPS_S: f64 = 1e-9;

/// How a charge gets its charger.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Booking {
    /// Every robot has a charger of its own, of the fastest kind (charger 0 of
    /// `fastest` stands for it): each charge starts as planned.
    Private {
        /// The index of the fastest charger.
        fastest: usize,
    },
    /// docs/fleet.md §4.2: the charger whose last booked end is soonest, among those
    /// that charge at the C-rate; the charge starts at the latest of its planned start,
    /// the robot being ready and that end.
    Append,
    /// The plan's booking: the latest start at or before the planned one (after the
    /// robot is ready) at which a charger that charges at the C-rate is free for the
    /// whole charge, in any gap; else the earliest start after it.
    FitLatest,
}

/// Chargers' bookings, each list sorted by start.
#[derive(Debug, Clone, Default)]
pub struct Chargers {
    /// (start, end, robot) of each charger's sessions.
    pub sessions: Vec<Vec<(f64, f64, usize)>>,
    /// Per charger, the latest end among its first i + 1 sessions: whether a span is
    /// free is then one binary search, not a scan of every session (the search on the
    /// real chargers lays a fleet of 1 000 groups out thousands of times).
    reach: Vec<Vec<f64>>,
}

/// The robot of the session that holds a charger busy until its `available_from_s`.
pub const BUSY: usize = usize::MAX;

impl Chargers {
    /// The chargers of `req`, each busy from 0 until its `available_from_s` (a session
    /// of robot [`BUSY`], which no time line shows).
    fn new(req: &FleetRequest) -> Self {
        let sessions: Vec<Vec<(f64, f64, usize)>> = req
            .chargers
            .iter()
            .map(|c| {
                let busy = c.available_from_s > 0.0;
                busy.then_some((0.0, c.available_from_s, BUSY))
                    .into_iter()
                    .collect()
            })
            .collect();
        let reach = sessions
            .iter()
            .map(|l| l.iter().map(|s| s.1).collect())
            .collect();
        Self { sessions, reach }
    }

    /// Whether no session of charger j overlaps [s, e] (touching is no overlap): the
    /// sessions that start before e − ε, a prefix of the list, all end by s + ε.
    fn free(&self, j: usize, s: f64, e: f64) -> bool {
        let before = self.sessions[j].partition_point(|x| x.0 < e - TIME_EPS_S);
        before == 0 || self.reach[j][before - 1] <= s + TIME_EPS_S
    }

    fn last_end(&self, j: usize) -> f64 {
        self.reach[j].last().copied().unwrap_or(0.0).max(0.0)
    }

    fn book(&mut self, j: usize, s: f64, e: f64, robot: usize) {
        let list = &mut self.sessions[j];
        let at = list.partition_point(|x| x.0 < s);
        list.insert(at, (s, e, robot));
        let reach = &mut self.reach[j];
        reach.insert(at, e);
        let mut m = if at == 0 {
            f64::NEG_INFINITY
        } else {
            reach[at - 1]
        };
        for (r, x) in reach[at..].iter_mut().zip(&list[at..]) {
            m = m.max(x.1);
            *r = m;
        }
    }

    /// The latest start in [lo, hi] at which charger j is free for `d`: `hi`, or the
    /// latest a − d in [lo, hi] of a session's start a (a − d grows with a).
    fn latest_fit(&self, j: usize, lo: f64, hi: f64, d: f64) -> Option<f64> {
        if self.free(j, hi, hi + d) {
            return Some(hi);
        }
        let list = &self.sessions[j];
        let upto = list.partition_point(|&(a, _, _)| a - d <= hi);
        list[..upto]
            .iter()
            .rev()
            .map(|&(a, _, _)| a - d)
            .take_while(|&s| s >= lo)
            .find(|&s| self.free(j, s, s + d))
    }

    /// The earliest start at or after `lo` at which charger j is free for `d`: `lo`,
    /// or the least end at or after it of a session.
    fn earliest_fit(&self, j: usize, lo: f64, d: f64) -> f64 {
        if self.free(j, lo, lo + d) {
            return lo;
        }
        self.sessions[j]
            .iter()
            .map(|&(_, b, _)| b)
            .filter(|&s| s >= lo && self.free(j, s, s + d))
            .fold(f64::INFINITY, f64::min)
    }
}

/// Whether charger j charges robot `ctx` at `c` (its c̄_kj, with rounding room).
fn charges_at(ctx: &RobotCtx, j: usize, c: f64) -> bool {
    ctx.charger_rate[j].is_some_and(|m| c <= m)
}

/// The (charger, time) of the soonest time, the first listed of equals; the first
/// charger even when every time is infinite. Every robot has a usable charger
/// (validation), and a charge's C-rate is one of them.
fn soonest(mut chargers: impl Iterator<Item = (usize, f64)>) -> (usize, f64) {
    let first = chargers
        .next()
        .unwrap_or_else(|| unreachable!("a charge's C-rate has a charger"));
    chargers.fold(first, |best, x| if x.1 < best.1 { x } else { best })
}

/// Picks the charger and start of one charge.
fn place(
    chargers: &Chargers,
    ctx: &RobotCtx,
    booking: Booking,
    ready: f64,
    planned: f64,
    c: f64,
    d: f64,
) -> (usize, f64) {
    let usable = (0..chargers.sessions.len()).filter(|&j| charges_at(ctx, j, c));
    match booking {
        Booking::Private { fastest } => (fastest, planned.max(ready)),
        Booking::Append => {
            let (j, end) = soonest(usable.map(|j| (j, chargers.last_end(j))));
            (j, planned.max(ready).max(end))
        }
        Booking::FitLatest => {
            let hi = planned.max(ready);
            let mut best: Option<(usize, f64)> = None;
            for j in usable.clone() {
                if let Some(s) = chargers.latest_fit(j, ready, hi, d) {
                    if best.is_none_or(|(_, b)| s > b) {
                        best = Some((j, s));
                    }
                }
            }
            best.unwrap_or_else(|| soonest(usable.map(|j| (j, chargers.earliest_fit(j, hi, d)))))
        }
    }
}

/// Where one robot is while its line is built: its next item, the end of its line,
/// its SOC there, and the segments so far.
pub(crate) struct Cursor {
    pub(crate) next: usize,
    pub(crate) t: f64,
    pub(crate) soc: f64,
    pub(crate) segs: Vec<Seg>,
}

impl Cursor {
    /// A robot at time 0 with the SOC `soc` and nothing done.
    pub(crate) fn start(soc: f64) -> Self {
        Self {
            next: 0,
            t: 0.0,
            soc,
            segs: Vec::new(),
        }
    }

    /// Appends a segment from the line's end to `end`, ending at `soc1` (an idle that
    /// would not last is left out).
    pub(crate) fn push(&mut self, kind: SegmentKind, end: f64, soc1: f64, what: usize, rate: f64) {
        if kind == SegmentKind::Idle && end <= self.t {
            return;
        }
        self.segs.push(Seg {
            kind,
            start: self.t,
            end,
            soc0: self.soc,
            soc1,
            what,
            rate,
        });
        self.t = end;
        self.soc = soc1;
    }
}

/// Lays every robot's items out on the chargers by `booking`: charges are taken in
/// the order of their planned start (ties: the robot listed first); each drive starts
/// at the latest of its planned start, its release and the robot being ready. Each
/// robot's line runs from 0 to at least the horizon. The items may be borrowed
/// (a search's trial is mostly the lists of the plan it moves from).
pub fn lay_out<L: AsRef<[Item]>>(
    req: &FleetRequest,
    ctxs: &[RobotCtx],
    items: &[L],
    booking: Booking,
) -> (Vec<Vec<Seg>>, Chargers) {
    let mut chargers = Chargers::new(req);
    // Each item makes at most an idle and itself, and the line ends with an idle: the
    // segments are held at once (the searches lay fleets out tens of thousands of times).
    let mut cursors: Vec<Cursor> = ctxs
        .iter()
        .zip(items)
        .map(|(c, list)| Cursor {
            segs: Vec::with_capacity(2 * list.as_ref().len() + 1),
            ..Cursor::start(c.initial_soc())
        })
        .collect();
    let mut heap = BinaryHeap::new();
    for k in 0..ctxs.len() {
        if let Some(p) = advance(req, &ctxs[k], items[k].as_ref(), &mut cursors[k]) {
            heap.push(Reverse((Key(p), k)));
        }
    }
    while let Some(Reverse((Key(planned), k))) = heap.pop() {
        let ctx = &ctxs[k];
        let cur = &mut cursors[k];
        let Item::Charge { to_soc, c_rate, .. } = items[k].as_ref()[cur.next] else {
            unreachable!("the heap holds charges only")
        };
        let ready = cur.t.max(ctx.available_from_s);
        let d = 3600.0 * (to_soc - cur.soc) / c_rate;
        let (j, s) = place(&chargers, ctx, booking, ready, planned, c_rate, d);
        cur.push(SegmentKind::Idle, s, cur.soc, 0, 0.0);
        cur.push(SegmentKind::Charge, s + d, to_soc, j, c_rate);
        if !matches!(booking, Booking::Private { .. }) {
            chargers.book(j, s, s + d, k);
        }
        cur.next += 1;
        if let Some(p) = advance(req, ctx, items[k].as_ref(), cur) {
            heap.push(Reverse((Key(p), k)));
        }
    }
    let lines = cursors
        .into_iter()
        .map(|mut cur| {
            cur.push(SegmentKind::Idle, req.horizon_s, cur.soc, 0, 0.0);
            cur.segs
        })
        .collect();
    (lines, chargers)
}

/// Lays out a robot's drives up to its next charge, whose planned start it returns.
fn advance(req: &FleetRequest, ctx: &RobotCtx, items: &[Item], cur: &mut Cursor) -> Option<f64> {
    while let Some(item) = items.get(cur.next) {
        match *item {
            Item::Charge { .. } => return Some(item.planned_start_s()),
            Item::Drive {
                group,
                speed_mps,
                planned_start_s,
            } => {
                let g = &req.task_groups[group];
                let earliest = g.release_s.max(ctx.available_from_s).max(cur.t);
                // A planned start a rounding error after the earliest is the earliest:
                // the sub-plans' clocks are offsets, and a delay of 1e-12 s is noise.
                let start = if planned_start_s - earliest <= TIME_EPS_S * earliest.max(1.0) {
                    earliest
                } else {
                    planned_start_s
                };
                cur.push(SegmentKind::Idle, start, cur.soc, 0, 0.0);
                let end = start + g.distance_m / speed_mps;
                cur.push(
                    SegmentKind::Drive,
                    end,
                    cur.soc - ctx.ds[group],
                    group,
                    speed_mps,
                );
                cur.next += 1;
            }
        }
    }
    None
}

/// A time ordered totally (no NaN reaches a time line).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Key(f64);

impl Eq for Key {}

impl PartialOrd for Key {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for Key {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        self.0.total_cmp(&other.0)
    }
}
