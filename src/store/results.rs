//! A succeeded plan's result in its rows (`plan_results`, `schedule_entries`,
//! `estimates`), written and read once for both backends; the decoding of the rows
//! is `rows::assemble_result`.

use super::dialect::{args, values, Arg, Tx};
use super::rows;
use super::{Result, StoreError};
use crate::model::{Estimate, ObjectiveBreakdown, PlanResult, ScheduleEntry};

/// Schedule rows per INSERT statement: 16 parameters each stays well under both
/// SQLite's limit of 32 766 bound parameters and PostgreSQL's of 65 535.
const SCHEDULE_ROWS_PER_INSERT: usize = 1_000;

/// Writes the rows of a succeeded plan's result inside `tx`.
pub(super) async fn insert(tx: &mut Tx, plan_id: &str, r: &PlanResult) -> Result<()> {
    let s = &r.solver;
    let charge_json = serde_json::to_string(&r.coefficients.charge_ah_per_soc)
        .map_err(|e| StoreError::Corrupt(format!("charge coefficients: {e}")))?;
    let life_json = serde_json::to_string(&r.life_by_model)
        .map_err(|e| StoreError::Corrupt(format!("life_by_model: {e}")))?;
    let solver_status = rows::name_of(&s.status)?;
    let stopped_by = rows::name_of(&s.stopped_by)?;
    let columns: Vec<Arg<'_>> = args![
        plan_id,
        solver_status.as_str(),
        s.objective_ah,
        s.best_bound_ah,
        s.mip_gap,
        s.build_ms,
        s.solve_ms,
        count(s.variables),
        count(s.binaries),
        count(s.constraints),
        r.decisions.target_soc,
        r.decisions.speed_mps,
        r.decisions.c_rate,
        r.approximation.drive_time_rel_error,
        r.approximation.charge_time_rel_error,
        r.approximation.product_rel_error,
        r.approximation.objective_rel_error,
        r.approximation.charge_rel_error,
        r.baseline.target_soc,
        r.baseline.speed_mps,
        r.baseline.c_rate,
        r.baseline.adjusted,
        r.savings.objective_pct,
        r.savings.fade_pct,
        r.savings.life_days,
        r.coefficients.calendar_ah_per_h,
        r.coefficients.calendar_ah_per_soc_h,
        charge_json.as_str(),
        r.coefficients.c_rate_stress_per_c,
        r.coefficients.delay_ah_per_h,
        s.total_ms,
        s.polish_ms,
        count(s.polish_rounds),
        stopped_by.as_str(),
        life_json.as_str(),
    ]
    .to_vec();
    let sql = format!(
        "INSERT INTO plan_results (plan_id, solver_status, objective_ah, best_bound_ah, \
             mip_gap, build_ms, solve_ms, variables, binaries, constraints, target_soc, \
             speed_mps, c_rate, drive_time_rel_error, charge_time_rel_error, \
             product_rel_error, objective_rel_error, charge_rel_error, baseline_target_soc, \
             baseline_speed_mps, baseline_c_rate, baseline_adjusted, savings_objective_pct, \
             savings_fade_pct, savings_life_days, calendar_ah_per_h, calendar_ah_per_soc_h, \
             charge_ah_per_soc_json, c_rate_stress_per_c, delay_ah_per_h, total_ms, \
             polish_ms, polish_rounds, stopped_by, life_by_model_json) VALUES {}",
        values(1, columns.len())
    );
    tx.execute(&sql, &columns).await?;
    for (series, schedule, estimate, objective) in [
        ("plan", &r.schedule, &r.estimate, &r.objective),
        (
            "baseline",
            &r.baseline.schedule,
            &r.baseline.estimate,
            &r.baseline.objective,
        ),
    ] {
        insert_schedule(tx, plan_id, series, schedule).await?;
        insert_estimate(tx, plan_id, series, estimate, objective).await?;
    }
    Ok(())
}

/// A count as the integer column that keeps it.
fn count(n: u64) -> i64 {
    i64::try_from(n).unwrap_or(i64::MAX)
}

/// Writes one series of schedule rows. Multi-row INSERTs: a 10 000-group plan writes
/// 20 000 rows inside the transaction, and one statement per row made that the
/// slowest part of a job.
async fn insert_schedule(
    tx: &mut Tx,
    plan_id: &str,
    series: &str,
    schedule: &[ScheduleEntry],
) -> Result<()> {
    const COLUMNS: usize = 16;
    for (chunk_index, chunk) in schedule.chunks(SCHEDULE_ROWS_PER_INSERT).enumerate() {
        let first = chunk_index * SCHEDULE_ROWS_PER_INSERT;
        let mut bound: Vec<Arg<'_>> = Vec::with_capacity(chunk.len() * COLUMNS);
        for (offset, e) in chunk.iter().enumerate() {
            let position = i64::try_from(first + offset).unwrap_or(i64::MAX);
            bound.extend_from_slice(args![
                plan_id,
                series,
                position,
                e.id.as_str(),
                e.release_s,
                e.start_s,
                e.delay_s,
                e.drive_s,
                e.charge_s,
                e.idle_s,
                e.speed_mps,
                e.c_rate,
                e.soc_start,
                e.soc_after_tasks,
                e.soc_after_charge,
                e.charge_start_s,
            ]);
        }
        let sql = format!(
            "INSERT INTO schedule_entries (plan_id, series, position, group_id, release_s, \
                 start_s, delay_s, drive_s, charge_s, idle_s, speed_mps, c_rate, soc_start, \
                 soc_after_tasks, soc_after_charge, charge_start_s) VALUES {}",
            values(chunk.len(), COLUMNS)
        );
        tx.execute(&sql, &bound).await?;
    }
    Ok(())
}

/// Writes the estimate row of one series.
async fn insert_estimate(
    tx: &mut Tx,
    plan_id: &str,
    series: &str,
    estimate: &Estimate,
    objective: &ObjectiveBreakdown,
) -> Result<()> {
    let columns: Vec<Arg<'_>> = args![
        plan_id,
        series,
        estimate.cycle_fade_ah,
        estimate.calendar_fade_ah,
        estimate.total_fade_ah,
        estimate.total_fade_pct,
        estimate.total_delay_s,
        estimate.projected_life_days,
        objective.charge_ah,
        objective.calendar_ah,
        objective.delay_ah,
        objective.total_ah,
    ]
    .to_vec();
    let sql = format!(
        "INSERT INTO estimates (plan_id, series, cycle_fade_ah, calendar_fade_ah, \
             total_fade_ah, total_fade_pct, total_delay_s, projected_life_days, \
             objective_charge_ah, objective_calendar_ah, objective_delay_ah, \
             objective_total_ah) VALUES {}",
        values(1, columns.len())
    );
    tx.execute(&sql, &columns).await?;
    Ok(())
}

/// Reassembles the result of `plan_id` from its rows, in `tx`'s snapshot.
pub(super) async fn read(tx: &mut Tx, plan_id: &str) -> Result<PlanResult> {
    let r = tx
        .fetch_one(
            "SELECT * FROM plan_results WHERE plan_id = ?",
            args![plan_id],
        )
        .await?;
    let entries = tx
        .fetch_all(
            "SELECT * FROM schedule_entries WHERE plan_id = ? ORDER BY series, position",
            args![plan_id],
        )
        .await?;
    let estimates = tx
        .fetch_all("SELECT * FROM estimates WHERE plan_id = ?", args![plan_id])
        .await?;
    rows::assemble_result(plan_id, &r, &entries, &estimates)
}
