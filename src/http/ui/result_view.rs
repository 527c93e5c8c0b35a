//! What a succeeded plan's page shows of its result ([`ResultView`]): the verdict,
//! the headline figures, plan against baseline, the chart, the schedules and the
//! solver's facts, each made by a function of its own.

use super::format::{grouped, rel_error, sig, signed, words};
use crate::http::plans::Plan;
use crate::model::degradation::MAX_LIFE_DAYS;
use crate::model::{Aim, CellModel, ModelLife, PlanResult, ScheduleEntry};

/// A figure of the summary: a name, a value, and a line under it.
#[derive(Debug, Clone)]
pub struct Stat {
    /// The element id, for tests and for links.
    pub id: &'static str,
    /// What it is.
    pub name: &'static str,
    /// The value with its unit.
    pub value: String,
    /// A short comparison or explanation.
    pub note: String,
    /// CSS class: `good` for a saving, `bad` for a loss, empty otherwise ([`tone`]).
    pub tone: &'static str,
}

/// The CSS class of a saving `x` (positive saves): `good`, `bad` for a loss (a loss is
/// never drawn as a saving), empty for none.
pub(super) fn tone(x: f64) -> &'static str {
    if x > 0.0 {
        "good"
    } else if x < 0.0 {
        "bad"
    } else {
        ""
    }
}

/// A row of the plan-against-baseline table.
#[derive(Debug, Clone)]
pub struct CompareRow {
    /// What the row measures, with its unit.
    pub name: String,
    /// True for a sub-row (a term of the row above).
    pub part: bool,
    /// The plan's figure.
    pub plan: String,
    /// The baseline's figure.
    pub baseline: String,
    /// The saving, when the row has one.
    pub saving: String,
    /// The saving's CSS class ([`tone`]).
    pub tone: &'static str,
}

/// A name and a value of the solver statistics, the approximation errors or the
/// delivery.
#[derive(Debug, Clone)]
pub struct Fact {
    /// What it is, with its unit.
    pub name: &'static str,
    /// Its value.
    pub value: String,
}

/// A [`Fact`].
pub(super) fn fact(name: &'static str, value: String) -> Fact {
    Fact { name, value }
}

/// The headers of the schedule table: every column of `schedule`, with its unit.
pub const SCHEDULE_HEADERS: [&str; 13] = [
    "group",
    "release (s)",
    "start (s)",
    "delay (s)",
    "drive (s)",
    "charge (s)",
    "charge start (s)",
    "idle (s)",
    "speed (m/s)",
    "C-rate (1/h)",
    "SOC at start",
    "SOC after tasks",
    "SOC after charge",
];

/// The cells of one schedule row, in the order of [`SCHEDULE_HEADERS`].
fn schedule_row(e: &ScheduleEntry) -> Vec<String> {
    vec![
        e.id.clone(),
        grouped(e.release_s),
        grouped(e.start_s),
        grouped(e.delay_s),
        grouped(e.drive_s),
        grouped(e.charge_s),
        e.charge_start_s.map_or_else(|| "—".into(), grouped),
        grouped(e.idle_s),
        format!("{:.3}", e.speed_mps),
        e.c_rate.map_or_else(|| "—".into(), |c| format!("{c:.2}")),
        format!("{:.3}", e.soc_start),
        format!("{:.3}", e.soc_after_tasks),
        format!("{:.3}", e.soc_after_charge),
    ]
}

/// A projected life in the table of lives by model: the figure, and where the duty
/// behind it leaves the range the model was tested in.
#[derive(Debug, Clone)]
pub struct LifeFigure {
    /// `plan` or `baseline`, the CSS class of its cell.
    pub side: &'static str,
    /// Years of 365.25 days, one decimal (`16.4`; `≥ 30.0` at the cap).
    pub years: String,
    /// Whole days (`5 990`).
    pub days: String,
    /// The phrases of `*_outside_tested_range`; empty inside the range.
    pub outside: Vec<String>,
}

impl LifeFigure {
    fn of(side: &'static str, days: f64, outside: &[String]) -> LifeFigure {
        let cap = if days >= MAX_LIFE_DAYS { "≥ " } else { "" };
        LifeFigure {
            side,
            years: format!("{cap}{:.1}", days / 365.25),
            days: grouped(days),
            outside: outside.to_vec(),
        }
    }
}

