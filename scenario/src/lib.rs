//! The scenario file: one TOML file that configures all three processes.
//!
//! ```toml
//! name = "paper-payload"
//! duration_s = 8.0
//! seed = 1
//! [trajectory]  # scenario::trajectory::TrajectoryConfig
//! [plant]       # plant::config::PlantConfig
//! [controller]  # controller::config::ControllerConfig
//! [rt.plant]    # RtConfig, likewise rt.controller and rt.monitor
//! [launch]      # children_outlive_monitor = false
//! [[timeline]]  # { t = 2.0, set = { ZZ1R = 8.0 } } or { t = 4.0, controller = { scheme = "tdc" } }
//! ```
//!
//! [`ScenarioFile`] is generic over the `plant` and `controller` sections so that each process
//! parses the whole file (unknown top-level keys rejected, line numbers in errors) while reading
//! only the section it owns in full; the launcher parses every section.

pub mod generate;
pub mod trajectory;

use rt::RtConfig;
use serde::de::DeserializeOwned;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
pub use trajectory::{Reference, Trajectory, TrajectoryConfig};

/// A config problem, naming the file and, where known, the key and line.
#[derive(Debug, thiserror::Error)]
#[error("{}: {message}", file.display())]
pub struct ConfigError {
    pub file: PathBuf,
    pub message: String,
}

/// `path` as seen from directory `base` (both resolved against the working directory and
/// through links first; a path that cannot be resolved is taken as given).
pub fn relative_path(path: &Path, base: &Path) -> PathBuf {
    let abs = |x: &Path| std::fs::canonicalize(x).unwrap_or_else(|_| x.to_path_buf());
    let (p, base) = (abs(path), abs(base));
    let pc: Vec<_> = p.components().collect();
    let bc: Vec<_> = base.components().collect();
    let common = pc.iter().zip(&bc).take_while(|(a, b)| a == b).count();
    let mut out = PathBuf::new();
    for _ in common..bc.len() {
        out.push("..");
    }
    for c in &pc[common..] {
        out.push(c);
    }
    out
}

/// The directory a scenario's relative paths (a URDF model) are read from: the file's own.
pub fn base_dir(path: &Path) -> PathBuf {
    path.parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."))
        .to_path_buf()
}

impl ConfigError {
    pub fn new(file: &Path, message: impl Into<String>) -> Self {
        Self {
            file: file.to_path_buf(),
            message: message.into(),
        }
    }
}

/// One timed change: at `t` (s from the start) set these plant parameters (`set`, through the
/// plant's parameter service) and/or these controller settings (`controller`, keys of
/// `[controller]`, through the controller's settings service). At least one of the two.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TimelineEntry {
    pub t: f64,
    #[serde(default)]
    pub set: BTreeMap<String, f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub controller: Option<toml::Table>,
}

/// The `[plant]` section as a process other than the plant reads it: which model, reduced to
/// which chain, with which parameter overrides. Everything else in the section is the plant's
/// and is not looked at (the plant itself rejects unknown keys).
#[derive(Debug, Clone, Deserialize, PartialEq)]
pub struct ModelSpec {
    #[serde(default = "default_model")]
    pub model: String,
    #[serde(default)]
    pub params: BTreeMap<String, f64>,
    /// Gravity of a URDF arm in its base frame (default 9.81 along −z).
    #[serde(default)]
    pub gravity: Option<[f64; 3]>,
    #[serde(default)]
    pub tip: Option<String>,
    #[serde(default)]
    pub lock: BTreeMap<String, f64>,
    #[serde(default)]
    pub armature: Option<ArmatureConfig>,
    /// Every mass-like quantity of the description times this (the plant's `mass_scale`).
    #[serde(default)]
    pub mass_scale: Option<f64>,
    /// Whether the plant saturates at the description's effort ratings (the plant's
    /// `effort_limit`; the controller's default torque limit follows it).
    #[serde(default = "yes")]
    pub effort_limit: bool,
    #[serde(flatten)]
    pub rest: toml::Table,
}

