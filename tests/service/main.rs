//! The service's tests: the HTTP contract, the store on both backends, the queue, its
//! faults and replicas, webhooks and the OpenAPI document, against a real server on
//! 127.0.0.1 port 0 and a real database. One crate, so that the suite links once; each
//! file is a module, and the helpers (`tests/common/`) are a plain module.

#[macro_use]
#[path = "../common/mod.rs"]
mod common;

mod api;
mod auth;
mod before_subjects;
mod crash;
mod faults;
/// The independent feasibility checker of fleet plans (the engine suite's).
#[path = "../engine/fleet_check.rs"]
mod fleet_check;
mod fleets;
mod kinds;
mod limits;
mod openapi;
mod replicas;
mod robots;
mod robots_store;
/// The seeded fleets of the benchmarks.
#[allow(dead_code)]
#[path = "../../benches/common/fleet.rs"]
mod seeded_fleets;
/// Shifts end to end, over a real broker and simulated robots.
mod shifts;
mod shifts_publish;
/// What a publishing shift does not send: withdrawn messages, publishing off.
mod shifts_withdraw;
mod store;
mod upgrade;
mod vda5050;
/// Telling the robots: the VDA 5050 rendering, against the standard's schema.
mod vda5050_render;
mod vda5050_robots;
/// `GET /fleet-plans/{id}/vda5050` end to end.
mod vda5050_route;
mod webhooks;
