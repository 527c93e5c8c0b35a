//! An independent feasibility checker for fleet plans (docs/fleet.md §2, docs/api.md "Fleet plans").
//! It reads only the request and the plan as JSON and knows nothing of the engine: every rule
//! is re-derived from the model, with the request's defaults applied here.

use serde_json::{json, Value};
use std::cmp::Ordering;
use std::collections::{BTreeMap, HashMap};

/// Relative tolerance on times (s): the engine's times are sums of f64 durations, so their
/// rounding grows with their magnitude; 1e-6 of a time is far below any time that matters.
const TIME_REL: f64 = 1e-6;
/// Absolute floor (s) under the relative time tolerance, so that times near 0 are not held
/// to exact equality.
const TIME_ABS_S: f64 = 1e-6;
/// Absolute tolerance on SOC (a fraction): f64 rounding of sums and differences of SOC
/// levels, far below any SOC that matters (1e-9 of 100 Ah is 0.1 µAh).
const SOC_TOL: f64 = 1e-9;
/// Relative tolerance on speeds and C-rates against their bounds (f64 rounding only).
const RATE_REL: f64 = 1e-9;

/// Pushes one formatted violation.
macro_rules! fail {
    ($errs:expr, $($fmt:tt)+) => { $errs.push(format!($($fmt)+)) };
}

type Errs = Vec<String>;

fn time_tol(a: f64, b: f64) -> f64 {
    TIME_ABS_S + TIME_REL * a.abs().max(b.abs())
}
fn close_t(a: f64, b: f64) -> bool {
    (a - b).abs() <= time_tol(a, b)
}
fn ge_t(a: f64, b: f64) -> bool {
    a >= b - time_tol(a, b)
}
fn in_rate(x: f64, lo: f64, hi: f64) -> bool {
    x > 0.0 && x >= lo * (1.0 - RATE_REL) && x <= hi * (1.0 + RATE_REL)
}
fn order<T: PartialOrd>(a: &T, b: &T) -> Ordering {
    a.partial_cmp(b).unwrap_or(Ordering::Equal)
}
fn num(v: &Value, key: &str) -> Option<f64> {
    v.get(key).and_then(Value::as_f64)
}
fn num_or(v: &Value, key: &str, default: f64) -> f64 {
    num(v, key).unwrap_or(default)
}
fn text(v: &Value, key: &str) -> Option<String> {
    v.get(key).and_then(Value::as_str).map(str::to_owned)
}
fn list<'a>(v: &'a Value, key: &str) -> &'a [Value] {
    let a = v.get(key).and_then(Value::as_array);
    a.map_or(&[], Vec::as_slice)
}

/// One robot of the request, defaults applied.
struct Robot {
    id: String,
    available: f64,
    /// SOC per metre driven: e / (C_nom · V_nom).
    kv: f64,
    speed: (f64, f64),
    c_rate: (f64, f64),
    /// [S_min, S_max].
    soc: (f64, f64),
    initial: f64,
    final_soc: f64,
}

/// A task group: `distance_m`, `release_s` and its allowed robots (`None`: every robot).
struct Group(f64, f64, Option<Vec<String>>);

struct Request {
    horizon: f64,
    robots: Vec<Robot>,
    /// Charger id to its `max_c_rate`, if any.
    chargers: HashMap<String, Option<f64>>,
    /// Charger id to its `available_from_s` (default 0): busy before it.
    charger_from: HashMap<String, f64>,
    groups: BTreeMap<String, Group>,
}

/// A segment of a robot's time line: kind, start_s, end_s, soc_start, soc_end.
struct Seg(String, f64, f64, f64, f64);

/// A drive or a charge: (group or charger id, robot id, start, end).
type Use = (String, String, f64, f64);
/// The drives and the charges of a plan.
type Uses = (Vec<Use>, Vec<Use>);

