//! The finite-difference baseline: the paper's model, window and solver, but one equation per
//! joint at points spread through the window with q̈ = (q_{i+1} − 2q_i + q_{i−1}) / Ts² from
//! the measured q ([`crate::estimator::Estimator::update_fd`]): what modulating functions buy.

use super::shared::{d_eig_floor, d_max_cond, estimator, seed};
use super::{Context, Observed, Part, SchemeError, Step, Terms};
use super::shared::{Prefilter, StepBound};
use crate::observation::Observation;
use crate::estimator::{Estimator, Regressor};
use crate::mf::default_bank;
use serde::{Deserialize, Serialize};

/// `scheme = "fd"`.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct FdSettings {
    #[serde(default = "d_window")]
    pub window_s: f64,
    #[serde(default)]
    pub step_bound: StepBound,
    #[serde(default = "d_eig_floor")]
    pub eig_floor: f64,
    #[serde(default = "d_max_cond")]
    pub max_cond: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub prefilter: Option<Prefilter>,
}

fn d_window() -> f64 {
    0.1
}

/// The fd part.
#[derive(Debug, Clone)]
pub struct FiniteDifferences<const N: usize> {
    est: Estimator<N>,
}

impl<const N: usize> FiniteDifferences<N> {
    pub fn new(s: &FdSettings, cx: &Context<N>) -> Result<Self, SchemeError> {
        // The bank only sizes the estimator; the fd system has its own rows.
        let est = estimator(
            cx,
            s.window_s,
            &default_bank(),
            &s.step_bound,
            s.eig_floor,
            s.max_cond,
            0.0,
            s.prefilter,
            Regressor::Position,
        )?;
        Ok(Self { est })
    }
}

impl<const N: usize> Part<N> for FiniteDifferences<N> {
    fn observe(&mut self, s: &Step<N>) -> Observed<N> {
        let o = s.obs;
        self.est.push_full(&o.q, &o.qd, &o.tau);
        self.est.update_fd().into()
    }

    fn hold(&mut self, last: &Observation<N>) {
        self.est.push_full(&last.q, &last.qd, &last.tau);
    }

    fn terms(&self) -> Terms<N> {
        Terms {
            m_bar: self.est.estimate().m,
            n_bar: self.est.n_now(),
        }
    }

    fn start_from(&mut self, t: &Terms<N>, _last: Option<&Observation<N>>) {
        seed(&mut self.est, t);
    }

    fn set_scale(&mut self, scale: &[f64; N]) {
        self.est.set_joint_scale(scale);
    }

    fn window_s(&self) -> Option<f64> {
        Some(self.est.window_s())
    }
}

impl super::Settings for FdSettings {
    fn build<const N: usize>(
        &self,
        cx: &super::Context<N>,
    ) -> Result<Box<dyn super::Part<N>>, super::SchemeError> {
        Ok(Box::new(FiniteDifferences::new(self, cx)?))
    }
}
