//! A whole scenario file, validated before anything starts: every section parsed (unknown keys
//! rejected), the plant and controller built from it, the timeline checked against the plant's
//! parameter names and physical limits.

use controller::{Controller, ControllerConfig};
use plant::config::PlantConfig;
use plant::sim::TS;
use plant::{Planar2, PlantSetup};
use scenario::trajectory::Trajectory;
use scenario::{ConfigError, ScenarioFile, TimelineEntry};
use std::path::{Path, PathBuf};

pub type Scenario = ScenarioFile<PlantConfig, ControllerConfig>;

/// A scenario ready to run.
#[derive(Debug, Clone)]
pub struct Prepared {
    pub path: PathBuf,
    pub name: String,
    pub file: Scenario,
    pub traj: Trajectory,
    pub plant: PlantSetup<Planar2, 2>,
    pub controller: Controller,
    /// Timeline entries with their cycle k (the first sample at or after t).
    pub timeline: Vec<(u64, TimelineEntry)>,
    pub cycles: u64,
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
    let plant = PlantSetup::planar2(&file.plant, &traj, file.duration_s, file.seed)
        .map_err(|e| err(e.to_string()))?;
    let controller = Controller::new(&file.controller, &traj, TS, Some(plant.params.model))
        .map_err(|e| err(e.to_string()))?;
    let rt = file.rt();
    for (who, c) in [
        ("plant", &rt.plant),
        ("controller", &rt.controller),
        ("monitor", &rt.monitor),
    ] {
        c.validate().map_err(|e| err(format!("rt.{who}.{e}")))?;
    }
    // Replay the timeline on the parameters so a bad value fails now, not mid-run.
    let mut params = plant.params;
    let mut timeline = Vec::new();
    for (i, e) in file.timeline.iter().enumerate() {
        let pairs: Vec<(&str, f64)> = e.set.iter().map(|(k, v)| (k.as_str(), *v)).collect();
        params = params
            .with(&pairs)
            .map_err(|x| err(format!("timeline[{i}].set: {x}")))?;
        timeline.push(((e.t / TS - 1e-9).ceil().max(0.0) as u64, e.clone()));
    }
    let cycles = (file.duration_s / TS).round() as u64;
    Ok(Prepared {
        path: path.to_path_buf(),
        name: file.display_name(path),
        file,
        traj,
        plant,
        controller,
        timeline,
        cycles,
    })
}
