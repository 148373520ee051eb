//! PID: eq. (3) with a fixed M̄ and N̄ = 0, the model-free bound the adaptive schemes must beat.
//! M̄ is diag(initial_m), or the scale commissioning found, or at a switch the M̄ in force.

use super::{Context, Observed, Part, Step, Terms};

use nalgebra::{SMatrix, SVector};
use serde::{Deserialize, Serialize};

/// `scheme = "pid"`: no settings of its own (the gains and initial_m are the law's).
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize, Default)]
#[serde(deny_unknown_fields)]
pub struct PidSettings {}

/// The pid part.
#[derive(Debug, Clone)]
pub struct Pid<const N: usize> {
    m: SMatrix<f64, N, N>,
}

impl<const N: usize> Pid<N> {
    pub fn new(cx: &Context<N>) -> Self {
        Self { m: *cx.m0 }
    }
}

impl<const N: usize> Part<N> for Pid<N> {
    fn set_scale(&mut self, scale: &[f64; N]) {
        self.m = SMatrix::from_diagonal(&SVector::from(*scale));
    }

    fn observe(&mut self, _s: &Step<N>) -> Observed<N> {
        Observed::default()
    }

    fn terms(&self) -> Terms<N> {
        Terms {
            m_bar: self.m,
            n_bar: SVector::zeros(),
        }
    }

    fn fixed_terms(&self) -> bool {
        true
    }

    /// M̄ continues as the one in force (the integral takes up the rest).
    fn start_from(&mut self, t: &Terms<N>, _last: Option<&crate::observation::Observation<N>>) {
        if let Some(m) = super::usable_m(&t.m_bar) {
            self.m = m;
        }
    }
}

impl super::Settings for PidSettings {
    fn build<const N: usize>(
        &self,
        cx: &super::Context<N>,
    ) -> Result<Box<dyn super::Part<N>>, super::SchemeError> {
        Ok(Box::new(Pid::new(cx)))
    }
}
