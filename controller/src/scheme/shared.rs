//! What several schemes share, so that no scheme imports another: the time-delay estimate of N̄
//! (tdc, and mf's `n_source = { source = "tdc" }`), the extended state observer's N̄ (adrc, and
//! mf's `n_source = { source = "eso" }`), and the window estimator with its settings and its
//! seed at a switch (mf and fd).

use super::{bad, finite_or_zero, Context, SchemeError, Step, Terms};
use crate::adrc::{Eso, EsoError};
use crate::estimator::{Estimate, Estimator, EstimatorSettings, Regressor};
use crate::filter::{FilterError, LowPass};
use crate::mf::{expand, BankEntry};
use crate::observation::Observation;
use nalgebra::{SMatrix, SVector};
use serde::{Deserialize, Serialize};

/// Bounds of the estimation increase step per 1 ms cycle.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, PartialEq)]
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

/// `prefilter = { cutoff_hz = 40, order = 4 }`: a Butterworth low-pass on q and τ, the same on
/// both so the model still holds ([`crate::filter`]).
#[derive(Debug, Clone, Copy, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Prefilter {
    pub cutoff_hz: f64,
    #[serde(default = "d_order")]
    pub order: usize,
}

fn d_order() -> usize {
    4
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

/// Time-delay estimation of N̄ (also mf's `n_source = { source = "tdc" }`).
#[derive(Debug, Clone)]
pub struct Tde<const N: usize> {
    lp: Option<LowPass<N>>,
}

impl<const N: usize> Tde<N> {
    pub fn new(filter_hz: Option<f64>, ts: f64) -> Result<Self, FilterError> {
        Ok(Self {
            lp: filter_hz.map(|hz| LowPass::new(hz, 2, ts)).transpose()?,
        })
    }

    /// N̄ = τ_{k−1} − M̄ q̈_{k−1}; zero before the second sample or if not finite.
    pub fn n_bar(&mut self, m: &SMatrix<f64, N, N>, s: &Step<N>) -> SVector<f64, N> {
        let Some(prev) = s.prev else {
            return SVector::zeros();
        };
        let (o, dt) = (s.obs, (s.obs.k - prev.k) as f64 * s.ts);
        let qdd = SVector::<f64, N>::from_fn(|j, _| (o.qd[j] - prev.qd[j]) / dt);
        let mut h: [f64; N] = (s.applied - m * qdd).into();
        if let Some(f) = self.lp.as_mut() {
            h = f.step(&h);
        }
        finite_or_zero(SVector::from(h))
    }

    /// The filter continues from N̄ (at rest there) instead of restarting at the next value.
    pub fn start_from(&mut self, t: &Terms<N>) {
        if let Some(f) = self.lp.as_mut() {
            f.settle(&t.n_bar.into());
        }
    }
}

/// N̄ from the observer (also mf's `n_source = { source = "eso" }`).
#[derive(Debug, Clone)]
pub struct Observer<const N: usize> {
    eso: Eso<N>,
}

impl<const N: usize> Observer<N> {
    pub fn new(bandwidth: f64, ts: f64) -> Result<Self, EsoError> {
        Ok(Self {
            eso: Eso::new(bandwidth, ts)?,
        })
    }

    /// N̄ = −M̄ f̂, the observer advanced over [t_{k−1}, t_k) with q_k and the input
    /// acceleration M̄⁻¹τ_{k−1} (M̄ is positive definite: the estimator's floor, or initial_m).
    pub fn n_bar(&mut self, m: &SMatrix<f64, N, N>, s: &Step<N>) -> SVector<f64, N> {
        let u: [f64; N] = match m.cholesky() {
            Some(c) => c.solve(&s.applied).into(),
            None => [0.0; N],
        };
        self.eso.step(&s.obs.q, &u);
        finite_or_zero(-(m * SVector::<f64, N>::from(self.eso.disturbance())))
    }

    /// The observer continues from the handed-over N̄ (f̂ = −M̄⁻¹N̄) at the last sample.
    pub fn start_from(&mut self, t: &Terms<N>, last: Option<&Observation<N>>) {
        let Some(o) = last else { return };
        let f: [f64; N] = match t.m_bar.cholesky() {
            Some(c) => (-c.solve(&t.n_bar)).into(),
            None => [0.0; N],
        };
        self.eso.seed(&o.q, &o.qd, &f);
    }
}

/// The ESO's default bandwidth, rad/s (adrc's `adrc_bandwidth`, mf's `n_source.bandwidth`).
pub(crate) fn d_bandwidth() -> f64 {
    200.0
}

pub(crate) fn d_eig_floor() -> f64 {
    0.25
}
pub(crate) fn d_max_cond() -> f64 {
    1e8
}
/// The window of `window_s` in periods of `ts`, refused unless a whole number of at most 5 s.
pub(crate) fn window_periods(window_s: f64, ts: f64) -> Result<usize, SchemeError> {
    if !(window_s.is_finite() && window_s > 0.0) {
        return Err(bad("window_s", "must be finite and > 0"));
    }
    let window = (window_s / ts).round() as usize;
    if (window as f64 * ts - window_s).abs() > 1e-9 {
        return Err(bad(
            "window_s",
            format!(
                "{window_s} s is not a whole number of {} ms periods",
                ts * 1e3
            ),
        ));
    }
    if window > 5000 {
        return Err(bad("window_s", "at most 5 s"));
    }
    Ok(window)
}

/// The estimator of `mf` and `fd`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn estimator<const N: usize>(
    cx: &Context<N>,
    window_s: f64,
    bank: &[BankEntry],
    step: &StepBound,
    eig_floor: f64,
    max_cond: f64,
    m_reg: f64,
    prefilter: Option<Prefilter>,
    regressor: Regressor,
) -> Result<Estimator<N>, SchemeError> {
    if !(m_reg.is_finite() && m_reg >= 0.0) {
        return Err(bad("m_reg", "must be finite and ≥ 0"));
    }
    let window = window_periods(window_s, cx.ts)?;
    let bank = expand(bank).map_err(|e| bad("bank", e.to_string()))?;
    Estimator::<N>::new(EstimatorSettings {
        window,
        ts: cx.ts,
        bank,
        step_m: step.m,
        step_n0: step.n0,
        step_n1: step.n1,
        eig_floor,
        max_cond,
        m_reg,
        joint_scale: cx.initial_m.map(<[f64]>::to_vec).unwrap_or_default(),
        prefilter: prefilter.map(|p| (p.cutoff_hz, p.order)),
        regressor,
    })
    .map_err(|e| bad("estimator", e.to_string()))
}

/// The seed of a window estimator at a switch: M̄ and N̄ as handed over (N̄1 = 0, so N̄ holds
/// until the window fills; then the estimate moves at most a step bound per cycle from it).
pub(crate) fn seed<const N: usize>(est: &mut Estimator<N>, t: &Terms<N>) {
    est.set_estimate(Estimate {
        m: t.m_bar,
        n0: t.n_bar,
        n1: nalgebra::SVector::zeros(),
    });
}
