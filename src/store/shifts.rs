//! Shifts (docs/fleet.md §9) on both backends: a shift's row holds its document and its
//! state, written whole under the row's lock by whichever replica holds it; each
//! revision's fleet plan is a row of `fleet_plans` owned by the shift (`shift_id`), queued
//! on the one queue in the same transaction as the state that asks for it. A shift is not
//! a job: the pure shift machine (`crate::model::shift`) decides, this module keeps.
//!
//! [`Store::with_shift`] is the one way a shift changes: it locks the row (on
//! PostgreSQL `FOR UPDATE`, or `SKIP LOCKED` for a tick: a replica that finds it locked
//! leaves the tick to the one that holds it), reads what the machine needs in the same
//! transaction (the robots' rows, the outcome of the revision in flight), lets the
//! caller's pure function change the state, and carries out its steps: a revision's fleet
//! plan and job, the `shift.replanned` and `shift.ended` events, the shift's end.

use chrono::{DateTime, Utc};

use super::dialect::{args, Row, Tx};
use super::records::{Enqueued, PlanStatus};
use super::robots::RobotRecord;
use super::rows::StoredRow;
use super::{now, outbox, outgoing, queue, robots, time_text, Result, Store, StoreError};
use crate::model::fleet::{FleetRequest, FleetResult};
use crate::model::shift::{ShiftDoc, ShiftState, Step};
use crate::vda5050::{outbound, render_shift, Addressee};

/// A shift as stored.
#[derive(Debug, Clone)]
pub struct ShiftRecord {
    /// Its id.
    pub id: String,
    /// Its label.
    pub label: Option<String>,
    /// The wall-clock time of shift second 0.
    pub starts_at: DateTime<Utc>,
    /// What it plans.
    pub doc: ShiftDoc,
    /// Where it is.
    pub state: ShiftState,
    /// Its webhook target.
    pub notify_url: Option<String>,
    /// When it was accepted.
    pub created_at: DateTime<Utc>,
    /// When it ended.
    pub ended_at: Option<DateTime<Utc>>,
    /// Its revisions' fleet plans and their statuses, by id.
    pub plans: Vec<(String, PlanStatus)>,
}

/// A shift to store, with its state at the start and the steps that start asked for.
#[derive(Debug, Clone)]
pub struct NewShift {
    /// What it plans.
    pub doc: ShiftDoc,
    /// Its state at the start ([`ShiftState::start`]).
    pub state: ShiftState,
    /// The steps of its start (revision 0's plan, or its merge).
    pub steps: Vec<Step>,
    /// Shift second 0.
    pub starts_at: DateTime<Utc>,
    /// The Idempotency-Key, when given.
    pub idempotency_key: Option<String>,
    /// Hex SHA-256 of the body.
    pub body_sha256: String,
}

/// The final outcome of a fleet plan of a shift.
#[derive(Debug, Clone)]
pub enum PlanOutcome {
    /// It succeeded with this result.
    Succeeded(Box<FleetResult>),
    /// It failed or was cancelled, for this reason.
    Failed(String),
}

/// What a change of a shift reads, in its transaction.
#[derive(Debug, Clone)]
pub struct ShiftContext {
    /// Now.
    pub now: DateTime<Utc>,
    /// The shift's second 0.
    pub starts_at: DateTime<Utc>,
    /// The shift's robots' rows, in the request's order (none for one not registered).
    pub robots: Vec<Option<RobotRecord>>,
    /// The outcome of the revision in flight, once its fleet plan is final.
    pub outcome: Option<PlanOutcome>,
}

/// How [`Store::with_shift`] takes the shift's lock.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Lock {
    /// Wait for it (a request).
    Wait,
    /// Skip a shift another replica holds (a tick).
    Skip,
}

/// One shift in a list.
#[derive(Debug, Clone)]
pub struct ShiftSummary {
    /// Its id.
    pub id: String,
    /// `active` or `ended`.
    pub ended: bool,
    /// Its label.
    pub label: Option<String>,
    /// Shift second 0.
    pub starts_at: DateTime<Utc>,
    /// Its horizon, in s.
    pub horizon_s: f64,
    /// When it was accepted.
    pub created_at: DateTime<Utc>,
}

