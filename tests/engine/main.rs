//! The engine's tests: the planning model as a pure function, request in, result out,
//! against closed forms, brute force, the paper's figures and the CLI's contract. One
//! crate, so that the suite links HiGHS once; each file is a module.

/// The benchmarks' seeded groups shaped like paper-5 (3–19 km, 2–4 h windows).
#[path = "../../benches/common/mod.rs"]
mod common;

mod aging;
/// The life aim and the baseline guard (docs/model.md §3.5).
mod aim;
mod bruteforce;
/// The published cell models (docs/model.md §3.4).
mod cells;
/// The fitted cells' fast projection against the window-by-window run.
mod cells_fast;
mod deadline;
/// Requests at the edges: the reach ± ulps, tiny windows, equal releases (issue 34).
mod edges;
mod fidelity;
mod fleet;
/// The fleet's proven lower bound and the status it decides (docs/fleet.md §6).
mod fleet_bound;
/// Fleet tests that can fail: a brute force over assignments and serving orders, a
/// charger-unaware schedule by hand, the balance weight, independent re-costing.
mod fleet_brute;
/// Fleets under fitted cells, each robot under its own model (docs/fleet.md §3).
mod fleet_cells;
/// Charging ahead, in a shared charger's idle time (docs/fleet.md §6, step 3).
mod fleet_charges;
/// The independent feasibility checker of fleet plans (docs/fleet.md §2).
mod fleet_check;
/// The independent checker's cost of a fleet plan (docs/fleet.md §3).
mod fleet_cost;
mod fleet_rules;
/// The warm start: a plan one group away as the search's start (docs/fleet.md §6).
mod fleet_warm;
mod outcomes;
/// An independent rainflow count (four-point rule) that the fidelity and brute-force tests
/// check the engine's count against.
mod rainflow;
mod rectangle;
mod reference;
/// Shifts: revisions and their triggers (docs/fleet.md §9).
mod shift;
/// The shift simulator (docs/fleet.md §9).
mod shift_sim;
mod validation;