fn parse_robot(r: &Value) -> Robot {
    let v = r.get("vehicle").unwrap_or(&Value::Null);
    let bounds = |k: &str, lo, hi| {
        let b = v.get(k).unwrap_or(&Value::Null);
        (num_or(b, "min", lo), num_or(b, "max", hi))
    };
    let wh = num_or(v, "capacity_ah", 100.0) * num_or(v, "nominal_voltage_v", 48.0);
    let initial = num_or(v, "initial_soc", 0.8);
    Robot {
        id: text(r, "id").unwrap_or_default(),
        available: num_or(r, "available_from_s", 0.0),
        kv: num_or(v, "energy_kwh_per_km", 0.1) / wh,
        speed: bounds("speed_mps", 0.5, 2.0),
        c_rate: bounds("c_rate", 0.5, 2.0),
        soc: (num_or(v, "reserve_soc", 0.2), num_or(v, "max_soc", 1.0)),
        initial,
        final_soc: num_or(v, "final_soc", initial),
    }
}

fn parse_request(req: &Value) -> Result<Request, String> {
    let charger = |c: &Value| (text(c, "id").unwrap_or_default(), num(c, "max_c_rate"));
    let mut groups = BTreeMap::new();
    for g in list(req, "task_groups") {
        let id = text(g, "id").unwrap_or_default();
        let need = |k: &str| num(g, k).ok_or(format!("request: group {id:?}: no {k}"));
        let robots = g.get("robots").and_then(Value::as_array);
        let robots = robots.map(|a| a.iter().filter_map(Value::as_str).map(str::to_owned));
        let allowed = robots.map(Iterator::collect);
        let group = Group(need("distance_m")?, need("release_s")?, allowed);
        groups.insert(id, group);
    }
    Ok(Request {
        horizon: num(req, "horizon_s").ok_or("request: no horizon_s")?,
        robots: list(req, "robots").iter().map(parse_robot).collect(),
        chargers: list(req, "chargers").iter().map(charger).collect(),
        charger_from: list(req, "chargers")
            .iter()
            .map(|c| {
                (
                    text(c, "id").unwrap_or_default(),
                    num_or(c, "available_from_s", 0.0),
                )
            })
            .collect(),
        groups,
    })
}

fn parse_seg(v: &Value) -> Result<Seg, String> {
    let f = |k: &str| num(v, k).ok_or(format!("missing or non-numeric {k}"));
    let kind = text(v, "kind").ok_or("missing kind")?;
    let (start, end) = (f("start_s")?, f("end_s")?);
    Ok(Seg(kind, start, end, f("soc_start")?, f("soc_end")?))
}

/// Checks that `plan` (a fleet plan, or one comparison, as JSON: its `groups`, `robots` and
/// `chargers`) is a feasible fleet plan of `request` (the fleet request JSON, possibly with
/// defaults omitted) in the sense of docs/fleet.md §2. On failure, every violation found, each a
/// readable sentence naming the robot, segment, group or charger at fault.
pub fn check(request: &Value, plan: &Value) -> Result<(), Vec<String>> {
    let req = parse_request(request).map_err(|m| vec![m])?;
    let (mut errs, mut uses) = (vec![], (vec![], vec![]));
    let mut seen: HashMap<&str, usize> = HashMap::new();
    for r in list(plan, "robots") {
        let id = r.get("id").and_then(Value::as_str).unwrap_or("");
        match req.robots.iter().find(|k| k.id == id) {
            None => fail!(errs, "robots: unknown robot {id:?}"),
            Some(robot) => {
                *seen.entry(&robot.id).or_default() += 1;
                check_robot(&req, robot, r, &mut uses, &mut errs);
            }
        }
    }
    for id in req.robots.iter().map(|k| k.id.as_str()) {
        let n = seen.get(id).copied().unwrap_or(0);
        if n != 1 {
            fail!(errs, "robot {id}: in robots {n} times, not once");
        }
    }
    check_groups(&req, plan, &uses.0, &mut errs);
    check_chargers(&req, plan, &mut uses.1, &mut errs);
    errs.is_empty().then_some(()).ok_or(errs)
}

/// Checks the whole fleet result: [`check`] on the plan itself (its top-level `groups`,
/// `robots` and `chargers`) and on each of `comparisons.dispatcher`, `.charger_unaware` and
/// `.threshold` (`charger_unaware.planned_robots`, which has a charger per robot, is not
/// checked). Messages are prefixed with `plan:` or `comparisons.NAME:`.
pub fn check_result(request: &Value, result: &Value) -> Result<(), Vec<String>> {
    let mut errs = vec![];
    let mut add = |p: &str, r: Result<(), Vec<String>>| {
        for m in r.err().unwrap_or_default() {
            fail!(errs, "{p}: {m}");
        }
    };
    add("plan", check(request, result));
    for name in ["dispatcher", "charger_unaware", "threshold"] {
        let p = format!("comparisons.{name}");
        match result.pointer(&format!("/comparisons/{name}")) {
            Some(c) if !c.is_null() => add(&p, check(request, c)),
            _ => add(&p, Err(vec!["missing".to_owned()])),
        }
    }
    errs.is_empty().then_some(()).ok_or(errs)
}

