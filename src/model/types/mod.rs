//! Request, result and progress types of the planning API (`docs/api.md`), with every
//! default of docs/model.md §1 next to the field that holds it.
//!
//! - `request.rs`: the request, its sections and their defaults;
//! - `result.rs`: the result, and the error of a solve without a plan;
//! - `progress.rs`: where a running solve is.

mod progress;
mod request;
mod result;

pub use progress::*;
pub(crate) use request::map_only;
pub use request::*;
pub use result::*;
