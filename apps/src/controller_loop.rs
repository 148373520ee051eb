//! The controller's cycle over its ports: the same code the `controller run` process loops on
//! and the allocation test (`apps/tests/loop_alloc.rs`) measures. The math is
//! [`controller::Session`] (estimator, law, nominal schedule); packing is [`controller::wire`].
//!
//! A cycle allocates nothing, locks nothing and logs nothing: what a person should hear (a new
//! plant, a silent one) is returned to the shell, which prints it outside the cycle.

use controller::wire::{self, CycleTimes};
use controller::{Session, Took};
use hdrhistogram::Histogram;
use protocol::liveness::{self, Silence};
use protocol::WireError;
use protocol::{Sample, PERIOD_NS};
use rt::WaitMode;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use transport::deployment::PeerState;
use transport::ports::ControllerPorts;

/// How long the sample stream may be silent before the controller asks whether the plant lives
/// (the loop's shared rule).
pub use protocol::liveness::SILENCE_NS;

/// A sample the controller refuses to drive (another joint count, a malformed slice).
#[derive(Debug, thiserror::Error)]
#[error("sample k = {k}: {source}; refusing to drive it")]
pub struct BadSample {
    pub k: u64,
    #[source]
    pub source: WireError,
}

/// What [`ControllerLoop::receive`] took in.
#[derive(Debug, Default, Clone, Copy)]
pub struct Received {
    /// The newest sample, which gets this cycle's command, with its receive time and the time
    /// the estimator took on it.
    pub newest: Option<(Sample, u64, u64)>,
    /// A new plant started (k went back): (its first k, the last k of the one before).
    pub restarted: Option<(u64, Option<u64>)>,
}

/// The controller's loop state.
pub struct ControllerLoop<const N: usize> {
    pub session: Session<N>,
    pub ports: ControllerPorts,
    /// Estimator time per cycle and receive-to-send time, ns.
    pub h_estimate: Histogram<u64>,
    pub h_cycle: Histogram<u64>,
    pub cycles: u64,
    /// Plants driven: each first sample of a plant (the first, and each after a restart or
    /// after the last one was judged gone) counts one.
    pub plants: u64,
    last_recv: u64,
    settings: Option<(crate::settings::SettingsLink<N>, Arc<AtomicU64>)>,
}

impl<const N: usize> ControllerLoop<N> {
    pub fn new(session: Session<N>, ports: ControllerPorts) -> Self {
        Self {
            session,
            ports,
            h_estimate: rt::latency::histogram(),
            h_cycle: rt::latency::histogram(),
            cycles: 0,
            plants: 0,
            last_recv: 0,
            settings: None,
        }
    }

    /// Takes settings from the settings thread at each cycle boundary, and keeps `next_k`
    /// (the k of the next sample it will observe) for the thread's answers.
    pub fn with_settings(
        mut self,
        link: crate::settings::SettingsLink<N>,
        next_k: Arc<AtomicU64>,
    ) -> Self {
        self.settings = Some((link, next_k));
        self
    }

    /// Installs settings waiting from the settings thread (at this cycle boundary: before the
    /// next sample is observed) and acknowledges them with the k they hold from. Allocates
    /// nothing: the controllers were built on the thread, the replaced ones go back to it.
    fn take_settings(&mut self) {
        let Some((link, _)) = &self.settings else {
            return;
        };
        if let Some(mut sw) = link.poll() {
            let k = self.session.install(&mut sw);
            // the thread waits for this ack (capacity 1, one switch at a time): it cannot be full
            let _ = link.acks.try_send((k, sw));
        }
    }

    /// Takes every queued sample into the window, in order; only the newest gets a command,
    /// and so does the newest before a second gap ([`Session::opens_second_gap`]: samples lost
    /// twice between two commands, as the catch-up burst after a host stall can do), so that
    /// each command's telemetry places its one gap and the run replays digit for digit.
    pub fn receive(&mut self) -> Result<Received, BadSample> {
        self.take_settings();
        let mut r = Received::default();
        while let Ok(Some(s)) = self.ports.samples.receive() {
            let s = *s;
            if let Some((prev, recv, est_ns)) = r.newest {
                if self.session.opens_second_gap(s.k) {
                    self.respond(&prev, recv, est_ns);
                    r.newest = None;
                }
            }
            let t1 = rt::now_ns();
            let first = self.session.last_k().is_none();
            let took = self
                .session
                .take_sample(&s)
                .map_err(|source| BadSample { k: s.k, source })?;
            let est_ns = rt::now_ns() - t1;
            match took {
                Took::Observed => self.plants += u64::from(first),
                Took::Stale => continue,
                Took::Restarted { after_k } => {
                    r.restarted = Some((s.k, after_k));
                    self.last_recv = 0;
                    self.plants += 1;
                }
            }
            r.newest = Some((s, t1, est_ns));
        }
        if let (Some((_, next_k)), Some(k)) = (&self.settings, self.session.last_k()) {
            next_k.store(k + 1, Ordering::Relaxed);
        }
        Ok(r)
    }

