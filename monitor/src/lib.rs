//! The monitor: scenario validation, tracking and timing metrics, report writers and plots,
//! live observation and the offline study. Pure apart from file output; the process shell in
//! `apps` does the IPC.
//!
//! Three layers, each using only those before it:
//! - shared: one cycle ([`cycle`]), its row ([`signals`]), what a run reports ([`events`],
//!   [`metrics`], [`timing`], [`report`], [`plots`]) and the one observer that feeds them
//!   ([`observer`]), the recording ([`schema`], [`recording`])
//!   and the scenario ([`scenario`], [`timeline`]);
//! - [`live`]: watching a running loop (the join of its streams, peer liveness, the recorder
//!   thread, the Foxglove view, the terminal panel, the report sink);
//! - [`study`]: no loop at all (the lockstep simulation, replay of a recording, the results
//!   study).

pub mod cycle;
pub mod events;
pub mod metrics;
pub mod observer;
pub mod plots;
pub mod recording;
pub mod report;
pub mod scenario;
pub mod schema;
pub mod signals;
pub mod sink;
pub mod timeline;
pub mod timing;

pub mod live;
pub mod study;