impl ModelSpec {
    /// The model this section names, reduced as it says, relative to `base_dir`.
    pub fn arm_spec(&self, base_dir: &Path) -> Result<dynamics::ArmSpec, dynamics::ArmError> {
        dynamics::ArmSpec::resolve(
            &self.model,
            base_dir,
            self.gravity,
            &chain_options(&self.tip, &self.lock, &self.armature, self.mass_scale),
            self.rest.get("engine").and_then(|v| v.as_str()),
        )
    }
}

/// `armature = 0.1` (every joint) or `armature = [0.1, 0.1, …]` (one per chain joint), kg·m².
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(untagged)]
pub enum ArmatureConfig {
    All(f64),
    PerJoint(Vec<f64>),
}

/// How the `[plant]` keys `tip`, `lock`, `armature` and `mass_scale` reduce a description.
pub fn chain_options(
    tip: &Option<String>,
    lock: &BTreeMap<String, f64>,
    armature: &Option<ArmatureConfig>,
    mass_scale: Option<f64>,
) -> dynamics::ChainOptions {
    dynamics::ChainOptions {
        tip: tip.clone(),
        lock: lock.clone(),
        armature: match armature {
            None => dynamics::Armature::None,
            Some(ArmatureConfig::All(a)) => dynamics::Armature::All(*a),
            Some(ArmatureConfig::PerJoint(v)) => dynamics::Armature::PerJoint(v.clone()),
        },
        mass_scale,
    }
}

fn default_model() -> String {
    "planar2".into()
}

fn yes() -> bool {
    true
}

impl TimelineEntry {
    /// The entry's parameter set as (name, value) pairs.
    pub fn pairs(&self) -> Vec<(String, f64)> {
        self.set.iter().map(|(n, v)| (n.clone(), *v)).collect()
    }
}

/// Real-time settings per process (`[rt.plant]`, `[rt.controller]`, `[rt.monitor]`).
#[derive(Debug, Clone, Deserialize, PartialEq, Default)]
#[serde(deny_unknown_fields)]
pub struct RtSection {
    #[serde(default = "RtConfig::plant_default")]
    pub plant: RtConfig,
    #[serde(default = "RtConfig::controller_default")]
    pub controller: RtConfig,
    #[serde(default)]
    pub monitor: RtConfig,
}

/// The whole scenario file; `P` and `C` are the plant and controller sections (or `toml::Table`
/// for a process that does not own them).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioFile<P, C> {
    /// Scenario name (default: the file stem).
    #[serde(default)]
    pub name: Option<String>,
    #[serde(default)]
    pub description: Option<String>,
    /// How long the run lasts, s.
    pub duration_s: f64,
    /// Seed of every random stream (noise, phases).
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// Tracking error is judged after this time, s (docs/design.md §7: 0.5, initial condition 1.0).
    #[serde(default = "default_judge_after")]
    pub judge_after_s: f64,
    /// iceoryx2 deployment name (default `ramp`).
    #[serde(default)]
    pub deployment: Option<String>,
    #[serde(default)]
    pub trajectory: TrajectoryConfig,
    pub plant: P,
    pub controller: C,
    #[serde(default)]
    pub rt: Option<RtSection>,
    #[serde(default)]
    pub launch: LaunchSection,
    #[serde(default)]
    pub timeline: Vec<TimelineEntry>,
}

/// `[launch]`: how `monitor run` treats the plant and controller it starts.
#[derive(Debug, Clone, Deserialize, PartialEq, Default)]
#[serde(deny_unknown_fields)]
pub struct LaunchSection {
    /// Whether the plant and controller go on when `monitor run` is killed by a signal it
    /// cannot catch (SIGKILL, a crash). Default false: they get SIGTERM from the kernel
    /// (`PR_SET_PDEATHSIG`) and stop cleanly. True keeps a loop running without its launcher,
    /// on purpose (stop it with `kill` on the pids in the deployment's directory).
    #[serde(default)]
    pub children_outlive_monitor: bool,
}

fn default_seed() -> u64 {
    1
}
/// The default `judge_after_s` (docs/design.md §7), also what `monitor attach` judges by without a scenario.
pub fn default_judge_after() -> f64 {
    0.5
}