/// One robot's time line: its segments, their charges between drives and its `groups` list.
fn check_robot(req: &Request, k: &Robot, rv: &Value, uses: &mut Uses, errs: &mut Errs) {
    let (id, mut segs) = (&k.id, vec![]);
    for (i, v) in list(rv, "segments").iter().enumerate() {
        match parse_seg(v) {
            Ok(s) => segs.push(s),
            Err(m) => return fail!(errs, "robot {id} segment {i}: {m}"),
        }
    }
    check_timeline(req.horizon, k, &segs, errs);
    let (mut drives, mut n) = (vec![], 0);
    for (i, (s, v)) in segs.iter().zip(list(rv, "segments")).enumerate() {
        let Seg(kind, start, end, ..) = s;
        let at = format!("robot {id} segment {i} ({kind})");
        match kind.as_str() {
            "idle" => {}
            "drive" => {
                let g = text(v, "group").unwrap_or_default();
                if n > 1 {
                    let last = drives.last().map_or("start", String::as_str);
                    fail!(errs, "robot {id}: {n} charges between {last} and {g}");
                }
                check_drive(req, k, s, v, &at, errs);
                uses.0.push((g.clone(), id.clone(), *start, *end));
                drives.push(g);
                n = 0;
            }
            "charge" => {
                check_charge(req, k, s, v, &at, errs);
                let c = text(v, "charger").unwrap_or_default();
                uses.1.push((c, id.clone(), *start, *end));
                n += 1;
            }
            other => fail!(errs, "{at}: unknown kind {other:?}"),
        }
    }
    if n > 1 {
        fail!(errs, "robot {id}: {n} charges after its last drive");
    }
    let want: Vec<Value> = drives.iter().map(|d| d.as_str().into()).collect();
    if rv.get("groups") != Some(&Value::Array(want)) {
        let got = rv.get("groups").unwrap_or(&Value::Null);
        fail!(errs, "robot {id}: groups {got} but drives {drives:?}");
    }
}

/// Continuity of time and SOC, SOC bounds, the start at 0, the end at or after H, the final
/// SOC, and a constant SOC while idle.
fn check_timeline(horizon: f64, k: &Robot, segs: &[Seg], errs: &mut Errs) {
    let (id, (lo, hi), initial, fin) = (&k.id, k.soc, k.initial, k.final_soc);
    let Some(Seg(_, _, last_end, _, last_soc)) = segs.last() else {
        return fail!(errs, "robot {id}: no segments");
    };
    for (i, Seg(kind, start, end, s0, s1)) in segs.iter().enumerate() {
        let at = format!("robot {id} segment {i} ({kind})");
        if i == 0 && !close_t(*start, 0.0) {
            fail!(errs, "{at}: starts at {start}, not 0");
        }
        if i == 0 && (s0 - initial).abs() > SOC_TOL {
            fail!(errs, "{at}: soc_start {s0}, not initial_soc {initial}");
        }
        if !ge_t(*end, *start) {
            fail!(errs, "{at}: ends at {end} before its start {start}");
        }
        if let Some(Seg(_, _, pe, _, ps)) = i.checked_sub(1).map(|j| &segs[j]) {
            if !close_t(*start, *pe) {
                fail!(errs, "{at}: starts at {start}, previous ends at {pe}");
            }
            if (s0 - ps).abs() > SOC_TOL {
                fail!(errs, "{at}: soc_start {s0}, previous soc_end {ps}");
            }
        }
        for soc in [s0, s1] {
            if *soc < lo - SOC_TOL || *soc > hi + SOC_TOL {
                fail!(errs, "{at}: SOC {soc} outside [{lo}, {hi}]");
            }
        }
        if kind == "idle" && (s1 - s0).abs() > SOC_TOL {
            fail!(errs, "{at}: SOC {s0} -> {s1} while idle");
        }
    }
    if !ge_t(*last_end, horizon) {
        fail!(errs, "robot {id}: ends at {last_end} < horizon_s {horizon}");
    }
    if *last_soc < fin - SOC_TOL {
        fail!(errs, "robot {id}: final SOC {last_soc} < final_soc {fin}");
    }
}

