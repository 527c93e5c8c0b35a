//! Validation of a fleet request (docs/fleet.md §5): every violation at once, each
//! with its field path, and the normalised request with every default filled in.

use std::collections::HashSet;

use super::request::FleetRequest;
use crate::model::validate::{final_soc_of, reach_m, Checker, MAX_TIME_LIMIT_S};
use crate::model::FieldError;

/// Most robots in one fleet request (docs/fleet.md §5).
pub const MAX_ROBOTS: usize = 1_000;
/// Most chargers in one fleet request.
pub const MAX_CHARGERS: usize = 1_000;
/// Most task groups in one fleet request.
pub const MAX_FLEET_GROUPS: usize = 10_000;
/// Longest horizon, in s: 10 000 000 s, about 116 days (a fleet plan is for a shift
/// or a few days; longer ones only reach numbers too large to hold).
pub const MAX_HORIZON_S: f64 = 1e7;
/// Most task groups × robots: the engine keeps a few numbers per (group, robot) pair
/// and its searches scan them; 100 000 pairs (N = 2 000 on K = 50, say) bound a
/// worker's memory to a few MB for them (docs/fleet.md, "Limits").
pub const MAX_GROUP_ROBOT_PAIRS: u64 = 100_000;

fn id_ok(id: &str) -> bool {
    !id.is_empty() && id.chars().count() <= 64
}

/// Unique ids of one list: an error on each empty, too long or repeated one.
fn unique_ids<'a>(c: &mut Checker, list: &str, ids: impl Iterator<Item = (usize, &'a str)>) {
    let mut seen = HashSet::new();
    for (i, id) in ids {
        if !id_ok(id) {
            c.errors.push(FieldError::new(
                format!("{list}[{i}].id"),
                "must be 1 to 64 characters",
            ));
        } else if !seen.insert(id) {
            c.errors.push(FieldError::new(
                format!("{list}[{i}].id"),
                format!("id {id:?} is used by an earlier entry; ids must be unique"),
            ));
        }
    }
}

impl FleetRequest {
    /// Validates the request (docs/fleet.md §5) and returns it with every default
    /// filled in: group ids `g1`, `g2`, … and each robot's `final_soc` =
    /// `initial_soc`. On failure, every violation is returned at once.
    pub fn normalized(mut self) -> Result<FleetRequest, Vec<FieldError>> {
        for (i, g) in self.task_groups.iter_mut().enumerate() {
            if g.id.is_none() {
                g.id = Some(format!("g{}", i + 1));
            }
        }
        let mut c = Checker { errors: Vec::new() };
        self.check_settings(&mut c);
        self.check_robots(&mut c);
        self.check_chargers(&mut c);
        self.check_groups(&mut c);
        if !c.errors.is_empty() {
            return Err(c.errors);
        }
        for r in &mut self.robots {
            r.vehicle.final_soc = Some(final_soc_of(&r.vehicle));
        }
        Ok(self)
    }

    fn check_settings(&self, c: &mut Checker) {
        if let Some(label) = &self.label {
            if label.chars().count() > crate::model::validate::MAX_LABEL_CHARS {
                c.errors
                    .push(FieldError::new("label", "must be at most 200 characters"));
            }
        }
        c.positive("horizon_s", self.horizon_s);
        if self.horizon_s > MAX_HORIZON_S {
            c.errors.push(FieldError::new(
                "horizon_s",
                format!("must be at most {MAX_HORIZON_S} s, got {}", self.horizon_s),
            ));
        }
        let o = &self.objective;
        c.non_negative("objective.delay_weight_ah_per_h", o.delay_weight_ah_per_h);
        c.non_negative("objective.balance_weight", o.balance_weight);
        c.within("baseline.target_soc", self.baseline.target_soc, 0.0, 1.0);
        if let Some(r) = self.baseline.recharge_soc {
            c.within("baseline.recharge_soc", r, 0.0, 1.0);
        }
        let tl = self.solver.time_limit_s;
        if c.finite("solver.time_limit_s", tl) && !(tl > 0.0 && tl <= MAX_TIME_LIMIT_S) {
            c.errors.push(FieldError::new(
                "solver.time_limit_s",
                format!("must be in (0, {MAX_TIME_LIMIT_S}], got {tl}"),
            ));
        }
        let gap = self.solver.mip_rel_gap;
        if c.finite("solver.mip_rel_gap", gap) && !(0.0..1.0).contains(&gap) {
            c.errors.push(FieldError::new(
                "solver.mip_rel_gap",
                format!("must be in [0, 1), got {gap}"),
            ));
        }
        c.degradation_of(&self.degradation);
    }

    fn in_horizon(&self, c: &mut Checker, field: &str, t: f64) {
        if c.finite(field, t) && self.horizon_s.is_finite() && !(t >= 0.0 && t < self.horizon_s) {
            c.errors.push(FieldError::new(
                field,
                format!(
                    "must be in [0, horizon_s) = [0, {}), got {t}",
                    self.horizon_s
                ),
            ));
        }
    }