    /// Answers sample `s` (received at `recv_ns`, `est_ns` in the estimator): command out,
    /// notify, telemetry out, histograms recorded.
    pub fn respond(&mut self, s: &Sample, recv_ns: u64, est_ns: u64) {
        let out = self.session.control();
        let mut times = CycleTimes {
            t_k_ns: s.t_k_ns,
            recv_ns,
            compute_ns: rt::now_ns(),
            send_ns: 0,
            interarrival_ns: if self.last_recv == 0 {
                0
            } else {
                recv_ns.saturating_sub(self.last_recv)
            },
            estimate_ns: est_ns,
        };
        if let Some(p) = &self.ports.commands {
            if let Ok(c) = p.loan_uninit() {
                times.send_ns = rt::now_ns();
                let _ = c.write_payload(wire::command(&out, &times)).send();
            }
        }
        let _ = self.ports.command_ready.notify();
        let sent = rt::now_ns();
        times.send_ns = sent;
        let _ = self.h_estimate.record(est_ns.max(1));
        let _ = self.h_cycle.record(sent.saturating_sub(recv_ns).max(1));
        if let Ok(t) = self.ports.telemetry.loan_uninit() {
            let _ = t.write_payload(wire::telemetry(&out, &times)).send();
        }
        self.last_recv = recv_ns;
        self.cycles += 1;
    }

    /// Waits for the next sample, at most a period (a stop signal or a dead peer is seen
    /// within one).
    pub fn wait(&self, mode: WaitMode, poll_sleep_ns: u64) {
        let now = rt::now_ns();
        let until = match mode {
            WaitMode::SleepPoll => now + poll_sleep_ns,
            _ => now + PERIOD_NS,
        };
        self.ports.sample_ready.wait(mode, until, poll_sleep_ns);
    }

    /// A new plant starts at k = 0 with a new trajectory clock: start afresh.
    pub fn reset(&mut self) {
        self.session.reset();
        self.last_recv = 0;
        if let Some((_, next_k)) = &self.settings {
            next_k.store(0, Ordering::Relaxed);
        }
    }
}

/// What the controller concludes from the sample stream's silence (decided here, printed by
/// the shell).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// Nothing to say (yet).
    Quiet,
    /// Silent for a while, but its node lives: stopped or stalled. Said once per silence.
    Stalled,
    /// Its node is gone: `died` when it did not end its run (dead node, or streams that
    /// stopped without END_OF_RUN: a dead node may already have been cleaned up by another
    /// process, so Absent alone proves nothing).
    Gone { died: bool },
}

/// The controller's view of the plant's liveness ([`protocol::liveness`]'s rules): fed the
/// sample times, asked about the plant's node only after [`SILENCE_NS`] of silence.
#[derive(Debug, Clone)]
pub struct PlantWatch {
    pub seen_plant: bool,
    silence: Silence,
    said_stalled: bool,
}

impl PlantWatch {
    pub fn new(now_ns: u64) -> Self {
        Self {
            seen_plant: false,
            silence: Silence::new(now_ns),
            said_stalled: false,
        }
    }

    /// A sample arrived at `now_ns`.
    pub fn heard(&mut self, now_ns: u64) {
        self.seen_plant = true;
        self.said_stalled = false;
        self.silence.heard(now_ns);
    }

    /// How long the stream has been silent.
    pub fn silent_ns(&self, now_ns: u64) -> u64 {
        self.silence.silent_ns(now_ns)
    }

    /// Whether to ask for the plant's node state now (and if so, marks the question asked).
    pub fn due(&mut self, now_ns: u64) -> bool {
        self.silence.due(now_ns)
    }

    /// The verdict on a silence, from the plant's node state and whether its last sample
    /// carried END_OF_RUN.
    pub fn judge(&mut self, state: PeerState, plant_ended: bool) -> Verdict {
        if !self.seen_plant {
            return Verdict::Quiet;
        }
        if state != PeerState::Alive {
            return Verdict::Gone {
                died: liveness::died(state, plant_ended),
            };
        }
        if self.said_stalled {
            Verdict::Quiet
        } else {
            self.said_stalled = true;
            Verdict::Stalled
        }
    }

    /// Forgets the plant (waiting for the next one).
    pub fn forget(&mut self) {
        self.seen_plant = false;
        self.said_stalled = false;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    #[test]
    fn a_live_silent_plant_is_said_stalled_once_per_silence() {
        let mut w = PlantWatch::new(0);
        w.heard(MS);
        assert_eq!(w.judge(PeerState::Alive, false), Verdict::Stalled);
        assert_eq!(w.judge(PeerState::Alive, false), Verdict::Quiet);
        w.heard(500 * MS);
        assert_eq!(w.judge(PeerState::Alive, false), Verdict::Stalled);
    }

    #[test]
    fn a_plant_gone_after_its_end_stopped_and_one_gone_without_died() {
        let mut w = PlantWatch::new(0);
        w.heard(MS);
        assert_eq!(
            w.judge(PeerState::Absent, true),
            Verdict::Gone { died: false }
        );
        assert_eq!(
            w.judge(PeerState::Absent, false),
            Verdict::Gone { died: true }
        );
        // A dead node is a death even with END_OF_RUN seen (it crashed while ending).
        assert_eq!(w.judge(PeerState::Dead, true), Verdict::Gone { died: true });
    }

    #[test]
    fn no_verdict_before_the_first_sample_nor_after_forgetting_the_plant() {
        let mut w = PlantWatch::new(0);
        assert_eq!(w.judge(PeerState::Absent, false), Verdict::Quiet);
        w.heard(MS);
        w.forget();
        assert_eq!(w.judge(PeerState::Dead, false), Verdict::Quiet);
        assert!(!w.seen_plant);
    }
}
