//! The plant's cycle in order, as pure steps on [`PlantSim`]: the process's 1 ms tick and the
//! lockstep simulation both run exactly these two calls, the process stamping clock times
//! between them, the lockstep leaving them 0.
//!
//! [`release`]: read the sensors at t_k; sample k to publish. [`complete`]: apply command k
//! (or, without one, the safe torque), step the arm to t_{k+1}; truth k to publish.

use crate::sim::{PlantSim, TruthState};
use crate::wire;
use dynamics::Manipulator;
use protocol::{flags, Sample, Truth};

/// What the first half of a tick leaves for the second.
#[derive(Debug, Clone, Copy)]
pub struct Released<const N: usize> {
    pub k: u64,
    pub t_k_ns: u64,
    /// When the tick woke and when the sample was published (0 in lockstep).
    pub wake_ns: u64,
    pub publish_ns: u64,
    pub sample_flags: u32,
    pub end_flag: u32,
    pub truth: TruthState<N>,
}

/// Sample k at t_k (`last`: the run's last sample, flagged END_OF_RUN).
pub fn release<M: Manipulator<N>, const N: usize>(
    sim: &mut PlantSim<M, N>,
    k: u64,
    t_k_ns: u64,
    last: bool,
) -> (Sample, Released<N>) {
    let end_flag = if last { flags::END_OF_RUN } else { 0 };
    let (m, fl) = sim.measure();
    let truth = sim.truth();
    let sample = wire::sample(k, t_k_ns, &m, fl | end_flag);
    (
        sample,
        Released {
            k,
            t_k_ns,
            wake_ns: 0,
            publish_ns: 0,
            sample_flags: fl,
            end_flag,
            truth,
        },
    )
}

/// Applies command k's torque (None: none came in time), steps the arm and returns truth k.
/// `arrival_ns` is when the command came (0: none, or lockstep); `applied_ns` is the caller's.
pub fn complete<M: Manipulator<N>, const N: usize>(
    sim: &mut PlantSim<M, N>,
    r: &Released<N>,
    cmd: Option<&[f64; N]>,
    arrival_ns: u64,
) -> Truth {
    let applied_flags = sim.advance(cmd);
    let mut t = Truth {
        k: r.k,
        t_k_ns: r.t_k_ns,
        wake_ns: r.wake_ns,
        publish_ns: r.publish_ns,
        cmd_arrival_ns: arrival_ns,
        epoch: sim.epoch(),
        misses: sim.total_misses(),
        // The sample's flags about the state at t_k belong to truth k too.
        flags: applied_flags
            | (r.sample_flags & (flags::PARAM_CHANGE | flags::OUT_OF_RANGE))
            | r.end_flag,
        ..Truth::default()
    };
    let applied = sim.applied_tau();
    wire::truth(&mut t, &r.truth, &std::array::from_fn(|j| applied[j]));
    t
}
