//! Joining the four streams of a live run into complete cycles, strictly in k order.
//!
//! Samples, commands, telemetry and truth arrive on four subscribers, each in k order of its
//! own publisher, but not together: telemetry of cycle k may come after the truth of k + 5, and a
//! cycle the controller skipped (it answers only the newest of a backlog) has no command and no
//! telemetry at all. [`CycleJoiner`] holds partial cycles and emits each one, in increasing k,
//! once it is final:
//! - its truth is in, and
//! - for each of sample, command and telemetry: it is in, or a later k of that stream is (the
//!   publishers send in k order, so the missing one will never come), or
//! - the plant has moved `horizon` cycles past it (a stalled or dead controller): emitted
//!   without what is missing, which the cycle says.
//!
//! Everything downstream (histograms, interval logs, misses and runs, parameter epochs, phases,
//! `signals.csv`) consumes the ordered output only. A plant that restarts (k goes back to 0
//! with a later t_k) flushes the previous run's cycles first and marks the first new one.
//! Memory is bounded: at most about `horizon` partial cycles are held.

use protocol::{Command, Sample, Telemetry, Truth};
use std::collections::BTreeMap;

/// How many cycles the plant may move past a cycle before it is emitted incomplete (300 ms).
pub const DEFAULT_HORIZON: u64 = 300;

pub use crate::cycle::Cycle;

/// What the joiner dropped or noticed, for the report.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct JoinStats {
    /// Messages for a cycle already emitted (arrived after the horizon).
    pub late: u64,
    /// A second message of one stream for the same k.
    pub duplicates: u64,
    /// Partial cycles whose truth never came, dropped at the horizon.
    pub without_truth: u64,
    pub restarts: u64,
    /// Cycles emitted without their telemetry / command.
    pub without_telemetry: u64,
    pub without_command: u64,
}

impl JoinStats {
    /// The report's `join` line: every count, the zero ones too (a reader checks them).
    pub fn describe(&self) -> String {
        format!(
            "{} cycles without telemetry, {} without command, {} partial cycles without truth dropped, \
             {} late messages, {} duplicates, {} plant restarts",
            self.without_telemetry,
            self.without_command,
            self.without_truth,
            self.late,
            self.duplicates,
            self.restarts
        )
    }
}

#[derive(Debug, Clone, Default)]
struct Partial {
    truth: Option<Truth>,
    sample: Option<Sample>,
    command: Option<Command>,
    telemetry: Option<Telemetry>,
}

/// The join (see the module doc).
#[derive(Debug, Clone)]
pub struct CycleJoiner {
    horizon: u64,
    pending: BTreeMap<u64, Partial>,
    /// (k, t_k) of the last emitted cycle.
    last: Option<(u64, u64)>,
    newest_truth: Option<u64>,
    newest_sample: Option<u64>,
    newest_command: Option<u64>,
    newest_telemetry: Option<u64>,
    restart_next: bool,
    ready: std::collections::VecDeque<Cycle>,
    pub stats: JoinStats,
}

impl Default for CycleJoiner {
    fn default() -> Self {
        Self::new(DEFAULT_HORIZON)
    }
}

fn newer(slot: &mut Option<u64>, k: u64) {
    *slot = Some(slot.map_or(k, |s| s.max(k)));
}

impl CycleJoiner {
    pub fn new(horizon: u64) -> Self {
        Self {
            horizon: horizon.max(1),
            pending: BTreeMap::new(),
            last: None,
            newest_truth: None,
            newest_sample: None,
            newest_command: None,
            newest_telemetry: None,
            restart_next: false,
            ready: Default::default(),
            stats: JoinStats::default(),
        }
    }

    /// Partial cycles held (for memory tests).
    pub fn held(&self) -> usize {
        self.pending.len() + self.ready.len()
    }

