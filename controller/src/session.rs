//! What the controller does with its sample stream, as a pure state machine: the one cycle
//! driver. The controller process, the lockstep simulation (`monitor sim`, `monitor results`)
//! and `monitor replay` all drive exactly this, so a replay of a recorded run computes the same
//! commands bit for bit and the lockstep is the processes' computation by construction.
//!
//! Per received sample: install new settings if any wait (a `controller set`, a timeline
//! entry: at this cycle boundary, bumplessly), recognize a new plant (with `persist`), let the
//! model follow a flagged parameter change, observe. [`Session::control`] is then called once
//! for the newest sample of each batch the process read (it answers the newest of a backlog).

use crate::baseline::NominalSchedule;
use crate::config::ControllerConfig;
use crate::cycle::{Controller, ControllerError, Observation, Output};
use crate::settings::Switch;
use crate::wire::{self, CycleTimes};
use dynamics::{with_model_params, Arm};
use protocol::{flags, Command, Sample, Telemetry, WireError};
use scenario::{ModelSpec, ScenarioFile, TimelineEntry, Trajectory};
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
    /// A timeline entry's plant parameters, replayed on the model.
    #[error("timeline: {0}")]
    Timeline(dynamics::ParamError),
    #[error(transparent)]
    Controller(#[from] crate::cycle::ControllerError),
}

/// The scenario's model, from the `[plant]` model (a URDF relative to `base_dir`) and its
/// parameters: computed torque's input. A model-free scheme never reads it; for one, a model
/// that cannot be built is None (a switch to computed torque is then refused), not an error.
pub fn nominal<const N: usize>(
    sc: &ControllerScenario,
    base_dir: &Path,
) -> Result<Option<Arm<N>>, BuildError> {
    match model::<N>(sc, base_dir) {
        Ok(m) => Ok(Some(m)),
        Err(e) if sc.controller.kind().needs_model() => Err(e),
        Err(_) => Ok(None),
    }
}

fn model<const N: usize>(sc: &ControllerScenario, base_dir: &Path) -> Result<Arm<N>, BuildError> {
    let spec = sc.plant.arm_spec(base_dir)?;
    let base = spec.build::<N>()?;
    let pairs: Vec<(&str, f64)> = sc
        .plant
        .params
        .iter()
        .map(|(n, v)| (n.as_str(), *v))
        .collect();
    Ok(with_model_params(&base, &pairs)?.0)
}

/// A fresh controller for the scenario, as the controller process builds it.
pub fn build<const N: usize>(
    sc: &ControllerScenario,
    traj: &Trajectory,
    base_dir: &Path,
) -> Result<(Controller<N>, Option<NominalSchedule<N>>), BuildError> {
    let model = nominal::<N>(sc, base_dir)?;
    build_for(
        &sc.controller,
        traj,
        model,
        &sc.timeline,
        sc.plant.effort_limit,
    )
}