impl Store {
    /// Stores a new shift with revision 0's fleet plan and job in one transaction,
    /// unless the queue already holds `capacity` jobs or the Idempotency-Key says
    /// otherwise.
    pub async fn create_shift(&self, new: NewShift, capacity: u64) -> Result<Enqueued<String>> {
        let mut tx = self.db.begin_enqueue().await?;
        if let Some(key) = &new.idempotency_key {
            let seen = tx
                .fetch_optional(
                    "SELECT id, body_sha256 FROM shifts WHERE idempotency_key = ?",
                    args![key],
                )
                .await?;
            if let Some(row) = seen {
                tx.rollback().await?;
                return Ok(if row.text("body_sha256")? == new.body_sha256 {
                    Enqueued::Replayed(row.text("id")?)
                } else {
                    Enqueued::KeyReused
                });
            }
        }
        if queue::queued(&mut tx).await? >= capacity {
            tx.rollback().await?;
            return Ok(Enqueued::QueueFull);
        }
        let id = uuid::Uuid::now_v7().to_string();
        let at = now();
        let request = &new.doc.request;
        tx.execute(
            "INSERT INTO shifts (id, status, label, starts_at, horizon_s, doc_json, state_json, \
                                 idempotency_key, body_sha256, notify_url, created_at, updated_at) \
             VALUES (?, 'active', ?, ?, ?, ?, '{}', ?, ?, ?, ?, ?)",
            args![
                &id,
                &request.label,
                new.starts_at,
                request.horizon_s,
                &json(&new.doc)?,
                &new.idempotency_key,
                &new.body_sha256,
                request.notify.as_ref().map(|n| n.url.as_str()),
                at,
                at
            ],
        )
        .await?;
        let mut state = new.state;
        let notify = request.notify.as_ref().map(|n| n.url.clone());
        let shift = Shift {
            id: &id,
            doc: &new.doc,
            starts_at: new.starts_at,
        };
        carry_out(&mut tx, shift, &mut state, &new.steps, notify, at).await?;
        write_state(&mut tx, &id, &new.doc, &state, at).await?;
        tx.commit().await?;
        Ok(Enqueued::Created(id))
    }

    /// The shift with this id.
    pub async fn get_shift(&self, id: &str) -> Result<Option<ShiftRecord>> {
        let mut tx = self.db.begin_read().await?;
        let row = tx
            .fetch_optional("SELECT * FROM shifts WHERE id = ?", args![id])
            .await?;
        let record = match row {
            Some(row) => Some(record(&mut tx, &row).await?),
            None => None,
        };
        tx.commit().await?;
        Ok(record)
    }

    /// Up to `limit` shifts, newest first, older than `before_id` when given; and
    /// whether more follow.
    pub async fn list_shifts(
        &self,
        limit: u32,
        before_id: Option<&str>,
    ) -> Result<(Vec<ShiftSummary>, bool)> {
        let found = self
            .db
            .fetch_all(
                "SELECT id, status, label, starts_at, horizon_s, created_at FROM shifts \
                 WHERE (CAST(?1 AS TEXT) IS NULL OR id < ?1) ORDER BY id DESC LIMIT ?2",
                args![before_id, i64::from(limit) + 1],
            )
            .await?;
        let more = found.len() > limit as usize;
        let shifts = found
            .iter()
            .take(limit as usize)
            .map(|row| {
                Ok(ShiftSummary {
                    id: row.text("id")?,
                    ended: row.text("status")? == "ended",
                    label: row.opt_text("label")?,
                    starts_at: row.time("starts_at")?,
                    horizon_s: row.real("horizon_s")?,
                    created_at: row.time("created_at")?,
                })
            })
            .collect::<Result<Vec<_>>>()?;
        Ok((shifts, more))
    }

