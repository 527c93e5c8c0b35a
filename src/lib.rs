//! amr-planner plans how an autonomous mobile robot (AMR) drives and charges so
//! that its battery lasts longer without making tasks late.
//!
//! # Layout
//!
//! - [`model`]: the planning domain, with no I/O — request and result types,
//!   validation, degradation models, exact simulation, baseline, and the MILP
//!   (good_lp + HiGHS). [`model::solve`] is the pure function everything calls.
//! - [`cli`]: the command line (`amr-planner solve FILE.json`).
#![warn(missing_docs)]

pub mod cli;
pub mod model;
