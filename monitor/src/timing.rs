//! Timing metrics of a live run, each in its own HdrHistogram (ns), with one-second interval
//! histograms for the interval log. Every latency is measured from the scheduled tick time t_k
//! (docs/design.md §1), so a stall shows up in full and cannot hide (no coordinated omission).
//!
//! Metrics: `wakeup` (plant wake − t_k), `sensor_to_actuator` (command k at the plant − t_k),
//! `estimate_solve` and `controller_cycle` (the controller's own timers), `plant_step` (the
//! plant's integration of one period, from the command's arrival to the torque applied: MuJoCo's
//! or the built-in engine's steps), `sample_interarrival`
//! (between consecutive samples at the controller), and `timer_floor` (a cyclictest-like thread in
//! the monitor: the machine's own floor in the same run).

use hdrhistogram::Histogram;
use protocol::{flags, Telemetry, Truth};
use serde::Serialize;

/// The metrics, in report order.
pub const METRICS: [&str; 7] = [
    "wakeup",
    "sensor_to_actuator",
    "estimate_solve",
    "controller_cycle",
    "plant_step",
    "sample_interarrival",
    "timer_floor",
];
pub const WAKEUP: usize = 0;
pub const S2A: usize = 1;
pub const ESTIMATE: usize = 2;
pub const CYCLE: usize = 3;
pub const PLANT_STEP: usize = 4;
pub const INTERARRIVAL: usize = 5;
pub const FLOOR: usize = 6;

pub use rt::latency::{histogram, quantiles_us};

/// One second of a metric, kept compressed (V2 + DEFLATE, a few hundred bytes): a whole
/// histogram per second would be 200 kB, 1.3 MB/s over the six metrics (the soak test).
#[derive(Debug, Clone)]
pub struct Interval {
    pub sec: u64,
    pub count: u64,
    pub max_ns: u64,
    data: Vec<u8>,
}

impl Interval {
    fn seal(sec: u64, h: &Histogram<u64>) -> Self {
        let mut data = Vec::new();
        // Serializing into a Vec cannot fail for a valid histogram; an empty `data` decodes to
        // None below rather than to a wrong histogram.
        let _ = hdrhistogram::serialization::Serializer::serialize(
            &mut hdrhistogram::serialization::V2DeflateSerializer::new(),
            h,
            &mut data,
        );
        Self {
            sec,
            count: h.len(),
            max_ns: h.max(),
            data,
        }
    }

    /// The second's histogram.
    pub fn histogram(&self) -> Option<Histogram<u64>> {
        hdrhistogram::serialization::Deserializer::new()
            .deserialize(&mut std::io::Cursor::new(&self.data))
            .ok()
    }

    /// Bytes held.
    pub fn size(&self) -> usize {
        self.data.capacity()
    }
}

/// One metric: the whole-run histogram and its per-second intervals.
#[derive(Debug, Clone)]
pub struct Metric {
    pub name: &'static str,
    pub hist: Histogram<u64>,
    /// The second being recorded.
    current: Option<(u64, Histogram<u64>)>,
    /// Completed seconds, compressed.
    sealed: Vec<Interval>,
}

impl Metric {
    fn new(name: &'static str) -> Self {
        Self {
            name,
            hist: histogram(),
            current: None,
            sealed: Vec::new(),
        }
    }

    /// Records `ns` at run time `t_s` (values clamp into the histogram's range).
    pub fn record(&mut self, t_s: f64, ns: u64) {
        let v = ns.clamp(1, self.hist.high());
        let _ = self.hist.record(v);
        let sec = t_s.max(0.0) as u64;
        match self.current.as_mut() {
            Some((s, h)) if *s == sec => {
                let _ = h.record(v);
            }
            _ => {
                if let Some((s, h)) = self.current.take() {
                    self.sealed.push(Interval::seal(s, &h));
                }
                let mut h = histogram();
                let _ = h.record(v);
                self.current = Some((sec, h));
            }
        }
    }

    /// The largest value of the second being recorded, ns (None before the first).
    pub fn recent_max_ns(&self) -> Option<u64> {
        self.current.as_ref().map(|(_, h)| h.max())
    }

    /// Every second with samples, in order (the current one sealed on the fly).
    pub fn intervals(&self) -> Vec<Interval> {
        let mut v = self.sealed.clone();
        if let Some((s, h)) = &self.current {
            v.push(Interval::seal(*s, h));
        }
        v
    }

