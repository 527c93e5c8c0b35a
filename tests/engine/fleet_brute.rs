//! Fleet tests that can fail (issue 34): tiny fleets against a brute force over
//! assignments *and* serving orders that shares nothing with the engine's method, a
//! charger-unaware schedule worked out by hand, `balance_weight` moving work off the
//! most-worn robot, and the rainflow and balance terms re-costed by the independent
//! checker (`fleet_check.rs` for feasibility, `fleet_cost.rs` for the cost).
//!
//! Every request here sets `aim: horizon` and keeps the default degradation, which is
//! what the independent cost covers.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::{json, Value};

use crate::common::fleet::random_fleet;
use crate::fleet::solve_checked;
use crate::fleet_check::check;
use crate::fleet_cost::{recost, robot_terms};

/// The default vehicle (docs/model.md §1), restated: k_v = e / (C·V) in SOC per metre,
/// speeds and C-rates in [0.5, 2], SOC in [0.2, 1].
const KV: f64 = 0.1 / (100.0 * 48.0);
const SPEED: (f64, f64) = (0.5, 2.0);
const C_RATE: (f64, f64) = (0.5, 2.0);
const RESERVE: f64 = 0.2;
const MAX_SOC: f64 = 1.0;

fn close(a: f64, b: f64, rel: f64, abs: f64) -> bool {
    (a - b).abs() <= rel * a.abs().max(b.abs()) + abs
}

// ---------------------------------------------------------------------------------------
// (a) Tiny fleets against a brute force over assignments and serving orders.

/// A tiny fleet: two robots, a charger each (no cap, so neither binds), N groups of
/// 2–9 km released within the first 60 % of a 4-hour horizon, so that groups overlap
/// and the serving order matters.
fn tiny(seed: u64, n: usize) -> Value {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let robots: Vec<Value> = (0..2)
        .map(|k| {
            json!({"id": format!("amr-{k}"), "vehicle": {
                "initial_soc": rng.random_range(0.35..0.9),
                "capacity_fade_ah": rng.random_range(0.0..15.0)}})
        })
        .collect();
    let groups: Vec<Value> = (0..n)
        .map(|g| {
            json!({"id": format!("g{g}"),
                   "distance_m": (rng.random_range(2_000.0..9_000.0f64) / 10.0).round() * 10.0,
                   "release_s": (rng.random_range(0.0..8_640.0f64) / 60.0).floor() * 60.0})
        })
        .collect();
    json!({
        "horizon_s": 14_400.0,
        "robots": robots,
        "chargers": [{"id": "dock-0"}, {"id": "dock-1"}],
        "task_groups": groups,
        "objective": {"aim": "horizon", "calendar_aging": "whole_horizon",
                      "delay_weight_ah_per_h": 0.1},
    })
}

/// One way of planning a robot's serving order, the brute force's own simple rules:
/// drive every group at `speed`; before a group the robot cannot drive (or before every
/// group, with `always`), charge to max(`target`, S_min + ΔS_g) (the target 0 is "just
/// enough"), ending at the group's release where the time allows: at the slowest C-rate
/// that fits the time to the release (or at c^L, with `slowest`); after the last group,
/// charge to S_end the same way, ending at H.
#[derive(Debug, Clone, Copy)]
struct Rule {
    speed: f64,
    target: f64,
    always: bool,
    slowest: bool,
}

fn rules() -> Vec<Rule> {
    let mut out = Vec::new();
    for speed in [SPEED.1, 1.5] {
        for target in [0.0, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0] {
            for always in [false, true] {
                for slowest in [false, true] {
                    out.push(Rule {
                        speed,
                        target,
                        always,
                        slowest,
                    });
                }
            }
        }
    }
    out
}

/// A robot's time line under the brute force's clock: segments as JSON, and its groups'
/// assignments (`id`, `robot`, `start_s`, `delay_s`).
struct Line {
    segs: Vec<Value>,
    groups: Vec<Value>,
    t: f64,
    soc: f64,
}

impl Line {
    fn idle_to(&mut self, until: f64) {
        if until > self.t {
            self.segs
                .push(json!({"kind": "idle", "start_s": self.t, "end_s": until,
                                  "soc_start": self.soc, "soc_end": self.soc}));
            self.t = until;
        }
    }

