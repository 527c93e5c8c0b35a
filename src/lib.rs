//! amr-planner plans how an autonomous mobile robot (AMR) drives and charges so
//! that its battery lasts longer without making tasks late, alone or in a fleet that
//! shares its chargers.
//!
//! # Layout
//!
//! Every module is named here; `overview_names_every_module` (`layout_tests.rs`) fails
//! when one is missing, and `no_module_imports_itself_through_others` when modules import
//! each other in a circle. A path with braces, `a::{b, c}`, names `a::b` and `a::c`.
//!
//! - [`model`]: the planning domain, with no I/O.
//!   - [`model::types`] (`model::types::{request, objective, result, progress}`: the
//!     request, its objective settings, the result and the progress reports),
//!     [`model::validate`], [`model::degradation`] (the fade models),
//!     [`model::rainflow`] (the cycle count), [`model::robot`] (a registered robot,
//!     its live state and the one usable rule), [`model::simulate`] (the exact timeline
//!     and objective), `model::lp` (HiGHS plumbing), [`model::budget`] (the one
//!     deadline and the progress reports);
//!   - [`model::aim`] (the life-equivalent objective J and its linear surrogate),
//!     [`model::scoring`] (the chosen model and aim: objective, estimate, n, the
//!     surrogate), `model::baseline` (the rule-based baseline from the robot's state),
//!     `model::finish` (polishing after the MILP) and `model::choose` (the baseline
//!     guard's choice among candidates), [`model::descent`] (the exact descent);
//!   - [`model::cells`], the published cell models:
//!     `model::cells::{fits, sim, profile, windows, stress, anode, project, end_of_life}`
//!     (the fits as data, the power-law machinery, the SOC profile of a schedule in
//!     windows, the stress factors, the anode's, a projection over the horizon, and the
//!     end of life);
//!   - [`model::fleet`], fleet plans: `model::fleet::{request, result, validate}` (the
//!     types and their checks), `model::fleet::robots` (each robot's physics and its
//!     one-robot plans), `model::fleet::items` (what a time line is made of),
//!     `model::fleet::timeline` (items booked onto the chargers), `model::fleet::cost`
//!     (the exact cost), `model::fleet::rules` (the dispatcher and threshold
//!     comparisons), `model::fleet::{lean, search, orders, improve, charges}` (the
//!     assignment search with a charger per robot, the serving orders, the search on the
//!     real chargers, and its charger-aware moves), `model::fleet::searches` (the two searches,
//!     at the robots' own C-rates and fast charging, side by side on two threads where two
//!     cores are there), `model::fleet::pool` (a step's one-robot solves on two
//!     threads), `model::fleet::warm` (the warm start from
//!     an earlier plan), `model::fleet::engine` (the engine's internal options: energy
//!     factors and a work limit, for the shift simulator), and `model::fleet::bound` with
//!     `model::fleet::bound::{fade, delay, energy}` (the proven lower bound, its fade, its
//!     delay over the drives alone and over the fleet's energy and chargers, and the
//!     status it decides);
//!   - [`model::shift`], shifts that re-plan as the day unfolds (docs/fleet.md §9):
//!     `model::shift::{timeline, revise, triggers}` (the shift's time line and the SOC
//!     it gives, one revision's committed part and fleet request, and when a revision
//!     starts), `model::shift::machine` (a shift's life as the service runs it: one pure
//!     tick) and `model::shift::{world, simulator, report}` (the shift simulator's
//!     seeded world, its policies and what it reports);
//!   - [`model::milp`], the MILP: `model::milp::builder` (the shared collector),
//!     `model::milp::{variables, rectangle, charge, calendar}`, and
//!     `model::milp::search`, which runs HiGHS on it;
//!   - [`model::polish`], per-group polishing: the loop in `polish/mod.rs`, the SOC
//!     and chain dynamic programmes (`model::polish::chain`), the moves over pairs of
//!     targets (`model::polish::moves`), the times LP with its refit bound
//!     (`model::polish::times`), the exact charge times (`model::polish::charge_times`)
//!     and the costs of a second that both price with (`model::polish::time_costs`),
//!     and paper mode's C-rate between the MILP's tangent cuts (`model::polish::paper`).
//!
//!   The solves are named for what they do: [`model::solve`] is the pure function
//!   everything calls, [`model::solve_observed`] the same reporting progress,
//!   [`model::solve_with`] with explicit MILP options, and [`model::solve_within`] the
//!   one under a budget that they all end in; under it, [`model::milp::solve_milp`]
//!   builds and searches the MILP, `milp::search::run_highs` runs HiGHS on it,
//!   `lp::solve_watched` runs one HiGHS model under the budget, and the times LP's
//!   `TimesLp::solve` refits one plan's times. [`model::fleet::solve_fleet`] plans a
//!   fleet with them.
//! - [`chart`]: the SVG charts, `chart::soc` (a plan's SOC over time) and `chart::gantt`
//!   (a fleet plan's or a shift's robots and chargers over time), with the text and axis
//!   code they share.
//! - [`cli`]: the command line (`amr-planner solve FILE.json`).
//! - [`config`]: the service's flags, each with an env fallback.
//! - [`http`]: axum routers, one per resource, all of them the generic handlers of
//!   [`http::resource`] (create, get, list, cancel, delete over a [`http::resource::Resource`],
//!   and the registry [`http::Resources`]) on a subject's URL root, with the documented
//!   wrappers `http::stamp` stamps for [`http::plans`] and [`http::fleet_plans`] (and
//!   their charts); [`http::robots`] (the registered robots with their live state,
//!   plain handlers: robots are not jobs), [`http::shifts`] (shifts, whose revisions are
//!   fleet plans; shown by [`http::shift_view`], their OpenAPI examples in
//!   `http::shift_examples`, their Gantt chart `gantt.svg` in [`http::shift_gantt`]) and `http::live` (live robots read into plan
//!   and fleet requests when they are accepted); [`http::list`] (pages and cursors),
//!   [`http::ops`], extractors
//!   ([`http::extract`]), `Prefer: wait` (`http::wait`), API keys ([`http::auth`]), the
//!   VDA 5050 rendering of a fleet plan ([`http::vda5050`]) and of a shift
//!   ([`http::shift_vda5050`]), the
//!   one error type (problem+json, [`http::error`]), the OpenAPI document and its
//!   examples ([`http::examples`]); and the pages for people under `/ui` ([`http::ui`]:
//!   [`http::ui::view`] and `http::ui::result_view` for plans, `http::ui::fleet_view`
//!   for fleet plans, `http::ui::robots_view` for the robots page,
//!   `http::ui::shifts_view` for the shift pages, `http::ui::format`
//!   for the figures all of them show; askama
//!   templates in `templates/ui/`).
//! - [`store`]: every SQL statement (SQLite and PostgreSQL, each written once),
//!   behind the [`store::Store`] boundary:
//!   - `store::dialect` (the one part that differs between the backends: placeholders,
//!     the transaction's start, NOTIFY, time encoding), `store::columns` (a row read
//!     back by column name), `store::sqlite` and `store::postgres` (opening each, its
//!     migrations and wake-ups);
//!   - `store::subject` (a resource as one typed [`store::Subject`]), `store::kind`
//!     (the one adapter from a subject and its engine to a [`store::JobKind`], and the
//!     registry [`store::Kinds`]), `store::subjects` (any subject's rows: the one
//!     enqueue, get, list, delete) and `store::lifecycle` (any subject's state at each
//!     step of its job, written once, and the duties every kind gets: events,
//!     retention, forgotten keys, counts);
//!   - `store::queue` (the job queue with leases, on jobs of any kind) and
//!     `store::outbox` (webhook events of any kind);
//!   - the subjects: `store::plans` ([`store::Plans`], with `store::results`, a plan's
//!     result as rows) and `store::fleets` ([`store::FleetPlans`]);
//!   - `store::robots`: the registered robots and their live state, with the
//!     ingestion of the VDA 5050 listener's reports (no job, not a subject);
//!   - `store::shifts`: shifts, each a row with its document and state, changed under
//!     its lock, its revisions' fleet plans owned by it; `store::outgoing`: a shift's
//!     outgoing VDA 5050 messages, written with the state that renders them, claimed
//!     once by one replica's publisher, with the robot's reported action states;
//!   - `store::rows` (reading rows back, the same on both backends) and
//!     `store::records` (the plain data the store takes and gives).
//! - [`vda5050`]: VDA 5050 2.1 (docs/service.md): `vda5050::report` (what an accepted
//!   message of a robot says, and what the store did with it).
//!   `vda5050::actions`: the outgoing `instantActions` message and the pure rendering of
//!   a fleet plan into it ([`vda5050::render`]); `vda5050::outbound`: a shift's time
//!   line rendered by the same code, and its messages to send and what became of them;
//!   [`vda5050::publisher`]: the MQTT client that publishes the due ones
//!   (`--vda5050-publish`).
//!   The listener's part: [`vda5050::messages`] (the incoming messages, typed),
//!   [`vda5050::read`] (a message into a report, or its rejection), `vda5050::pending`
//!   (the newest report per robot between batched writes) and [`vda5050::listener`]
//!   (the MQTT client, its back-off and its counts).
//! - [`worker`]: the pool — claim a job of any kind, have its kind solve it on a
//!   blocking thread while heartbeating, write the result, requeue the jobs of dead
//!   workers.
//! - [`webhooks`]: which `notify.url` targets may be called, the signature, and the
//!   loop that delivers the outbox.
//! - [`shifts`]: the shifts' clock, ticking every active shift on every replica (the
//!   row lock makes one tick of one replica count).
//! - [`retention`]: the background sweep of every kind's finished subjects past their
//!   retention ([`store::Subject::RETAIN`]), and of old Idempotency-Keys.
//! - [`service`]: the composition root: the subjects with their engines
//!   ([`service::kinds`]), config, store, workers and HTTP wired together; graceful
//!   shutdown.
//!
//! A plan takes this path: request → validate ([`http::extract`]) → store (plan +
//! queued job in one transaction) → a worker claims it → [`model::solve`] → store →
//! `GET /plans/{id}`.
#![warn(missing_docs)]

pub mod chart;
pub mod cli;
pub mod config;
pub mod http;
pub mod model;
pub mod retention;
pub mod service;
pub mod shifts;
pub mod store;
pub mod vda5050;
pub mod webhooks;
pub mod worker;

#[cfg(test)]
mod layout_tests;
