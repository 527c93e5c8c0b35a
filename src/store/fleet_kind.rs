//! Fleet plans, the second kind of job (docs/fleet.md): a fleet plan's job solves its
//! request with the fleet engine ([`FleetSolveFn`]), and each step of the job is a step
//! of the fleet plan's row in `fleets.rs`.

use std::sync::Arc;

use chrono::{DateTime, Utc};

use super::dialect::Tx;
use super::fleets::{self, StoredFleetPlan, TABLE};
use super::kind::{JobKind, Payload, StepFuture};
use super::plans;
use super::rows;
use super::StoreError;
use crate::model::budget::Observer;
use crate::model::fleet::{self, FleetRequest, FleetResult};
use crate::model::{SolveError, SolveErrorCode};

/// The function a fleet plan's job calls to solve its normalised request.
pub type FleetSolveFn =
    Arc<dyn Fn(&FleetRequest, Observer) -> Result<FleetResult, SolveError> + Send + Sync>;

/// The fleet engine's pure solve, as a [`FleetSolveFn`]: every valid fleet request has
/// a plan (docs/fleet.md §5).
pub fn fleet_engine() -> FleetSolveFn {
    Arc::new(|req, observer| Ok(fleet::solve_fleet_observed(req, observer)))
}

/// Fleet plans as a kind of job (`jobs.kind = 'fleet_plan'`).
pub struct FleetKind {
    solve: FleetSolveFn,
}

impl FleetKind {
    /// The kind's name in `jobs.kind`, and the prefix of its webhook events.
    pub const NAME: &'static str = "fleet_plan";

    /// Fleet plans solved by `solve`.
    pub fn new(solve: FleetSolveFn) -> FleetKind {
        FleetKind { solve }
    }

    /// Fleet plans solved by the fleet engine.
    pub fn engine() -> FleetKind {
        FleetKind::new(fleet_engine())
    }
}

fn foreign(what: &str) -> StoreError {
    StoreError::Corrupt(format!(
        "a fleet plan job was handed a {what} of another kind"
    ))
}

impl JobKind for FleetKind {
    fn name(&self) -> &'static str {
        FleetKind::NAME
    }

    fn link(&self, subject_id: &str) -> String {
        format!("/fleet-plans/{subject_id}")
    }

    fn stored<'a>(
        &'a self,
        tx: &'a mut Tx,
        subject_id: &'a str,
        request: &'a Payload,
    ) -> StepFuture<'a, bool> {
        Box::pin(async move {
            let plan = request
                .downcast_ref::<StoredFleetPlan>()
                .ok_or_else(|| foreign("request"))?;
            fleets::stored(tx, subject_id, plan).await
        })
    }

    fn claimed<'a>(
        &'a self,
        tx: &'a mut Tx,
        subject_id: &'a str,
        now: DateTime<Utc>,
    ) -> StepFuture<'a, Payload> {
        Box::pin(async move {
            let json = plans::claimed_in(tx, TABLE, subject_id, now).await?;
            let request: FleetRequest = rows::parse_fleet_request(&json)?;
            Ok(Box::new(request) as Payload)
        })
    }

    fn solve(&self, request: &Payload, observer: Observer<'_>) -> Result<Payload, SolveError> {
        let request = request
            .downcast_ref::<FleetRequest>()
            .ok_or_else(|| SolveError {
                code: SolveErrorCode::SolverError,
                detail: "the job's request is not a fleet request".into(),
            })?;
        let result = (self.solve)(request, observer)?;
        // A result is stored as JSON, where a non-finite number becomes null and could
        // not be read back: a request extreme enough for one (a tiny speed over a long
        // distance) fails with the reason instead.
        let readable = serde_json::to_string(&result)
            .ok()
            .and_then(|text| serde_json::from_str::<FleetResult>(&text).ok())
            .is_some();
        if !readable {
            return Err(SolveError {
                code: SolveErrorCode::SolverError,
                detail: "the fleet plan has figures too large for a number (a horizon, \
                         distance or speed beyond what its times and fades can hold)"
                    .into(),
            });
        }
        Ok(Box::new(result) as Payload)
    }

    fn requeued<'a>(&'a self, tx: &'a mut Tx, subject_id: &'a str) -> StepFuture<'a> {
        Box::pin(plans::requeued(tx, TABLE, subject_id))
    }

    fn succeeded<'a>(
        &'a self,
        tx: &'a mut Tx,
        subject_id: &'a str,
        result: &'a Payload,
        now: DateTime<Utc>,
    ) -> StepFuture<'a> {
        Box::pin(async move {
            let result = result
                .downcast_ref::<FleetResult>()
                .ok_or_else(|| foreign("result"))?;
            fleets::succeeded(tx, self, subject_id, result, now).await
        })
    }

    fn failed<'a>(
        &'a self,
        tx: &'a mut Tx,
        subject_id: &'a str,
        err: &'a SolveError,
        now: DateTime<Utc>,
    ) -> StepFuture<'a> {
        Box::pin(plans::failed(tx, self, TABLE, subject_id, err, now))
    }

    fn cancelled<'a>(
        &'a self,
        tx: &'a mut Tx,
        subject_id: &'a str,
        now: DateTime<Utc>,
    ) -> StepFuture<'a> {
        Box::pin(plans::cancelled(tx, self, TABLE, subject_id, now))
    }

    fn swept<'a>(
        &'a self,
        tx: &'a mut Tx,
        before: DateTime<Utc>,
        batch: u32,
    ) -> StepFuture<'a, Vec<String>> {
        Box::pin(plans::swept(tx, FleetKind::NAME, TABLE, before, batch))
    }
}
