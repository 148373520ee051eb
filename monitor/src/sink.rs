//! Where each joined row of a run goes, with constant memory, live and in lockstep alike: the
//! last row (the live view), the plots' min/max envelope and the tracking accumulator (rows with
//! the controller's telemetry only). `signals.csv` is written beside it by
//! [`crate::signals::CsvThread`].

use crate::events::EventLog;
use crate::metrics::TrackingAcc;
use crate::plots::Envelope;
use crate::signals::SignalRow;

pub struct RowSink {
    pub last: Option<SignalRow>,
    pub env: Envelope,
    pub acc: TrackingAcc,
    /// Rows the tracking was judged on.
    pub judged: u64,
    /// Rows taken.
    pub rows: u64,
    changes_seen: usize,
}

impl RowSink {
    pub fn new(judge_after_s: f64) -> Self {
        Self {
            last: None,
            env: Envelope::new(1000),
            acc: TrackingAcc::new(judge_after_s, 0.004),
            judged: 0,
            rows: 0,
            changes_seen: 0,
        }
    }

    /// One row, after `events` has seen its cycle (as [`EventLog::see`] sees it).
    pub fn push(&mut self, r: &SignalRow, events: &EventLog) {
        // A change the event log registered at this row is announced before the row.
        for c in events.changes.iter().skip(self.changes_seen) {
            self.acc.change(c.k);
        }
        self.changes_seen = events.changes.len();
        if r.flags & protocol::flags::NO_TELEMETRY == 0 {
            self.acc.push(r);
            self.judged += 1;
        }
        self.env.push(r);
        self.rows += 1;
        self.last = Some(*r);
    }
}