    /// Whether a message of cycle k (scheduled at `t_k_ns`, when the stream carries it) still
    /// belongs to the join; handles a restarted plant.
    fn admit(&mut self, k: u64, t_k_ns: Option<u64>) -> bool {
        let Some((lk, lt)) = self.last else {
            return true;
        };
        if k > lk {
            return true;
        }
        match t_k_ns {
            // Same or earlier k at a later scheduled time: the plant started over.
            Some(t) if t > lt => {
                self.flush_into_ready();
                self.last = None;
                self.newest_truth = None;
                self.newest_sample = None;
                self.newest_command = None;
                self.newest_telemetry = None;
                self.restart_next = true;
                self.stats.restarts += 1;
                true
            }
            _ => {
                self.stats.late += 1;
                false
            }
        }
    }

    pub fn push_sample(&mut self, s: &Sample) {
        if self.admit(s.k, Some(s.t_k_ns)) {
            newer(&mut self.newest_sample, s.k);
            let p = self.pending.entry(s.k).or_default();
            if p.sample.is_some() {
                self.stats.duplicates += 1;
            } else {
                p.sample = Some(*s);
            }
        }
    }

    pub fn push_command(&mut self, c: &Command) {
        if self.admit(c.k, None) {
            newer(&mut self.newest_command, c.k);
            let p = self.pending.entry(c.k).or_default();
            if p.command.is_some() {
                self.stats.duplicates += 1;
            } else {
                p.command = Some(*c);
            }
        }
    }

    pub fn push_telemetry(&mut self, t: &Telemetry) {
        if self.admit(t.k, Some(t.t_k_ns)) {
            newer(&mut self.newest_telemetry, t.k);
            let p = self.pending.entry(t.k).or_default();
            if p.telemetry.is_some() {
                self.stats.duplicates += 1;
            } else {
                p.telemetry = Some(*t);
            }
        }
    }

    pub fn push_truth(&mut self, g: &Truth) {
        if self.admit(g.k, Some(g.t_k_ns)) {
            newer(&mut self.newest_truth, g.k);
            let p = self.pending.entry(g.k).or_default();
            if p.truth.is_some() {
                self.stats.duplicates += 1;
            } else {
                p.truth = Some(*g);
            }
        }
    }

    fn emit(&mut self, k: u64, p: Partial, truth: Truth) {
        let lost_before = self
            .last
            .map(|(lk, _)| k.saturating_sub(lk + 1))
            .unwrap_or(0);
        if p.telemetry.is_none() {
            self.stats.without_telemetry += 1;
        }
        if p.command.is_none() {
            self.stats.without_command += 1;
        }
        self.last = Some((k, truth.t_k_ns));
        let restart = std::mem::take(&mut self.restart_next);
        self.ready.push_back(Cycle {
            truth,
            sample: p.sample,
            command: p.command,
            telemetry: p.telemetry,
            lost_before,
            restart,
        });
    }

    fn flush_into_ready(&mut self) {
        while let Some((k, p)) = self.pending.pop_first() {
            match p.truth {
                Some(t) => self.emit(k, p, t),
                None => self.stats.without_truth += 1,
            }
        }
    }

    /// The next final cycle, in k order, or None while the oldest one may still complete.
    pub fn pop(&mut self) -> Option<Cycle> {
        if let Some(c) = self.ready.pop_front() {
            return Some(c);
        }
        let newest = self.newest_truth?;
        loop {
            let (&k, p) = self.pending.first_key_value()?;
            let stale = newest >= k + self.horizon;
            let Some(truth) = p.truth else {
                if stale {
                    self.pending.pop_first();
                    self.stats.without_truth += 1;
                    continue;
                }
                return None;
            };
            // A truth missing before this one may still come, unless the plant is far past it.
            if let Some((lk, _)) = self.last {
                if k > lk + 1 && newest < lk + 1 + self.horizon {
                    return None;
                }
            }
            let done =
                |have: bool, newest_of: Option<u64>| have || newest_of.is_some_and(|n| n > k);
            let complete = done(p.sample.is_some(), self.newest_sample)
                && done(p.command.is_some(), self.newest_command)
                && done(p.telemetry.is_some(), self.newest_telemetry);
            if !(complete || stale) {
                return None;
            }
            let p = self.pending.pop_first().map(|e| e.1).unwrap_or_default();
            self.emit(k, p, truth);
            return self.ready.pop_front();
        }
    }

