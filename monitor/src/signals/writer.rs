//! The one writer of `signals.csv`: rows are formatted and written by a thread of its own
//! ([`super::CsvStream`] on a buffered file), handed over in batches in their order, so the run
//! or the monitor's loop never formats a float. Emptied batches come back to be filled again
//! (a fresh batch would cost a page fault every 4 KB). A write error stops the writing, the
//! rows that follow are drained (the caller never blocks on a failed writer), and
//! [`CsvThread::finish`] returns the error.

use super::{CsvStream, SignalRow};
use std::path::Path;
use std::sync::mpsc;

/// Rows per batch of a live monitor: a quarter second, 256 KB a batch, so the monitor's memory
/// stays within a few MB of batches whatever the run's length.
pub const LIVE_CSV_BATCH: usize = 256;
/// Rows per batch of the lockstep, which makes rows far faster than real time.
pub const SIM_CSV_BATCH: usize = 4096;

/// Batches in flight between the caller and the thread.
const IN_FLIGHT: usize = 8;

/// `signals.csv` written on a thread of its own.
pub struct CsvThread {
    tx: Option<mpsc::SyncSender<Vec<SignalRow>>>,
    back: mpsc::Receiver<Vec<SignalRow>>,
    handle: Option<std::thread::JoinHandle<std::io::Result<u64>>>,
    batch: Vec<SignalRow>,
    batch_rows: usize,
    /// Batches allocated so far (they are recycled, never freed before the end).
    allocated: usize,
}

impl CsvThread {
    /// Creates `path` and starts the thread; rows go over in batches of `batch_rows`.
    pub fn start(path: &Path, batch_rows: usize) -> std::io::Result<Self> {
        let f = std::fs::File::create(path)?;
        let (tx, rx) = mpsc::sync_channel::<Vec<SignalRow>>(IN_FLIGHT);
        let (back_tx, back) = mpsc::sync_channel::<Vec<SignalRow>>(IN_FLIGHT);
        let handle = std::thread::Builder::new()
            .name("signals.csv".into())
            .spawn(move || {
                let mut s = CsvStream::new(std::io::BufWriter::with_capacity(1 << 20, f));
                let mut failed: Option<std::io::Error> = None;
                for mut batch in rx {
                    if failed.is_none() {
                        for r in &batch {
                            if let Err(e) = s.push(r) {
                                failed = Some(e);
                                break;
                            }
                        }
                    }
                    batch.clear();
                    // the caller may have ended and dropped `back`, or have spares enough
                    let _ = back_tx.try_send(batch);
                }
                if let Some(e) = failed {
                    return Err(e);
                }
                let rows = s.rows;
                s.finish()?;
                Ok(rows)
            })?;
        let batch_rows = batch_rows.max(1);
        Ok(Self {
            tx: Some(tx),
            back,
            handle: Some(handle),
            batch: Vec::with_capacity(batch_rows),
            batch_rows,
            allocated: 1,
        })
    }

    /// One row, in order.
    pub fn push(&mut self, r: SignalRow) {
        self.batch.push(r);
        if self.batch.len() >= self.batch_rows {
            let spare = self.back.try_recv().unwrap_or_else(|_| {
                self.allocated += 1;
                Vec::with_capacity(self.batch_rows)
            });
            let full = std::mem::replace(&mut self.batch, spare);
            if let Some(tx) = &self.tx {
                // the thread only ends when the sender is dropped: a send cannot fail before
                let _ = tx.send(full);
            }
        }
    }

    /// The heap the batches hold: they are allocated while the thread lags behind (at most
    /// the batches in flight both ways, about twice `IN_FLIGHT`), recycled, and freed at the end.
    pub fn batch_bytes(&self) -> usize {
        self.allocated * self.batch_rows * std::mem::size_of::<SignalRow>()
    }

    /// Hands over the last rows and waits for the file: the rows written, or the first error.
    pub fn finish(mut self) -> std::io::Result<u64> {
        if let Some(tx) = self.tx.take() {
            let _ = tx.send(std::mem::take(&mut self.batch));
        }
        match self.handle.take().map(|h| h.join()) {
            Some(Ok(r)) => r,
            _ => Err(std::io::Error::other("the signals.csv thread panicked")),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_across_several_batches_are_written_in_order_as_csv_stream_writes_them() {
        let dir = std::env::temp_dir().join(format!("csvthread-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let rows: Vec<SignalRow> = (0..10_000u64)
            .map(|k| {
                let mut r = SignalRow {
                    k,
                    t: k as f64 * 1e-3,
                    joints: 2,
                    ..Default::default()
                };
                r.q[0] = (k as f64 * 0.37).sin();
                r
            })
            .collect();
        // the independent writer: CsvStream into memory, one row at a time
        let mut want = CsvStream::new(Vec::new());
        for r in &rows {
            want.push(r).unwrap();
        }
        let want = want.finish().unwrap();
        for batch in [1, 7, 4096] {
            let path = dir.join(format!("b{batch}.csv"));
            let mut w = CsvThread::start(&path, batch).unwrap();
            for r in &rows {
                w.push(*r);
            }
            assert_eq!(w.finish().unwrap(), rows.len() as u64);
            assert_eq!(std::fs::read(&path).unwrap(), want, "batch {batch}");
        }
        // a file that cannot be written: the error comes back, nothing hangs
        let mut w = CsvThread::start(Path::new("/dev/full"), 16).unwrap();
        for r in rows.iter().take(5000) {
            w.push(*r);
        }
        assert!(w.finish().is_err());
    }
}
