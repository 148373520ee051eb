//! The recorder thread, the one way a run is recorded: the observer hands every message to
//! [`Tap::send`], and this thread encodes it once and writes it to `recording.mcap` and to a
//! live view. So neither a zstd chunk nor a slow disk stalls the join or the lockstep.
//!
//! Live ([`Pace::NeverWait`]), a send is a copy into a bounded queue, never a wait: if the queue
//! is ever full (the writer more than [`QUEUE`] messages behind), the message is not recorded
//! and counted; the report says how many, and replay will say the recording is incomplete. A
//! lockstep, which has no clock to keep, waits instead ([`Pace::Wait`]) and loses nothing. A
//! write error ends the recording (never the run), and the live view goes on.

use crate::recording::Recorder;
use crate::schema::{Encoded, Encoder, Wire};

/// Where the recorder thread also shows each encoded message (the Foxglove view of
/// [`crate::live::live_view`]).
pub trait Viewer: Send {
    /// Shows one message (a no-op without a client).
    fn log(&self, e: &Encoded<'_>);
    /// Clients connected now.
    fn clients(&self) -> usize;
    /// Closes the connections.
    fn stop(self: Box<Self>);
}

/// What a send does when the writer is [`QUEUE`] messages behind.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pace {
    /// Drop the message and count it (a live monitor keeps its loop's rhythm).
    NeverWait,
    /// Wait for the writer (a lockstep: nothing is lost).
    Wait,
}
use std::sync::mpsc::{sync_channel, Receiver, SyncSender, TrySendError};

/// Messages the queue holds: 2 s of the four 1 kHz streams.
pub const QUEUE: usize = 8192;

/// What the recorder thread did.
#[derive(Debug, Default)]
pub struct TapReport {
    /// Messages written to the recording (None: no recording).
    pub recorded: Option<u64>,
    /// The first recording error (the recording stops there).
    pub failed: Option<String>,
    /// Messages not recorded because the queue was full.
    pub dropped: u64,
    /// Messages logged to the live view (whether or not a client was there).
    pub served: u64,
    /// Clients connected at the end.
    pub clients: usize,
}

/// The handle the monitor's loop holds.
pub struct Tap {
    tx: Option<SyncSender<Wire>>,
    handle: Option<std::thread::JoinHandle<TapReport>>,
    dropped: u64,
    pace: Pace,
}

fn work(
    rx: Receiver<Wire>,
    mut rec: Option<Recorder>,
    live: Option<Box<dyn Viewer>>,
    offset_ns: i128,
) -> TapReport {
    let mut enc = Encoder::new(offset_ns);
    let mut rep = TapReport {
        recorded: rec.as_ref().map(|_| 0),
        ..TapReport::default()
    };
    for w in rx {
        let e = enc.encode(&w);
        if let Some(Err(err)) = rec.as_mut().map(|r| r.write(&e)) {
            rep.failed.get_or_insert(err.to_string());
            rec = None;
        }
        if let Some(l) = &live {
            l.log(&e);
            rep.served += 1;
        }
    }
    if let Some(r) = rec.take() {
        match r.finish() {
            Ok(n) => rep.recorded = Some(n),
            Err(e) => {
                rep.failed.get_or_insert(e.to_string());
            }
        }
    }
    if let Some(l) = live {
        rep.clients = l.clients();
        l.stop();
    }
    rep
}

impl Tap {
    /// Starts the thread with a recording, a live view, both or neither; `offset_ns` maps
    /// the messages' clock to the wall clock (wall − monotonic live; the wall time of k = 0 in
    /// a lockstep).
    pub fn start(
        rec: Option<Recorder>,
        live: Option<Box<dyn Viewer>>,
        offset_ns: i128,
        pace: Pace,
    ) -> std::io::Result<Self> {
        let (tx, rx) = sync_channel(QUEUE);
        let handle = std::thread::Builder::new()
            .name("recorder".into())
            .spawn(move || work(rx, rec, live, offset_ns))?;
        Ok(Self {
            tx: Some(tx),
            handle: Some(handle),
            dropped: 0,
            pace,
        })
    }