/// A drive: an allowed robot, its speed, duration and SOC drop, not before release/arrival.
fn check_drive(req: &Request, k: &Robot, s: &Seg, v: &Value, at: &str, errs: &mut Errs) {
    let (Some(gid), Some(speed)) = (text(v, "group"), num(v, "speed_mps")) else {
        return fail!(errs, "{at}: a drive needs group and speed_mps");
    };
    let Some(Group(d, r, allowed)) = req.groups.get(&gid) else {
        return fail!(errs, "{at}: unknown group {gid:?}");
    };
    let (&Seg(_, start, end, s0, s1), id, (lo, hi), a) = (s, &k.id, k.speed, k.available);
    if allowed.as_ref().is_some_and(|l| !l.contains(id)) {
        fail!(errs, "{at}: robot {id} is not allowed on {gid}");
    }
    if !in_rate(speed, lo, hi) {
        fail!(errs, "{at}: speed_mps {speed} outside [{lo}, {hi}]");
    }
    let (dur, want) = (end - start, d / speed);
    if (dur - want).abs() > time_tol(start, end) {
        fail!(errs, "{at}: lasts {dur} s, not {d} / {speed} = {want} s");
    }
    let ds = k.kv * d;
    if (s1 - (s0 - ds)).abs() > SOC_TOL {
        fail!(errs, "{at}: SOC {s0} -> {s1}, but {gid} uses {ds}");
    }
    if !ge_t(start, r.max(a)) {
        fail!(errs, "{at}: starts {start} < max(release {r}, arrival {a})");
    }
}

/// A charge: a usable charger, its C-rate, duration and SOC rise, not before arrival.
fn check_charge(req: &Request, k: &Robot, s: &Seg, v: &Value, at: &str, errs: &mut Errs) {
    let (Some(cid), Some(c)) = (text(v, "charger"), num(v, "c_rate")) else {
        return fail!(errs, "{at}: a charge needs charger and c_rate");
    };
    let Some(&max_c) = req.chargers.get(&cid) else {
        return fail!(errs, "{at}: unknown charger {cid:?}");
    };
    let (&Seg(_, start, end, s0, s1), (lo, hi), a) = (s, k.c_rate, k.available);
    if s1 <= s0 {
        fail!(errs, "{at}: SOC does not rise: {s0} -> {s1}");
    }
    if max_c.is_some_and(|m| m < lo) {
        fail!(errs, "{at}: may not use {cid} (max_c_rate < {lo})");
    }
    let hi = max_c.map_or(hi, |m| m.min(hi));
    if !in_rate(c, lo, hi) {
        fail!(errs, "{at}: c_rate {c} outside [{lo}, {hi}] at {cid}");
    }
    // The duration is derived from two SOCs, each good to SOC_TOL.
    let (dur, want) = (end - start, 3600.0 * (s1 - s0) / c);
    if (dur - want).abs() > time_tol(start, end) + 7200.0 * SOC_TOL / c {
        fail!(errs, "{at}: lasts {dur} s, not {want} s at {c} C");
    }
    if !ge_t(start, a) {
        fail!(errs, "{at}: starts {start} < available_from_s {a}");
    }
}

/// Each group served exactly once, and the plan's `groups` list agrees with the drives.
fn check_groups(req: &Request, plan: &Value, drives: &[Use], errs: &mut Errs) {
    let mut entries: HashMap<&str, Vec<&Value>> = HashMap::new();
    for e in list(plan, "groups") {
        let gid = e.get("id").and_then(Value::as_str).unwrap_or("");
        if !req.groups.contains_key(gid) {
            fail!(errs, "groups: unknown group {gid:?}");
        }
        entries.entry(gid).or_default().push(e);
    }
    for (gid, g) in &req.groups {
        let ds: Vec<&Use> = drives.iter().filter(|d| &d.0 == gid).collect();
        let by: Vec<&str> = ds.iter().map(|d| d.1.as_str()).collect();
        let n = ds.len();
        if n != 1 {
            fail!(errs, "group {gid}: served {n} times (by {by:?}), not once");
        }
        let es = entries.get(gid.as_str()).map_or(&[][..], Vec::as_slice);
        let n = es.len();
        if n != 1 {
            fail!(errs, "group {gid}: in groups {n} times, not once");
        }
        let (Some((_, robot, start, _)), Some(e)) = (ds.first(), es.first()) else {
            continue;
        };
        let listed = e.get("robot").and_then(Value::as_str).unwrap_or("");
        if listed != robot {
            fail!(errs, "group {gid}: listed robot {listed:?}, not {robot}");
        }
        let s = num_or(e, "start_s", f64::NAN);
        if !close_t(s, *start) {
            fail!(errs, "group {gid}: start_s {s}, but drive at {start}");
        }
        let (delay, r) = (num_or(e, "delay_s", f64::NAN), g.1);
        if (delay - (s - r)).abs() > time_tol(s, r) || !ge_t(s, r) {
            fail!(errs, "group {gid}: delay_s {delay}, start {s}, release {r}");
        }
    }
}