    fn check_robots(&self, c: &mut Checker) {
        let k = self.robots.len();
        if k == 0 || k > MAX_ROBOTS {
            c.errors.push(FieldError::new(
                "robots",
                format!("must hold 1 to {MAX_ROBOTS} robots, got {k}"),
            ));
        }
        unique_ids(
            c,
            "robots",
            self.robots.iter().map(|r| r.id.as_str()).enumerate(),
        );
        for (i, r) in self.robots.iter().enumerate() {
            if r.live && r.live_source.is_none() {
                c.errors.push(FieldError::new(
                    format!("robots[{i}].live"),
                    "a live robot is read when the service accepts the request \
                     (POST /fleet-plans); here give its `vehicle` instead",
                ));
            }
            let at = format!("robots[{i}].vehicle");
            let before = c.errors.len();
            c.vehicle_at(&at, &r.vehicle);
            if let Some(d) = &r.degradation {
                c.degradation_at(&format!("robots[{i}].degradation"), d);
            }
            let eol = self.degradation_of(i).end_of_life_fade;
            c.life_left(&at, &r.vehicle, eol);
            self.in_horizon(
                c,
                &format!("robots[{i}].available_from_s"),
                r.available_from_s,
            );
            if c.errors.len() > before {
                continue;
            }
            let v = &r.vehicle;
            c.soc_in_band(&at, "initial_soc", v.initial_soc, v);
            c.soc_in_band(&at, "final_soc", final_soc_of(v), v);
            let usable = self.chargers.iter().any(|ch| ch.rate_for(v).is_some());
            if !self.chargers.is_empty() && !usable {
                c.errors.push(FieldError::new(
                    format!("{at}.c_rate.min"),
                    format!(
                        "robot {:?} charges at {} C at least, above every charger's max_c_rate: it can use no charger",
                        r.id, v.c_rate.min
                    ),
                ));
            }
        }
    }

    fn check_chargers(&self, c: &mut Checker) {
        let n = self.chargers.len();
        if n == 0 || n > MAX_CHARGERS {
            c.errors.push(FieldError::new(
                "chargers",
                format!("must hold 1 to {MAX_CHARGERS} chargers, got {n}"),
            ));
        }
        unique_ids(
            c,
            "chargers",
            self.chargers.iter().map(|ch| ch.id.as_str()).enumerate(),
        );
        for (i, ch) in self.chargers.iter().enumerate() {
            if let Some(m) = ch.max_c_rate {
                c.positive(&format!("chargers[{i}].max_c_rate"), m);
            }
            self.in_horizon(
                c,
                &format!("chargers[{i}].available_from_s"),
                ch.available_from_s,
            );
        }
    }

    fn check_groups(&self, c: &mut Checker) {
        let n = self.task_groups.len();
        if n == 0 || n > MAX_FLEET_GROUPS {
            c.errors.push(FieldError::new(
                "task_groups",
                format!("must hold 1 to {MAX_FLEET_GROUPS} task groups, got {n}"),
            ));
        }
        let pairs = n as u64 * self.robots.len() as u64;
        if pairs > MAX_GROUP_ROBOT_PAIRS {
            c.errors.push(FieldError::new(
                "task_groups",
                format!(
                    "task groups × robots = {n} × {} = {pairs} is over the limit of {MAX_GROUP_ROBOT_PAIRS}; split the batch",
                    self.robots.len()
                ),
            ));
        }
        unique_ids(
            c,
            "task_groups",
            self.task_groups
                .iter()
                .map(|g| g.id.as_deref().unwrap_or_default())
                .enumerate(),
        );
        let robots_ok = c.errors.is_empty();
        let ids: HashSet<&str> = self.robots.iter().map(|r| r.id.as_str()).collect();
        for (i, g) in self.task_groups.iter().enumerate() {
            c.positive(&format!("task_groups[{i}].distance_m"), g.distance_m);
            self.in_horizon(c, &format!("task_groups[{i}].release_s"), g.release_s);
            match &g.robots {
                Some(list) if list.is_empty() => c.errors.push(FieldError::new(
                    format!("task_groups[{i}].robots"),
                    "must name at least one robot (leave it out to allow every robot)",
                )),
                Some(list) => {
                    for (j, id) in list.iter().enumerate() {
                        if !ids.contains(id.as_str()) {
                            c.errors.push(FieldError::new(
                                format!("task_groups[{i}].robots[{j}]"),
                                format!("no robot has the id {id:?}"),
                            ));
                        }
                    }
                }
                None => {}
            }
            if robots_ok && g.distance_m.is_finite() && g.distance_m > 0.0 {
                self.check_drivable(c, i);
            }
        }
    }

    /// A group some robot may serve ([`super::FleetRobot::may_serve`], the engine's own
    /// rule), or an error naming the group and the best listed robot's reach. A group
    /// that lists no known robot has its error already.
    fn check_drivable(&self, c: &mut Checker, i: usize) {
        let g = &self.task_groups[i];
        let listed = || self.robots.iter().filter(|r| g.lists(&r.id));
        if listed().any(|r| r.may_serve(g)) {
            return;
        }
        let best = listed()
            .map(|r| (r, reach_m(&r.vehicle)))
            .max_by(|a, b| a.1.total_cmp(&b.1));
        if let Some((r, reach)) = best {
            c.errors.push(FieldError::new(
                format!("task_groups[{i}].distance_m"),
                format!(
                    "group {} ({} m) is longer than any allowed robot can drive on one charge: the best, {:?}, drives at most {reach} m between max_soc and reserve_soc",
                    g.id.as_deref().unwrap_or_default(),
                    g.distance_m,
                    r.id
                ),
            ));
        }
    }
}
