//! The `[plant]` section of a scenario file, parsed with unknown keys rejected, then validated
//! into a [`crate::setup::PlantSetup`].
//!
//! ```toml
//! [plant]
//! model = "planar2"                    # or "models/ur5.urdf", or an MJCF "….xml" (relative to the scenario)
//! engine = "mujoco"                    # or "builtin" (default: MuJoCo for MJCF, built-in otherwise)
//! gravity = [0.0, 0.0, -9.81]          # URDF arms only (the default)
//! tip = "tool0"                        # URDF: the link the chain ends at (default: found)
//! lock = { finger_joint1 = 0.04 }      # URDF: joints held at a position (others off the chain: 0)
//! armature = 0.1                       # URDF: reflected rotor inertia, kg·m² (or one per joint)
//! effort_limit = true                  # URDF: saturate the torque at <limit effort>
//! mass_scale = 1.0                     # every mass, inertia, armature, friction, effort × this
//! params = { ZZ1R = 3.9, L = 1.0 }     # overrides of the paper's values
//! q0 = [0.0, 0.0]                      # default: where the reference starts
//! qd0 = [0.0, 0.0]
//! substeps = 4                         # RK4 substeps per 1 ms (default: 4, or what stability needs)
//! [plant.noise.q]                      # likewise noise.qd, noise.tau
//! kind = "hp"                          # none | hp | white (hp30 / w30: with snr_db = 30)
//! snr_db = 30.0                        # or rms = [σ1, σ2] (absolute)
//! [plant.safety]
//! budget_us = 1000                     # command k must arrive before t_k + budget
//! max_misses = 20                      # consecutive misses before the safe torque
//! safe_damping = 5.0                   # safe torque τ = −D q̇, Nm·s/rad, every joint
//!                                      # (default: D_j = M_jj(q0) / 0.05 s, from the arm)
//! ```

use serde::Deserialize;
use std::collections::BTreeMap;

/// `[plant]`.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PlantConfig {
    /// `"planar2"` (the paper's arm) or the path of a URDF file, relative to the scenario.
    #[serde(default = "default_model")]
    pub model: String,
    /// What steps the arm: "builtin" (RK4 over the chain's own dynamics) or "mujoco" (MuJoCo,
    /// the `mujoco` build feature). Default: MuJoCo for an MJCF file, built-in otherwise.
    #[serde(default)]
    pub engine: Option<String>,
    /// Gravity in the base frame, m/s² (URDF arms only; default 9.81 along −z).
    #[serde(default)]
    pub gravity: Option<[f64; 3]>,
    /// The link a URDF chain ends at (default: the last movable joint, or where the tree
    /// branches into subtrees that move).
    #[serde(default)]
    pub tip: Option<String>,
    /// URDF joints held at a position, rad or m.
    #[serde(default)]
    pub lock: BTreeMap<String, f64>,
    /// Reflected rotor inertia added to M's diagonal, kg·m².
    #[serde(default)]
    pub armature: Option<scenario::ArmatureConfig>,
    /// Saturate each applied torque at the URDF's `<limit effort>` (flagged, counted).
    #[serde(default = "yes")]
    pub effort_limit: bool,
    /// The same arm in other units: every mass, inertia, armature, damping, friction and
    /// effort rating of the description (the planar arm: ZZ1R … FC2) times this. `params`,
    /// payloads and the timeline's values are taken as written, not scaled.
    #[serde(default)]
    pub mass_scale: Option<f64>,
    #[serde(default)]
    pub params: BTreeMap<String, f64>,
    #[serde(default)]
    pub q0: Option<Vec<f64>>,
    #[serde(default)]
    pub qd0: Option<Vec<f64>>,
    /// RK4 substeps per 1 ms; default: 4, or more where the arm's damping over its inertia
    /// needs them for RK4 to stay stable ([`crate::integrator::stable_substeps`]).
    #[serde(default)]
    pub substeps: Option<u32>,
    #[serde(default)]
    pub noise: NoiseSection,
    #[serde(default)]
    pub safety: SafetyConfig,
}

