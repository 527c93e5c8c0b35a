//! Fleet plans (docs/fleet.md), the second kind of job, written once for both
//! backends: storing a fleet request with its queued job, reading fleet plans and pages
//! of them back, and what a fleet plan's row does at each step of its job. The steps a
//! fleet plan shares with a plan (claimed, requeued, failed, cancelled, deleted, swept,
//! keys forgotten) are `plans.rs`'s on the `fleet_plans` table.

use chrono::{DateTime, Utc};
use serde::Serialize;

use super::dialect::{args, Db, Tx};
use super::fleet_kind::FleetKind;
use super::kind::{JobKind, Payload};
use super::plans;
use super::queue::{self, Enqueue};
use super::rows::{self, StoredRow};
use super::{
    now, outbox, Enqueued, ListQuery, NotifyState, Page, PlanStatus, PlanSummary, Result,
    StoreError,
};
use crate::model::fleet::{FleetRequest, FleetResult};
use crate::model::SolveError;

/// The table of fleet plans.
pub(super) const TABLE: &str = "fleet_plans";

/// A fleet request to store with its job.
#[derive(Debug, Clone)]
pub struct NewFleetPlan {
    /// The request with every default filled in; this is what the worker solves.
    pub request: FleetRequest,
    /// The client's Idempotency-Key header, when it sent one.
    pub idempotency_key: Option<String>,
    /// Hex SHA-256 of the body as received, to tell a replay from a reused key.
    pub body_sha256: String,
}

/// A stored fleet plan.
#[derive(Debug, Clone)]
pub struct FleetPlanRecord {
    /// Id, status, label and times.
    pub summary: PlanSummary,
    /// The normalised request.
    pub request: FleetRequest,
    /// The result, once succeeded.
    pub result: Option<FleetResult>,
    /// Why it failed, once failed.
    pub error: Option<SolveError>,
    /// The delivery of its webhook event, when the request has `notify`.
    pub notify: Option<NotifyState>,
}

/// A new fleet plan as its kind stores it: the request and when it came.
pub(super) struct StoredFleetPlan {
    pub(super) plan: NewFleetPlan,
    pub(super) created_at: DateTime<Utc>,
}

fn json<T: Serialize>(value: &T, what: &str) -> Result<String> {
    serde_json::to_string(value).map_err(|e| StoreError::Corrupt(format!("{what}: {e}")))
}

/// Stores a fleet plan and its queued job in one transaction, unless the queue already
/// holds `capacity` jobs or the Idempotency-Key says otherwise.
pub(super) async fn enqueue(
    db: &Db,
    kind: &dyn JobKind,
    plan: NewFleetPlan,
    capacity: u64,
) -> Result<Enqueued<FleetPlanRecord>> {
    let mut tx = db.begin_enqueue().await?;
    if let Some(key) = &plan.idempotency_key {
        if let Some(seen) = plans::keyed_in(&mut tx, TABLE, key).await? {
            tx.rollback().await?;
            return replay(db, seen, &plan.body_sha256).await;
        }
    }
    let id = uuid::Uuid::now_v7().to_string();
    let created_at = now();
    let body_sha256 = plan.body_sha256.clone();
    let key = plan.idempotency_key.clone();
    let request: Payload = Box::new(StoredFleetPlan { plan, created_at });
    match queue::enqueue(&mut tx, kind, &id, &request, capacity).await? {
        Enqueue::Queued => {}
        Enqueue::Full => {
            tx.rollback().await?;
            return Ok(Enqueued::QueueFull);
        }
        Enqueue::Conflict => {
            tx.rollback().await?;
            let key = key.as_deref().unwrap_or_default();
            let mut read = db.begin_read().await?;
            let seen = plans::keyed_in(&mut read, TABLE, key).await?;
            read.commit().await?;
            let seen = seen.ok_or_else(|| StoreError::Corrupt(format!("key {key:?} vanished")))?;
            return replay(db, seen, &body_sha256).await;
        }
    }
    tx.commit().await?;
    let plan = request
        .downcast::<StoredFleetPlan>()
        .map_err(|_| StoreError::Corrupt("the stored fleet plan changed type".into()))?
        .plan;
    Ok(Enqueued::Created(FleetPlanRecord {
        notify: rows::fresh_notify(plan.request.notify.as_ref()),
        summary: PlanSummary {
            id,
            status: PlanStatus::Queued,
            label: plan.request.label.clone(),
            created_at,
            started_at: None,
            finished_at: None,
        },
        request: plan.request,
        result: None,
        error: None,
    }))
}

