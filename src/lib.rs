//! amr-planner plans how an autonomous mobile robot (AMR) drives and charges so
//! that its battery lasts longer without making tasks late.
//!
//! # Layout
//!
//! - [`model`]: the planning domain, with no I/O.
//!   - [`model::types`] (request, result, progress: `types/request.rs`, `result.rs`,
//!     `progress.rs`), [`model::validate`], [`model::degradation`] (the fade models),
//!     [`model::rainflow`] (the cycle count), [`model::simulate`] (the exact timeline
//!     and objective), `model::lp` (HiGHS plumbing), [`model::budget`] (the one
//!     deadline and the progress reports);
//!   - [`model::aim`] (the life-equivalent objective J and its linear surrogate),
//!     [`model::scoring`] (the chosen model and aim: objective, estimate, n, the
//!     surrogate), `model::baseline` (the rule-based baseline from the robot's state),
//!     `model::finish` (polishing after the MILP) and `model::choose` (the baseline
//!     guard's choice among candidates), [`model::descent`] (the exact descent);
//!   - [`model::cells`], the published cell models, and [`model::fleet`], fleet plans;
//!   - [`model::milp`], the MILP: `builder` (the shared collector), `variables`,
//!     `rectangle`, `charge`, `calendar`, and `search`, which runs HiGHS;
//!   - [`model::polish`], per-group polishing: the loop in `polish/mod.rs`, the SOC
//!     and chain dynamic programmes (`chain`), the moves over pairs of targets
//!     (`moves`), the times LP with its refit bound (`times`), and paper mode's C-rate
//!     between the MILP's tangent cuts (`paper`).
//!
//!   The solves are named for what they do: [`model::solve`] is the pure function
//!   everything calls, [`model::solve_observed`] the same reporting progress,
//!   [`model::solve_with`] with explicit MILP options, and [`model::solve_within`] the
//!   one under a budget that they all end in; under it, [`model::milp::solve_milp`]
//!   builds and searches the MILP, `milp::search::run_highs` runs HiGHS on it,
//!   `lp::solve_watched` runs one HiGHS model under the budget, and the times LP's
//!   `TimesLp::solve` refits one plan's times. A job's kind ([`store::JobKind::solve`])
//!   calls the first of them on a worker's thread.
//! - [`cli`]: the command line (`amr-planner solve FILE.json`).
//! - [`config`]: the service's flags, each with an env fallback.
//! - [`http`]: axum routers (one per resource: [`http::plans`], [`http::ops`]),
//!   extractors ([`http::extract`]), API keys ([`http::auth`]), the one error type
//!   (problem+json, [`http::error`]), the OpenAPI document and its examples
//!   ([`http::examples`]); and the pages for people under `/ui` ([`http::ui`], with
//!   [`http::ui::view`] and `result_view`; askama templates in `templates/ui/`).
//! - [`store`]: every SQL statement (SQLite and PostgreSQL, each written once),
//!   behind the [`store::Store`] boundary:
//!   - `dialect` (the one part that differs between the backends: placeholders, the
//!     transaction's start, NOTIFY, time encoding), `sqlite` and `postgres` (opening
//!     each, its migrations and wake-ups);
//!   - `queue` (the job queue with leases, on jobs of any kind), `kind` (the
//!     [`store::JobKind`] trait and the registry), `outbox` (webhook events of any
//!     kind);
//!   - plans, the first kind: `plan_kind` ([`store::PlanKind`]), `plans` (their rows
//!     at each step), `results` (a result as rows);
//!   - `rows` (reading rows back, the same on both backends) and `records` (the plain
//!     data the store takes and gives).
//! - [`worker`]: the pool — claim a job of any kind, have its kind solve it on a
//!   blocking thread while heartbeating, write the result, requeue the jobs of dead
//!   workers.
//! - [`webhooks`]: which `notify.url` targets may be called, the signature, and the
//!   loop that delivers the outbox.
//! - [`retention`]: the background sweep of finished subjects (plans) past their
//!   retention, kind by kind ([`store::JobKind::swept`]).
//! - [`svg`]: the SOC chart of a plan (for `soc.svg` and the plan page).
//! - [`service`]: wires config, store, workers and HTTP together; graceful shutdown.
//!
//! A plan takes this path: request → validate ([`http::extract`]) → store (plan +
//! queued job in one transaction) → a worker claims it → [`model::solve`] → store →
//! `GET /plans/{id}`.
#![warn(missing_docs)]

pub mod cli;
pub mod config;
pub mod gantt;
pub mod http;
pub mod model;
pub mod retention;
pub mod service;
pub mod store;
pub mod svg;
pub mod webhooks;
pub mod worker;
