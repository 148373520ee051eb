//! Computed torque with the scenario's model: M̄ = M(q), N̄ = N(q, q̇) at each sample. The
//! upper bound of the comparison and the only scheme that reads a model, as its configured
//! input (the scenario's `[plant]` model, following the timeline's parameter changes).

use super::{bad, Context, Observed, Part, SchemeError, Step, Terms};

use dynamics::{Arm, Manipulator, Vector};
use nalgebra::{SMatrix, SVector};
use serde::{Deserialize, Serialize};

/// `scheme = "computed-torque"`: no settings of its own.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize, Default)]
#[serde(deny_unknown_fields)]
pub struct ComputedTorqueSettings {}

/// The computed-torque part.
#[derive(Debug, Clone)]
pub struct ComputedTorque<const N: usize> {
    model: Arm<N>,
    terms: Terms<N>,
}

impl<const N: usize> ComputedTorque<N> {
    pub fn new(cx: &Context<N>) -> Result<Self, SchemeError> {
        let model = *cx.nominal.ok_or_else(|| {
            bad(
                "scheme",
                "computed-torque needs a nominal model (the scenario's [plant] model)",
            )
        })?;
        Ok(Self {
            model,
            terms: Terms {
                m_bar: SMatrix::identity(),
                n_bar: SVector::zeros(),
            },
        })
    }
}

impl<const N: usize> Part<N> for ComputedTorque<N> {
    fn observe(&mut self, s: &Step<N>) -> Observed<N> {
        let (q, qd) = (Vector::<N>::from(s.obs.q), Vector::<N>::from(s.obs.qd));
        self.terms = Terms {
            m_bar: self.model.mass(&q),
            n_bar: self.model.n_vec(&q, &qd),
        };
        Observed::default()
    }

    fn terms(&self) -> Terms<N> {
        self.terms
    }

    fn fixed_terms(&self) -> bool {
        true
    }

    fn start_from(&mut self, _t: &Terms<N>, last: Option<&crate::observation::Observation<N>>) {
        if let Some(o) = last {
            let (q, qd) = (Vector::<N>::from(o.q), Vector::<N>::from(o.qd));
            self.terms = Terms {
                m_bar: self.model.mass(&q),
                n_bar: self.model.n_vec(&q, &qd),
            };
        }
    }

    fn set_model(&mut self, m: &Arm<N>) {
        self.model = *m;
    }
}

impl super::Settings for ComputedTorqueSettings {
    const NEEDS_MODEL: bool = true;

    fn build<const N: usize>(
        &self,
        cx: &super::Context<N>,
    ) -> Result<Box<dyn super::Part<N>>, super::SchemeError> {
        Ok(Box::new(ComputedTorque::new(cx)?))
    }
}
