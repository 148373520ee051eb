//! The plant's 1 ms tick over its ports: the same code the `plant run` process loops on and
//! the allocation test (`apps/tests/loop_alloc.rs`) measures. The physics is
//! [`plant::PlantSim`]; what goes on the wire is [`plant::wire`]; this is the order of the
//! steps and the clock reads between them.
//!
//! A tick allocates nothing, locks nothing and logs nothing: a change of parameters arrives
//! validated from the parameter thread through a bounded channel ([`crate::params`]).

use plant::sim::{ParamSet, PlantSim};
use plant::tick::{self, Released};
use plant::{wire, Arm};
use protocol::flags;
use rt::WaitMode;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender};
use std::sync::Arc;
use transport::ports::PlantPorts;

/// A validated change for the real-time loop.
pub type Change<const N: usize> = ParamSet<Arm<N>, N>;

/// The loop's end of the parameter thread: changes in, (epoch, effective k) acknowledgements out.
pub struct ParamLink<const N: usize> {
    pub changes: Receiver<Change<N>>,
    pub acks: SyncSender<(u64, u64)>,
}

/// What the loop counts for its closing line.
#[derive(Debug, Default, Clone, Copy)]
pub struct LoopStats {
    pub misses: u64,
    /// The longest run of consecutive missed cycles (K of them start the safe torque).
    pub longest_miss_run: u64,
    run: u64,
    pub max_wake_ns: u64,
}

/// How the plant waits for command k.
#[derive(Debug, Clone, Copy)]
pub struct CommandWait {
    pub mode: WaitMode,
    /// From the sample's release: past it the cycle's torque is the safe one.
    pub budget_ns: u64,
    /// Between looks in sleep-poll mode.
    pub poll_sleep_ns: u64,
}

/// The plant's loop state: its simulation, ports, parameter link and counters.
pub struct PlantLoop<const N: usize> {
    pub sim: PlantSim<Arm<N>, N>,
    pub ports: PlantPorts,
    pub stats: LoopStats,
    wait: CommandWait,
    params: Option<ParamLink<N>>,
    current_k: Arc<AtomicU64>,
}

impl<const N: usize> PlantLoop<N> {
    pub fn new(
        sim: PlantSim<Arm<N>, N>,
        ports: PlantPorts,
        wait: CommandWait,
        params: Option<ParamLink<N>>,
        current_k: Arc<AtomicU64>,
    ) -> Self {
        Self {
            sim,
            ports,
            stats: LoopStats::default(),
            wait,
            params,
            current_k,
        }
    }

    /// Cycle k, released at `t_k_ns` (absolute, CLOCK_MONOTONIC): sleeps until then, then
    /// [`release`](Self::release) and [`complete`](Self::complete). `last` marks the sample and
    /// truth of this cycle END_OF_RUN.
    pub fn tick(&mut self, k: u64, t_k_ns: u64, last: bool) {
        rt::sleep_until_ns(t_k_ns);
        let r = self.release(k, t_k_ns, rt::now_ns(), last);
        self.complete(&r);
    }

    /// The first half of cycle k: a pending parameter change is installed, the sensors are
    /// read ([`tick::release`]), sample k is published and the controller notified.
    pub fn release(&mut self, k: u64, t_k_ns: u64, wake_ns: u64, last: bool) -> Released<N> {
        self.stats.max_wake_ns = self.stats.max_wake_ns.max(wake_ns.saturating_sub(t_k_ns));
        if let Some(p) = &self.params {
            if let Ok(change) = p.changes.try_recv() {
                let ack = self.sim.install(change);
                let _ = p.acks.try_send(ack);
            }
        }
        self.current_k.store(k, Ordering::Relaxed);
        let (mut out, mut r) = tick::release(&mut self.sim, k, t_k_ns, last);
        r.wake_ns = wake_ns;
        if let Ok(s) = self.ports.samples.loan_uninit() {
            out.publish_ns = rt::now_ns();
            let _ = s.write_payload(out).send();
        }
        let _ = self.ports.sample_ready.notify();
        r.publish_ns = rt::now_ns();
        r
    }

    /// The second half: command k is waited for until the budget's deadline (the safe torque
    /// without it), the arm is stepped and truth k published ([`tick::complete`]).
    pub fn complete(&mut self, r: &Released<N>) {
        let got = self.wait_command(r.k, r.t_k_ns + self.wait.budget_ns);
        let arrival = if got.is_some() { rt::now_ns() } else { 0 };
        let mut t = tick::complete(&mut self.sim, r, got.as_ref(), arrival);
        if t.flags & flags::MISSED != 0 {
            self.stats.misses += 1;
            self.stats.run += 1;
            self.stats.longest_miss_run = self.stats.longest_miss_run.max(self.stats.run);
        } else {
            self.stats.run = 0;
        }
        if let Ok(s) = self.ports.truth.loan_uninit() {
            t.applied_ns = rt::now_ns();
            let _ = s.write_payload(t).send();
        }
    }

    /// Waits until command k is in or the deadline passes, whatever the controller does: every
    /// wait is bounded by the deadline itself, never by a peer's message. Older commands (late
    /// answers to earlier samples) are drained and dropped; a command for another joint count
    /// counts as no command.
    fn wait_command(&self, k: u64, deadline: u64) -> Option<[f64; N]> {
        loop {
            while let Ok(Some(c)) = self.ports.commands.receive() {
                if c.k == k {
                    return wire::command_torque::<N>(&c).ok();
                }
            }
            if rt::now_ns() >= deadline {
                return None;
            }
            self.ports
                .command_ready
                .wait(self.wait.mode, deadline, self.wait.poll_sleep_ns);
        }
    }
}
