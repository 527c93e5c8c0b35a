//! Reading plans, results and deliveries back from their rows, the same on both
//! backends: the columns, and what they mean, are the same on both (`migrations/*`).

use serde::de::DeserializeOwned;
use serde::Serialize;

pub use super::columns::StoredRow;
use super::{
    Delivery, DeliveryStatus, ListedPlan, NotifyState, Page, PlanStatus, PlanSummary, Result,
    StatusCounts, StoreError,
};
use crate::model::{
    Approximation, BaselineResult, Coefficients, Decisions, Estimate, NotifySettings,
    ObjectiveBreakdown, PlanRequest, PlanResult, Savings, ScheduleEntry, SolveError,
    SolveErrorCode, SolverStats,
};

/// The plans (as `p`) of a list page with each one's request and its `plan_results`
/// row's figures (left-joined), the columns [`listed`] reads.
pub(super) const LIST_FIGURES: &str = "SELECT p.id, p.status, p.label, p.created_at, \
     p.started_at, p.finished_at, p.request_json, r.plan_id AS result_id, r.target_soc, \
     r.savings_fade_pct, r.savings_life_days \
     FROM plans p LEFT JOIN plan_results r ON r.plan_id = p.id";

/// Columns of `deliveries` that [`delivery`] reads.
pub(super) const DELIVERY_COLUMNS: &str =
    "kind, subject_id, event_id, url, body, attempts, created_ms";

/// The error a failed subject's row keeps (`error_code`, `error_detail`), if any.
pub(super) fn solve_error(row: &impl StoredRow) -> Result<Option<SolveError>> {
    match row.opt_text("error_code")? {
        Some(code) => Ok(Some(SolveError {
            code: from_name(&code, "error code")?,
            detail: row.opt_text("error_detail")?.unwrap_or_default(),
        })),
        None => Ok(None),
    }
}

/// A subject as the list shows it (its `id`, `status`, `label` and times).
pub(super) fn summary(row: &impl StoredRow) -> Result<PlanSummary> {
    Ok(PlanSummary {
        id: row.text("id")?,
        status: parse_status(&row.text("status")?)?,
        label: row.opt_text("label")?,
        created_at: row.time("created_at")?,
        started_at: row.opt_time("started_at")?,
        finished_at: row.opt_time("finished_at")?,
    })
}

/// A page of the newest-first list from up to `limit + 1` rows, each read by `decode`;
/// the extra row only tells that there are more, and `id` names the last plan's id.
pub(super) fn page<R: StoredRow, T>(
    mut found: Vec<R>,
    limit: u32,
    decode: impl Fn(&R) -> Result<T>,
    id: impl Fn(&T) -> &str,
) -> Result<Page<T>> {
    let more = found.len() > limit as usize;
    found.truncate(limit as usize);
    let plans = found.iter().map(decode).collect::<Result<Vec<_>>>()?;
    let next_before_id = if more {
        plans.last().map(|p| id(p).to_string())
    } else {
        None
    };
    Ok(Page {
        plans,
        next_before_id,
    })
}

/// Plans per status from `status, n` rows, every status counted (0 when absent).
pub(super) fn status_counts(found: &[impl StoredRow]) -> Result<StatusCounts> {
    let mut counts: Vec<(PlanStatus, u64)> = PlanStatus::ALL.map(|s| (s, 0)).to_vec();
    for row in found {
        let status = parse_status(&row.text("status")?)?;
        let n = row.count("n")?;
        if let Some(slot) = counts.iter_mut().find(|(s, _)| *s == status) {
            slot.1 = n;
        }
    }
    Ok(StatusCounts { counts })
}

/// A plan with its result's figures, from [`LIST_FIGURES`].
pub(super) fn listed(row: &impl StoredRow) -> Result<ListedPlan> {
    Ok(ListedPlan {
        summary: summary(row)?,
        request: parse_request(&row.text("request_json")?)?,
        solved: row.opt_text("result_id")?.is_some(),
        target_soc: row.opt_real("target_soc")?,
        fade_saving_pct: row.opt_real("savings_fade_pct")?,
        life_gain_days: row.opt_real("savings_life_days")?,
    })
}

/// A claimed delivery, from [`DELIVERY_COLUMNS`].
pub(super) fn delivery(row: &impl StoredRow) -> Result<Delivery> {
    Ok(Delivery {
        kind: row.text("kind")?,
        subject_id: row.text("subject_id")?,
        event_id: row.text("event_id")?,
        url: row.text("url")?,
        body: row.text("body")?,
        attempts: u32::try_from(row.int("attempts")?).unwrap_or(0),
        created_ms: row.int("created_ms")?,
    })
}

