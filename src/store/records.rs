//! The plain data the store takes and gives: plans' statuses, records, summaries and
//! pages, deliveries, and what each store operation did.

use std::sync::LazyLock;

use chrono::{DateTime, Utc};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use crate::model::PlanRequest;

/// Life cycle of a plan (docs/api.md).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum PlanStatus {
    /// Accepted and waiting for a worker.
    Queued,
    /// A worker is solving it.
    Running,
    /// Solved; the result is there.
    Succeeded,
    /// No plan: infeasible, no solution in the time limit, or a solver failure.
    Failed,
    /// Cancelled by a client before it finished.
    Cancelled,
}

impl PlanStatus {
    /// Every status, in life-cycle order (metrics report each one).
    pub const ALL: [PlanStatus; 5] = [
        PlanStatus::Queued,
        PlanStatus::Running,
        PlanStatus::Succeeded,
        PlanStatus::Failed,
        PlanStatus::Cancelled,
    ];

    /// The name used in JSON, in the database and in metric labels: serde's, so that
    /// the one `rename_all` above names it everywhere.
    pub fn as_str(self) -> &'static str {
        static NAMES: LazyLock<[String; 5]> = LazyLock::new(|| {
            PlanStatus::ALL.map(|s| crate::model::wire_name(&s).unwrap_or_default())
        });
        // The discriminant is the position in `ALL`, which lists the variants in order.
        NAMES.get(self as usize).map_or("", String::as_str)
    }

    /// Parses [`PlanStatus::as_str`] back.
    pub fn parse(s: &str) -> Option<PlanStatus> {
        serde_json::from_value(serde_json::Value::String(s.to_string())).ok()
    }

    /// True once the plan can change no more.
    pub fn is_final(self) -> bool {
        matches!(
            self,
            PlanStatus::Succeeded | PlanStatus::Failed | PlanStatus::Cancelled
        )
    }
}

/// Where the webhook event of a plan is (docs/api.md "Webhooks").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum DeliveryStatus {
    /// The plan is not final yet, or its event is still being delivered (retried with
    /// back-off for 24 h).
    Pending,
    /// The target answered 2xx.
    Delivered,
    /// 24 h of attempts failed, or the target is no longer allowed.
    Failed,
}

impl DeliveryStatus {
    /// The name used in JSON and in the database: serde's.
    pub fn as_str(self) -> &'static str {
        static NAMES: LazyLock<[String; 3]> = LazyLock::new(|| {
            [
                DeliveryStatus::Pending,
                DeliveryStatus::Delivered,
                DeliveryStatus::Failed,
            ]
            .map(|s| crate::model::wire_name(&s).unwrap_or_default())
        });
        NAMES.get(self as usize).map_or("", String::as_str)
    }
}

/// The `notify` state a plan shows.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct NotifyState {
    /// The target.
    pub url: String,
    /// Where the delivery of the plan's final event is.
    pub status: DeliveryStatus,
    /// Attempts made so far.
    pub attempts: u32,
    /// Why the last attempt failed.
    pub last_error: Option<String>,
    /// When the target acknowledged the event.
    pub delivered_at: Option<DateTime<Utc>>,
}

/// An event due for delivery, claimed by the delivery loop.
#[derive(Debug, Clone)]
pub struct Delivery {
    /// The kind of the subject the event is about (`plan`).
    pub kind: String,
    /// The subject the event is about (a plan's id).
    pub subject_id: String,
    /// `webhook-id`.
    pub event_id: String,
    /// The target.
    pub url: String,
    /// The event as sent.
    pub body: String,
    /// Attempts before this one.
    pub attempts: u32,
    /// When the event was written (Unix ms).
    pub created_ms: i64,
}

/// What an attempt of a delivery came to.
#[derive(Debug, Clone)]
pub enum DeliveryOutcome {
    /// A 2xx answer.
    Delivered,
    /// Failed; try again at this Unix ms.
    RetryAt(i64, String),
    /// Failed for good.
    Failed(String),
}

