//! VDA 5050 2.1, the AGV–master-control interface over MQTT (docs/service.md#robots,
//! §5; docs/service.md): what the robots tell the service, read into plain reports.
//!
//! - `report`: the reports an accepted message yields (a state, a connection, a
//!   factsheet), keyed by the robot's VDA 5050 identity, and the outcome of handing one
//!   to the store. The listener makes them; the store keeps them.
//! - `messages`: the incoming messages as typed serde structs, from the standard's
//!   text; `read`: one message (topic and payload) into a report, or a rejection with
//!   its reason (the rules of docs/service.md#vda-5050-listener). Neither talks to a broker or a database.
//! - `pending`: the newest report per robot and topic between two batched writes;
//!   `listener`: the MQTT client that hears the robots and hands the store their
//!   reports.
//! - `actions`: telling the robots (docs/service.md "Telling the robots"): the outgoing
//!   `instantActions` message as typed structs, and the pure rendering of a fleet plan
//!   into the messages it implies ([`render`]); `outbound`: a shift's time line
//!   rendered the same way, and the messages it is to send with what became of them;
//!   `publisher`: the MQTT client that claims the due ones and publishes them.

mod actions;
pub mod listener;
pub mod messages;
mod outbound;
mod pending;
pub mod publisher;
pub mod read;
mod report;

pub use actions::{
    fits_wall_clock, last_s, render, render_lines, timestamp, wall_clock, Action, ActionParameter,
    Addressee, ChargeCommand, ChargeKey, DriveSpeed, EdgeSpeed, InstantActions, Outgoing,
    RenderStatus, Rendering, RobotRendering, START_CHARGING, STOP_CHARGING, VERSION,
};

pub use outbound::{
    outbound, render_shift, shift_scope, OutboundMessage, OutboundRecord, OutboundStatus,
};

pub use report::{
    ActionStateReport, BlockingType, ChargingActions, ConnectionReport, ConnectionState,
    FactsheetReport, Ingested, Report, RobotKey, StateReading, StateReport,
};