    /// The ids of the shifts that have not ended.
    pub async fn active_shifts(&self) -> Result<Vec<String>> {
        let found = self
            .db
            .fetch_all(
                "SELECT id FROM shifts WHERE status = 'active' ORDER BY id",
                &[],
            )
            .await?;
        found.iter().map(|row| row.text("id")).collect()
    }

    /// Changes shift `id` under its lock (module docs): `change` is given its document,
    /// its state and what it reads ([`ShiftContext`]), and returns the steps to carry
    /// out, and are returned once committed. `None` when there is no such shift, or
    /// (with [`Lock::Skip`]) another replica holds it. The shift is not read back: a
    /// tick needs only its steps, and a request reads it after the lock is released.
    pub async fn with_shift<F>(&self, id: &str, lock: Lock, change: F) -> Result<Option<Vec<Step>>>
    where
        F: FnOnce(&mut ShiftDoc, &mut ShiftState, &ShiftContext) -> Vec<Step>,
    {
        let mut tx = self.db.begin_write().await?;
        let clause = match lock {
            Lock::Wait => tx.lock("FOR UPDATE"),
            Lock::Skip => tx.lock("FOR UPDATE SKIP LOCKED"),
        };
        let sql = format!("SELECT * FROM shifts WHERE id = ? {clause}");
        let Some(row) = tx.fetch_optional(&sql, args![id]).await? else {
            tx.rollback().await?;
            return Ok(None);
        };
        let mut doc: ShiftDoc = parse(&row.text("doc_json")?, "document")?;
        let mut state: ShiftState = parse(&row.text("state_json")?, "state")?;
        let mut robots = Vec::with_capacity(doc.request.robots.len());
        for r in &doc.request.robots {
            robots.push(robots::read_in(&mut tx, &r.id).await?);
        }
        let outcome = match state.in_flight().and_then(|r| r.fleet_plan.clone()) {
            Some(plan) => outcome_of(&mut tx, &plan).await?,
            None => None,
        };
        let at = now();
        let context = ShiftContext {
            now: at,
            starts_at: row.time("starts_at")?,
            robots,
            outcome,
        };
        let steps = change(&mut doc, &mut state, &context);
        let notify = row.opt_text("notify_url")?;
        let shift = Shift {
            id,
            doc: &doc,
            starts_at: context.starts_at,
        };
        carry_out(&mut tx, shift, &mut state, &steps, notify, at).await?;
        write_state(&mut tx, id, &doc, &state, at).await?;
        tx.commit().await?;
        Ok(Some(steps))
    }

    /// Deletes shift `id` with its fleet plans, their jobs and every event of either;
    /// false when there is no such shift.
    pub async fn delete_shift(&self, id: &str) -> Result<bool> {
        let mut tx = self.db.begin_write().await?;
        let plans = plan_ids(&mut tx, id).await?;
        let plan_refs: Vec<&str> = plans.iter().map(String::as_str).collect();
        // The jobs first (the order of every writer, `queue.rs`).
        queue::lock_jobs(&mut tx, "fleet_plan", &plan_refs).await?;
        queue::remove(&mut tx, "fleet_plan", &plan_refs).await?;
        tx.execute("DELETE FROM fleet_plans WHERE shift_id = ?", args![id])
            .await?;
        tx.execute("DELETE FROM vda5050_outgoing WHERE shift_id = ?", args![id])
            .await?;
        let prefix = format!("{id}/%");
        tx.execute(
            "DELETE FROM deliveries WHERE kind = 'shift' AND subject_id LIKE ?",
            args![&prefix],
        )
        .await?;
        let deleted = tx
            .execute("DELETE FROM shifts WHERE id = ?", args![id])
            .await?;
        tx.commit().await?;
        Ok(deleted > 0)
    }