/// A row of the table of lives by degradation model (`life_by_model`).
#[derive(Debug, Clone)]
pub struct LifeRow {
    /// The model's name in `degradation.model`.
    pub model: &'static str,
    /// True for the model the request chose (the one that judged the plan).
    pub chosen: bool,
    /// The plan's projected life.
    pub plan: LifeFigure,
    /// The baseline's projected life.
    pub baseline: LifeFigure,
    /// Plan against baseline, in % (`+36.6 %`).
    pub difference_pct: String,
    /// Plan against baseline, in days (`+2 189 d`).
    pub difference_days: String,
    /// CSS class: `good` for a longer life, empty otherwise.
    pub tone: &'static str,
    /// The model's note, if any.
    pub note: Option<String>,
}

impl LifeRow {
    fn of(life: &ModelLife, chosen: CellModel) -> LifeRow {
        LifeRow {
            model: life.model.name(),
            chosen: life.model == chosen,
            plan: LifeFigure::of("plan", life.plan_life_days, &life.plan_outside_tested_range),
            baseline: LifeFigure::of(
                "baseline",
                life.baseline_life_days,
                &life.baseline_outside_tested_range,
            ),
            difference_pct: format!("{} %", signed(life.life_pct, sig(life.life_pct, 3))),
            difference_days: format!("{} d", signed(life.life_days, grouped(life.life_days))),
            tone: tone(life.life_days),
            note: life.note.clone(),
        }
    }

    /// The plan's and the baseline's life, in the order of the table's columns.
    pub fn figures(&self) -> [&LifeFigure; 2] {
        [&self.plan, &self.baseline]
    }
}

/// What a succeeded plan shows.
#[derive(Debug, Clone)]
pub struct ResultView {
    /// The verdict in one sentence.
    pub verdict: String,
    /// The verdict's CSS class: `loss` when the plan shortens the projected life.
    pub verdict_tone: &'static str,
    /// The headline figures.
    pub stats: Vec<Stat>,
    /// Plan against baseline.
    pub compare: Vec<CompareRow>,
    /// Plan and baseline life under each built-in model; empty for plans stored
    /// before the models existed.
    pub life_by_model: Vec<LifeRow>,
    /// The SOC chart (SVG markup drawn by `crate::svg`, every text in it escaped).
    pub chart: String,
    /// The plan's schedule.
    pub schedule: Vec<Vec<String>>,
    /// The baseline's schedule.
    pub baseline_schedule: Vec<Vec<String>>,
    /// True when the baseline's target was raised or lowered to be feasible.
    pub baseline_adjusted: bool,
    /// Solver statistics.
    pub solver: Vec<Fact>,
    /// Approximation errors.
    pub approximation: Vec<Fact>,
}

/// The range of a per-group figure, `0.45–0.62`, or its single value.
pub(super) fn range(values: impl Iterator<Item = f64>, digits: usize) -> String {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    if !lo.is_finite() {
        return "—".into();
    }
    let (lo, hi) = (format!("{lo:.digits$}"), format!("{hi:.digits$}"));
    if lo == hi {
        lo
    } else {
        format!("{lo}–{hi}")
    }
}

/// The decisions as the plan shows them: each one value in paper mode, or the range
/// over the groups (over the groups that charge, for the target and the C-rate) per
/// group.
struct Shown {
    target: String,
    speed: String,
    c_rate: String,
    per_group: bool,
}

impl Shown {
    fn of(result: &PlanResult) -> Shown {
        let charging = || result.schedule.iter().filter(|e| e.charge_s > 0.0);
        // The decisions, each one value in paper mode, or the range over the groups
        // (over the groups that charge, for the target and the C-rate) per group.
        let (target, speed, c_rate) = match (
            result.decisions.target_soc,
            result.decisions.speed_mps,
            result.decisions.c_rate,
        ) {
            (Some(s), Some(v), Some(c)) => {
                (format!("{s:.2}"), format!("{v:.2}"), format!("{c:.2}"))
            }
            _ => (
                range(charging().map(|e| e.soc_after_charge), 2),
                range(result.schedule.iter().map(|e| e.speed_mps), 2),
                range(charging().filter_map(|e| e.c_rate), 2),
            ),
        };
        Shown {
            target,
            speed,
            c_rate,
            per_group: result.decisions.target_soc.is_none(),
        }
    }
}