/// The controller and its model's schedule for a model already built: the one place a
/// controller is made from a scenario's sections, by the controller process ([`build`]) and by
/// the lockstep (with the plant's own model). Only timeline entries that set plant parameters
/// reach the plant (and are flagged by it), so only they move the schedule.
pub fn build_for<const N: usize>(
    cfg: &ControllerConfig,
    traj: &Trajectory,
    model: Option<Arm<N>>,
    timeline: &[TimelineEntry],
    effort_limit: bool,
) -> Result<(Controller<N>, Option<NominalSchedule<N>>), BuildError> {
    let mut ctrl = Controller::new(cfg, traj, protocol::PERIOD_S, model)?;
    if !effort_limit {
        ctrl.ignore_effort_ratings();
    }
    let schedule = match model {
        Some(m) => {
            let tl: Vec<Vec<(String, f64)>> = timeline
                .iter()
                .filter(|e| !e.set.is_empty())
                .map(|e| e.pairs())
                .collect();
            Some(NominalSchedule::new(m, &tl).map_err(BuildError::Timeline)?)
        }
        None => None,
    };
    Ok((ctrl, schedule))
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

    /// The controllers for the current settings overlaid with `overlay` (for
    /// [`Session::install`]), validated as a whole. Allocates: a process calls it off its cycle
    /// (the settings thread does the same through [`crate::settings::SettingsDesk`]); it
    /// changes nothing.
    pub fn prepare(&self, overlay: &toml::Table) -> Result<Switch<N>, ControllerError> {
        let cfg = self
            .ctrl
            .settings()
            .overlaid(overlay)
            .map_err(|why| crate::cycle::invalid("", why))?;
        Switch::to(&self.fresh, &cfg)
    }

    /// Switches to prepared settings at this cycle boundary: the next sample observed is the
    /// first under them (its k is returned: last k + 1, or 0 before any sample), bumplessly
    /// ([`Controller::take_over`]). A plant that restarts later starts with them too. After
    /// the call `sw` holds the replaced controllers, for the caller to drop outside the cycle.
    /// Allocates nothing.
    pub fn install(&mut self, sw: &mut Switch<N>) -> u64 {
        self.ctrl.take_over(&mut sw.next);
        std::mem::swap(&mut self.fresh, &mut sw.fresh);
        self.last_k.map_or(0, |k| k + 1)
    }

    /// [`Session::prepare`] and [`Session::install`] at once (the lockstep's timeline): the k
    /// the settings hold from.
    pub fn reconfigure(&mut self, overlay: &toml::Table) -> Result<u64, ControllerError> {
        let mut sw = self.prepare(overlay)?;
        Ok(self.install(&mut sw))
    }

    /// Diagnostics for the lockstep's error split: the law's next evaluation uses this q
    /// ([`Controller::set_law_q`]). A real-time process never calls it.
    pub fn set_law_q(&mut self, q: [f64; N]) {
        self.ctrl.set_law_q(q);
    }

    /// The last k observed.
    pub fn last_k(&self) -> Option<u64> {
        self.last_k
    }

    /// Sample k would open a second gap since the last command: samples before it were lost
    /// (k skips past the last k + 1), and samples were lost earlier since that command too. A
    /// command's telemetry places one gap (`lost`, and `after_gap`: the samples taken since
    /// it), so the process answers its newest sample before it takes such a sample: a replay
    /// then knows which samples the controller never saw, and follows it digit for digit.
    pub fn opens_second_gap(&self, k: u64) -> bool {
        !self.plant_ended
            && self.last_k.is_some_and(|lk| k > lk.saturating_add(1))
            && self.ctrl.gap_pending()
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
        if sample_flags & flags::PARAM_CHANGE != 0 {
            if let Some(m) = self.schedule.as_mut().and_then(|s| s.on_param_change()) {
                self.ctrl.set_nominal_model(m);
            }
        }
        self.ctrl.observe_flagged(obs, sample_flags);
        self.last_k = Some(obs.k);
        took
    }

    /// Command for the last observed sample.
    pub fn control(&mut self) -> Output<N> {
        self.ctrl.control()
    }

    /// One sample off the wire: [`Session::take`] of its observation. A sample for another
    /// joint count is refused (nothing is taken).
    pub fn take_sample(&mut self, s: &Sample) -> Result<Took, WireError> {
        let obs = wire::observation::<N>(s)?;
        Ok(self.take(&obs, s.flags))
    }

    /// The command and telemetry for the last observed sample, stamped with `times` (the
    /// process's clock reads; 0 in lockstep). The command's send time is the caller's.
    pub fn respond(&mut self, times: &CycleTimes) -> (Output<N>, Command, Telemetry) {
        let out = self.ctrl.control();
        (
            out,
            wire::command(&out, times),
            wire::telemetry(&out, times),
        )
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
    fn a_second_gap_before_the_next_command_is_seen_before_it_is_taken() {
        let mut s = session(true);
        for k in 0..5 {
            s.take(&obs(k), 0);
        }
        // k = 5 and 6 lost: a first gap is not a second one
        assert!(!s.opens_second_gap(7));
        s.take(&obs(7), 0);
        // the next one in order is no gap; k = 9 after 7 is the second
        assert!(!s.opens_second_gap(8));
        assert!(s.opens_second_gap(9));
        // answered: the gap is reported, and the next gap is a first one again
        assert_eq!(s.control().lost, 2);
        assert!(!s.opens_second_gap(9));
        s.take(&obs(9), 0);
        assert!(s.opens_second_gap(11));
        // a new plant (k not after the last) is no gap
        assert!(!s.opens_second_gap(0));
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

#[cfg(test)]
mod switch_tests {
    use crate::scheme::hold::tests::{closed_loop, max_e};
    use protocol::flags;

    /// The largest per-cycle change of τ over `outs[a..b]`.
    fn max_step(outs: &[crate::Output<2>], a: usize, b: usize) -> f64 {
        (a + 1..b)
            .flat_map(|k| (0..2).map(move |j| (k, j)))
            .map(|(k, j)| (outs[k].tau[j] - outs[k - 1].tau[j]).abs())
            .fold(0.0, f64::max)
    }

    #[test]
    fn a_switch_holds_from_its_cycle_and_is_flagged_once() {
        let outs = closed_loop(
            "",
            3000,
            &[(1500, "scheme = \"tdc\"\ninitial_m = [3.0, 0.2]")],
        );
        let flagged: Vec<u64> = outs
            .iter()
            .filter(|o| o.flags & flags::SETTINGS_CHANGE != 0)
            .map(|o| o.k)
            .collect();
        assert_eq!(flagged, [1500]);
        assert_ne!(outs[1499].m_bar[(1, 1)], 0.2, "mf's estimate before");
        assert_eq!(outs[1500].m_bar[(1, 1)], 0.2, "tdc's M̄ from the switch on");
    }

    #[test]
    fn switching_schemes_does_not_kick_the_arm() {
        // mf → tdc → mf and mf → pid → mf: the command's step at each switch is of the order
        // of its ordinary per-cycle steps, and the tracking error stays small across both.
        for mid in ["scheme = \"tdc\"", "scheme = \"pid\""] {
            let back = "scheme = \"mf\"";
            let base = closed_loop("initial_m = [3.0, 0.2]", 4000, &[]);
            let outs = closed_loop("initial_m = [3.0, 0.2]", 4000, &[(1500, mid), (2500, back)]);
            for at in [1500, 2500] {
                // the step into the switch's cycle, against the same cycle without a switch
                let (step, ordinary) = (
                    max_step(&outs, at - 1, at + 1),
                    max_step(&base, at - 1, at + 1),
                );
                eprintln!(
                    "{mid}: switch at {at}: step {step:.4} Nm, without a switch {ordinary:.4} Nm"
                );
                assert!(
                    step <= 2.0 * ordinary + 0.5,
                    "{mid}: τ jumps by {step} Nm at the switch (without one: {ordinary} Nm)"
                );
            }
            let (e, e0) = (max_e(&outs, 1000), max_e(&base, 1000));
            eprintln!("{mid}: max |e| with switches {e}, without {e0}");
            assert!(e < 0.02, "{mid}: max |e| {e} across the switches");
        }
    }
}
