//! What the three binaries (`plant`, `controller`, `monitor`) share: command-line flags that
//! every real-time command takes, one definition flattened into each.

use rt::{RtOverrides, WaitMode};

/// Overrides of the scenario's `[rt.<process>]` section.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct RtArgs {
    /// SCHED_FIFO priority 1..=99, overriding the scenario (0: SCHED_OTHER).
    #[arg(long)]
    pub fifo_priority: Option<i32>,
    /// Pin to this CPU.
    #[arg(long)]
    pub cpu: Option<usize>,
    /// How to wait for the peer's message: event, poll or sleep-poll.
    #[arg(long)]
    pub wait: Option<WaitMode>,
}

impl RtArgs {
    pub fn overrides(&self) -> RtOverrides {
        RtOverrides {
            fifo_priority: self.fifo_priority,
            cpu: self.cpu,
            wait: self.wait,
        }
    }
}