impl ResultView {
    pub(super) fn new(plan: &Plan, result: &PlanResult) -> Result<ResultView, String> {
        let shown = Shown::of(result);
        let chart = crate::chart::soc::soc_chart(
            result,
            plan.request.vehicle.reserve_soc,
            plan.label.as_deref().unwrap_or(&plan.id),
        )?;
        let base = &result.baseline;
        Ok(ResultView {
            verdict: verdict(result),
            verdict_tone: if result.savings.life_days < 0.0 {
                "loss"
            } else {
                ""
            },
            stats: stats(result, &shown),
            compare: compare(result, &shown, plan.request.objective.aim),
            life_by_model: result
                .life_by_model
                .iter()
                .map(|life| LifeRow::of(life, plan.request.degradation.model))
                .collect(),
            chart,
            schedule: result.schedule.iter().map(schedule_row).collect(),
            baseline_schedule: base.schedule.iter().map(schedule_row).collect(),
            baseline_adjusted: base.adjusted,
            solver: solver_facts(result),
            approximation: approximation_facts(result),
        })
    }
}

/// The verdict in one sentence: this horizon's fade and the projected life, each said as
/// a saving or as a cost, and plainly when the plan spends fade this horizon to live
/// longer (docs/model.md §3.5).
fn verdict(result: &PlanResult) -> String {
    let (base, est, saving) = (&result.baseline, &result.estimate, &result.savings);
    let fade = if saving.fade_pct >= 0.0 {
        format!(
            "saves {} % of the baseline's battery fade over this horizon",
            sig(saving.fade_pct, 3)
        )
    } else {
        format!(
            "fades {} % more than the baseline over this horizon",
            sig(saving.fade_pct.abs(), 3)
        )
    };
    let life = format!(
        "the battery is projected to last {} days ({} %) {} ({} against {} days)",
        grouped(saving.life_days.abs()),
        sig(saving.life_pct.abs(), 3),
        if saving.life_days >= 0.0 {
            "longer"
        } else {
            "shorter"
        },
        grouped(est.projected_life_days),
        grouped(base.estimate.projected_life_days),
    );
    let why = match (saving.fade_pct < 0.0, saving.life_days > 0.0) {
        (true, true) => ": it spends a little more this horizon to live longer",
        (_, false) if saving.life_days < 0.0 => ": it shortens the battery's life",
        _ => "",
    };
    format!("This plan {fade}, and {life}{why}.")
}

/// The headline figures.
fn stats(result: &PlanResult, shown: &Shown) -> Vec<Stat> {
    let (base, est, saving) = (&result.baseline, &result.estimate, &result.savings);
    let (target, speed, c_rate, per_group) =
        (&shown.target, &shown.speed, &shown.c_rate, shown.per_group);
    let baseline_note = |text: String| {
        if per_group {
            format!("per group · baseline {text}")
        } else {
            format!("baseline {text}")
        }
    };
    vec![
        Stat {
            id: "target-soc",
            name: "Target SOC",
            value: target.clone(),
            note: baseline_note(format!("{:.2}", base.target_soc)),
            tone: "",
        },
        Stat {
            id: "speed",
            name: "Speed",
            value: format!("{speed} m/s"),
            note: baseline_note(format!("{:.2} m/s", base.speed_mps)),
            tone: "",
        },
        Stat {
            id: "c-rate",
            name: "Charge C-rate",
            value: format!("{c_rate} C"),
            note: baseline_note(format!("{:.2} C", base.c_rate)),
            tone: "",
        },
        Stat {
            id: "fade-saving",
            name: "Fade saving",
            value: format!("{} %", sig(saving.fade_pct, 3)),
            note: format!("objective {} %", sig(saving.objective_pct, 3)),
            tone: tone(saving.fade_pct),
        },
        Stat {
            id: "life",
            name: "Projected life",
            value: format!("{} days", grouped(est.projected_life_days)),
            note: format!(
                "{} days ({} %) against the baseline",
                signed(saving.life_days, grouped(saving.life_days)),
                signed(saving.life_pct, sig(saving.life_pct, 3))
            ),
            tone: tone(saving.life_days),
        },
    ]
}

/// A row of the comparison table with no tone.
fn row(name: &str, part: bool, plan: String, baseline: String, saving: String) -> CompareRow {
    CompareRow {
        name: name.to_string(),
        part,
        plan,
        baseline,
        saving,
        tone: "",
    }
}

/// A row of the comparison table whose saving `x` sets its tone ([`tone`]).
fn saving_row(name: &str, plan: String, baseline: String, x: f64, saving: String) -> CompareRow {
    CompareRow {
        tone: tone(x),
        ..row(name, false, plan, baseline, saving)
    }
}