    /// Charges to `to` at the slowest fitting C-rate (or c^L), ending at `by` where it
    /// can.
    fn charge(&mut self, to: f64, by: f64, slowest: bool, charger: &str) {
        let q = to - self.soc;
        if q <= 1e-12 {
            return;
        }
        let span = by - self.t;
        let c = if slowest {
            C_RATE.0
        } else if span > 0.0 {
            (3600.0 * q / span).clamp(C_RATE.0, C_RATE.1)
        } else {
            C_RATE.1
        };
        let d = 3600.0 * q / c;
        self.idle_to(by - d);
        self.segs.push(
            json!({"kind": "charge", "start_s": self.t, "end_s": self.t + d,
                              "soc_start": self.soc, "soc_end": to, "charger": charger,
                              "c_rate": c}),
        );
        self.t += d;
        self.soc = to;
    }
}

/// The robot's plan of `order` under `rule`, or `None` where a group needs more than
/// S_max allows.
fn plan_robot(req: &Value, k: usize, order: &[usize], rule: Rule) -> Option<Line> {
    let r = &req["robots"][k];
    let s0 = r["vehicle"]["initial_soc"].as_f64().unwrap();
    let robot = r["id"].as_str().unwrap();
    let charger = format!("dock-{k}");
    let mut line = Line {
        segs: Vec::new(),
        groups: Vec::new(),
        t: 0.0,
        soc: s0,
    };
    for &g in order {
        let group = &req["task_groups"][g];
        let (d, release) = (
            group["distance_m"].as_f64().unwrap(),
            group["release_s"].as_f64().unwrap(),
        );
        let need = RESERVE + KV * d;
        if need > MAX_SOC {
            return None;
        }
        if line.soc < need || (rule.always && line.soc < rule.target) {
            line.charge(
                rule.target.max(need).min(MAX_SOC),
                release,
                rule.slowest,
                &charger,
            );
        }
        line.idle_to(release);
        let dur = d / rule.speed;
        line.segs.push(
            json!({"kind": "drive", "start_s": line.t, "end_s": line.t + dur,
                              "soc_start": line.soc, "soc_end": line.soc - KV * d,
                              "group": group["id"], "speed_mps": rule.speed}),
        );
        line.groups
            .push(json!({"id": group["id"], "robot": robot, "start_s": line.t,
                                "delay_s": line.t - release}));
        line.t += dur;
        line.soc -= KV * d;
    }
    let horizon = req["horizon_s"].as_f64().unwrap();
    line.charge(s0, horizon, rule.slowest, &charger);
    line.idle_to(horizon);
    Some(line)
}

/// Every order of `items` (Heap's algorithm).
fn permutations(items: &[usize]) -> Vec<Vec<usize>> {
    let mut out = vec![items.to_vec()];
    let mut a = items.to_vec();
    let mut c = vec![0; a.len()];
    let mut i = 1;
    while i < a.len() {
        if c[i] < i {
            a.swap(if i % 2 == 0 { 0 } else { c[i] }, i);
            out.push(a.clone());
            c[i] += 1;
            i = 1;
        } else {
            c[i] = 0;
            i += 1;
        }
    }
    out
}

