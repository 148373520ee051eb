//! The `[controller]` section of a scenario file.
//!
//! ```toml
//! [controller]
//! scheme = "mf"              # mf (the paper) | fd (finite differences) | pid (M̄ = I, N̄ = 0) | computed-torque | tdc | adrc
//! prefilter = { cutoff_hz = 15, order = 4 }   # low-pass q and τ before the window (default: none)
//! regressor = "position"     # position (the paper: ∫g″q) | velocity (−∫g′q̇, needs a clean q̇)
//! window_s = 0.1             # T; the window has T/Ts intervals
//! bank = [ { family = "sin", l = [4, 5, 6, 7, 8, 9, 10, 11, 12] },
//!          { family = "poly", ab = [[4, 4], [4, 6], [6, 4], [4, 8], [8, 4], [6, 6]] } ]
//! step_bound = { m = 0.02, n0 = 0.5, n1 = 10.0 }   # per 1 ms cycle
//! eig_floor = 0.05
//! max_cond = 1e8
//! gains = { pole = 20.0 }    # or { lambda_d = 60, lambda_p = 1200, lambda_i = 8000 }
//! torque_limit_nm = 1000.0
//! integral_limit = 1.0       # rad·s
//! velocity = { source = "measured" }   # or { source = "differentiator", cutoff_hz = 30, zeta = 0.8 }
//! initial_m = [1.0, 1.0]     # diagonal of M̄ before the first window (and of pid's fixed M̄)
//! ```
//!
//! `eig_floor` is relative to `initial_m` when that is given: M̄ ⪰ eig_floor · diag(initial_m).
//!
//! `initial_m` is a gain scale, not a model: the paper starts from M̄ = I for its arm, whose
//! inertias are of order 1 kg·m². A 7-joint arm's wrist has inertias of order 0.01 kg·m², and
//! M̄ = I there multiplies its feedback gains by 100, which at 1 kHz is unstable before the first
//! estimate. A number per joint of the right order (read off a data sheet, or from a slow
//! identification run) is enough; the estimator takes over after one window.

use crate::mf::{default_bank, BankEntry};
use serde::Deserialize;

/// Which controller runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Scheme {
    /// The paper: modulating-function estimation of M̄, N̄ every cycle.
    #[default]
    Mf,
    /// The same estimator fed finite-difference accelerations instead of modulating functions.
    Fd,
    /// PID with M̄ = I, N̄ = 0: the model-free bound.
    Pid,
    /// Computed torque with a nominal model (the scenario's `[plant]` model): the upper bound.
    /// Not model-free: the only scheme that reads a model, and only as its configured input.
    ComputedTorque,
    /// Time-delay control (Youcef-Toumi and Ito, 1990), a model-free baseline: M̄ is the
    /// constant diag(initial_m), and the rest of the dynamics is taken from one cycle ago,
    /// N̄ = τ_{k−1} − M̄ q̈_{k−1}, with τ_{k−1} the controller's own previous command and
    /// q̈_{k−1} = (q̇_k − q̇_{k−1}) / Ts from the velocity the law uses; `tdc_filter_hz`
    /// low-passes N̄ (2nd-order Butterworth).
    Tdc,
    /// Active disturbance rejection control (Han; Gao 2003), a model-free baseline: M̄ is the
    /// constant diag(initial_m) and N̄ = −M̄·f̂, f̂ from a linear extended state observer of
    /// bandwidth `adrc_bandwidth` on the measured q and the applied τ ([`crate::adrc`]).
    Adrc,
}

