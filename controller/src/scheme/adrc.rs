//! Active disturbance rejection control (Han; Gao 2003), a model-free baseline: M̄ is the
//! constant scale (found or given, or the estimate in force at a switch) and N̄ = −M̄·f̂, f̂ from a linear extended state observer of
//! bandwidth `adrc_bandwidth` on the measured q and the applied τ ([`crate::adrc`]).

use super::shared::{d_bandwidth, Observer};
use super::{Context, Observed, Part, SchemeError, Step, Terms};
use crate::observation::Observation;

use nalgebra::{SMatrix, SVector};
use serde::{Deserialize, Serialize};

/// `scheme = "adrc"`.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct AdrcSettings {
    /// The observer's bandwidth ω_o, rad/s (all three poles at −ω_o).
    #[serde(default = "d_bandwidth")]
    pub adrc_bandwidth: f64,
}

impl Default for AdrcSettings {
    fn default() -> Self {
        Self {
            adrc_bandwidth: d_bandwidth(),
        }
    }
}


/// The adrc part.
#[derive(Debug, Clone)]
pub struct Adrc<const N: usize> {
    m: SMatrix<f64, N, N>,
    obs: Observer<N>,
    n: SVector<f64, N>,
}

impl<const N: usize> Adrc<N> {
    pub fn new(s: &AdrcSettings, cx: &Context<N>) -> Result<Self, SchemeError> {
        Ok(Self {
            m: *cx.m0,
            obs: Observer::new(s.adrc_bandwidth, cx.ts)
                .map_err(|e| super::bad("adrc_bandwidth", e.to_string()))?,
            n: SVector::zeros(),
        })
    }
}

impl<const N: usize> Part<N> for Adrc<N> {
    fn set_scale(&mut self, scale: &[f64; N]) {
        self.m = SMatrix::from_diagonal(&SVector::from(*scale));
    }

    fn observe(&mut self, s: &Step<N>) -> Observed<N> {
        self.n = self.obs.n_bar(&self.m, s);
        Observed::default()
    }

    fn terms(&self) -> Terms<N> {
        Terms {
            m_bar: self.m,
            n_bar: self.n,
        }
    }

    fn start_from(&mut self, t: &Terms<N>, last: Option<&Observation<N>>) {
        // M̄ continues as the one in force; the observer's f̂ in it: N̄ continues unchanged.
        if let Some(m) = super::usable_m(&t.m_bar) {
            self.m = m;
        }
        self.obs.start_from(
            &Terms {
                m_bar: self.m,
                n_bar: t.n_bar,
            },
            last,
        );
        self.n = t.n_bar;
    }
}

impl super::Settings for AdrcSettings {
    fn build<const N: usize>(
        &self,
        cx: &super::Context<N>,
    ) -> Result<Box<dyn super::Part<N>>, super::SchemeError> {
        Ok(Box::new(Adrc::new(self, cx)?))
    }
}
