//! One cycle's four messages as the monitor holds them: the live join assembles them from the
//! streams, the lockstep and replay make them in memory. The row, the events and the reports are
//! built from it whichever made it.

use protocol::{Command, Sample, Telemetry, Truth};

/// One joined cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cycle {
    pub truth: Truth,
    pub sample: Option<Sample>,
    pub command: Option<Command>,
    pub telemetry: Option<Telemetry>,
    /// Cycles between the previous emitted one and this one whose truth never arrived.
    pub lost_before: u64,
    /// The first cycle of a restarted plant.
    pub restart: bool,
}

impl Cycle {
    pub fn k(&self) -> u64 {
        self.truth.k
    }
}