    /// The run ended: every held cycle with a truth, in k order.
    pub fn flush(&mut self) -> Vec<Cycle> {
        self.flush_into_ready();
        self.ready.drain(..).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_join_line_names_every_count_in_its_place() {
        let st = JoinStats {
            late: 4,
            duplicates: 5,
            without_truth: 3,
            restarts: 6,
            without_telemetry: 1,
            without_command: 2,
        };
        assert_eq!(
            st.describe(),
            "1 cycles without telemetry, 2 without command, 3 partial cycles without truth \
             dropped, 4 late messages, 5 duplicates, 6 plant restarts"
        );
    }

    const T0: u64 = 1_000_000_000;

    fn truth(k: u64, epoch: u64) -> Truth {
        Truth {
            k,
            t_k_ns: T0 + k * 1_000_000,
            epoch,
            ..Truth::default()
        }
    }
    fn sample(k: u64) -> Sample {
        Sample {
            k,
            t_k_ns: T0 + k * 1_000_000,
            ..Sample::default()
        }
    }
    fn cmd(k: u64) -> Command {
        Command {
            k,
            ..Command::default()
        }
    }
    fn tel(k: u64) -> Telemetry {
        Telemetry {
            k,
            t_k_ns: T0 + k * 1_000_000,
            ..Telemetry::default()
        }
    }

    /// Feeds cycle k as a healthy loop publishes it (the controller answering).
    fn healthy(j: &mut CycleJoiner, k: u64, epoch: u64) {
        j.push_sample(&sample(k));
        j.push_command(&cmd(k));
        j.push_truth(&truth(k, epoch));
        j.push_telemetry(&tel(k));
    }

    fn drain(j: &mut CycleJoiner) -> Vec<Cycle> {
        std::iter::from_fn(|| j.pop()).collect()
    }

    #[test]
    fn cycles_the_controller_skipped_before_a_change_come_out_in_k_order() {
        // The controller misses k = 1990..1999 (no command, no telemetry); the parameter epoch
        // changes at k = 1999. Finalizing on telemetry arrival used to emit 2000.. first.
        let mut j = CycleJoiner::new(300);
        let mut out = Vec::new();
        for k in 0..3000u64 {
            let epoch = u64::from(k >= 1999);
            if (1990..2000).contains(&k) {
                j.push_sample(&sample(k));
                j.push_truth(&truth(k, epoch));
            } else {
                healthy(&mut j, k, epoch);
            }
            out.extend(drain(&mut j));
        }
        out.extend(j.flush());
        let ks: Vec<u64> = out.iter().map(Cycle::k).collect();
        assert_eq!(
            ks,
            (0..3000).collect::<Vec<_>>(),
            "every cycle once, in order"
        );
        let changes: Vec<u64> = out
            .windows(2)
            .filter(|w| w[0].truth.epoch != w[1].truth.epoch)
            .map(|w| w[1].k())
            .collect();
        assert_eq!(changes, vec![1999], "exactly one epoch change");
        // Skipped cycles are emitted as soon as a later telemetry shows they are final.
        assert_eq!(j.stats.without_telemetry, 10);
        assert!(out[1995].telemetry.is_none() && out[2000].telemetry.is_some());
    }

    #[test]
    fn reordered_arrival_across_streams_is_joined() {
        let mut j = CycleJoiner::new(300);
        // Truth of 0..5 first, then their telemetry, commands and samples in reverse.
        for k in 0..5 {
            j.push_truth(&truth(k, 0));
        }
        assert!(
            j.pop().is_none(),
            "nothing is final while its streams may still come"
        );
        for k in (0..5).rev() {
            j.push_telemetry(&tel(k));
            j.push_command(&cmd(k));
            j.push_sample(&sample(k));
        }
        let out = drain(&mut j);
        assert_eq!(
            out.iter().map(Cycle::k).collect::<Vec<_>>(),
            vec![0, 1, 2, 3, 4]
        );
        assert!(out
            .iter()
            .all(|c| c.telemetry.is_some() && c.command.is_some()));
    }

    #[test]
    fn a_1_5_s_controller_stall_is_emitted_in_order_at_the_horizon() {
        let mut j = CycleJoiner::new(300);
        let mut out = Vec::new();
        for k in 0..4000u64 {
            if (1000..2500).contains(&k) {
                // The plant ticks on and holds; nothing from the controller.
                j.push_sample(&sample(k));
                j.push_truth(&truth(k, 0));
            } else {
                healthy(&mut j, k, 0);
            }
            let got = drain(&mut j);
            // While stalled, cycles come out no later than the horizon behind the plant.
            if let Some(c) = got.last() {
                assert!(k - c.k() <= 300, "k {k}, emitted {}", c.k());
            }
            out.extend(got);
        }
        out.extend(j.flush());
        assert_eq!(out.len(), 4000);
        assert!(out.windows(2).all(|w| w[1].k() == w[0].k() + 1));
        assert_eq!(j.stats.without_telemetry, 1500);
        assert_eq!(j.stats.without_command, 1500);
    }

    #[test]
    fn duplicates_are_counted_once_and_late_messages_dropped() {
        let mut j = CycleJoiner::new(10);
        healthy(&mut j, 0, 0);
        j.push_truth(&truth(0, 0));
        j.push_telemetry(&tel(0));
        assert_eq!(j.stats.duplicates, 2);
        for k in 1..40 {
            healthy(&mut j, k, 0);
        }
        let out = drain(&mut j);
        assert_eq!(
            out.len(),
            40,
            "a cycle with all four messages is final at once"
        );
        j.push_telemetry(&tel(3));
        assert_eq!(j.stats.late, 1);
        assert!(j.flush().is_empty());
    }

    #[test]
    fn a_monitor_that_starts_late_begins_at_the_first_k_it_sees() {
        let mut j = CycleJoiner::new(300);
        for k in 5000..5010 {
            healthy(&mut j, k, 3);
        }
        let out: Vec<u64> = drain(&mut j).iter().map(Cycle::k).collect();
        assert_eq!(out, (5000..5010).collect::<Vec<_>>());
        assert_eq!(j.pop(), None);
        assert_eq!(j.stats.late, 0);
    }

    #[test]
    fn a_restarted_plant_flushes_the_old_run_and_starts_over_at_k_0() {
        let mut j = CycleJoiner::new(300);
        for k in 0..100 {
            healthy(&mut j, k, 0);
        }
        let mut out = drain(&mut j);
        // The new plant starts 1 s later, at k = 0.
        let later = |k: u64| T0 + 1_000_000_000 + k * 1_000_000;
        for k in 0..50u64 {
            j.push_sample(&Sample {
                t_k_ns: later(k),
                ..sample(k)
            });
            j.push_command(&cmd(k));
            j.push_truth(&Truth {
                t_k_ns: later(k),
                ..truth(k, 0)
            });
            j.push_telemetry(&Telemetry {
                t_k_ns: later(k),
                ..tel(k)
            });
            out.extend(drain(&mut j));
        }
        out.extend(j.flush());
        assert_eq!(out.len(), 150);
        assert_eq!(out[99].k(), 99);
        assert!(out[100].restart && out[100].k() == 0 && !out[101].restart);
        assert_eq!((j.stats.restarts, j.stats.late), (1, 0));
    }

    #[test]
    fn a_lost_truth_is_waited_for_then_counted() {
        let mut j = CycleJoiner::new(20);
        let mut out = Vec::new();
        for k in 0..100 {
            if k == 10 {
                j.push_sample(&sample(k));
                j.push_command(&cmd(k));
                j.push_telemetry(&tel(k));
            } else {
                healthy(&mut j, k, 0);
            }
            out.extend(drain(&mut j));
        }
        out.extend(j.flush());
        assert_eq!(out.len(), 99);
        assert_eq!(out[10].k(), 11);
        assert_eq!(out[10].lost_before, 1);
        assert_eq!(j.stats.without_truth, 1);
    }

    #[test]
    fn memory_is_bounded_by_the_horizon_over_a_long_stall() {
        let mut j = CycleJoiner::new(300);
        let mut max_held = 0;
        for k in 0..100_000u64 {
            j.push_truth(&truth(k, 0));
            while j.pop().is_some() {}
            max_held = max_held.max(j.held());
        }
        assert!(max_held <= 301, "held {max_held}");
    }
}