/// The brute force: for every assignment of the groups to the two robots, for every
/// serving order of each robot's groups (or only the order by release, without
/// `any_order`), every [`Rule`]; each robot's line costed by the
/// independent cost (`fleet_cost.rs`). With a charger each and μ = 0 the fleet's
/// objective is the sum of the robots', so each (robot, set) is searched once. Returns
/// the best total and its plan as JSON (checked feasible by `fleet_check.rs`).
fn brute_force(req: &Value, any_order: bool) -> (f64, Value) {
    let n = req["task_groups"].as_array().unwrap().len();
    let rules = rules();
    // best[k][mask]: the cheapest line of robot k serving the set `mask`.
    let mut best: Vec<Vec<(f64, Option<Line>)>> = Vec::new();
    for k in 0..2 {
        let vehicle = &req["robots"][k]["vehicle"];
        let mut per_set = Vec::with_capacity(1 << n);
        for mask in 0..1usize << n {
            let set: Vec<usize> = (0..n).filter(|g| mask >> g & 1 == 1).collect();
            let mut top: (f64, Option<Line>) = (f64::INFINITY, None);
            let orders = if any_order {
                permutations(&set)
            } else {
                let mut by_release = set.clone();
                let release = |g: usize| req["task_groups"][g]["release_s"].as_f64().unwrap();
                by_release.sort_by(|&a, &b| release(a).total_cmp(&release(b)).then(a.cmp(&b)));
                vec![by_release]
            };
            for order in orders {
                for &rule in &rules {
                    let Some(line) = plan_robot(req, k, &order, rule) else {
                        continue;
                    };
                    let t = robot_terms(req, vehicle, &line.segs, &line.groups);
                    let total = t.charge + t.calendar + t.delay;
                    if total < top.0 {
                        top = (total, Some(line));
                    }
                }
            }
            per_set.push(top);
        }
        best.push(per_set);
    }
    let full = (1usize << n) - 1;
    let mask = (0..=full)
        .min_by(|&a, &b| {
            let ta = best[0][a].0 + best[1][full ^ a].0;
            let tb = best[0][b].0 + best[1][full ^ b].0;
            ta.total_cmp(&tb)
        })
        .unwrap();
    let lines = [&best[0][mask], &best[1][full ^ mask]];
    let total = lines[0].0 + lines[1].0;
    let mut robots = Vec::new();
    let mut groups = Vec::new();
    for (k, (_, line)) in lines.iter().enumerate() {
        let line = line.as_ref().expect("a plan of every set");
        let ids: Vec<Value> = line.groups.iter().map(|g| g["id"].clone()).collect();
        robots.push(json!({"id": req["robots"][k]["id"], "segments": line.segs, "groups": ids}));
        groups.extend(line.groups.iter().cloned());
    }
    (total, json!({"robots": robots, "groups": groups}))
}

#[test]
fn tiny_fleets_are_within_1_percent_of_a_brute_force_over_assignments_and_orders() {
    let mut worst: f64 = 0.0;
    let mut report = Vec::new();
    let mut order_matters = 0;
    for seed in 0..8u64 {
        let n = 3 + (seed % 4) as usize;
        let req = tiny(3400 + seed, n);
        let (bf, bf_plan) = brute_force(&req, true);
        // Serving in release order only: the plan a search that never reorders could reach.
        let (by_release, _) = brute_force(&req, false);
        order_matters += usize::from(by_release > 1.01 * bf);
        if let Err(e) = check(&req, &bf_plan) {
            panic!("seed {seed}: the brute force's plan is infeasible: {e:#?}");
        }
        // The brute force's total is its plan's independent cost.
        let again = recost(&req, &bf_plan).total;
        assert!(
            close(again, bf, 1e-12, 1e-15),
            "seed {seed}: {again} vs {bf}"
        );
        let (_, out) = solve_checked(&req);
        let engine = out["objective"]["total_ah"].as_f64().unwrap();
        let ratio = engine / bf;
        worst = worst.max(ratio);
        report.push(format!(
            "seed {seed} N={n}: engine {engine:.6e}, brute force {bf:.6e} (release order \
             only {by_release:.6e}), ratio {ratio:.4}"
        ));
        assert!(
            engine <= 1.01 * bf,
            "seed {seed}: engine {engine} above 1.01 × brute force {bf}\n{}",
            report.join("\n")
        );
    }
    println!("{}\nworst ratio {worst:.4}", report.join("\n"));
    // The instances are ones where the order decides: on some, serving by release only
    // is more than 1 % above the brute force, so an engine that never reorders fails.
    let all = report.join("\n");
    assert!(
        order_matters >= 2,
        "order matters on {order_matters} of 8 seeds\n{all}"
    );
}

// ---------------------------------------------------------------------------------------
// (b) A charger-unaware schedule worked out by hand.