/// No two charges share a charger at once; the `chargers` sessions (when given) match them.
fn check_chargers(req: &Request, plan: &Value, charges: &mut [Use], errs: &mut Errs) {
    charges.sort_by(|a, b| order(&(&a.0, a.2, a.3), &(&b.0, b.2, b.3)));
    let mut by: BTreeMap<&str, Vec<&Use>> = BTreeMap::new();
    for c in charges.iter() {
        by.entry(&c.0).or_default().push(c);
    }
    for (cid, list) in &by {
        let mut prev: Option<&Use> = None;
        for &c in list {
            let from = req.charger_from.get(*cid).copied().unwrap_or(0.0);
            if !ge_t(c.2, from) {
                let (robot, start) = (&c.1, c.2);
                fail!(errs, "charger {cid}: charge of {robot:?} at {start} before its available_from_s {from}");
            }
            if let Some(p) = prev.filter(|p| !ge_t(c.2, p.3)) {
                let (a, b) = ((&p.1, p.2, p.3), (&c.1, c.2, c.3));
                fail!(errs, "charger {cid}: charges {a:?} and {b:?} overlap");
            }
            if prev.is_none_or(|p| c.3 > p.3) {
                prev = Some(c);
            }
        }
    }
    let Some(entries) = plan.get("chargers").and_then(Value::as_array) else {
        return;
    };
    let mut seen: HashMap<&str, usize> = HashMap::new();
    for e in entries {
        let cid = e.get("id").and_then(Value::as_str).unwrap_or("");
        *seen.entry(cid).or_default() += 1;
        if !req.chargers.contains_key(cid) {
            fail!(errs, "chargers: unknown charger {cid:?}");
        }
        let session = |s: &Value| (text(s, "robot"), num(s, "start_s"), num(s, "end_s"));
        let mut got: Vec<_> = list(e, "sessions").iter().map(session).collect();
        got.sort_by(|a, b| order(&(a.1, a.2), &(b.1, b.2)));
        let want = by.get(cid).map_or(&[][..], Vec::as_slice);
        let t = |a: Option<f64>, b| a.is_some_and(|a| close_t(a, b));
        let same = |(g, w): (&(Option<String>, _, _), &&Use)| {
            g.0.as_ref() == Some(&w.1) && t(g.1, w.2) && t(g.2, w.3)
        };
        if got.len() != want.len() || !got.iter().zip(want).all(same) {
            let w: Vec<_> = want.iter().map(|c| (&c.1, c.2, c.3)).collect();
            fail!(errs, "charger {cid}: sessions {got:?}, charges {w:?}");
        }
    }
    for (cid, n) in seen.iter().filter(|(_, n)| **n > 1) {
        fail!(errs, "chargers: charger {cid} listed {n} times");
    }
    for cid in by.keys().filter(|c| !seen.contains_key(*c)) {
        fail!(errs, "chargers: {cid} has charges but is not listed");
    }
}

