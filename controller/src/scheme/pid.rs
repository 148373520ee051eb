//! PID: eq. (3) with M̄ = diag(initial_m) and N̄ = 0, the model-free bound the adaptive schemes
//! must beat.

use super::{Context, Part, Step, Terms};
use crate::estimator::EstimateReport;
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
    fn observe(&mut self, _s: &Step<N>) -> EstimateReport {
        EstimateReport::default()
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
}