/// The notify state of a plan from its `deliveries` row (`status, attempts,
/// last_error, delivered_at`), or pending when the plan is not final yet.
pub(super) fn notify_state(url: String, row: Option<&impl StoredRow>) -> Result<NotifyState> {
    let Some(row) = row else {
        // Not final yet: the event is still to come.
        return Ok(NotifyState {
            url,
            status: DeliveryStatus::Pending,
            attempts: 0,
            last_error: None,
            delivered_at: None,
        });
    };
    let status = from_name(&row.text("status")?, "delivery status")?;
    Ok(NotifyState {
        url,
        status,
        attempts: u32::try_from(row.int("attempts")?).unwrap_or(0),
        last_error: row.opt_text("last_error")?,
        delivered_at: row.opt_time("delivered_at")?,
    })
}

/// The notify state of a plan just accepted: its event is still to come.
pub(super) fn fresh_notify(notify: Option<&NotifySettings>) -> Option<NotifyState> {
    notify.map(|n| NotifyState {
        url: n.url.clone(),
        status: DeliveryStatus::Pending,
        attempts: 0,
        last_error: None,
        delivered_at: None,
    })
}

/// The estimate and the objective of one `estimates` row.
fn estimate_row<R: StoredRow>(e: &R) -> Result<(Estimate, ObjectiveBreakdown)> {
    Ok((
        Estimate {
            cycle_fade_ah: e.real("cycle_fade_ah")?,
            calendar_fade_ah: e.real("calendar_fade_ah")?,
            total_fade_ah: e.real("total_fade_ah")?,
            total_fade_pct: e.real("total_fade_pct")?,
            total_delay_s: e.real("total_delay_s")?,
            projected_life_days: e.real("projected_life_days")?,
        },
        ObjectiveBreakdown {
            charge_ah: e.real("objective_charge_ah")?,
            calendar_ah: e.real("objective_calendar_ah")?,
            delay_ah: e.real("objective_delay_ah")?,
            total_ah: e.real("objective_total_ah")?,
        },
    ))
}

/// Reassembles a result from its `plan_results` row, its `schedule_entries` rows
/// (ordered by series, position) and its two `estimates` rows.
pub(super) fn assemble_result<R: StoredRow>(
    plan_id: &str,
    r: &R,
    entries: &[R],
    estimates: &[R],
) -> Result<PlanResult> {
    let mut schedule = Vec::new();
    let mut baseline_schedule = Vec::new();
    for e in entries {
        let entry = ScheduleEntry {
            id: e.text("group_id")?,
            release_s: e.real("release_s")?,
            start_s: e.real("start_s")?,
            delay_s: e.real("delay_s")?,
            drive_s: e.real("drive_s")?,
            charge_s: e.real("charge_s")?,
            charge_start_s: e.opt_real("charge_start_s")?,
            idle_s: e.real("idle_s")?,
            speed_mps: e.real("speed_mps")?,
            c_rate: e.opt_real("c_rate")?,
            soc_start: e.real("soc_start")?,
            soc_after_tasks: e.real("soc_after_tasks")?,
            soc_after_charge: e.real("soc_after_charge")?,
        };
        if e.text("series")? == "plan" {
            schedule.push(entry);
        } else {
            baseline_schedule.push(entry);
        }
    }
    let mut plan_est = None;
    let mut baseline_est = None;
    for e in estimates {
        let pair = estimate_row(e)?;
        if e.text("series")? == "plan" {
            plan_est = Some(pair);
        } else {
            baseline_est = Some(pair);
        }
    }
    let missing = || StoreError::Corrupt(format!("plan {plan_id} lacks an estimate row"));
    let (estimate, objective) = plan_est.ok_or_else(missing)?;
    let (baseline_estimate, baseline_objective) = baseline_est.ok_or_else(missing)?;
    let lives = (
        estimate.projected_life_days,
        baseline_estimate.projected_life_days,
    );
    let charge_json = r.text("charge_ah_per_soc_json")?;
    Ok(PlanResult {
        solver: SolverStats {
            status: from_name(&r.text("solver_status")?, "solver status")?,
            objective_ah: r.real("objective_ah")?,
            best_bound_ah: r.real("best_bound_ah")?,
            mip_gap: r.real("mip_gap")?,
            build_ms: r.real("build_ms")?,
            solve_ms: r.real("solve_ms")?,
            total_ms: r.real("total_ms")?,
            polish_ms: r.real("polish_ms")?,
            polish_rounds: r.count("polish_rounds")?,
            stopped_by: from_name(&r.text("stopped_by")?, "stopped_by")?,
            variables: r.count("variables")?,
            binaries: r.count("binaries")?,
            constraints: r.count("constraints")?,
        },
        decisions: Decisions {
            target_soc: r.opt_real("target_soc")?,
            speed_mps: r.opt_real("speed_mps")?,
            c_rate: r.opt_real("c_rate")?,
        },
        schedule,
        objective,
        approximation: Approximation {
            drive_time_rel_error: r.real("drive_time_rel_error")?,
            charge_time_rel_error: r.real("charge_time_rel_error")?,
            product_rel_error: r.real("product_rel_error")?,
            objective_rel_error: r.real("objective_rel_error")?,
            charge_rel_error: r.real("charge_rel_error")?,
        },
        estimate,
        baseline: BaselineResult {
            target_soc: r.real("baseline_target_soc")?,
            speed_mps: r.real("baseline_speed_mps")?,
            c_rate: r.real("baseline_c_rate")?,
            adjusted: r.flag("baseline_adjusted")?,
            schedule: baseline_schedule,
            objective: baseline_objective,
            estimate: baseline_estimate,
        },
        savings: Savings {
            objective_pct: r.real("savings_objective_pct")?,
            fade_pct: r.real("savings_fade_pct")?,
            life_days: r.real("savings_life_days")?,
            life_pct: Savings::life_pct_of(lives.0, lives.1),
        },
        coefficients: Coefficients {
            calendar_ah_per_h: r.real("calendar_ah_per_h")?,
            calendar_ah_per_soc_h: r.real("calendar_ah_per_soc_h")?,
            charge_ah_per_soc: serde_json::from_str(&charge_json)
                .map_err(|e| StoreError::Corrupt(format!("charge coefficients: {e}")))?,
            c_rate_stress_per_c: r.real("c_rate_stress_per_c")?,
            delay_ah_per_h: r.real("delay_ah_per_h")?,
        },
        life_by_model: match r.opt_text("life_by_model_json")? {
            Some(json) => serde_json::from_str(&json)
                .map_err(|e| StoreError::Corrupt(format!("life_by_model: {e}")))?,
            None => Vec::new(),
        },
    })
}