// A hand-made feasible fleet plan, and one mutation per rule that must fail. Both robots have
// C·V = 100 Ah · 50 V = 5000 Wh and e = 0.1 Wh/m, so k_v = 2e-5 SOC/m:
// g1 (9000 m) uses 0.18, g2 (5000 m) 0.1, g3 (6000 m) 0.12.
const REQUEST: &str = r#"{"horizon_s": 10000,
    "robots": [{"id": "amr-01", "vehicle": {"nominal_voltage_v": 50}},
               {"id": "amr-02", "available_from_s": 1000,
                "vehicle": {"nominal_voltage_v": 50, "initial_soc": 0.6, "final_soc": 0.5}}],
    "chargers": [{"id": "dock-1"}, {"id": "dock-2", "max_c_rate": 1.0}],
    "task_groups": [{"id": "g1", "distance_m": 9000, "release_s": 0},
                    {"id": "g2", "distance_m": 5000, "release_s": 2000, "robots": ["amr-02"]},
                    {"id": "g3", "distance_m": 6000, "release_s": 3000, "robots": ["amr-01"]}],
    "objective": {}, "baseline": {}}"#;

/// amr-01: g1 at 2 m/s (9000 / 2 = 4500 s, 0.8 → 0.62); dock-1 at 1 C back to 0.8
/// (3600 · 0.18 = 648 s); g3 at 1.5 m/s (4000 s, → 0.68, 2148 s late); dock-1 at 2 C to 0.8
/// (3600 · 0.12 / 2 = 216 s), ending at 9364; idle at 0.8 to H.
const AMR_01: &str = "drive g1 0 4500 0.8 0.62 2; charge dock-1 4500 5148 0.62 0.8 1;
    drive g3 5148 9148 0.8 0.68 1.5; charge dock-1 9148 9364 0.68 0.8 2; idle 9364 10000 0.8";
/// amr-02 (arrives at 1000): dock-2 at its cap of 1 C to 0.7 (360 s); g2 at 1 m/s (5000 s,
/// → 0.6); dock-1 at 2 C to 0.7 (180 s) from 9364, touching amr-01's charge; final 0.7 ≥ 0.5.
const AMR_02: &str = "idle 0 1000 0.6; charge dock-2 1000 1360 0.6 0.7 1; idle 1360 2000 0.7;
    drive g2 2000 7000 0.7 0.6 1; idle 7000 9364 0.6; charge dock-1 9364 9544 0.6 0.7 2;
    idle 9544 10000 0.7";

/// One mutation a line (or two, the second starting `  =>`), `EDIT => a message it must
/// cause`. EDIT is `req POINTER = JSON` or `plan POINTER = JSON` (set), `plan POINTER -`
/// (remove), or `seg K A..B SEGMENTS`: robot K's segments A..B replaced, the plan re-derived.
const MUTATIONS: &str = r#"
plan /robots/1/segments/5/start_s = 9300 => and ("amr-02", 9300.0, 9544.0) overlap
seg 0 4..5 idle 9400 10000 0.8 => amr-01 segment 4 (idle): starts at 9400, previous ends at 9364
seg 1 0..1 idle 5 1000 0.6 => amr-02 segment 0 (idle): starts at 5, not 0
seg 0 4..5 idle 9364 9000 0.8 => amr-01 segment 4 (idle): ends at 9000 before its start 9364
seg 0 4..5 idle 9364 9990 0.8 => robot amr-01: ends at 9990 < horizon_s 10000
seg 1 6..7 idle 9544 10000 0.75 => segment 6 (idle): soc_start 0.75, previous soc_end 0.7
req /robots/1/vehicle/initial_soc = 0.65 => segment 0 (idle): soc_start 0.6, not initial_soc 0.65
req /robots/1/vehicle/reserve_soc = 0.65 => amr-02 segment 0 (idle): SOC 0.6 outside [0.65, 1]
req /robots/0/vehicle/max_soc = 0.75 => amr-01 segment 0 (drive): SOC 0.8 outside [0.2, 0.75]
req /robots/1/vehicle/final_soc = 0.75 => robot amr-02: final SOC 0.7 < final_soc 0.75
plan /robots/0/segments/4/soc_end = 0.81 => amr-01 segment 4 (idle): SOC 0.8 -> 0.81 while idle
plan /robots/0/segments/4/kind = "wait" => amr-01 segment 4 (wait): unknown kind "wait"
plan /robots/1 - => robot amr-02: in robots 0 times, not once
seg 0 2..3 drive g1 5148 9148 0.8 0.68 1.5 => group g1: served 2 times (by ["amr-01", "amr-01"])
seg 0 2..3 drive g1 5148 9148 0.8 0.68 1.5 => group g3: served 0 times (by []), not once
req /task_groups/1/robots = ["amr-01"] => segment 3 (drive): robot amr-02 is not allowed on g2
plan /robots/0/groups = ["g3", "g1"] => robot amr-01: groups ["g3","g1"] but drives ["g1", "g3"]
plan /groups/2 - => group g2: in groups 0 times, not once
plan /groups/1/robot = "amr-02" => group g3: listed robot "amr-02", not amr-01
plan /groups/1/start_s = 5000 => group g3: start_s 5000, but drive at 5148
plan /groups/1/delay_s = 0 => group g3: delay_s 0, start 5148, release 3000
req /task_groups/1/release_s = 2500 => (drive): starts 2000 < max(release 2500, arrival 1000)
req /task_groups/1/release_s = 2500 => group g2: delay_s 0, start 2000, release 2500
req /robots/1/available_from_s = 2100 => (drive): starts 2000 < max(release 2000, arrival 2100)
seg 0 0..1 drive g1 0 4500 0.8 0.62 2.5 => segment 0 (drive): speed_mps 2.5 outside [0.5, 2]
seg 0 0..1 drive g1 0 4600 0.8 0.62 2 => segment 0 (drive): lasts 4600 s, not 9000 / 2 = 4500 s
seg 1 3..4 drive g2 2000 7000 0.7 0.65 1 => (drive): SOC 0.7 -> 0.65, but g2 uses 0.1
plan /robots/1/segments/1/c_rate = 2 => segment 1 (charge): c_rate 2 outside [0.5, 1] at dock-2
req /chargers/1/max_c_rate = 0.4 => segment 1 (charge): may not use dock-2 (max_c_rate < 0.5)
req /robots/1/available_from_s = 1200 => (charge): starts 1000 < available_from_s 1200
plan /robots/0/segments/1/c_rate = 0.9 => amr-01 segment 1 (charge): lasts 648 s, not 720
plan /robots/0/segments/1/charger = "dock-9" => segment 1 (charge): unknown charger "dock-9"
plan /robots/1/segments/5/soc_end = 0.6 => (charge): SOC does not rise: 0.6 -> 0.6
seg 0 1..2 charge dock-1 4500 4788 0.62 0.7 1; charge dock-2 4788 5148 0.7 0.8 1
  => robot amr-01: 2 charges between g1 and g3