impl<P: DeserializeOwned, C: DeserializeOwned> ScenarioFile<P, C> {
    /// Reads and parses `path`; checks the envelope (duration, timeline times).
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| ConfigError::new(path, format!("cannot read: {e}")))?;
        Self::parse(&text, path)
    }

    /// Parses `text` as if read from `path`.
    pub fn parse(text: &str, path: &Path) -> Result<Self, ConfigError> {
        let s: Self =
            toml::from_str(text).map_err(|e| ConfigError::new(path, one_line(&e.to_string())))?;
        s.check(path)?;
        Ok(s)
    }

    fn check(&self, path: &Path) -> Result<(), ConfigError> {
        if !(self.duration_s.is_finite() && self.duration_s > 0.0 && self.duration_s <= 86_400.0) {
            return Err(ConfigError::new(
                path,
                format!(
                    "duration_s: must be in (0, 86400] s, got {}",
                    self.duration_s
                ),
            ));
        }
        if !(self.judge_after_s.is_finite()
            && self.judge_after_s >= 0.0
            && self.judge_after_s < self.duration_s)
        {
            return Err(ConfigError::new(
                path,
                format!(
                    "judge_after_s: must be in [0, duration_s), got {}",
                    self.judge_after_s
                ),
            ));
        }
        if let Some(d) = &self.deployment {
            let ok = !d.is_empty()
                && d.len() <= 32
                && d.bytes()
                    .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-');
            if !ok {
                return Err(ConfigError::new(
                    path,
                    format!("deployment: {d:?} must be 1-32 of A-Z a-z 0-9 _ -"),
                ));
            }
        }
        let mut last = f64::NEG_INFINITY;
        for (i, e) in self.timeline.iter().enumerate() {
            if !(e.t.is_finite() && e.t >= 0.0 && e.t < self.duration_s) {
                return Err(ConfigError::new(
                    path,
                    format!(
                        "timeline[{i}].t: {} is outside the run [0, duration_s = {})",
                        e.t, self.duration_s
                    ),
                ));
            }
            if e.t < last {
                return Err(ConfigError::new(
                    path,
                    format!("timeline[{i}].t: entries must be in time order"),
                ));
            }
            last = e.t;
            let no_settings = e.controller.as_ref().is_none_or(|c| c.is_empty());
            if e.set.is_empty() && no_settings {
                return Err(ConfigError::new(
                    path,
                    format!(
                        "timeline[{i}]: changes nothing (give set = {{ NAME = value }} and/or \
                         controller = {{ key = value }})"
                    ),
                ));
            }
        }
        Ok(())
    }

    /// The scenario name: `name`, or the file stem.
    pub fn display_name(&self, path: &Path) -> String {
        self.name.clone().unwrap_or_else(|| {
            path.file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "scenario".into())
        })
    }

    /// Real-time settings, defaults where the file has none.
    pub fn rt(&self) -> RtSection {
        self.rt.clone().unwrap_or(RtSection {
            plant: RtConfig::plant_default(),
            controller: RtConfig::controller_default(),
            monitor: RtConfig::default(),
        })
    }
}

/// toml's errors span several lines with a source excerpt; keep them but make them one block.
fn one_line(s: &str) -> String {
    s.trim_end().to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    type Envelope = ScenarioFile<toml::Table, toml::Table>;

    #[test]
    fn unknown_top_level_key_names_key_and_line() {
        let text = "duration_s = 1.0\nplant = {}\ncontroller = {}\nbogus = 3\n";
        let err = Envelope::parse(text, Path::new("x.toml"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("x.toml"), "{err}");
        assert!(err.contains("bogus"), "{err}");
        assert!(err.contains("line 4"), "{err}");
    }

    #[test]
    fn timeline_beyond_duration_is_rejected() {
        let text = "duration_s = 1.0\nplant = {}\ncontroller = {}\n[[timeline]]\nt = 2.0\nset = { ZZ1R = 8.0 }\n";
        let err = Envelope::parse(text, Path::new("x.toml"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("timeline[0].t"), "{err}");
    }

    #[test]
    fn a_minimal_file_parses_with_defaults() {
        let s = Envelope::parse(
            "duration_s = 2.0\nplant = {}\ncontroller = {}\n",
            Path::new("a/b/minimal.toml"),
        )
        .unwrap();
        assert_eq!(s.seed, 1);
        assert_eq!(s.display_name(Path::new("a/b/minimal.toml")), "minimal");
        assert_eq!(s.trajectory, TrajectoryConfig::default());
    }
}