    /// (second, max ns) of every second with samples.
    pub fn per_second_max(&self) -> Vec<(u64, u64)> {
        let mut v: Vec<(u64, u64)> = self.sealed.iter().map(|i| (i.sec, i.max_ns)).collect();
        if let Some((s, h)) = &self.current {
            v.push((*s, h.max()));
        }
        v
    }

    /// Heap bytes held by the completed seconds.
    pub fn interval_bytes(&self) -> usize {
        self.sealed.iter().map(Interval::size).sum::<usize>()
            + self.sealed.capacity() * std::mem::size_of::<Interval>()
    }

    /// Value at quantile q, µs.
    pub fn us(&self, q: f64) -> f64 {
        self.hist.value_at_quantile(q) as f64 / 1e3
    }
}

/// Sequence-number bookkeeping of one stream.
#[derive(Debug, Clone, Copy, Default, Serialize, PartialEq)]
pub struct SeqCheck {
    #[serde(skip)]
    last: Option<u64>,
    pub received: u64,
    pub lost: u64,
    pub duplicated: u64,
    pub reordered: u64,
}

impl SeqCheck {
    /// Sees sequence number k.
    pub fn see(&mut self, k: u64) {
        self.received += 1;
        match self.last {
            None => self.last = Some(k),
            Some(l) if k == l => self.duplicated += 1,
            Some(l) if k < l => self.reordered += 1,
            Some(l) => {
                self.lost += k - l - 1;
                self.last = Some(k);
            }
        }
    }
}

/// Deadline misses.
#[derive(Debug, Clone, Copy, Default, Serialize, PartialEq)]
pub struct Misses {
    pub count: u64,
    pub safe_torque_cycles: u64,
    pub longest_run: u64,
    pub longest_run_start_k: u64,
    #[serde(skip)]
    run: u64,
    #[serde(skip)]
    run_start: u64,
    #[serde(skip)]
    last_k: Option<u64>,
}

impl Misses {
    /// Sees the plant's verdict on cycle k.
    pub fn see(&mut self, k: u64, missed: bool, safe: bool) {
        let consecutive = self.last_k.map(|l| k == l + 1).unwrap_or(false);
        self.last_k = Some(k);
        if safe {
            self.safe_torque_cycles += 1;
        }
        if !missed {
            self.run = 0;
            return;
        }
        self.count += 1;
        if self.run > 0 && consecutive {
            self.run += 1;
        } else {
            self.run = 1;
            self.run_start = k;
        }
        if self.run > self.longest_run {
            self.longest_run = self.run;
            self.longest_run_start_k = self.run_start;
        }
    }
}

/// All timing of a run.
#[derive(Debug, Clone)]
pub struct Timing {
    pub metrics: Vec<Metric>,
    pub misses: Misses,
    /// Sequence checks of the four streams of a cycle ([`protocol::streams::CYCLE`], in its
    /// order) as the monitor received them.
    pub seq: [SeqCheck; 4],
    /// Worst sensor-to-actuator latency: (k, t_s, ns).
    pub worst_s2a: Option<(u64, f64, u64)>,
    /// Cycles whose command never reached the plant in time and whose send time is unknown.
    pub never_answered: u64,
    pub t0_ns: Option<u64>,
    pub cycles: u64,
    pub first_k: Option<u64>,
    pub last_k: u64,
}

impl Default for Timing {
    fn default() -> Self {
        Self {
            metrics: METRICS.iter().map(|n| Metric::new(n)).collect(),
            misses: Misses::default(),
            seq: [SeqCheck::default(); 4],
            worst_s2a: None,
            never_answered: 0,
            t0_ns: None,
            cycles: 0,
            first_k: None,
            last_k: 0,
        }
    }
}

impl Timing {
    /// Run time of t_k, s (t = 0 at the plant's k = 0).
    pub fn t_of(&self, t_k_ns: u64, k: u64) -> f64 {
        let t0 = self.t0_ns.unwrap_or(t_k_ns.saturating_sub(k * 1_000_000));
        (t_k_ns.saturating_sub(t0)) as f64 * 1e-9
    }

    /// Takes a joined cycle: the plant's truth of k, the controller's telemetry of k if it came,
    /// and the send time of command k if the monitor saw it.
    /// A cycle without clock readings (a lockstep's): its misses and whether it was answered,
    /// counted as [`Timing::add_cycle`] counts them; no latency.
    pub fn add_untimed(&mut self, truth: &Truth, answered: bool) {
        self.first_k.get_or_insert(truth.k);
        self.last_k = truth.k;
        self.cycles += 1;
        self.misses.see(
            truth.k,
            truth.flags & flags::MISSED != 0,
            truth.flags & flags::SAFE_TORQUE != 0,
        );
        if !answered {
            self.never_answered += 1;
        }
    }

