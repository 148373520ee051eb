//! Time-delay control (Youcef-Toumi and Ito, 1990), a model-free baseline: M̄ is constant,
//! `tdc_m_factor` (0.5) × diag(initial_m), × the M found by commissioning, or × the M̄ in force
//! at a switch to it; the rest of the dynamics is taken from one cycle ago,
//! N̄ = τ_{k−1} − M̄ q̈_{k−1}, with τ_{k−1} the controller's own previous command and
//! q̈_{k−1} = (q̇_k − q̇_{k−1}) / Ts from the velocity the law uses. `tdc_filter_hz`
//! low-passes N̄ (2nd-order Butterworth).

use super::shared::Tde;
use super::{Context, Observed, Part, SchemeError, Step, Terms};
use crate::observation::Observation;
use nalgebra::{SMatrix, SVector};
use serde::{Deserialize, Serialize};

/// `scheme = "tdc"`.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize, Default)]
#[serde(deny_unknown_fields)]
pub struct TdcSettings {
    /// Cutoff of the low-pass on N̄, Hz (absent: none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tdc_filter_hz: Option<f64>,
    /// The share of the M̄ it is given that it uses, in (0, 1] (absent: [`D_M_FACTOR`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tdc_m_factor: Option<f64>,
}

/// Time-delay control is stable only while its M̄ stays below about twice the arm's M, less
/// with the one-cycle delay of its acceleration; the classic choice is an M̄ below the arm's.
/// With the found M (commissioning) or the M̄ in force at a switch, the factor 1 left the Panda,
/// the Z1 and the xArm7 (armature 0.1) at 0.03–0.1 rad max |e|; 0.5 tracks them (RESULTS.md,
/// "Other arms").
pub const D_M_FACTOR: f64 = 0.5;

/// The tdc part.
#[derive(Debug, Clone)]
pub struct TimeDelay<const N: usize> {
    m: SMatrix<f64, N, N>,
    factor: f64,
    tde: Tde<N>,
    n: SVector<f64, N>,
}

impl<const N: usize> TimeDelay<N> {
    pub fn new(s: &TdcSettings, cx: &Context<N>) -> Result<Self, SchemeError> {
        let factor = s.tdc_m_factor.unwrap_or(D_M_FACTOR);
        if !(factor > 0.0 && factor <= 1.0) {
            return Err(super::bad("tdc_m_factor", "must be in (0, 1]"));
        }
        Ok(Self {
            m: *cx.m0 * factor,
            factor,
            tde: Tde::new(s.tdc_filter_hz, cx.ts)
                .map_err(|e| super::bad("tdc_filter_hz", e.to_string()))?,
            n: SVector::zeros(),
        })
    }
}

impl<const N: usize> Part<N> for TimeDelay<N> {
    fn set_scale(&mut self, scale: &[f64; N]) {
        self.m = SMatrix::from_diagonal(&SVector::from(*scale)) * self.factor;
    }

    /// Reports the inertia estimate it was given, before its factor.
    fn observe(&mut self, s: &Step<N>) -> Observed<N> {
        self.n = self.tde.n_bar(&self.m, s);
        Observed {
            m_estimate: Some(self.m / self.factor),
            ..Observed::default()
        }
    }

    fn terms(&self) -> Terms<N> {
        Terms {
            m_bar: self.m,
            n_bar: self.n,
        }
    }

    /// M̄ continues as the one in force, N̄ from the handed-over value.
    fn start_from(&mut self, t: &Terms<N>, _last: Option<&Observation<N>>) {
        if let Some(m) = super::usable_m(&t.m_bar) {
            self.m = m * self.factor;
        }
        self.tde.start_from(t);
        self.n = t.n_bar;
    }
}

impl super::Settings for TdcSettings {
    fn build<const N: usize>(
        &self,
        cx: &super::Context<N>,
    ) -> Result<Box<dyn super::Part<N>>, super::SchemeError> {
        Ok(Box::new(TimeDelay::new(self, cx)?))
    }
}
