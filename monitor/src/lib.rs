//! The monitor: scenario validation, the lockstep simulation, tracking and timing metrics,
//! report writers and plots. Pure apart from file output; the process shell in `main.rs` does
//! the IPC and the live view.

pub mod events;
pub mod join;
pub mod live_view;
pub mod liveness;
pub mod lockstep;
pub mod metrics;
pub mod panel;
pub mod plots;
pub mod recording;
pub mod replay;
pub mod report;
pub mod results;
pub mod scenario;
pub mod schema;
pub mod signals;
pub mod sink;
pub mod tap;
pub mod timeline;
pub mod timing;
