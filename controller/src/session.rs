//! What the controller process does with its sample stream, as a pure state machine: the process
//! shell and `monitor replay` both drive exactly this, so a replay of a recorded run computes the
//! same commands bit for bit.
//!
//! Per received sample: recognize a new plant (with `persist`), let the computed-torque baseline
//! follow a flagged parameter change, observe. [`Session::control`] is then called once for the
//! newest sample of each batch the process read (it answers the newest of a backlog).

use crate::baseline::NominalSchedule;
use crate::config::{ControllerConfig, Scheme};
use crate::cycle::{Controller, Observation, Output};
use dynamics::{with_model_params, Arm};
use protocol::flags;
use scenario::{ModelSpec, ScenarioFile, Trajectory};
use std::path::Path;

/// The controller's view of a scenario file: `[plant]` only for the baseline's model.
pub type ControllerScenario = ScenarioFile<ModelSpec, ControllerConfig>;

/// Why a controller could not be built from a scenario.
#[derive(Debug, thiserror::Error)]
pub enum BuildError {
    /// The computed-torque baseline's model (`[plant]` model, its parameters, the timeline's).
    #[error("plant.model (the computed-torque baseline's): {0}")]
    Model(#[from] dynamics::ArmError),
    #[error("the computed-torque baseline's parameters: {0}")]
    Params(#[from] dynamics::ParamError),
    #[error(transparent)]
    Controller(#[from] crate::cycle::ControllerError),
}

/// The computed-torque baseline's model and its timeline, from the scenario's `[plant]` model
/// (a URDF relative to `base_dir`); None for the model-free schemes, which never read it.
pub fn nominal<const N: usize>(
    sc: &ControllerScenario,
    base_dir: &Path,
) -> Result<Option<(Arm<N>, NominalSchedule<N>)>, BuildError> {
    if sc.controller.scheme != Scheme::ComputedTorque {
        return Ok(None);
    }
    let spec = sc.plant.arm_spec(base_dir)?;
    let base = spec.build::<N>()?;
    let pairs: Vec<(&str, f64)> = sc
        .plant
        .params
        .iter()
        .map(|(n, v)| (n.as_str(), *v))
        .collect();
    let (model, _) = with_model_params(&base, &pairs)?;
    let tl: Vec<Vec<(String, f64)>> = sc.timeline.iter().map(|e| e.pairs()).collect();
    let sched = NominalSchedule::new(model, &tl)?;
    Ok(Some((model, sched)))
}

/// A fresh controller for the scenario, as the controller process builds it.
pub fn build<const N: usize>(
    sc: &ControllerScenario,
    traj: &Trajectory,
    base_dir: &Path,
) -> Result<(Controller<N>, Option<NominalSchedule<N>>), BuildError> {
    let nominal = nominal::<N>(sc, base_dir)?;
    let ctrl = Controller::new(
        &sc.controller,
        traj,
        protocol::PERIOD_S,
        nominal.as_ref().map(|n| n.0),
    )?;
    Ok((ctrl, nominal.map(|n| n.1)))
}

/// What [`Session::take`] did with a sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Took {
    Observed,
    /// A new plant: the controller started afresh, then observed it.
    Restarted {
        after_k: Option<u64>,
    },
    /// Not after the last k (a stale or repeated sample): ignored.
    Stale,
}

#[derive(Debug, Clone)]
pub struct Session<const N: usize> {
    fresh: Controller<N>,
    fresh_schedule: Option<NominalSchedule<N>>,
    ctrl: Controller<N>,
    schedule: Option<NominalSchedule<N>>,
    persist: bool,
    last_k: Option<u64>,
    plant_ended: bool,
}

impl<const N: usize> Session<N> {
    pub fn new(ctrl: Controller<N>, schedule: Option<NominalSchedule<N>>, persist: bool) -> Self {
        Self {
            fresh: ctrl.clone(),
            fresh_schedule: schedule.clone(),
            ctrl,
            schedule,
            persist,
            last_k: None,
            plant_ended: false,
        }
    }

    pub fn controller(&self) -> &Controller<N> {
        &self.ctrl
    }

    /// The last k observed.
    pub fn last_k(&self) -> Option<u64> {
        self.last_k
    }

    /// Whether the plant's last sample (END_OF_RUN) has been seen.
    pub fn plant_ended(&self) -> bool {
        self.plant_ended
    }

    /// Starts afresh (the process does so when it learns that its plant is gone).
    pub fn reset(&mut self) {
        self.ctrl = self.fresh.clone();
        self.schedule = self.fresh_schedule.clone();
        (self.last_k, self.plant_ended) = (None, false);
    }

    /// One received sample with its flags. A sample after the plant's last one, or whose k is
    /// not after the last k, comes from a new plant (it starts at k = 0): with `persist` the
    /// controller starts afresh for it; without, it is stale and ignored.
    pub fn take(&mut self, obs: &Observation<N>, sample_flags: u32) -> Took {
        let mut took = Took::Observed;
        let restarted = self.plant_ended || self.last_k.is_some_and(|lk| obs.k <= lk);
        if restarted && self.last_k.is_some() {
            if !self.persist {
                return Took::Stale;
            }
            took = Took::Restarted {
                after_k: self.last_k,
            };
            self.reset();
        }
        self.plant_ended |= sample_flags & flags::END_OF_RUN != 0;
        if sample_flags & flags::PARAM_CHANGE != 0 && self.ctrl.scheme() == Scheme::ComputedTorque {
            if let Some(m) = self.schedule.as_mut().and_then(|s| s.on_param_change()) {
                self.ctrl.set_nominal_model(m);
            }
        }
        self.ctrl.observe(obs);
        self.last_k = Some(obs.k);
        took
    }

    /// Command for the last observed sample.
    pub fn control(&mut self) -> Output<N> {
        self.ctrl.control()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use scenario::trajectory::TrajectoryConfig;

    fn session(persist: bool) -> Session<2> {
        let traj = Trajectory::new(&TrajectoryConfig::default()).unwrap();
        let c = Controller::new(&ControllerConfig::default(), &traj, 1e-3, None).unwrap();
        Session::new(c, None, persist)
    }
    fn obs(k: u64) -> Observation<2> {
        Observation {
            k,
            q: [1.5, 2.0],
            qd: [0.0; 2],
            tau: [0.1; 2],
        }
    }

    #[test]
    fn a_new_plant_restarts_with_persist_and_is_stale_without() {
        let mut s = session(true);
        for k in 0..10 {
            assert_eq!(s.take(&obs(k), 0), Took::Observed);
        }
        assert_eq!(s.take(&obs(0), 0), Took::Restarted { after_k: Some(9) });
        assert_eq!(s.last_k(), Some(0));
        // after END_OF_RUN any next sample is a new plant, even with a larger k
        s.take(&obs(1), flags::END_OF_RUN);
        assert!(s.plant_ended());
        assert_eq!(s.take(&obs(5), 0), Took::Restarted { after_k: Some(1) });
        let mut s = session(false);
        s.take(&obs(4), 0);
        assert_eq!(s.take(&obs(2), 0), Took::Stale);
        assert_eq!(s.last_k(), Some(4));
    }

    #[test]
    fn a_restarted_session_computes_what_a_fresh_one_does() {
        let mut a = session(true);
        for k in 0..300 {
            a.take(&obs(k), 0);
            a.control();
        }
        let mut b = session(true);
        for k in 0..50 {
            let o = Observation {
                k,
                q: [1.5 + k as f64 * 1e-3, 2.0],
                ..obs(k)
            };
            assert_eq!(a.take(&o, 0) == Took::Observed, k > 0);
            b.take(&o, 0);
            assert_eq!(
                a.control().tau.map(f64::to_bits),
                b.control().tau.map(f64::to_bits)
            );
        }
    }
}