/// A plan as the list shows it: no request, no result.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct PlanSummary {
    /// Opaque id of the plan.
    pub id: String,
    /// Where the plan is in its life cycle.
    pub status: PlanStatus,
    /// The request's label.
    pub label: Option<String>,
    /// When the plan was accepted (RFC 3339 UTC).
    pub created_at: DateTime<Utc>,
    /// When its latest attempt started.
    pub started_at: Option<DateTime<Utc>>,
    /// When it finished.
    pub finished_at: Option<DateTime<Utc>>,
}

/// One page of the newest-first list.
#[derive(Debug, Clone)]
pub struct ListQuery {
    /// Only plans in this status, when given.
    pub status: Option<PlanStatus>,
    /// Most plans on the page.
    pub limit: u32,
    /// Only plans older than this id (the previous page's last one).
    pub before_id: Option<String>,
}

/// A page of plans, newest first.
#[derive(Debug, Clone)]
pub struct Page<T = PlanSummary> {
    /// The plans on this page.
    pub plans: Vec<T>,
    /// Id to continue after, when there are more plans.
    pub next_before_id: Option<String>,
}

/// A plan as the list page for people shows it: its summary, its request, and the
/// figures of its result, without the result's schedules.
#[derive(Debug, Clone)]
pub struct ListedPlan {
    /// The plan's summary.
    pub summary: PlanSummary,
    /// The normalised request.
    pub request: PlanRequest,
    /// True once the plan has a result.
    pub solved: bool,
    /// The result's target SOC (none in per-group mode).
    pub target_soc: Option<f64>,
    /// The result's fade saving against the baseline, %.
    pub fade_saving_pct: Option<f64>,
    /// The result's projected life gained against the baseline, days.
    pub life_gain_days: Option<f64>,
}

/// What [`Store::enqueue`](super::Store::enqueue) did.
#[derive(Debug, Clone)]
pub enum Enqueued<R> {
    /// A new plan and its job were stored.
    Created(R),
    /// The Idempotency-Key was seen before with the same body: the plan it made.
    Replayed(R),
    /// The Idempotency-Key was seen before with another body; nothing was stored.
    KeyReused,
    /// The queue holds `capacity` plans already; nothing was stored.
    QueueFull,
}

/// What [`Store::cancel`](super::Store::cancel) did.
#[derive(Debug, Clone)]
pub enum Cancel<R> {
    /// The plan was queued or running and is now cancelled.
    Cancelled(R),
    /// The plan had finished already and was left alone.
    AlreadyFinished(R),
    /// No plan has that id.
    NotFound,
}

/// What [`Store::requeue_expired`](super::Store::requeue_expired) did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Recovered {
    /// Jobs whose lease had expired and that are queued again.
    pub requeued: u64,
    /// Jobs whose lease had expired on their last allowed attempt; their plans failed.
    pub failed: u64,
}

/// Plans per status, for metrics.
#[derive(Debug, Clone, Default)]
pub struct StatusCounts {
    /// Count of each status, in [`PlanStatus::ALL`] order.
    pub counts: Vec<(PlanStatus, u64)>,
}

#[cfg(test)]
mod tests {
    use super::{DeliveryStatus, PlanStatus};

    /// The names come from serde, in the order of the variants.
    #[test]
    fn status_names_are_serdes() {
        let names: Vec<&str> = PlanStatus::ALL.iter().map(|s| s.as_str()).collect();
        assert_eq!(
            names,
            ["queued", "running", "succeeded", "failed", "cancelled"]
        );
        for s in PlanStatus::ALL {
            assert_eq!(PlanStatus::parse(s.as_str()), Some(s));
        }
        assert_eq!(PlanStatus::parse("sleeping"), None);
        assert_eq!(DeliveryStatus::Delivered.as_str(), "delivered");
        assert_eq!(DeliveryStatus::Failed.as_str(), "failed");
    }
}
