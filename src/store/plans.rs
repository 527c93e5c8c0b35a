//! Plans, the first subject ([`Plans`]): one robot's plan (docs/model.md). Its result is
//! kept as rows (`results.rs`: `plan_results`, `schedule_entries`, `estimates`), not as
//! JSON, and a page of plans can be read with each one's figures for the plan list of
//! the pages for people ([`list_figures`]). Everything else a plan goes through is every
//! subject's (`subjects.rs`, `lifecycle.rs`).

use super::dialect::{Db, Row, Tx};
use super::records::{ListQuery, ListedPlan, Page};
use super::subject::{New, Record, StepFuture};
use super::{results, rows, subjects, Result};
use crate::model::{PlanRequest, PlanResult};

crate::subject! {
    /// Plans: `POST /plans`, solved by the engine ([`crate::model::solve_observed`]).
    pub struct Plans { kind: "plan", table: "plans", root: "/plans", noun: "plan" }
    PlanRequest => PlanResult;

    fn parse_request(json: &str) -> Result<PlanRequest> {
        rows::parse_request(json)
    }

    /// A result is kept as rows, where every figure the engine returns fits.
    fn check_result(_: &PlanResult) -> std::result::Result<(), String> {
        Ok(())
    }

    fn keep_result<'a>(tx: &'a mut Tx, id: &'a str, result: &'a PlanResult) -> StepFuture<'a> {
        Box::pin(results::insert(tx, id, result))
    }

    fn read_result<'a>(
        tx: &'a mut Tx,
        id: &'a str,
        _row: &'a Row,
    ) -> StepFuture<'a, Option<PlanResult>> {
        Box::pin(async move { results::read(tx, id).await.map(Some) })
    }

    fn summary(result: &PlanResult) -> serde_json::Value {
        serde_json::json!({
            "target_soc": result.decisions.target_soc,
            "savings": result.savings,
        })
    }
}

/// A stored plan.
pub type PlanRecord = Record<Plans>;

/// A plan request to store with its job.
pub type NewPlan = New<Plans>;

/// A page of plans, newest first, each with its request and its result's figures, in
/// one query (no schedule rows are read).
pub(super) async fn list_figures(db: &Db, query: &ListQuery) -> Result<Page<ListedPlan>> {
    let found = subjects::list_rows(db, rows::LIST_FIGURES, query).await?;
    rows::page(found, query.limit, rows::listed, |p| &p.summary.id)
}
