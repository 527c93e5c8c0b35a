//! Plans, the first kind of job: a plan's job solves its request with the engine
//! ([`SolveFn`]), and each step of the job is a step of the plan's row in `plans.rs`.

use std::sync::Arc;

use chrono::{DateTime, Utc};

use super::dialect::Tx;
use super::kind::{JobKind, Payload, StepFuture};
use super::plans::{self, StoredPlan};
use super::StoreError;
use crate::model::budget::Observer;
use crate::model::{self, PlanRequest, PlanResult, SolveError, SolveErrorCode};

/// The function a plan's job calls to solve its normalised request, telling the
/// observer where it is: [`model::solve_observed`] in the service, something slower
/// or failing in tests.
pub type SolveFn =
    Arc<dyn Fn(&PlanRequest, Observer) -> Result<PlanResult, SolveError> + Send + Sync>;

/// The engine's pure solve, as a [`SolveFn`]: [`model::solve_observed`].
pub fn engine() -> SolveFn {
    Arc::new(model::solve_observed)
}

/// Plans as a kind of job (`jobs.kind = 'plan'`), solved by a [`SolveFn`].
pub struct PlanKind {
    solve: SolveFn,
}

impl PlanKind {
    /// The kind's name in `jobs.kind`.
    pub const NAME: &'static str = "plan";

    /// Plans solved by `solve`.
    pub fn new(solve: SolveFn) -> PlanKind {
        PlanKind { solve }
    }

    /// Plans solved by the engine, [`model::solve_observed`].
    pub fn engine() -> PlanKind {
        PlanKind::new(engine())
    }
}

/// A payload that is not the plan kind's own type (a bug).
fn foreign(what: &str) -> StoreError {
    StoreError::Corrupt(format!("a plan job was handed a {what} of another kind"))
}

impl JobKind for PlanKind {
    fn name(&self) -> &'static str {
        PlanKind::NAME
    }

    fn link(&self, subject_id: &str) -> String {
        format!("/plans/{subject_id}")
    }

    fn stored<'a>(
        &'a self,
        tx: &'a mut Tx,
        subject_id: &'a str,
        request: &'a Payload,
    ) -> StepFuture<'a, bool> {
        Box::pin(async move {
            let plan = request
                .downcast_ref::<StoredPlan>()
                .ok_or_else(|| foreign("request"))?;
            plans::stored(tx, subject_id, plan).await
        })
    }

    fn claimed<'a>(
        &'a self,
        tx: &'a mut Tx,
        subject_id: &'a str,
        now: DateTime<Utc>,
    ) -> StepFuture<'a, Payload> {
        Box::pin(async move {
            let request = plans::claimed(tx, subject_id, now).await?;
            Ok(Box::new(request) as Payload)
        })
    }

    fn solve(&self, request: &Payload, observer: Observer<'_>) -> Result<Payload, SolveError> {
        let request = request
            .downcast_ref::<PlanRequest>()
            .ok_or_else(|| SolveError {
                code: SolveErrorCode::SolverError,
                detail: "the job's request is not a plan request".into(),
            })?;
        (self.solve)(request, observer).map(|result| Box::new(result) as Payload)
    }

    fn requeued<'a>(&'a self, tx: &'a mut Tx, subject_id: &'a str) -> StepFuture<'a> {
        Box::pin(plans::requeued(tx, "plans", subject_id))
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
                .downcast_ref::<PlanResult>()
                .ok_or_else(|| foreign("result"))?;
            plans::succeeded(tx, self, subject_id, result, now).await
        })
    }

    fn failed<'a>(
        &'a self,
        tx: &'a mut Tx,
        subject_id: &'a str,
        err: &'a SolveError,
        now: DateTime<Utc>,
    ) -> StepFuture<'a> {
        Box::pin(plans::failed(tx, self, "plans", subject_id, err, now))
    }

    fn cancelled<'a>(
        &'a self,
        tx: &'a mut Tx,
        subject_id: &'a str,
        now: DateTime<Utc>,
    ) -> StepFuture<'a> {
        Box::pin(plans::cancelled(tx, self, "plans", subject_id, now))
    }

    fn swept<'a>(
        &'a self,
        tx: &'a mut Tx,
        before: DateTime<Utc>,
        batch: u32,
    ) -> StepFuture<'a, Vec<String>> {
        Box::pin(plans::swept(tx, PlanKind::NAME, "plans", before, batch))
    }
}