    pub fn add_cycle(&mut self, truth: &Truth, tel: Option<&Telemetry>, cmd_send_ns: Option<u64>) {
        let k = truth.k;
        if self.t0_ns.is_none() {
            self.t0_ns = Some(truth.t_k_ns.saturating_sub(k * 1_000_000));
        }
        self.first_k.get_or_insert(k);
        self.last_k = k;
        self.cycles += 1;
        let t = self.t_of(truth.t_k_ns, k);
        self.metrics[WAKEUP].record(t, truth.wake_ns.saturating_sub(truth.t_k_ns));
        let missed = truth.flags & flags::MISSED != 0;
        self.misses
            .see(k, missed, truth.flags & flags::SAFE_TORQUE != 0);
        // A command that missed its budget still has a latency: when it was sent, if known.
        let arrival = if truth.cmd_arrival_ns != 0 {
            Some(truth.cmd_arrival_ns)
        } else {
            cmd_send_ns
        };
        if truth.cmd_arrival_ns != 0 && truth.applied_ns >= truth.cmd_arrival_ns {
            self.metrics[PLANT_STEP].record(t, truth.applied_ns - truth.cmd_arrival_ns);
        }
        match arrival {
            Some(a) => {
                let ns = a.saturating_sub(truth.t_k_ns);
                self.metrics[S2A].record(t, ns);
                if self.worst_s2a.map(|w| ns > w.2).unwrap_or(true) {
                    self.worst_s2a = Some((k, t, ns));
                }
            }
            None => self.never_answered += 1,
        }
        if let Some(tel) = tel {
            self.metrics[ESTIMATE].record(t, tel.estimate_ns);
            self.metrics[CYCLE].record(t, tel.cycle_ns);
            if tel.interarrival_ns > 0 {
                self.metrics[INTERARRIVAL].record(t, tel.interarrival_ns);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sequence_gaps_duplicates_and_reorders_are_counted() {
        let mut s = SeqCheck::default();
        for k in [0, 1, 2, 5, 5, 4, 6] {
            s.see(k);
        }
        assert_eq!(
            (s.received, s.lost, s.duplicated, s.reordered),
            (7, 2, 1, 1)
        );
    }

    #[test]
    fn misses_count_with_the_longest_run() {
        let mut m = Misses::default();
        let missed = [false, true, true, false, true, true, true, false, true];
        for (k, &x) in missed.iter().enumerate() {
            m.see(k as u64, x, false);
        }
        assert_eq!((m.count, m.longest_run, m.longest_run_start_k), (6, 3, 4));
    }

    #[test]
    fn percentiles_come_from_the_recorded_latencies() {
        let mut t = Timing::default();
        // 1000 cycles: arrival t_k + 40 µs, but cycle 500 arrives 5 ms late (a stall) and misses.
        for k in 0..1000u64 {
            let t_k = 1_000_000_000 + k * 1_000_000;
            let late = if k == 500 { 5_000_000 } else { 40_000 };
            let tr = Truth {
                k,
                t_k_ns: t_k,
                wake_ns: t_k + 20_000,
                cmd_arrival_ns: if k == 500 { 0 } else { t_k + late },
                flags: if k == 500 { flags::MISSED } else { 0 },
                ..Truth::default()
            };
            t.add_cycle(&tr, None, if k == 500 { Some(t_k + late) } else { None });
        }
        let s2a = &t.metrics[S2A];
        assert_eq!(s2a.hist.len(), 1000);
        assert!((s2a.us(0.5) - 40.0).abs() < 0.1, "{}", s2a.us(0.5));
        // the stall is in the tail, measured from t_k: max ≈ 5000 µs
        assert!((s2a.hist.max() as f64 / 1e3 - 5000.0).abs() < 5.0);
        assert_eq!(t.misses.count, 1);
        assert_eq!(t.worst_s2a.unwrap().0, 500);
        assert_eq!(t.metrics[WAKEUP].intervals().len(), 1);
        let h = t.metrics[WAKEUP].intervals()[0].histogram().unwrap();
        assert_eq!(
            (h.len(), h.max()),
            (t.metrics[WAKEUP].hist.len(), t.metrics[WAKEUP].hist.max())
        );
    }
}
