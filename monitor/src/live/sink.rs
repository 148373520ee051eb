//! Where each joined row of a live run goes, with constant memory: the live view
//! (the last row), the plots' min/max envelope, the tracking accumulator (rows with the
//! controller's telemetry only), and `signals.csv` on disk as the rows come.

use crate::events::EventLog;
use crate::metrics::TrackingAcc;
use crate::plots::Envelope;
use crate::signals::{CsvStream, SignalRow};
use std::io::Write;

pub struct RowSink<W: Write> {
    pub last: Option<SignalRow>,
    pub env: Envelope,
    pub acc: TrackingAcc,
    /// Rows the tracking was judged on.
    pub judged: u64,
    pub csv: Option<CsvStream<W>>,
    /// The first write error of signals.csv (writing stops there; the report says so).
    pub csv_err: Option<String>,
    changes_seen: usize,
}

impl RowSink<std::io::Sink> {
    /// A sink whose rows are written to signals.csv elsewhere (`monitor sim` writes them on a
    /// thread of its own).
    pub fn without_csv(judge_after_s: f64) -> Self {
        let mut s = Self::new(std::io::sink(), judge_after_s);
        s.csv = None;
        s
    }
}

impl<W: Write> RowSink<W> {
    pub fn new(csv: W, judge_after_s: f64) -> Self {
        Self {
            last: None,
            env: Envelope::new(1000),
            acc: TrackingAcc::new(judge_after_s, 0.004),
            judged: 0,
            csv: Some(CsvStream::new(csv)),
            csv_err: None,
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
        if let Some(w) = self.csv.as_mut() {
            if let Err(e) = w.push(r) {
                self.csv_err = Some(e.to_string());
                self.csv = None;
            }
        }
        self.last = Some(*r);
    }
}
