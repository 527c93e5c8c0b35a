//! The fleet plan page (`/ui/fleet-plans/{id}`) and the fleet plans of the list page:
//! what they show of a fleet plan, worked out from it once.

use askama::Template;

use super::format::{code_and_detail, time, words, Status};
use crate::http::fleet_plans::FleetPlan;
use crate::model::fleet::{FleetSavings, FleetSchedule};
use crate::store::PlanSummary;

/// Seconds between refreshes of a fleet plan that is not final.
const REFRESH_S: u32 = 2;

/// One row of the comparison table: the plan or a comparison, with its figures.
#[derive(Debug, Clone)]
pub struct ComparisonRow {
    /// `plan`, `dispatcher`, …
    pub name: &'static str,
    /// What it is.
    pub what: &'static str,
    /// Objective, Ah.
    pub objective: String,
    /// Estimated fade, Ah.
    pub fade: String,
    /// Total delay, s.
    pub delay: String,
    /// Shortest projected life, days.
    pub life: String,
    /// The plan's objective saving against it, %.
    pub saving: String,
}

impl ComparisonRow {
    fn new(
        name: &'static str,
        what: &'static str,
        s: &FleetSchedule,
        saving: Option<&FleetSavings>,
    ) -> Self {
        ComparisonRow {
            name,
            what,
            objective: format!("{:.4}", s.objective.total_ah),
            fade: format!("{:.4}", s.estimate.total_fade_ah),
            delay: format!("{:.0}", s.estimate.total_delay_s),
            life: format!("{:.0}", s.estimate.shortest_life_days),
            saving: saving.map_or_else(|| "—".into(), |v| format!("{:.1} %", v.objective_pct)),
        }
    }
}

/// One row of the robots table.
#[derive(Debug, Clone)]
pub struct RobotRow {
    /// The robot's id.
    pub id: String,
    /// Its groups in order.
    pub groups: String,
    /// Its charges.
    pub charges: usize,
    /// Its objective, Ah.
    pub objective: String,
    /// Its estimated fade, Ah.
    pub fade: String,
    /// Its projected life, days.
    pub life: String,
}

/// What the page shows of a succeeded fleet plan.
#[derive(Debug, Clone)]
pub struct FleetResultView {
    /// The Gantt chart, SVG markup (every text in it escaped).
    pub chart: String,
    /// The plan and the three comparisons.
    pub comparisons: Vec<ComparisonRow>,
    /// Each robot.
    pub robots: Vec<RobotRow>,
    /// The status, how the search stopped, the bound and gap, the method and its time.
    pub solver: String,
}

/// `GET /ui/fleet-plans/{id}`.
#[derive(Template)]
#[template(path = "ui/fleet.html")]
pub struct FleetPage {
    /// The fleet plan's id.
    pub id: String,
    /// Its label, or `Fleet plan {id}`.
    pub title: String,
    /// Its status.
    pub status: Status,
    /// Robots, chargers and groups.
    pub size: String,
    /// When it was accepted.
    pub created: String,
    /// When it ended.
    pub finished: String,
    /// Seconds between refreshes while it is not final.
    pub refresh_s: Option<u32>,
    /// Why there is no plan: (code, detail).
    pub error: Option<(String, String)>,
    /// The result, once succeeded.
    pub result: Option<FleetResultView>,
}

impl FleetPage {
    /// The page of `plan`.
    pub fn new(plan: &FleetPlan) -> FleetPage {
        let title = plan
            .label
            .clone()
            .unwrap_or_else(|| format!("Fleet plan {}", plan.id));
        let req = &plan.request;
        let result = plan.result.as_ref().map(|r| {
            let c = &r.comparisons;
            FleetResultView {
                chart: crate::chart::gantt::gantt(req, r, &title),
                comparisons: vec![
                    ComparisonRow::new("plan", "this fleet plan", &r.plan, None),
                    ComparisonRow::new(
                        "dispatcher",
                        "nearest available robot, charge back to the target after every drive",
                        &c.dispatcher,
                        Some(&r.savings.dispatcher),
                    ),
                    ComparisonRow::new(
                        "charger_unaware",
                        "this service's plan made with a charger per robot, run on the real chargers",
                        &c.charger_unaware.schedule,
                        Some(&r.savings.charger_unaware),
                    ),
                    ComparisonRow::new(
                        "threshold",
                        "charge only below the reserve, to the recharge SOC",
                        &c.threshold,
                        Some(&r.savings.threshold),
                    ),
                ],
                robots: r
                    .plan
                    .robots
                    .iter()
                    .map(|robot| RobotRow {
                        id: robot.id.clone(),
                        groups: robot.groups.join(", "),
                        charges: robot
                            .segments
                            .iter()
                            .filter(|s| s.charger.is_some())
                            .count(),
                        objective: format!("{:.4}", robot.objective.total_ah),
                        fade: format!("{:.4}", robot.estimate.total_fade_ah),
                        life: format!("{:.0}", robot.estimate.projected_life_days),
                    })
                    .collect(),
                solver: format!(
                    "{} ({}), {}; {}, {} one-robot solves, {:.0} ms",
                    words(r.solver.status),
                    words(r.solver.stopped_by),
                    match (r.solver.best_bound_ah, r.solver.gap) {
                        (Some(b), Some(g)) =>
                            format!("lower bound {b:.4} Ah, gap {:.1} %", 100.0 * g),
                        _ => "no lower bound".to_string(),
                    },
                    r.solver.method,
                    r.solver.robot_solves,
                    r.solver.total_ms
                ),
            }
        });
        FleetPage {
            id: plan.id.clone(),
            title,
            status: Status::of(plan.status),
            size: format!(
                "{} robots, {} chargers, {} task groups",
                req.robots.len(),
                req.chargers.len(),
                req.task_groups.len()
            ),
            created: time(Some(plan.created_at)),
            finished: time(plan.finished_at),
            refresh_s: (!plan.status.is_final()).then_some(REFRESH_S),
            error: plan.error.as_ref().map(code_and_detail),
            result,
        }
    }
}

/// One fleet plan of the list page.
#[derive(Debug, Clone)]
pub struct FleetListRow {
    /// Its status.
    pub status: Status,
    /// Its label, or its id.
    pub title: String,
    /// Whether the title is the id.
    pub untitled: bool,
    /// Its page.
    pub href: String,
    /// When it was accepted.
    pub created: String,
}

impl FleetListRow {
    /// The row of a fleet plan's summary.
    pub fn new(s: &PlanSummary) -> Self {
        FleetListRow {
            status: Status::of(s.status),
            title: s.label.clone().unwrap_or_else(|| s.id.clone()),
            untitled: s.label.is_none(),
            href: format!("/ui/fleet-plans/{}", s.id),
            created: time(Some(s.created_at)),
        }
    }
}
