//! The lockstep simulation: plant and controller library code in one process, cycle by cycle
//! per docs/design.md §1, with no IPC and no waiting. Deterministic for a seed. It steps the
//! same cycle code the real-time processes step (the plant's tick, the controller's session,
//! the monitor's row); only the transport (memory instead of iceoryx2) and the clock (none)
//! differ.

use crate::cycle::Cycle;
use crate::observer::Observe;
use crate::scenario::{Built, Prepared};
use crate::signals::{row_of, SignalRow};
use crate::study::replay::AsRun;
use controller::wire::CycleTimes;

/// What a lockstep run produced.
#[derive(Debug, Clone)]
pub struct LockstepRun {
    pub rows: Vec<SignalRow>,
    /// (k at which the change held, the entry's index) for each timeline entry that sets
    /// plant parameters.
    pub changes: Vec<(u64, usize)>,
    /// The same for each entry that sets controller settings.
    pub controller_changes: Vec<(u64, usize)>,
    /// Cycles simulated.
    pub cycles: u64,
    /// The joint scale the controller found from its own first second of estimates (mf), at
    /// the end of the run.
    pub found_scale: Option<Vec<f64>>,
    /// The factor mf's time-delay N̄ applies to the estimated M̄ (`m_factor`, as decided).
    pub m_factor: Option<f64>,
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
    run_any(
        p,
        path,
        Rows::Keep,
        &mut |_: &Cycle, _: &SignalRow| {},
        None,
    )
}

/// [`run_noise`] keeping no rows (`LockstepRun::rows` is empty): every cycle's four messages
/// and its row, and every controller settings change, are shown to `observe` as they are made,
/// and go no further. So a run of hours takes constant memory (`monitor sim`: the live
/// monitor's [`crate::observer::Observer`]); a kept row is 1 KB, 3.6 GB an hour.
pub fn run_streamed(p: &Prepared, path: NoisePath, observe: &mut dyn Observe) -> LockstepRun {
    run_any(p, path, Rows::Drop, observe, None)
}

/// [`run_streamed`] following a live run of the same scenario ([`AsRun`], from its recording):
/// its controller sees and answers the samples the live controller saw and answered, the
/// plant applies no fresh command where the live plant missed one, and the parameter and
/// settings changes hold from the k they held from live. So a live run with misses is still
/// this lockstep's, row for row (`monitor sim --as-run`).
pub fn run_as(p: &Prepared, live: &AsRun, observe: &mut dyn Observe) -> LockstepRun {
    run_any(p, NoisePath::Everywhere, Rows::Drop, observe, Some(live))
}

/// Whether a run keeps its rows in [`LockstepRun::rows`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Rows {
    Keep,
    Drop,
}

fn run_any(
    p: &Prepared,
    path: NoisePath,
    rows: Rows,
    observe: &mut dyn Observe,
    live: Option<&AsRun>,
) -> LockstepRun {
    let empty = LockstepRun {
        rows: Vec::new(),
        changes: Vec::new(),
        controller_changes: Vec::new(),
        cycles: 0,
        found_scale: None,
        m_factor: None,
    };
    protocol::with_joints!(p.joints, N => match p.build::<N>() {
        Ok(b) => run_built(p, b, path, rows, observe, live),
        Err(_) => empty,
    }, else empty)
}

/// Runs the plant and controller built for N joints: each cycle is the plant's
/// [`plant::tick::release`] and [`plant::tick::complete`] around the controller's
/// [`controller::Session::take_sample`] and [`controller::Session::respond`], the messages
/// passed in memory instead of over iceoryx2, and the row built by the live monitor's
/// [`row_of`]. The timeline's entries are applied at their k: plant parameters installed as the
/// plant's parameter thread hands them to its loop, controller settings as the controller's
/// settings thread hands them to its loop.
fn run_built<const N: usize>(
    p: &Prepared,
    b: Built<N>,
    path: NoisePath,
    keep: Rows,
    observe: &mut dyn Observe,
    live: Option<&AsRun>,
) -> LockstepRun {
    let mut plant = plant::PlantSim::new(&b.plant);
    let mut session = b.session;
    let mut rows = match keep {
        Rows::Keep => Vec::with_capacity(p.cycles as usize),
        Rows::Drop => Vec::new(),
    };
    let mut changes = Vec::new();
    let mut controller_changes = Vec::new();
    let mut next = 0;
    // following a live run: its plant changes at the k they held from, in the timeline's order
    let mut param_ks = live.map(|l| l.param_changes.iter().copied());
    let mut next_param_k = param_ks.as_mut().and_then(|i| i.next());
    let cycles = live.map_or(p.cycles, |l| l.cycles.min(p.cycles));
    for k in 0..cycles {
        while next < p.timeline.len() {
            let entry = &p.timeline[next].1;
            let due = match live {
                None => p.timeline[next].0 <= k,
                // a controller-only entry is installed from the recording's changes below
                Some(_) if entry.set.is_empty() => true,
                Some(_) => next_param_k.is_some_and(|pk| pk <= k),
            };
            if !due {
                break;
            }
            if !entry.set.is_empty() {
                let pairs: Vec<(&str, f64)> =
                    entry.set.iter().map(|(n, v)| (n.as_str(), *v)).collect();
                // validated by prepare(): cannot fail here, but never panic on it either
                if let Ok(params) = plant.params().with(&pairs) {
                    let (_, at) = plant.install(params);
                    changes.push((at, next));
                }
                next_param_k = param_ks.as_mut().and_then(|i| i.next());
            }
            if let (Some(c), None) = (&entry.controller, live) {
                // validated by prepare() against the settings in force then
                if let Ok(at) = session.reconfigure(c) {
                    controller_changes.push((at, next));
                    observe.settings_change(at, &toml::to_string(c).unwrap_or_default());
                }
            }
            next += 1;
        }
        if let Some(text) = live.and_then(|l| l.settings_at(k)) {
            if let Ok(t) = toml::from_str::<toml::Table>(text) {
                if let Ok(at) = session.reconfigure(&t) {
                    observe.settings_change(at, text);
                }
            }
        }
        let (sample, released) =
            plant::tick::release(&mut plant, k, k * protocol::PERIOD_NS, k + 1 == p.cycles);
        let seen = live.is_none_or(|l| l.seen(k));
        if seen {
            // the sample's joint count is N: take_sample cannot refuse it
            let _ = session.take_sample(&sample);
        }
        if path == NoisePath::EstimatorOnly {
            session.set_law_q(released.truth.q.into());
        }
        let answer = (seen && live.is_none_or(|l| l.answered(k))).then(|| {
            let (_, command, telemetry) = session.respond(&CycleTimes {
                t_k_ns: sample.t_k_ns,
                ..CycleTimes::default()
            });
            (command, telemetry)
        });
        let tau = answer
            .filter(|_| !live.is_some_and(|l| l.missed(k)))
            .and_then(|(c, _)| plant::wire::command_torque::<N>(&c).ok());
        let truth = plant::tick::complete(&mut plant, &released, tau.as_ref(), 0);
        let cycle = Cycle {
            truth,
            sample: Some(sample),
            command: answer.map(|a| a.0),
            telemetry: answer.map(|a| a.1),
            lost_before: 0,
            restart: false,
        };
        let row = row_of(&cycle, k as f64 * plant::TS);
        observe.cycle(&cycle, &row);
        if keep == Rows::Keep {
            rows.push(row);
        }
    }
    LockstepRun {
        rows,
        changes,
        controller_changes,
        cycles,
        found_scale: session.controller().found_scale().map(|s| s.to_vec()),
        m_factor: session.controller().m_factor(),
    }
}
