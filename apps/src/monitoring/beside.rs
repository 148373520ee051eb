//! The threads beside the attach loop: the timer floor (the machine's own wake-up latency,
//! measured in the same run) and the reader of the controller's settings after each switch.
//! Neither may hold up the loop that drains the four streams: each hands its results over
//! through a channel or a lock the loop only polls.

use anyhow::{anyhow, Result};
use monitor::events::EventLog;
use monitor::timing::{Timing, FLOOR};
use protocol::{PERIOD_NS, PERIOD_S};
use rt::{self, RtConfig};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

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

/// Reads the controller's settings after each switch its telemetry flags, on a thread of its
/// own (a request takes milliseconds; the monitor's loop must keep draining its streams), so
/// the report can list what each switch switched to.
pub(super) struct SettingsReader {
    tx: Option<std::sync::mpsc::Sender<u64>>,
    seen: usize,
    read: Arc<std::sync::Mutex<Vec<(u64, String)>>>,
    handle: Option<std::thread::JoinHandle<()>>,
}

impl SettingsReader {
    pub(super) fn start(dep: &str) -> Self {
        let (tx, rx) = std::sync::mpsc::channel::<u64>();
        let read = Arc::new(std::sync::Mutex::new(Vec::new()));
        let handle = {
            let (dep, read) = (dep.to_string(), read.clone());
            std::thread::spawn(move || {
                let mut client = None;
                for k in rx {
                    if client.is_none() {
                        client = transport::client::SettingsClient::connect(&dep).ok();
                    }
                    let text = match (
                        client.as_ref(),
                        transport::client::settings_request(protocol::ParamOp::Get, ""),
                    ) {
                        (Some(c), Ok(req)) => match c.request(&req, Duration::from_secs(1)) {
                            Ok(r) => {
                                let t: toml::Table =
                                    toml::from_str(protocol::read_str(&r.text)).unwrap_or_default();
                                monitor::timeline::one_line(&t)
                            }
                            Err(e) => format!("settings not read: {e}"),
                        },
                        _ => "settings not read: the controller's settings service is gone".into(),
                    };
                    read.lock().map(|mut v| v.push((k, text))).ok();
                }
            })
        };
        Self {
            tx: Some(tx),
            seen: 0,
            read,
            handle: Some(handle),
        }
    }

    pub(super) fn see(&mut self, events: &EventLog) {
        for c in events.controller_changes.iter().skip(self.seen) {
            if let Some(tx) = &self.tx {
                let _ = tx.send(c.k);
            }
        }
        self.seen = events.controller_changes.len();
    }

    /// (k, t, settings) of each switch (waits for the reads still under way: 1 s each at most).
    pub(super) fn finish(&mut self, events: &EventLog) -> Vec<(u64, f64, String)> {
        self.tx = None;
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
        let read = self.read.lock().map(|v| v.clone()).unwrap_or_default();
        events
            .controller_changes
            .iter()
            .map(|c| {
                let text = read
                    .iter()
                    .find(|(k, _)| *k == c.k)
                    .map(|(_, t)| t.clone())
                    .unwrap_or_else(|| "settings not read".into());
                (c.k, c.t, text)
            })
            .collect()
    }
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