    /// Hands one message over: never waits ([`Pace::NeverWait`]), or waits for room
    /// ([`Pace::Wait`]).
    pub fn send(&mut self, w: Wire) {
        let Some(tx) = &self.tx else { return };
        let sent = match self.pace {
            Pace::NeverWait => match tx.try_send(w) {
                Ok(()) => Ok(()),
                Err(TrySendError::Full(_)) => {
                    self.dropped += 1;
                    Ok(())
                }
                Err(TrySendError::Disconnected(_)) => Err(()),
            },
            Pace::Wait => tx.send(w).map_err(|_| ()),
        };
        // The thread is gone (it cannot panic short of a bug): stop handing over.
        if sent.is_err() {
            self.tx = None;
        }
    }

    /// Sends the last messages, waits for the thread to write them and close the recording.
    pub fn finish(mut self, tail: impl IntoIterator<Item = Wire>) -> TapReport {
        if let Some(tx) = self.tx.take() {
            for w in tail {
                // Blocking here is fine: the run is over.
                if tx.send(w).is_err() {
                    break;
                }
            }
        }
        let mut rep = match self.handle.take().map(|h| h.join()) {
            Some(Ok(r)) => r,
            _ => TapReport {
                failed: Some("the recorder thread panicked".into()),
                ..TapReport::default()
            },
        };
        rep.dropped += self.dropped;
        rep
    }
}

impl Drop for Tap {
    fn drop(&mut self) {
        self.tx = None;
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::recording::Recording;
    use protocol::Sample;

    #[test]
    fn every_message_handed_over_is_recorded_in_order() {
        let dir = std::env::temp_dir().join(format!("tap-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("r.mcap");
        let mut tap = Tap::start(
            Some(Recorder::create(&path, 0, None).unwrap()),
            None,
            0,
            Pace::NeverWait,
        )
        .unwrap();
        for k in 0..20_000u64 {
            tap.send(Wire::Sample(Sample {
                k,
                n: 2,
                ..Sample::default()
            }));
            // a producer faster than any writer would fill the queue: pace it as the loop is
            if k % 1000 == 999 {
                std::thread::sleep(std::time::Duration::from_millis(20));
            }
        }
        let rep = tap.finish([]);
        assert_eq!(rep.failed, None);
        let r = Recording::open(&path).unwrap();
        // whatever was dropped is counted: recorded + dropped = sent, and the recorded are in order
        assert_eq!(rep.recorded.unwrap() + rep.dropped, 20_000);
        assert_eq!(r.samples.len() as u64, rep.recorded.unwrap());
        assert!(rep.recorded.unwrap() >= 10_000, "{rep:?}");
        assert!(r.samples.windows(2).all(|w| w[0].k < w[1].k));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_lockstep_tap_waits_for_the_writer_and_loses_nothing() {
        let dir = std::env::temp_dir().join(format!("tap-wait-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("r.mcap");
        let rec = Recorder::create(&path, 0, None).unwrap();
        let mut tap = Tap::start(Some(rec), None, 0, Pace::Wait).unwrap();
        // far faster than the writer, with no pause: a tap that dropped would lose most
        let n = 3 * QUEUE as u64;
        for k in 0..n {
            tap.send(Wire::Sample(Sample {
                k,
                n: 2,
                ..Sample::default()
            }));
        }
        let rep = tap.finish([]);
        assert_eq!((rep.failed, rep.dropped, rep.recorded), (None, 0, Some(n)));
        let r = Recording::open(&path).unwrap();
        assert_eq!(r.samples.len() as u64, n);
        assert!(r.samples.iter().zip(0..).all(|(s, k)| s.k == k));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_full_queue_drops_and_counts_instead_of_waiting() {
        // No thread drains this queue: a sender that waited would hang the test.
        let (tx, _rx) = sync_channel::<Wire>(4);
        let mut tap = Tap {
            tx: Some(tx),
            handle: None,
            dropped: 0,
            pace: Pace::NeverWait,
        };
        for k in 0..10 {
            tap.send(Wire::Sample(Sample {
                k,
                ..Sample::default()
            }));
        }
        assert_eq!(tap.dropped, 6);
        tap.tx = None;
    }
}