seg 1 1..2 charge dock-2 1000 1180 0.6 0.65 1; charge dock-2 1180 1360 0.65 0.7 1
  => robot amr-02: 2 charges between start and g2
seg 1 6..7 charge dock-1 9544 9724 0.7 0.8 2; idle 9724 10000 0.8
  => robot amr-02: 2 charges after its last drive
plan /chargers/1/sessions/0/end_s = 1400
  => charger dock-2: sessions [(Some("amr-02"), Some(1000.0), Some(1400.0))], charges
plan /chargers/1 - => chargers: dock-2 has charges but is not listed
req /chargers/1/available_from_s = 1200
  => charger dock-2: charge of "amr-02" at 1000 before its available_from_s 1200
"#;

/// Segments written "idle A B S", "drive G A B S0 S1 V" or "charge C A B S0 S1 RATE", `;` apart.
fn segments(spec: &str) -> Vec<Value> {
    let seg = |s: &str| {
        let w: Vec<&str> = s.split_whitespace().collect();
        let n = |i: usize| w[i].parse::<f64>().unwrap();
        match w[0] {
            "idle" => json!({"kind": "idle", "start_s": n(1), "end_s": n(2),
                             "soc_start": n(3), "soc_end": n(3)}),
            "drive" => json!({"kind": "drive", "group": w[1], "start_s": n(2), "end_s": n(3),
                              "soc_start": n(4), "soc_end": n(5), "speed_mps": n(6)}),
            _ => json!({"kind": "charge", "charger": w[1], "start_s": n(2), "end_s": n(3),
                        "soc_start": n(4), "soc_end": n(5), "c_rate": n(6)}),
        }
    };
    spec.split(';').map(seg).collect()
}