async fn replay(
    db: &Db,
    seen: (String, String),
    body_sha256: &str,
) -> Result<Enqueued<FleetPlanRecord>> {
    let (id, hash) = seen;
    if hash != body_sha256 {
        return Ok(Enqueued::KeyReused);
    }
    get(db, &id)
        .await?
        .map(Enqueued::Replayed)
        .ok_or_else(|| StoreError::Corrupt(format!("fleet plan {id} vanished")))
}

/// Stores the row of a new fleet plan `id`; false when its Idempotency-Key is taken.
pub(super) async fn stored(tx: &mut Tx, id: &str, new: &StoredFleetPlan) -> Result<bool> {
    let plan = &new.plan;
    let inserted = tx
        .fetch_optional(
            "INSERT INTO fleet_plans (id, status, label, request_json, idempotency_key, \
                                      body_sha256, created_at, notify_url) \
             VALUES (?, 'queued', ?, ?, ?, ?, ?, ?) \
             ON CONFLICT (idempotency_key) DO NOTHING RETURNING id",
            args![
                id,
                &plan.request.label,
                &json(&plan.request, "fleet request")?,
                &plan.idempotency_key,
                &plan.body_sha256,
                new.created_at,
                plan.request.notify.as_ref().map(|n| n.url.as_str()),
            ],
        )
        .await?;
    Ok(inserted.is_some())
}

/// The fleet plan with this id, read in one snapshot.
pub(super) async fn get(db: &Db, id: &str) -> Result<Option<FleetPlanRecord>> {
    let mut tx = db.begin_read().await?;
    let Some(row) = tx
        .fetch_optional(
            "SELECT id, status, label, created_at, started_at, finished_at, request_json, \
                    result_json, error_code, error_detail FROM fleet_plans WHERE id = ?",
            args![id],
        )
        .await?
    else {
        tx.rollback().await?;
        return Ok(None);
    };
    let corrupt = |what: &str, e: serde_json::Error| StoreError::Corrupt(format!("{what}: {e}"));
    let request: FleetRequest = rows::parse_fleet_request(&row.text("request_json")?)?;
    let result = row
        .opt_text("result_json")?
        .map(|j| serde_json::from_str(&j).map_err(|e| corrupt("stored fleet result", e)))
        .transpose()?;
    let error = rows::solve_error(&row)?;
    let notify = match request.notify.as_ref().map(|n| n.url.clone()) {
        Some(url) => Some(outbox::notify_state(&mut tx, FleetKind::NAME, id, url).await?),
        None => None,
    };
    tx.commit().await?;
    Ok(Some(FleetPlanRecord {
        summary: rows::summary(&row)?,
        request,
        result,
        error,
        notify,
    }))
}

/// A page of fleet plans, newest first.
pub(super) async fn list(db: &Db, query: &ListQuery) -> Result<Page> {
    let select = "SELECT p.id, p.status, p.label, p.created_at, p.started_at, p.finished_at \
                  FROM fleet_plans p";
    let found = plans::list_rows(db, select, query).await?;
    rows::page(found, query.limit, rows::summary, |p| &p.id)
}

/// The fleet plan of a job that solved keeps its result, and its event is in the outbox.
pub(super) async fn succeeded(
    tx: &mut Tx,
    kind: &dyn JobKind,
    id: &str,
    result: &FleetResult,
    now: DateTime<Utc>,
) -> Result<()> {
    tx.execute(
        "UPDATE fleet_plans SET status = 'succeeded', finished_at = ?, result_json = ?, \
                                error_code = NULL, error_detail = NULL \
         WHERE id = ? AND status = 'running'",
        args![now, &json(result, "fleet result")?, id],
    )
    .await?;
    let summary = serde_json::json!({
        "objective_ah": result.plan.objective.total_ah,
        "total_delay_s": result.plan.estimate.total_delay_s,
        "savings": result.savings,
    });
    let url = plans::notify_url(tx, TABLE, id).await?;
    outbox::write(tx, kind, id, url, PlanStatus::Succeeded, now, summary).await
}
