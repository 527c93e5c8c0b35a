//! Request, result and progress types of the planning API (`docs/api.md`), with every
//! default of docs/model.md §1 next to the field that holds it.
//!
//! - `request.rs`: the request, its sections and their defaults;
//! - `objective.rs`: the objective settings (aim, calendar form, charge timing, guard);
//! - `result.rs`: the result, and the error of a solve without a plan;
//! - `progress.rs`: where a running solve is.

mod objective;
mod progress;
mod request;
mod result;

pub use objective::*;
pub use progress::*;
pub(crate) use request::map_only;
pub use request::*;
pub use result::*;

/// The name serde gives a unit variant in JSON (its `rename_all`: `time_limit`), which
/// is also its name in the database and on the pages; `None` for a value that is not
/// a unit variant.
pub fn wire_name<T: serde::Serialize>(value: &T) -> Option<String> {
    match serde_json::to_value(value) {
        Ok(serde_json::Value::String(name)) => Some(name),
        _ => None,
    }
}