/// Plan against baseline, row by row; the objective's row names the aim's objective.
fn compare(result: &PlanResult, shown: &Shown, aim: Aim) -> Vec<CompareRow> {
    let (base, est, saving) = (&result.baseline, &result.estimate, &result.savings);
    let (target, speed, c_rate, per_group) =
        (&shown.target, &shown.speed, &shown.c_rate, shown.per_group);
    let per_group_suffix = if per_group { " (per group)" } else { "" };
    let ah = |x: f64| sig(x, 4);
    let objective = match aim {
        Aim::Life => "Objective J, life-equivalent (Ah per horizon)",
        Aim::Horizon => "Exact objective, this horizon (Ah)",
    };
    vec![
        row(
            "Target SOC (fraction)",
            false,
            format!("{target}{per_group_suffix}"),
            format!(
                "{:.2}{}",
                base.target_soc,
                if base.adjusted { " (adjusted)" } else { "" }
            ),
            String::new(),
        ),
        row(
            "Speed (m/s)",
            false,
            format!("{speed}{per_group_suffix}"),
            format!("{:.2}", base.speed_mps),
            String::new(),
        ),
        row(
            "C-rate (1/h)",
            false,
            format!("{c_rate}{per_group_suffix}"),
            format!("{:.2}", base.c_rate),
            String::new(),
        ),
        saving_row(
            objective,
            ah(result.objective.total_ah),
            ah(base.objective.total_ah),
            saving.objective_pct,
            format!("{} %", sig(saving.objective_pct, 3)),
        ),
        row(
            "charge term (Ah)",
            true,
            ah(result.objective.charge_ah),
            ah(base.objective.charge_ah),
            String::new(),
        ),
        row(
            "calendar term (Ah)",
            true,
            ah(result.objective.calendar_ah),
            ah(base.objective.calendar_ah),
            String::new(),
        ),
        row(
            "delay term (Ah)",
            true,
            ah(result.objective.delay_ah),
            ah(base.objective.delay_ah),
            String::new(),
        ),
        saving_row(
            "Estimated fade, this horizon (Ah)",
            ah(est.total_fade_ah),
            ah(base.estimate.total_fade_ah),
            saving.fade_pct,
            format!("{} %", sig(saving.fade_pct, 3)),
        ),
        row(
            "cycling (Ah)",
            true,
            ah(est.cycle_fade_ah),
            ah(base.estimate.cycle_fade_ah),
            String::new(),
        ),
        row(
            "calendar (Ah)",
            true,
            ah(est.calendar_fade_ah),
            ah(base.estimate.calendar_fade_ah),
            String::new(),
        ),
        row(
            "of capacity (%)",
            true,
            sig(est.total_fade_pct, 4),
            sig(base.estimate.total_fade_pct, 4),
            String::new(),
        ),
        saving_row(
            "Projected life (days)",
            grouped(est.projected_life_days),
            grouped(base.estimate.projected_life_days),
            saving.life_days,
            format!(
                "{} d ({} %)",
                signed(saving.life_days, grouped(saving.life_days)),
                signed(saving.life_pct, sig(saving.life_pct, 3))
            ),
        ),
        row(
            "Total delay (s)",
            false,
            grouped(est.total_delay_s),
            grouped(base.estimate.total_delay_s),
            String::new(),
        ),
    ]
}

/// The solver's statistics.
fn solver_facts(result: &PlanResult) -> Vec<Fact> {
    let s = &result.solver;
    vec![
        fact("status", words(s.status)),
        fact("stopped by", words(s.stopped_by)),
        fact("MILP objective (Ah)", sig(s.objective_ah, 6)),
        fact("best bound (Ah)", sig(s.best_bound_ah, 6)),
        fact("MIP gap", rel_error(s.mip_gap)),
        fact("build (ms)", sig(s.build_ms, 3)),
        fact("HiGHS solve (ms)", sig(s.solve_ms, 3)),
        fact("polish (ms)", sig(s.polish_ms, 3)),
        fact("total (ms)", sig(s.total_ms, 3)),
        fact("polish rounds", s.polish_rounds.to_string()),
        fact("variables", s.variables.to_string()),
        fact("binaries", s.binaries.to_string()),
        fact("constraints", s.constraints.to_string()),
    ]
}

/// The approximation errors.
fn approximation_facts(result: &PlanResult) -> Vec<Fact> {
    let a = &result.approximation;
    vec![
        fact("drive time", rel_error(a.drive_time_rel_error)),
        fact("charge time", rel_error(a.charge_time_rel_error)),
        fact("charge term", rel_error(a.charge_rel_error)),
        fact("SOC × time products", rel_error(a.product_rel_error)),
        fact("objective", rel_error(a.objective_rel_error)),
    ]
}
