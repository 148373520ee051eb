//! The lockstep simulation: plant and controller library code in one process, cycle by cycle
//! per docs/design.md §1, with no IPC and no waiting. Deterministic for a seed. It drives exactly the
//! `PlantSim` and `Controller` that the real-time processes drive.

use crate::scenario::{Built, Prepared};
use crate::signals::{tri, SignalRow};
use controller::Observation;

/// What a lockstep run produced.
#[derive(Debug, Clone)]
pub struct LockstepRun {
    pub rows: Vec<SignalRow>,
    /// (k at which the change held, the entry's index) for each timeline entry.
    pub changes: Vec<(u64, usize)>,
    /// Cycles simulated.
    pub cycles: u64,
}

/// Where the measurement noise reaches the controller (the error split of `monitor results`). Only [`NoisePath::Everywhere`] is what a real controller gets.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum NoisePath {
    /// The estimator and the law both see the noisy measurements.
    #[default]
    Everywhere,
    /// The estimator sees the noisy measurements; the law's e uses the true q, so no noise is
    /// fed back into τ: what is left is the noise's own effect on the estimate (variance).
    EstimatorOnly,
}

/// Runs a prepared scenario to its end (an empty run if it cannot be built, which
/// [`crate::scenario::prepare`] has already ruled out).
pub fn run(p: &Prepared) -> LockstepRun {
    run_noise(p, NoisePath::Everywhere)
}

/// [`run`] with the noise reaching the controller by `path`.
pub fn run_noise(p: &Prepared, path: NoisePath) -> LockstepRun {
    let empty = LockstepRun {
        rows: Vec::new(),
        changes: Vec::new(),
        cycles: 0,
    };
    protocol::with_joints!(p.joints, N => match p.build::<N>() {
        Ok(b) => run_built(p, b, path),
        Err(_) => empty,
    }, else empty)
}

/// Runs the plant and controller built for N joints.
pub fn run_built<const N: usize>(p: &Prepared, b: Built<N>, path: NoisePath) -> LockstepRun {
    let mut plant = plant::PlantSim::new(&b.plant);
    let mut ctrl = b.controller;
    let mut rows = Vec::with_capacity(p.cycles as usize);
    let mut changes = Vec::new();
    let mut next = 0;
    for k in 0..p.cycles {
        while next < p.timeline.len() && p.timeline[next].0 <= k {
            let pairs: Vec<(&str, f64)> = p.timeline[next]
                .1
                .set
                .iter()
                .map(|(n, v)| (n.as_str(), *v))
                .collect();
            // validated by prepare(): cannot fail here, but never panic on it either
            if let Ok(params) = plant.params().with(&pairs) {
                let (_, at) = plant.install(params);
                changes.push((at, next));
                ctrl.set_nominal_model(params.model);
            }
            next += 1;
        }
        let (m, pflags) = plant.measure();
        let truth = plant.truth();
        ctrl.observe(&Observation {
            k,
            q: m.q,
            qd: m.qd,
            tau: m.tau,
        });
        if path == NoisePath::EstimatorOnly {
            ctrl.set_law_q(truth.q.into());
        }
        let out = ctrl.control();
        let applied = plant.advance(Some(&out.tau));
        let n = out.tau.len();
        let mut r = SignalRow {
            k,
            t: k as f64 * plant::TS,
            joints: n,
            cond: out.cond,
            // The last cycle is the end of the run, as the real plant flags it.
            flags: out.flags
                | pflags
                | applied
                | if k + 1 == p.cycles {
                    protocol::flags::END_OF_RUN
                } else {
                    0
                },
            epoch: plant.epoch(),
            ..SignalRow::default()
        };
        for i in 0..n {
            r.q[i] = truth.q[i];
            r.q_ref[i] = out.q_ref[i];
            r.tau[i] = out.tau[i];
            r.n_bar[i] = out.n_bar[i];
            r.n[i] = truth.n[i];
            for j in i..n {
                r.m_bar[tri(n, i, j)] = out.m_bar[(i, j)];
                r.m[tri(n, i, j)] = truth.m[(i, j)];
            }
        }
        rows.push(r);
    }
    LockstepRun {
        rows,
        changes,
        cycles: p.cycles,
    }
}