impl Default for PlantConfig {
    fn default() -> Self {
        Self {
            model: default_model(),
            engine: None,
            gravity: None,
            tip: None,
            lock: BTreeMap::new(),
            armature: None,
            effort_limit: true,
            mass_scale: None,
            params: BTreeMap::new(),
            q0: None,
            qd0: None,
            substeps: None,
            noise: NoiseSection::default(),
            safety: SafetyConfig::default(),
        }
    }
}

fn default_model() -> String {
    "planar2".into()
}

impl PlantConfig {
    /// The model this section names, resolved against `base_dir` (the scenario's directory).
    pub fn arm_spec(
        &self,
        base_dir: &std::path::Path,
    ) -> Result<dynamics::ArmSpec, dynamics::ArmError> {
        dynamics::ArmSpec::resolve(
            &self.model,
            base_dir,
            self.gravity,
            &scenario::chain_options(&self.tip, &self.lock, &self.armature, self.mass_scale),
            self.engine.as_deref(),
        )
    }
}

fn yes() -> bool {
    true
}

/// The substeps of a plant that is not told otherwise, where stability allows.
pub const DEFAULT_SUBSTEPS: u32 = 4;

/// `[plant.noise]`: one entry per measured signal.
#[derive(Debug, Clone, Deserialize, PartialEq, Default)]
#[serde(deny_unknown_fields)]
pub struct NoiseSection {
    #[serde(default)]
    pub q: NoiseConfig,
    #[serde(default)]
    pub qd: NoiseConfig,
    #[serde(default)]
    pub tau: NoiseConfig,
}

/// The noise kinds of docs/design.md §6.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "lowercase")]
pub enum NoiseKindConfig {
    #[default]
    None,
    /// Half a sinusoid, half Gaussian noise through a 150 Hz high-pass (power shares).
    Hp,
    /// Gaussian white noise.
    White,
    /// `hp` at SNR 30 dB (the paper's).
    Hp30,
    /// `white` at SNR 30 dB.
    W30,
}

/// Noise of one signal.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct NoiseConfig {
    /// `none`, `hp`, `white`, or the presets `hp30` / `w30` (SNR 30 dB unless given).
    #[serde(default)]
    pub kind: NoiseKindConfig,
    /// SNR against the clean reference signal, dB.
    #[serde(default)]
    pub snr_db: Option<f64>,
    /// Absolute RMS per joint (instead of snr_db).
    #[serde(default)]
    pub rms: Option<Vec<f64>>,
    /// Sinusoid frequency of `hp` noise, Hz (default 173 on q and q̇, 211 on τ).
    #[serde(default)]
    pub sin_hz: Option<f64>,
    /// High-pass corner of `hp` noise, Hz.
    #[serde(default = "default_hp")]
    pub hp_hz: f64,
    /// Quantization step (encoder resolution), in the signal's unit; 0: none.
    #[serde(default)]
    pub quantum: f64,
}

impl Default for NoiseConfig {
    fn default() -> Self {
        Self {
            kind: NoiseKindConfig::None,
            snr_db: None,
            rms: None,
            sin_hz: None,
            hp_hz: default_hp(),
            quantum: 0.0,
        }
    }
}

fn default_hp() -> f64 {
    150.0
}

/// `[plant.safety]`, docs/design.md §1.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SafetyConfig {
    #[serde(default = "default_budget")]
    pub budget_us: u64,
    #[serde(default = "default_max_misses")]
    pub max_misses: u32,
    /// D of the safe torque τ = −D q̇, Nm·s/rad, one value for every joint. Absent: each
    /// joint's own, [`crate::setup::SAFE_BRAKE_TIME_S`] of its inertia at q0.
    #[serde(default)]
    pub safe_damping: Option<f64>,
}

impl Default for SafetyConfig {
    fn default() -> Self {
        Self {
            budget_us: default_budget(),
            max_misses: default_max_misses(),
            safe_damping: None,
        }
    }
}

fn default_budget() -> u64 {
    1000
}
fn default_max_misses() -> u32 {
    20
}
