//! The plant's 1 ms tick over its ports: the same code the `plant run` process loops on and
//! the allocation test (`apps/tests/loop_alloc.rs`) measures. The physics is
//! [`plant::PlantSim`]; what goes on the wire is [`plant::wire`]; this is the order of the
//! steps and the clock reads between them.
//!
//! A tick allocates nothing, locks nothing and logs nothing: a change of parameters arrives
//! validated from the parameter thread through a bounded channel ([`crate::params`]).

use plant::sim::{ParamSet, PlantSim, TruthState};
use plant::{wire, Arm};
use protocol::{flags, Truth};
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

/// What the first half of a tick leaves for the second.
#[derive(Debug, Clone, Copy)]
pub struct Released<const N: usize> {
    k: u64,
    t_k_ns: u64,
    wake_ns: u64,
    publish_ns: u64,
    sample_flags: u32,
    end_flag: u32,
    truth: TruthState<N>,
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
    /// read, sample k is published and the controller notified.
    pub fn release(&mut self, k: u64, t_k_ns: u64, wake_ns: u64, last: bool) -> Released<N> {
        self.stats.max_wake_ns = self.stats.max_wake_ns.max(wake_ns.saturating_sub(t_k_ns));
        if let Some(p) = &self.params {
            if let Ok(change) = p.changes.try_recv() {
                let ack = self.sim.install(change);
                let _ = p.acks.try_send(ack);
            }
        }
        self.current_k.store(k, Ordering::Relaxed);
        let end_flag = if last { flags::END_OF_RUN } else { 0 };
        let (m, fl) = self.sim.measure();
        let state = self.sim.truth();
        if let Ok(s) = self.ports.samples.loan_uninit() {
            let mut out = wire::sample(k, t_k_ns, &m, fl | end_flag);
            out.publish_ns = rt::now_ns();
            let _ = s.write_payload(out).send();
        }
        let _ = self.ports.sample_ready.notify();
        Released {
            k,
            t_k_ns,
            wake_ns,
            publish_ns: rt::now_ns(),
            sample_flags: fl,
            end_flag,
            truth: state,
        }
    }

    /// The second half: command k is waited for until the budget's deadline (the safe torque
    /// without it), the arm is stepped, truth k is published.
    pub fn complete(&mut self, r: &Released<N>) {
        let got = self.wait_command(r.k, r.t_k_ns + self.wait.budget_ns);
        let arrival = if got.is_some() { rt::now_ns() } else { 0 };
        let applied_flags = self.sim.advance(got.as_ref());
        if applied_flags & flags::MISSED != 0 {
            self.stats.misses += 1;
            self.stats.run += 1;
            self.stats.longest_miss_run = self.stats.longest_miss_run.max(self.stats.run);
        } else {
            self.stats.run = 0;
        }
        if let Ok(s) = self.ports.truth.loan_uninit() {
            let mut t = Truth {
                k: r.k,
                t_k_ns: r.t_k_ns,
                wake_ns: r.wake_ns,
                publish_ns: r.publish_ns,
                cmd_arrival_ns: arrival,
                epoch: self.sim.epoch(),
                misses: self.sim.total_misses(),
                // The sample's flags about the state at t_k belong to truth k too.
                flags: applied_flags
                    | (r.sample_flags & (flags::PARAM_CHANGE | flags::OUT_OF_RANGE))
                    | r.end_flag,
                ..Truth::default()
            };
            let applied = self.sim.applied_tau();
            wire::truth(&mut t, &r.truth, &std::array::from_fn(|j| applied[j]));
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
