//! The computed-torque baseline's model over a run: τ = M(q)(q̈_ref − λd ė − λp e − λi ∫e) + N(q, q̇)
//! with M, N of a nominal model, the upper bound the model-free schemes are judged against.
//!
//! The baseline is given the scenario's plant model and timeline (it is an oracle by design). A
//! live run learns *when* a change held from the plant's `PARAM_CHANGE` flag on sample k, and
//! *what* changed from the timeline entry, so it switches models at the same k as the lockstep
//! run does. The models are computed at start-up: the cycle only copies one.

use dynamics::{with_model_params, Arm, ParamError};

/// The nominal models after each timeline entry, in order.
#[derive(Debug, Clone, PartialEq)]
pub struct NominalSchedule<const N: usize> {
    models: Vec<Arm<N>>,
    next: usize,
}

impl<const N: usize> NominalSchedule<N> {
    /// `base` is the scenario's model; `timeline` the parameter sets of its entries in time
    /// order. Names that are not model parameters (noise levels, safe damping) are ignored.
    pub fn new(base: Arm<N>, timeline: &[Vec<(String, f64)>]) -> Result<Self, ParamError> {
        let mut models = Vec::with_capacity(timeline.len());
        let mut m = base;
        for set in timeline {
            let pairs: Vec<(&str, f64)> = set.iter().map(|(n, v)| (n.as_str(), *v)).collect();
            m = with_model_params(&m, &pairs)?.0;
            models.push(m);
        }
        Ok(Self { models, next: 0 })
    }

    /// The plant flagged a parameter change: the model of the next timeline entry, or None
    /// when the timeline is exhausted (a change made by hand, which the baseline cannot know).
    pub fn on_param_change(&mut self) -> Option<Arm<N>> {
        let m = self.models.get(self.next).copied();
        if m.is_some() {
            self.next += 1;
        }
        m
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use dynamics::Manipulator;

    #[test]
    fn follows_the_timeline_one_change_at_a_time() {
        let tl = vec![
            vec![
                ("ZZ1R".to_string(), 8.0),
                ("TAU_NOISE_RMS1".to_string(), 0.2),
            ],
            vec![("ZZ1R".to_string(), 5.0)],
        ];
        let base = Arm::<2>::planar2(dynamics::Planar2::default()).unwrap();
        let mut s = NominalSchedule::new(base, &tl).unwrap();
        let zz1r = |m: Arm<2>| m.param(m.param_index("ZZ1R").unwrap());
        assert_eq!(s.on_param_change().map(zz1r), Some(8.0));
        assert_eq!(s.on_param_change().map(zz1r), Some(5.0));
        assert_eq!(
            s.on_param_change(),
            None,
            "a third change is not in the timeline"
        );
    }
}