    /// Deletes up to `batch` shifts that ended before `before`, with their fleet plans;
    /// returns how many.
    pub async fn sweep_shifts(&self, before: DateTime<Utc>, batch: u32) -> Result<u64> {
        let found = self
            .db
            .fetch_all(
                "SELECT id FROM shifts WHERE status = 'ended' AND ended_at < ? \
                 ORDER BY ended_at LIMIT ?",
                args![before, i64::from(batch)],
            )
            .await?;
        let mut swept = 0;
        for row in &found {
            if self.delete_shift(&row.text("id")?).await? {
                swept += 1;
            }
        }
        Ok(swept)
    }
}

/// `value` as JSON text.
fn json<T: serde::Serialize>(value: &T) -> Result<String> {
    serde_json::to_string(value).map_err(|e| StoreError::Corrupt(format!("a shift: {e}")))
}

fn parse<T: serde::de::DeserializeOwned>(text: &str, what: &str) -> Result<T> {
    serde_json::from_str(text).map_err(|e| StoreError::Corrupt(format!("a shift's {what}: {e}")))
}

async fn write_state(
    tx: &mut Tx,
    id: &str,
    doc: &ShiftDoc,
    state: &ShiftState,
    at: DateTime<Utc>,
) -> Result<()> {
    let status = if state.ended { "ended" } else { "active" };
    tx.execute(
        "UPDATE shifts SET doc_json = ?, state_json = ?, status = ?, updated_at = ?, \
                           ended_at = CASE WHEN ? = 'ended' THEN COALESCE(ended_at, ?) END \
         WHERE id = ?",
        args![&json(doc)?, &json(state)?, status, at, status, at, id],
    )
    .await?;
    Ok(())
}

/// The shift [`carry_out`] acts for.
#[derive(Clone, Copy)]
struct Shift<'a> {
    id: &'a str,
    doc: &'a ShiftDoc,
    starts_at: DateTime<Utc>,
}

/// Carries out `steps` for `shift`: each revision's fleet plan with its job, each
/// event to `notify` (when the shift has a target), and (with `dispatch.vda5050`) the
/// outgoing messages of the time line a revision made current, or their withdrawal
/// when the shift ends.
async fn carry_out(
    tx: &mut Tx,
    shift: Shift<'_>,
    state: &mut ShiftState,
    steps: &[Step],
    notify: Option<String>,
    at: DateTime<Utc>,
) -> Result<()> {
    let Shift { id, doc, .. } = shift;
    for step in steps {
        let (subject, body) = match step {
            Step::Plan { revision, request } => {
                let plan = insert_plan(tx, id, request, at).await?;
                state.planned_as(*revision, plan);
                continue;
            }
            Step::Replanned { revision } => {
                if doc.dispatch.vda5050 {
                    dispatch(tx, shift, state, *revision).await?;
                }
                (
                    format!("{id}/revisions/{revision}"),
                    replanned(id, state, *revision, at),
                )
            }
            Step::Ended => {
                outgoing::withdraw(tx, id, Some(at)).await?;
                let body = serde_json::json!({
                    "type": "shift.ended",
                    "shift_id": id,
                    "status": "ended",
                    "at": time_text(at),
                    "summary": {
                        "revisions": state.revisions.len(),
                        "groups": doc.request.task_groups.len(),
                    },
                    "links": {"shift": format!("/shifts/{id}")},
                });
                (format!("{id}/ended"), body)
            }
        };
        if let Some(url) = &notify {
            outbox::insert(tx, "shift", &subject, url, &body.to_string()).await?;
        }
    }
    Ok(())
}

/// The `shift.replanned` event of revision `revision`.
fn replanned(id: &str, state: &ShiftState, revision: u32, at: DateTime<Utc>) -> serde_json::Value {
    let record = state.revisions.get(revision as usize);
    serde_json::json!({
        "type": "shift.replanned",
        "shift_id": id,
        "revision": revision,
        "reason": record.map(|r| r.reason),
        "status": "active",
        "at": time_text(at),
        "links": {
            "shift": format!("/shifts/{id}"),
            "fleet_plan": record
                .and_then(|r| r.fleet_plan.as_ref())
                .map(|p| format!("/fleet-plans/{p}")),
        },
    })
}

