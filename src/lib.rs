//! amr-planner plans how an autonomous mobile robot (AMR) drives and charges so
//! that its battery lasts longer without making tasks late.
//!
//! # Layout
//!
//! - [`model`]: the planning domain, with no I/O — request and result types,
//!   validation, degradation models, exact simulation, baseline, and the MILP
//!   (good_lp + HiGHS). [`model::solve`] is the pure function everything calls.
//! - [`cli`]: the command line (`amr-planner solve FILE.json`).
//! - [`config`]: the service's flags, each with an env fallback.
//! - [`http`]: axum routers (one per resource), extractors, the one error type
//!   (problem+json) and the OpenAPI document; and the pages for people under `/ui`
//!   ([`http::ui`], askama templates in `templates/ui/`).
//! - [`store`]: every SQL statement (SQLite and PostgreSQL, each written once),
//!   behind the [`store::Store`] boundary: plans, their job queue with leases, and
//!   their results as rows.
//! - [`worker`]: the pool — claim a job, solve it on a blocking thread while
//!   heartbeating, write the result, requeue the jobs of dead workers.
//! - [`webhooks`]: which `notify.url` targets may be called, the signature, and the
//!   loop that delivers the outbox.
//! - [`retention`]: the background sweep of finished plans past their retention.
//! - [`svg`]: the SOC chart of a plan (for `soc.svg` and the plan page).
//! - [`service`]: wires config, store, workers and HTTP together; graceful shutdown.
//!
//! A plan takes this path: request → validate ([`http::extract`]) → store (plan +
//! queued job in one transaction) → a worker claims it → [`model::solve`] → store →
//! `GET /plans/{id}`.
#![warn(missing_docs)]

pub mod cli;
pub mod config;
pub mod http;
pub mod model;
pub mod retention;
pub mod service;
pub mod store;
pub mod svg;
pub mod webhooks;
pub mod worker;
