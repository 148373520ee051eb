//! The thread beside the attach loop: the timer floor (the machine's own wake-up latency,
//! measured in the same run). It may not hold up the loop that drains the streams: it hands
//! its results over through a channel the loop only polls.

use anyhow::{anyhow, Result};
use monitor::timing::{Timing, FLOOR};
use protocol::{PERIOD_NS, PERIOD_S};
use rt::{self, RtConfig};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// The cyclictest-like timer floor: absolute clock_nanosleep at 1 ms, wake-up latency recorded.
/// Latencies go to the main loop through a bounded channel (a full channel drops the value and
/// counts it rather than block the timer thread).
fn timer_floor(
    cfg: RtConfig,
    stop: Arc<AtomicBool>,
    tx: std::sync::mpsc::SyncSender<(u64, u64)>,
) -> (u64, String) {
    let rep = rt::apply(&cfg);
    let mut dropped = 0u64;
    rt::timer_floor(PERIOD_NS, |k, lat| {
        if tx.try_send((k, lat)).is_err() {
            dropped += 1;
        }
        !stop.load(Ordering::Relaxed)
    });
    (dropped, rep.summary())
}

/// The monitor's timer floor as a thread, stopped through `stop`.
pub(super) struct FloorThread {
    stop: Arc<AtomicBool>,
    handle: std::thread::JoinHandle<(u64, String)>,
    rx: std::sync::mpsc::Receiver<(u64, u64)>,
}

impl FloorThread {
    pub(super) fn start(cfg: RtConfig) -> Result<Self> {
        let stop = Arc::new(AtomicBool::new(false));
        let (tx, rx) = std::sync::mpsc::sync_channel::<(u64, u64)>(65_536);
        let handle = {
            let stop = stop.clone();
            std::thread::Builder::new()
                .name("timer-floor".into())
                .spawn(move || timer_floor(cfg, stop, tx))?
        };
        Ok(Self { stop, handle, rx })
    }

    /// Moves the latencies measured so far into the FLOOR metric.
    pub(super) fn collect(&self, timing: &mut Timing) {
        Self::drain(&self.rx, timing);
    }

    fn drain(rx: &std::sync::mpsc::Receiver<(u64, u64)>, timing: &mut Timing) {
        while let Ok((k, lat)) = rx.try_recv() {
            timing.metrics[FLOOR].record(k as f64 * PERIOD_S, lat);
        }
    }

    /// Stops the thread: the setup line (its scheduling, samples dropped).
    pub(super) fn finish(self, timing: &mut Timing) -> Result<String> {
        let Self { stop, handle, rx } = self;
        stop.store(true, Ordering::Relaxed);
        let (dropped, sched) = handle
            .join()
            .map_err(|_| anyhow!("timer-floor thread panicked"))?;
        Self::drain(&rx, timing);
        Ok(if dropped > 0 {
            format!("{sched} ({dropped} samples dropped)")
        } else {
            sched
        })
    }
}
