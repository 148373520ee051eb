//! Controller schemes as parts: each computes, every cycle, the M̄ and N̄ that the shared law of
//! eq. (3) uses, τ = M̄ (q̈_ref − λd ė − λp e − λi ∫e) + N̄ ([`crate::law`]).
//!
//! A scheme is one file here: its settings (implementing [`Settings`]) and a [`Part`] built
//! from them, declared by one line of [`schemes!`](SchemeConfig). The cycle
//! ([`crate::cycle::Controller`]) owns what every scheme shares: sanitizing the sample, filling
//! gaps, the velocity the law uses, the law and its integral, the torque applied over the last
//! period. Adding a scheme is one new file and one line in the `schemes!` list here
//! (docs/design.md §11); what several schemes share is in [`shared`], not in each other.

pub mod shared;

use crate::estimator::EstimateReport;
use crate::observation::Observation;
use dynamics::Arm;
use nalgebra::{SMatrix, SVector};
use serde::{Deserialize, Serialize};

/// M̄ and N̄ at the newest sample: what the law needs from a scheme.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Terms<const N: usize> {
    pub m_bar: SMatrix<f64, N, N>,
    pub n_bar: SVector<f64, N>,
}

/// Sample k as the cycle hands it to a scheme.
#[derive(Debug, Clone, Copy)]
pub struct Step<'a, const N: usize> {
    /// Sample k, sanitized (finite), with the velocity the law uses.
    pub obs: &'a Observation<N>,
    /// The sample before it (None for the first, and after a restart).
    pub prev: Option<&'a Observation<N>>,
    /// The torque applied over [t_{k−1}, t_k): the controller's own command for k − 1 when
    /// there was one, else the measured τ of sample k.
    pub applied: SVector<f64, N>,
    /// The sample period, s.
    pub ts: f64,
}

/// What a scheme is given when it is built.
#[derive(Debug, Clone, Copy)]
pub struct Context<'a, const N: usize> {
    pub ts: f64,
    /// diag(initial_m) (I without one, until commissioning sets the scale): the M̄ before the
    /// first estimate, and the fixed M̄ of pid, tdc and adrc.
    pub m0: &'a SMatrix<f64, N, N>,
    /// initial_m as given (None: 1 for every joint).
    pub initial_m: Option<&'a [f64]>,
    /// The scenario's model, for the one scheme that reads one (computed torque).
    pub nominal: Option<&'a Arm<N>>,
}

/// What a scheme's [`Part::observe`] returns: its estimate's report, and what only some schemes
/// know (None for the others). The cycle keeps the last one for telemetry, a switch and the
/// report, so no scheme carries a method another has no use for.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Observed<const N: usize> {
    /// Flags, condition, residual and rank of the window's solve (all 0 without a window).
    pub report: EstimateReport,
    /// The scheme's estimate of the arm's inertia, where it differs from the law's M̄ (a scheme
    /// that applies a factor to it: mf's time-delay N̄ with `m_factor` < 1, tdc): what telemetry
    /// reports beside M(q) and what a switch hands on. None: the law's M̄ is the estimate.
    pub m_estimate: Option<SMatrix<f64, N, N>>,
    /// Each joint's inertia order found from the scheme's own estimates
    /// ([`crate::estimator::Estimator::found_scale`]), for schemes that estimate M̄.
    pub found_scale: Option<[f64; N]>,
    /// The factor the law applies to the estimated M̄ while a time-delay N̄ is in force (mf's
    /// `n_source.m_factor`, once decided).
    pub m_factor: Option<f64>,
}

impl<const N: usize> From<EstimateReport> for Observed<N> {
    fn from(report: EstimateReport) -> Self {
        Self {
            report,
            ..Self::default()
        }
    }
}

/// One controller scheme's state and per-cycle computation. Never allocates, locks, reads a
/// clock or panics in [`Part::observe`], [`Part::hold`] or [`Part::terms`].
pub trait Part<const N: usize>: dyn_clone::DynClone + std::fmt::Debug + Send {
    /// Takes sample k and returns what its estimate did (flags, condition, residual) with the
    /// scheme's own diagnostics.
    fn observe(&mut self, s: &Step<N>) -> Observed<N>;
    /// A lost sample, filled by holding `last` (the window stays evenly spaced in time).
    fn hold(&mut self, _last: &Observation<N>) {}
    /// M̄, N̄ at the last observed sample.
    fn terms(&self) -> Terms<N>;
    /// Starts from another scheme's terms at a switch (`last`: the last sample), so the switch
    /// does not kick the arm: `t.m_bar` is the inertia estimate in force, which becomes this
    /// scheme's (before any factor it applies). A scheme whose M̄ or N̄ is fixed by definition
    /// may ignore either.
    fn start_from(&mut self, _t: &Terms<N>, _last: Option<&Observation<N>>) {}
    /// Whether M̄ and N̄ are fixed by the scheme's definition (pid, computed torque): at a switch
    /// to it, the integral takes up the difference instead ([`crate::Controller::take_over`]).
    fn fixed_terms(&self) -> bool {
        false
    }
    /// Each joint's inertia scale, found by commissioning ([`crate::commission`]) after the
    /// part was built without one: what `initial_m` would have given (the fixed M̄ of pid, tdc
    /// and adrc; the estimator's start, floor, step bounds and weights). Allocates nothing.
    fn set_scale(&mut self, _scale: &[f64; N]) {}
    /// The model changed (a timeline's parameter change). A scheme that reads the scenario's
    /// model ([`Settings::NEEDS_MODEL`]) follows it; the others ignore it.
    fn set_model(&mut self, _m: &Arm<N>) {}
    /// The estimation window, s, for schemes that have one.
    fn window_s(&self) -> Option<f64> {
        None
    }
}