/// Two robots, one charger, each with one group it must charge for. Speeds and C-rates
/// are fixed (min = max), S_0 = 0.3 and S_end = S_min = 0.2, so each robot's own plan
/// (a charger of its own) is forced: a group of 9 600 m uses k_v·d = 2.0833e-5 · 9 600
/// = 0.2 SOC, so the robot charges 0.3 → 0.4 (not more: every extra SOC costs cycling and
/// calendar fade and nothing needs it), at 1 C for 3 600 · 0.1 / 1 = 360 s, just in
/// time: amr-a (release 1 000 s) charges [640, 1 000], drives at 2 m/s for 4 800 s,
/// [1 000, 5 800]; amr-b (release 1 100 s) charges [740, 1 100] and drives
/// [1 100, 5 900]. Both end at 0.2 and idle to H = 7 200 s.
///
/// On the one real charger (docs/fleet.md §4.2), charges in the order of their planned
/// start: amr-a's at 640 (the charger is free) until 1 000; amr-b's at max(740, the
/// robot ready at 0, the charger's last end 1 000) = 1 000, until 1 360; amr-b's drive
/// at max(its planned 1 100, 1 360) = 1 360, until 6 160: 260 s late. Delay term:
/// λ · 260 / 3600 = 0.1 · 260 / 3600 = 7.2222e-3 Ah; no overrun (6 160 < 7 200).
#[test]
fn a_charger_unaware_schedule_worked_by_hand() {
    let vehicle = json!({"initial_soc": 0.3, "final_soc": 0.2,
                         "speed_mps": {"min": 2.0, "max": 2.0},
                         "c_rate": {"min": 1.0, "max": 1.0}});
    let req = json!({
        "horizon_s": 7_200.0,
        "robots": [{"id": "amr-a", "vehicle": vehicle}, {"id": "amr-b", "vehicle": vehicle}],
        "chargers": [{"id": "dock"}],
        "task_groups": [
            {"id": "ga", "distance_m": 9_600.0, "release_s": 1_000.0, "robots": ["amr-a"]},
            {"id": "gb", "distance_m": 9_600.0, "release_s": 1_100.0, "robots": ["amr-b"]}
        ],
        "objective": {"aim": "horizon", "delay_weight_ah_per_h": 0.1},
    });
    let (_, out) = solve_checked(&req);
    let unaware = &out["comparisons"]["charger_unaware"];
    // (robot, kind, start, end, soc_start, soc_end) of the hand calculation.
    let want_planned = [
        ("amr-a", "charge", 640.0, 1_000.0, 0.3, 0.4),
        ("amr-a", "drive", 1_000.0, 5_800.0, 0.4, 0.2),
        ("amr-b", "charge", 740.0, 1_100.0, 0.3, 0.4),
        ("amr-b", "drive", 1_100.0, 5_900.0, 0.4, 0.2),
    ];
    let want_real = [
        ("amr-a", "charge", 640.0, 1_000.0, 0.3, 0.4),
        ("amr-a", "drive", 1_000.0, 5_800.0, 0.4, 0.2),
        ("amr-b", "charge", 1_000.0, 1_360.0, 0.3, 0.4),
        ("amr-b", "drive", 1_360.0, 6_160.0, 0.4, 0.2),
    ];
    let busy = |robots: &Value| -> Vec<(String, String, f64, f64, f64, f64)> {
        let mut v = Vec::new();
        for r in robots.as_array().unwrap() {
            for s in r["segments"].as_array().unwrap() {
                if s["kind"] != "idle" {
                    let f = |k: &str| s[k].as_f64().unwrap();
                    v.push((
                        r["id"].as_str().unwrap().to_owned(),
                        s["kind"].as_str().unwrap().to_owned(),
                        f("start_s"),
                        f("end_s"),
                        f("soc_start"),
                        f("soc_end"),
                    ));
                }
            }
        }
        v
    };
    for (what, got, want) in [
        ("planned", busy(&unaware["planned_robots"]), &want_planned),
        ("real", busy(&unaware["robots"]), &want_real),
    ] {
        assert_eq!(got.len(), want.len(), "{what}: {got:?}");
        for (g, w) in got.iter().zip(want.iter()) {
            let same = g.0 == w.0
                && g.1 == w.1
                && close(g.2, w.2, 1e-9, 1e-6)
                && close(g.3, w.3, 1e-9, 1e-6)
                && close(g.4, w.4, 0.0, 1e-9)
                && close(g.5, w.5, 0.0, 1e-9);
            assert!(same, "{what}: {g:?}, by hand {w:?}");
        }
    }
    let delay_b = unaware["groups"]
        .as_array()
        .unwrap()
        .iter()
        .find(|g| g["id"] == "gb")
        .unwrap()["delay_s"]
        .as_f64()
        .unwrap();
    assert!(close(delay_b, 260.0, 1e-9, 1e-6), "delay {delay_b}");
    let delay_ah = unaware["objective"]["delay_ah"].as_f64().unwrap();
    assert!(
        close(delay_ah, 0.1 * 260.0 / 3600.0, 1e-9, 1e-12),
        "{delay_ah}"
    );
}

// ---------------------------------------------------------------------------------------
// (c) balance_weight moves work off the most-worn robot.