/// The plan of both robots' segments, with `groups`, each robot's `groups` and the charger
/// sessions read off them.
fn plan_of(segs: [Vec<Value>; 2]) -> Value {
    let (req, mut groups, mut robots): (Value, _, _) = (REQUEST.parse().unwrap(), vec![], vec![]);
    let mut sessions: BTreeMap<String, Vec<Value>> = BTreeMap::new();
    for (id, mine_segs) in ["amr-01", "amr-02"].into_iter().zip(segs) {
        let mut mine = vec![];
        for s in &mine_segs {
            let (a, b) = (&s["start_s"], &s["end_s"]);
            if let Some(g) = s["group"].as_str() {
                let group = list(&req, "task_groups").iter().find(|t| t["id"] == g);
                let delay = a.as_f64().unwrap() - group.unwrap()["release_s"].as_f64().unwrap();
                groups.push(json!({"id": g, "robot": id, "start_s": a, "delay_s": delay}));
                mine.push(g);
            } else if let Some(c) = s["charger"].as_str() {
                let session = json!({"robot": id, "start_s": a, "end_s": b});
                sessions.entry(c.to_owned()).or_default().push(session);
            }
        }
        robots.push(json!({"id": id, "groups": mine, "segments": mine_segs}));
    }
    let session = |(id, s)| json!({"id": id, "sessions": s});
    let chargers: Vec<Value> = sessions.into_iter().map(session).collect();
    json!({"groups": groups, "robots": robots, "chargers": chargers})
}

fn feasible() -> Value {
    plan_of([segments(AMR_01), segments(AMR_02)])
}

/// Applies `POINTER = JSON` (set, also a new key) or `POINTER -` (remove) to `doc`.
fn edit(doc: &mut Value, e: &str) {
    let (pointer, value) = e.split_once(' ').unwrap();
    let (parent, key) = pointer.rsplit_once('/').unwrap();
    match (doc.pointer_mut(parent).unwrap(), value.strip_prefix("= ")) {
        (Value::Array(a), None) => drop(a.remove(key.parse().unwrap())),
        (p, None) => drop(p.as_object_mut().unwrap().remove(key)),
        (p, Some(v)) => p[key] = v.parse().unwrap(),
    }
}

#[test]
fn the_hand_made_plan_is_feasible() {
    let (mut r, mut plan): (Value, _) = (REQUEST.parse().unwrap(), feasible());
    assert_eq!(check(&r, &plan), Ok(()));
    let mut res = plan.clone();
    res["comparisons"] = json!({"dispatcher": plan, "charger_unaware": plan, "threshold": plan});
    edit(&mut res, "/comparisons/charger_unaware/planned_robots = 1");
    assert_eq!(check_result(&r, &res), Ok(()));
    let late = "/comparisons/threshold/robots/0/segments/4/end_s = 9999";
    edit(&mut res, late);
    let want = "comparisons.threshold: robot amr-01: ends at 9999 < horizon_s 10000";
    assert_eq!(check_result(&r, &res), Err(vec![want.to_owned()]));
    edit(&mut res, "/comparisons/dispatcher -");
    let missing = "comparisons.dispatcher: missing".to_owned();
    assert_eq!(check_result(&r, &res), Err(vec![missing, want.to_owned()]));
    // final_soc null means initial_soc (0.8 for amr-01), which amr-01 meets exactly; and a
    // plan without `chargers` is not checked against them.
    edit(&mut r, "/robots/0/vehicle/final_soc = null");
    edit(&mut plan, "/chargers -");
    assert_eq!(check(&r, &plan), Ok(()));
}

#[test]
fn every_mutation_fails_with_its_message() {
    let table = MUTATIONS.replace("\n  =>", " =>");
    for line in table.lines().filter(|l| !l.is_empty()) {
        let (what, needle) = line.split_once(" => ").unwrap();
        let (mut r, mut plan): (Value, _) = (REQUEST.parse().unwrap(), feasible());
        match what.split_once(' ').unwrap() {
            ("req", e) => edit(&mut r, e),
            ("plan", e) => edit(&mut plan, e),
            (_, e) => {
                let w: Vec<&str> = e.splitn(3, ' ').collect();
                let int = |s: &str| s.parse::<usize>().unwrap();
                let (a, b) = w[1].split_once("..").unwrap();
                let mut segs = [segments(AMR_01), segments(AMR_02)];
                segs[int(w[0])].splice(int(a)..int(b), segments(w[2]));
                plan = plan_of(segs);
            }
        }
        let errs = check(&r, &plan).expect_err(line);
        let found = errs.iter().any(|e| e.contains(needle));
        assert!(found, "{what}: no {needle:?} in {errs:#?}");
    }
}