dyn_clone::clone_trait_object!(<const N: usize> Part<N>);

/// Why a scheme's settings cannot be used: the key and what is wrong.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{key}: {why}")]
pub struct SchemeError {
    pub key: &'static str,
    pub why: String,
}

pub(crate) fn bad(key: &'static str, why: impl Into<String>) -> SchemeError {
    SchemeError {
        key,
        why: why.into(),
    }
}

/// What each scheme's settings type provides beside its [`Part`]: the part they build.
pub trait Settings {
    /// Whether the scheme reads the scenario's model (only computed torque does).
    const NEEDS_MODEL: bool = false;
    /// The part these settings describe, for N joints.
    fn build<const N: usize>(&self, cx: &Context<N>) -> Result<Box<dyn Part<N>>, SchemeError>;
}

/// The schemes, declared once: each line is a scheme's variant, its module (one file here, with
/// its settings type implementing [`Settings`]) and its name in a config file. From it follow
/// the modules, [`SchemeConfig`] (`scheme = "…"` and that scheme's own settings, so a setting of
/// another scheme cannot be written), [`Scheme`] (which one, without its settings),
/// [`Scheme::ALL`], the names, the kinds and the build.
macro_rules! schemes {
    ($( $(#[doc = $doc:literal])* $(#[cfg($cfg:meta)])? $variant:ident($module:ident::$settings:ident) = $name:literal, )*) => {
        $( $(#[cfg($cfg)])? pub mod $module; )*

        /// `scheme = "…"` and that scheme's own settings.
        #[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
        #[serde(tag = "scheme")]
        pub enum SchemeConfig {
            $( $(#[doc = $doc])* $(#[cfg($cfg)])? #[serde(rename = $name)] $variant($module::$settings), )*
        }

        /// Which scheme, without its settings.
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
        pub enum Scheme {
            $( $(#[doc = $doc])* $(#[cfg($cfg)])? #[serde(rename = $name)] $variant, )*
        }

        impl Scheme {
            /// Every scheme, in declaration order.
            pub const ALL: &'static [Scheme] = &[ $( $(#[cfg($cfg)])? Scheme::$variant, )* ];

            /// The name in a config file.
            pub fn name(self) -> &'static str {
                match self { $( $(#[cfg($cfg)])? Scheme::$variant => $name, )* }
            }

            /// Whether it reads a model ([`Settings::NEEDS_MODEL`]).
            pub fn needs_model(self) -> bool {
                match self {
                    $( $(#[cfg($cfg)])? Scheme::$variant => <$module::$settings as Settings>::NEEDS_MODEL, )*
                }
            }
        }

        impl SchemeConfig {
            pub fn kind(&self) -> Scheme {
                match self { $( $(#[cfg($cfg)])? SchemeConfig::$variant(_) => Scheme::$variant, )* }
            }

            /// The part these settings describe, for N joints.
            pub fn build<const N: usize>(&self, cx: &Context<N>) -> Result<Box<dyn Part<N>>, SchemeError> {
                match self { $( $(#[cfg($cfg)])? SchemeConfig::$variant(s) => Settings::build(s, cx), )* }
            }
        }
    };
}

schemes! {
    /// The paper: modulating-function estimation of M̄, N̄ every cycle.
    Mf(mf::MfSettings) = "mf",
    /// The same estimator fed finite-difference accelerations.
    Fd(fd::FdSettings) = "fd",
    /// PID with M̄ = the scale (found or given), N̄ = 0: the model-free bound.
    Pid(pid::PidSettings) = "pid",
    /// Computed torque with the scenario's model: the upper bound, not model-free.
    ComputedTorque(computed_torque::ComputedTorqueSettings) = "computed-torque",
    /// Time-delay control (Youcef-Toumi and Ito, 1990).
    Tdc(tdc::TdcSettings) = "tdc",
    /// Active disturbance rejection control (Han; Gao 2003).
    Adrc(adrc::AdrcSettings) = "adrc",
    /// A test-only scheme (the README's "add a scheme" walkthrough, followed).
    #[cfg(test)]
    Hold(hold::HoldSettings) = "hold",
}

impl Default for SchemeConfig {
    fn default() -> Self {
        SchemeConfig::Mf(mf::MfSettings::default())
    }
}

impl std::fmt::Display for Scheme {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// The M̄ a switch hands over, if a fixed-M̄ scheme can use it: finite, symmetric positive
/// definite (its Cholesky factor exists).
pub(crate) fn usable_m<const N: usize>(m: &SMatrix<f64, N, N>) -> Option<SMatrix<f64, N, N>> {
    let sym = (m + m.transpose()) * 0.5;
    (sym.iter().all(|v| v.is_finite()) && sym.cholesky().is_some()).then_some(sym)
}

/// A vector with every entry finite, or zeros.
pub(crate) fn finite_or_zero<const N: usize>(v: SVector<f64, N>) -> SVector<f64, N> {
    if v.iter().all(|x| x.is_finite()) {
        v
    } else {
        SVector::zeros()
    }
}