/// Two robots: amr-worn has faded 18 Ah of 100 (Q_0/C = 0.18) and works in the cold
/// (10 °C), amr-new has faded 2 Ah at 25 °C. Six groups of 4 km (0.0833 SOC each) an
/// hour apart, so either robot could serve any of them on time. With μ = 0 the worn
/// robot is the cheaper one to drive: its cycling fade carries the Arrhenius factor
/// exp(−(78 060 / 8.314)·(1/283.15 − 1/298.15)) = 0.19 of the other's, and its calendar
/// rates (1.18^−30 = 0.0070 of a fresh cell's, against 1.02^−30 = 0.55) leave it little
/// to gain from idling lower. With μ = 20 the fleet's worst relative fade is the worn
/// robot's (0.18 against 0.02), so every Ah it fades costs another μ·C̄/C_worn = 20 Ah:
/// its fade must fall, and with it the groups it serves.
#[test]
fn balance_weight_moves_work_off_the_most_worn_robot() {
    let request = |mu: f64| {
        let groups: Vec<Value> = (0..6)
            .map(|g| {
                json!({"id": format!("g{g}"), "distance_m": 4_000.0,
                            "release_s": 3_600.0 * g as f64})
            })
            .collect();
        json!({
            "horizon_s": 25_200.0,
            "robots": [
                {"id": "amr-worn", "vehicle": {"initial_soc": 0.7, "capacity_fade_ah": 18.0,
                                                "temperature_c": 10.0}},
                {"id": "amr-new", "vehicle": {"initial_soc": 0.7, "capacity_fade_ah": 2.0}}
            ],
            "chargers": [{"id": "dock-0"}, {"id": "dock-1"}],
            "task_groups": groups,
            "objective": {"aim": "horizon", "balance_weight": mu},
        })
    };
    let outcome = |mu: f64| {
        let req = request(mu);
        let (_, out) = solve_checked(&req);
        let terms = recost(&req, &out);
        let worn = &out["robots"][0];
        assert_eq!(worn["id"], "amr-worn");
        let served = worn["groups"].as_array().unwrap().len();
        let fade = terms.robots[0].charge + terms.robots[0].calendar;
        (served, fade)
    };
    let (served0, fade0) = outcome(0.0);
    let (served20, fade20) = outcome(20.0);
    println!(
        "μ = 0: worn serves {served0}, fades {fade0:.4e} Ah; μ = 20: {served20}, {fade20:.4e} Ah"
    );
    assert!(
        served20 < served0,
        "μ = 20 leaves the worn robot {served20} groups, μ = 0 {served0}"
    );
    assert!(
        fade20 < fade0,
        "worn robot's fade {fade20} at μ = 20, {fade0} at μ = 0"
    );
}

// ---------------------------------------------------------------------------------------
// (d) The rainflow and balance terms re-costed by the independent checker.

/// The seeded random fleets under `aim: horizon`: every schedule's charge (rainflow ×
/// F̄), calendar, delay and balance terms, and its total, re-costed from its segments by
/// `fleet_cost.rs`, match the engine's report. Half the fleets have μ = 1, and the test
/// requires some balance term to be non-zero, so that it is checked.
#[test]
fn the_rainflow_and_balance_terms_recost_independently() {
    let mut balanced = 0;
    for seed in 0..12u64 {
        let mut req = random_fleet(seed);
        req["objective"]["aim"] = json!("horizon");
        req["solver"]["time_limit_s"] = json!(5);
        let (_, out) = solve_checked(&req);
        for (name, plan) in [
            ("plan", &out),
            ("dispatcher", &out["comparisons"]["dispatcher"]),
            ("charger_unaware", &out["comparisons"]["charger_unaware"]),
            ("threshold", &out["comparisons"]["threshold"]),
        ] {
            let t = recost(&req, plan);
            let o = &plan["objective"];
            for (term, mine) in [
                ("charge_ah", t.charge),
                ("calendar_ah", t.calendar),
                ("delay_ah", t.delay),
                ("balance_ah", t.balance),
                ("total_ah", t.total),
            ] {
                let theirs = o[term].as_f64().unwrap();
                assert!(
                    close(mine, theirs, 1e-9, 1e-13),
                    "seed {seed} {name}: {term} {theirs} reported, {mine} re-costed"
                );
            }
            balanced += usize::from(t.balance > 0.0);
        }
    }
    assert!(balanced > 0, "no schedule had a balance term to check");
}
