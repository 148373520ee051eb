//! A whole scenario file, validated before anything starts: every section parsed (unknown keys
//! rejected), the plant and controller built from it, the timeline checked against the plant's
//! parameter names and physical limits.

use controller::{ControllerConfig, Session};
use plant::config::PlantConfig;
use plant::sim::TS;
use plant::{Arm, ArmSpec, PlantSetup};
use scenario::trajectory::Trajectory;
use scenario::{ConfigError, ScenarioFile, TimelineEntry};
use std::path::{Path, PathBuf};

pub type Scenario = ScenarioFile<PlantConfig, ControllerConfig>;

/// A scenario ready to run, for any joint count: [`Prepared::build`] makes its plant and
/// controller for the const-generic N equal to [`Prepared::joints`].
#[derive(Debug, Clone)]
pub struct Prepared {
    pub path: PathBuf,
    pub name: String,
    pub file: Scenario,
    pub traj: Trajectory,
    /// The plant's model, resolved (a URDF path is read relative to the scenario file).
    pub arm: ArmSpec,
    pub joints: usize,
    /// Command deadline after t_k at the plant, ns.
    pub budget_ns: u64,
    /// Timeline entries with their cycle k (the first sample at or after t).
    pub timeline: Vec<(u64, TimelineEntry)>,
    pub cycles: u64,
}

/// The plant and controller of a prepared scenario, for N joints.
#[derive(Debug, Clone)]
pub struct Built<const N: usize> {
    pub plant: PlantSetup<Arm<N>, N>,
    /// The controller as the controller process drives it (model: the plant's, following the
    /// timeline's parameter changes).
    pub session: Session<N>,
}

/// Loads and validates `path`.
pub fn prepare(path: &Path) -> Result<Prepared, ConfigError> {
    let file = Scenario::load(path)?;
    prepare_parsed(path, file)
}

/// Validates an already parsed scenario.
pub fn prepare_parsed(path: &Path, file: Scenario) -> Result<Prepared, ConfigError> {
    let err = |m: String| ConfigError::new(path, m);
    let traj = Trajectory::new(&file.trajectory).map_err(|e| err(format!("trajectory: {e}")))?;
    let arm = file
        .plant
        .arm_spec(&scenario::base_dir(path))
        .map_err(|e| err(format!("plant.{e}")))?;
    let joints = arm.joints();
    if traj.joints() != joints {
        return Err(err(format!(
            "trajectory: {} joints, but the plant model ({}) has {joints}",
            traj.joints(),
            arm.label()
        )));
    }
    let rt = file.rt();
    for (who, c) in [
        ("plant", &rt.plant),
        ("controller", &rt.controller),
        ("monitor", &rt.monitor),
    ] {
        c.validate().map_err(|e| err(format!("rt.{who}.{e}")))?;
    }
    let mut p = Prepared {
        path: path.to_path_buf(),
        name: file.display_name(path),
        budget_ns: file.plant.safety.budget_us.saturating_mul(1000),
        file,
        traj,
        arm,
        joints,
        timeline: Vec::new(),
        cycles: 0,
    };
    p.timeline = protocol::with_joints!(joints, N => p.check_timeline::<N>()?, else {
        return Err(err(format!(
            "plant.model: {joints} joints; this build drives 1 to {}",
            protocol::MAX_JOINTS
        )))
    });
    p.cycles = (p.file.duration_s / TS).round() as u64;
    Ok(p)
}

impl Prepared {
    /// The plant and controller for N = [`Self::joints`] joints.
    pub fn build<const N: usize>(&self) -> Result<Built<N>, ConfigError> {
        let err = |m: String| ConfigError::new(&self.path, m);
        let f = &self.file;
        let arm = self
            .arm
            .build::<N>()
            .map_err(|e| err(format!("plant.{e}")))?;
        let plant = PlantSetup::new(&f.plant, arm, &self.traj, f.duration_s, f.seed)
            .map_err(|e| err(e.to_string()))?
            .on(self.arm.engine(), &f.plant);
        let (controller, schedule) = controller::session::build_for(
            &f.controller,
            &self.traj,
            Some(plant.params.model),
            &f.timeline,
            f.plant.effort_limit,
        )
        .map_err(|e| err(e.to_string()))?;
        Ok(Built {
            plant,
            session: Session::new(controller, schedule, false),
        })
    }

    /// Builds the plant and controller (so every error shows now) and replays the timeline on
    /// the parameters, so a bad value fails now, not mid-run.
    fn check_timeline<const N: usize>(&self) -> Result<Vec<(u64, TimelineEntry)>, ConfigError> {
        let err = |m: String| ConfigError::new(&self.path, m);
        let built = self.build::<N>()?;
        let mut params = built.plant.params;
        let mut session = built.session;
        let mut timeline = Vec::new();
        for (i, e) in self.file.timeline.iter().enumerate() {
            let pairs: Vec<(&str, f64)> = e.set.iter().map(|(k, v)| (k.as_str(), *v)).collect();
            params = params
                .with(&pairs)
                .map_err(|x| err(format!("timeline[{i}].set: {x}")))?;
            if let Some(c) = &e.controller {
                session
                    .reconfigure(c)
                    .map_err(|x| err(format!("timeline[{i}].{x}")))?;
            }
            timeline.push(((e.t / TS - 1e-9).ceil().max(0.0) as u64, e.clone()));
        }
        Ok(timeline)
    }
}