/// The messages of `state`'s time line (revision `revision` just made it current)
/// replace the shift's unsent ones (docs/fleet.md §10), its robots addressed as the
/// registry knows them now.
async fn dispatch(tx: &mut Tx, shift: Shift<'_>, state: &ShiftState, revision: u32) -> Result<()> {
    let mut addressees = std::collections::HashMap::new();
    for r in &shift.doc.request.robots {
        if let Some(record) = robots::read_in(tx, &r.id).await? {
            let addressee = Addressee {
                key: record.key(),
                charging: record.charging_actions(),
            };
            addressees.insert(r.id.clone(), addressee);
        }
    }
    let rendered = render_shift(shift.id, &state.timeline, shift.starts_at, |robot| {
        addressees.get(robot).cloned()
    });
    let messages: Vec<_> = outbound(&rendered)
        .into_iter()
        .filter_map(|m| Some((addressees.get(&m.robot)?.key.clone(), m)))
        .collect();
    outgoing::replace(tx, shift.id, revision, &messages).await
}

/// Stores a revision's fleet plan, owned by shift `shift_id`, with its queued job.
async fn insert_plan(
    tx: &mut Tx,
    shift_id: &str,
    request: &FleetRequest,
    at: DateTime<Utc>,
) -> Result<String> {
    let id = uuid::Uuid::now_v7().to_string();
    let request_json = json(request)?;
    tx.execute(
        "INSERT INTO fleet_plans (id, status, label, request_json, body_sha256, created_at, \
                                  shift_id) \
         VALUES (?, 'queued', ?, ?, '', ?, ?)",
        args![&id, &request.label, &request_json, at, shift_id],
    )
    .await?;
    queue::push(tx, "fleet_plan", &id).await?;
    Ok(id)
}

/// The outcome of fleet plan `id`, once it is final.
async fn outcome_of(tx: &mut Tx, id: &str) -> Result<Option<PlanOutcome>> {
    let Some(row) = tx
        .fetch_optional(
            "SELECT status, result_json, error_detail FROM fleet_plans WHERE id = ?",
            args![id],
        )
        .await?
    else {
        return Ok(Some(PlanOutcome::Failed(
            "its fleet plan was deleted".into(),
        )));
    };
    Ok(match row.text("status")?.as_str() {
        "succeeded" => {
            let text = row.opt_text("result_json")?.unwrap_or_default();
            let result: FleetResult = parse(&text, "fleet plan")?;
            Some(PlanOutcome::Succeeded(Box::new(result)))
        }
        "failed" => Some(PlanOutcome::Failed(
            row.opt_text("error_detail")?
                .unwrap_or_else(|| "its fleet plan failed".into()),
        )),
        "cancelled" => Some(PlanOutcome::Failed("its fleet plan was cancelled".into())),
        _ => None,
    })
}

async fn plan_ids(tx: &mut Tx, shift_id: &str) -> Result<Vec<String>> {
    let found = tx
        .fetch_all(
            "SELECT id FROM fleet_plans WHERE shift_id = ? ORDER BY id",
            args![shift_id],
        )
        .await?;
    found.iter().map(|row| row.text("id")).collect()
}

async fn record(tx: &mut Tx, row: &Row) -> Result<ShiftRecord> {
    let id = row.text("id")?;
    let found = tx
        .fetch_all(
            "SELECT id, status FROM fleet_plans WHERE shift_id = ? ORDER BY id",
            args![&id],
        )
        .await?;
    let plans = found
        .iter()
        .map(|r| {
            Ok((
                r.text("id")?,
                super::rows::parse_status(&r.text("status")?)?,
            ))
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(ShiftRecord {
        label: row.opt_text("label")?,
        starts_at: row.time("starts_at")?,
        doc: parse(&row.text("doc_json")?, "document")?,
        state: parse(&row.text("state_json")?, "state")?,
        notify_url: row.opt_text("notify_url")?,
        created_at: row.time("created_at")?,
        ended_at: row.opt_time("ended_at")?,
        plans,
        id,
    })
}