/// `[controller]`.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ControllerConfig {
    #[serde(default)]
    pub scheme: Scheme,
    #[serde(default = "default_window")]
    pub window_s: f64,
    #[serde(default = "default_bank")]
    pub bank: Vec<BankEntry>,
    #[serde(default)]
    pub step_bound: StepBound,
    #[serde(default = "default_eig_floor")]
    pub eig_floor: f64,
    #[serde(default = "default_max_cond")]
    pub max_cond: f64,
    #[serde(default)]
    pub gains: GainsConfig,
    #[serde(default = "default_torque_limit")]
    pub torque_limit_nm: f64,
    #[serde(default = "default_integral_limit")]
    pub integral_limit: f64,
    #[serde(default)]
    pub velocity: VelocityConfig,
    /// Diagonal of the initial M̄ per joint (default 1 for every joint).
    #[serde(default)]
    pub initial_m: Option<Vec<f64>>,
    /// Low-pass q and τ before the window; absent: the paper's unfiltered window.
    #[serde(default)]
    pub prefilter: Option<Prefilter>,
    /// `position` (the paper: ∫g″q) or `velocity` (−∫g′q̇ from the law's velocity).
    #[serde(default)]
    pub regressor: crate::estimator::Regressor,
    /// scheme = "mf": where N̄ comes from (the estimated M̄ is used in every case).
    #[serde(default)]
    pub n_source: NSource,
    /// scheme = "adrc" and n_source = "eso": the observer's bandwidth ω_o, rad/s (all three poles at −ω_o).
    #[serde(default = "d_adrc")]
    pub adrc_bandwidth: f64,
    /// scheme = "tdc": cutoff of the low-pass on its N̄, Hz (absent: none).
    #[serde(default)]
    pub tdc_filter_hz: Option<f64>,
}

/// Where the mf scheme's N̄ comes from.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "lowercase")]
pub enum NSource {
    /// The paper: N̄0 + N̄1·T of the window fit.
    #[default]
    Window,
    /// Time-delay estimation with the estimated M̄: N̄ = τ_{k−1} − M̄ q̈_{k−1} (q̈ from the
    /// velocity the law uses; see [`Scheme::Tdc`]).
    Tdc,
    /// An extended state observer with the estimated M̄: N̄ = −M̄ f̂ ([`crate::adrc`]).
    Eso,
}

/// `prefilter = { cutoff_hz = 40, order = 4 }`: a Butterworth low-pass on q and τ, the same on
/// both so the model still holds ([`crate::filter`]).
#[derive(Debug, Clone, Copy, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Prefilter {
    pub cutoff_hz: f64,
    #[serde(default = "d_order")]
    pub order: usize,
}

fn d_adrc() -> f64 {
    200.0
}

fn d_order() -> usize {
    4
}

impl Default for ControllerConfig {
    fn default() -> Self {
        toml::from_str("").expect("defaults parse")
    }
}

/// Bounds of the estimation increase step per 1 ms cycle.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct StepBound {
    #[serde(default = "d_m")]
    pub m: f64,
    #[serde(default = "d_n0")]
    pub n0: f64,
    #[serde(default = "d_n1")]
    pub n1: f64,
}

impl Default for StepBound {
    fn default() -> Self {
        Self {
            m: d_m(),
            n0: d_n0(),
            n1: d_n1(),
        }
    }
}

/// Gains by pole placement or given directly.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Default)]
#[serde(deny_unknown_fields)]
pub struct GainsConfig {
    pub pole: Option<f64>,
    pub lambda_d: Option<f64>,
    pub lambda_p: Option<f64>,
    pub lambda_i: Option<f64>,
}

/// Source of ė.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Default)]
#[serde(deny_unknown_fields, tag = "source", rename_all = "kebab-case")]
pub enum VelocityConfig {
    /// The plant's measured q̇.
    #[default]
    Measured,
    /// A causal differentiator of the measured q.
    Differentiator {
        #[serde(default = "d_cut")]
        cutoff_hz: f64,
        #[serde(default = "d_zeta")]
        zeta: f64,
    },
}

fn default_window() -> f64 {
    0.1
}
fn default_eig_floor() -> f64 {
    0.05
}
fn default_max_cond() -> f64 {
    1e8
}
fn default_torque_limit() -> f64 {
    1000.0
}
fn default_integral_limit() -> f64 {
    1.0
}
fn d_m() -> f64 {
    0.02
}
fn d_n0() -> f64 {
    0.5
}
fn d_n1() -> f64 {
    10.0
}
fn d_cut() -> f64 {
    30.0
}
fn d_zeta() -> f64 {
    0.8
}
