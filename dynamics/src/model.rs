//! Rigid-body manipulator dynamics, paper eq. (1):
//! τ = M(q) q̈ + C(q, q̇) q̇ + Q(q) + τf(q̇), so q̈ = M⁻¹ (τ − C q̇ − Q − τf).
//!
//! A [`Manipulator`] is an n-joint model with named, hot-swappable parameters. Parameters are
//! validated as a whole ([`Manipulator::validate`]) before a change is accepted, so a running plant
//! never holds a non-physical model (e.g. an inertia matrix that is not positive definite for
//! some q).

use nalgebra::{SMatrix, SVector};

pub type Vector<const N: usize> = SVector<f64, N>;
pub type Matrix<const N: usize> = SMatrix<f64, N, N>;

/// Why a parameter value or set is refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParamError {
    #[error("unknown parameter {0:?} (known: {1})")]
    Unknown(String, String),
    #[error("{name} = {value}: not a finite number")]
    NonFinite { name: String, value: f64 },
    #[error("{name} = {value}: {why}")]
    OutOfRange {
        name: String,
        value: f64,
        why: String,
    },
    #[error("inertia matrix not positive definite for every q: {0}")]
    NotPositiveDefinite(String),
}

/// An n-joint rigid-body model.
pub trait Manipulator<const N: usize>: Copy + Send + std::fmt::Debug {
    /// The model's parameter names, in a stable order.
    fn param_names(&self) -> &'static [&'static str];
    /// The value of a parameter by index into [`Self::param_names`].
    fn param(&self, index: usize) -> f64;
    /// Writes a parameter by index, unchecked: call [`Self::validate`] before using the model.
    fn set_param_unchecked(&mut self, index: usize, value: f64);
    /// Whole-model physical check.
    fn validate(&self) -> Result<(), ParamError>;

    /// M(q), symmetric positive definite.
    fn mass(&self, q: &Vector<N>) -> Matrix<N>;
    /// C(q, q̇), the Coriolis/centrifugal matrix (Christoffel form, so Ṁ − 2C is skew).
    fn coriolis(&self, q: &Vector<N>, qd: &Vector<N>) -> Matrix<N>;
    /// The actuators' ratings |τ_j| ≤ limit_j, N·m (∞: none).
    fn effort_limits(&self) -> Vector<N> {
        Vector::<N>::repeat(f64::INFINITY)
    }
    /// The joints' position ranges (lower, upper) (±∞: none).
    fn position_range(&self) -> (Vector<N>, Vector<N>) {
        (
            Vector::<N>::repeat(f64::NEG_INFINITY),
            Vector::<N>::repeat(f64::INFINITY),
        )
    }
    /// Q(q), gravity torques.
    fn gravity(&self, q: &Vector<N>) -> Vector<N>;
    /// τf(q̇), friction torques.
    fn friction(&self, qd: &Vector<N>) -> Vector<N>;

    /// N(q, q̇) = C q̇ + Q + τf: everything but the inertial term (the paper's N(t)).
    fn n_vec(&self, q: &Vector<N>, qd: &Vector<N>) -> Vector<N> {
        self.coriolis(q, qd) * qd + self.gravity(q) + self.friction(qd)
    }

    /// Forward dynamics q̈ = M⁻¹ (τ − N). A singular M (impossible for a validated model)
    /// gives q̈ = 0 rather than a non-finite value.
    fn forward(&self, q: &Vector<N>, qd: &Vector<N>, tau: &Vector<N>) -> Vector<N> {
        let rhs = tau - self.n_vec(q, qd);
        match self.mass(q).cholesky() {
            Some(ch) => ch.solve(&rhs),
            None => Vector::<N>::zeros(),
        }
    }

    /// Inverse dynamics τ = M q̈ + N.
    fn inverse(&self, q: &Vector<N>, qd: &Vector<N>, qdd: &Vector<N>) -> Vector<N> {
        self.mass(q) * qdd + self.n_vec(q, qd)
    }

    /// Kinetic energy ½ q̇ᵀ M q̇.
    fn kinetic_energy(&self, q: &Vector<N>, qd: &Vector<N>) -> f64 {
        0.5 * qd.dot(&(self.mass(q) * qd))
    }

    /// Index of a named parameter.
    fn param_index(&self, name: &str) -> Option<usize> {
        self.param_names()
            .iter()
            .position(|n| n.eq_ignore_ascii_case(name))
    }
}

/// A copy of `model` with the named model parameters set and checked as a whole. Names the
/// model does not have are skipped and returned, so a caller holding a wider parameter set (a
/// plant's noise levels, say) can pass it unfiltered and decide what an unknown name means.
pub fn with_model_params<'a, M: Manipulator<N>, const N: usize>(
    model: &M,
    pairs: &[(&'a str, f64)],
) -> Result<(M, Vec<&'a str>), ParamError> {
    let mut out = *model;
    let mut skipped = Vec::new();
    for &(name, value) in pairs {
        match out.param_index(name) {
            Some(i) if value.is_finite() => out.set_param_unchecked(i, value),
            Some(_) => {
                return Err(ParamError::NonFinite {
                    name: name.to_string(),
                    value,
                })
            }
            None => skipped.push(name),
        }
    }
    out.validate()?;
    Ok((out, skipped))
}

/// sign(x) with sign(0) = 0 (docs/design.md §5).
#[inline]
pub fn sign0(x: f64) -> f64 {
    if x > 0.0 {
        1.0
    } else if x < 0.0 {
        -1.0
    } else {
        0.0
    }
}