/// Parses a stored status.
pub(super) fn parse_status(s: &str) -> Result<PlanStatus> {
    from_name(s, "status")
}

/// Parses a stored request.
pub(super) fn parse_request(json: &str) -> Result<PlanRequest> {
    // Before the aim a plan minimised one horizon, and only a fitted cell had a guard
    // (another rule than today's).
    let before_aim = [("aim", "horizon".into()), ("baseline_guard", false.into())];
    parse_stored(json, "stored request", &before_aim)
}

/// A stored request of any kind (`what` names it for the error). One stored before
/// `objective.aim` existed was planned under the settings `before_aim` names (one
/// horizon, docs/model.md §3.5): it reads back, and a queued one is solved, with them,
/// not under today's defaults.
pub(super) fn parse_stored<T: serde::de::DeserializeOwned>(
    json: &str,
    what: &str,
    before_aim: &[(&str, serde_json::Value)],
) -> Result<T> {
    let corrupt = |e: serde_json::Error| StoreError::Corrupt(format!("{what}: {e}"));
    let mut value: serde_json::Value = serde_json::from_str(json).map_err(corrupt)?;
    if let Some(objective) = value
        .get_mut("objective")
        .and_then(serde_json::Value::as_object_mut)
    {
        if !objective.contains_key("aim") {
            for (field, setting) in before_aim {
                objective.insert((*field).into(), setting.clone());
            }
        }
    }
    serde_json::from_value(value).map_err(corrupt)
}

/// The name a unit variant is stored as: the one serde gives it (its `rename_all`),
/// which is also its JSON name, so the database, the API and the docs agree.
pub(super) fn name_of<T: Serialize>(value: &T) -> Result<String> {
    crate::model::wire_name(value)
        .ok_or_else(|| StoreError::Corrupt(format!("{} has no name", std::any::type_name::<T>())))
}

/// The unit variant stored as `name` ([`name_of`]); `what` names the column for the
/// error.
pub(super) fn from_name<T: DeserializeOwned>(name: &str, what: &str) -> Result<T> {
    serde_json::from_value(serde_json::Value::String(name.to_string()))
        .map_err(|_| StoreError::Corrupt(format!("{what} {name:?}")))
}

/// Why the plan of a job whose worker died `max_attempts` times fails.
pub(super) fn interrupted_too_often(max_attempts: u32) -> SolveError {
    SolveError {
        code: SolveErrorCode::SolverError,
        detail: format!("the solve was interrupted {max_attempts} times (its worker stopped)"),
    }
}
