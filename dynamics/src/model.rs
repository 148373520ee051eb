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
pub trait Manipulator<const N: usize>: Copy + Send + std::fmt::Debug + 'static {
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
    /// The model as `Any`, so that an engine other than the built-in one can ask whether it is
    /// a serial chain ([`crate::arm::chain_of`]) without this trait naming every kind of model.
    fn as_any(&self) -> &dyn std::any::Any
    where
        Self: Sized,
    {
        self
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

/// `m.cholesky().map(|c| c.solve(b))` for a 2 × 2 `m`, nalgebra's operations in nalgebra's
/// order (so the same bits, signs of zero included: a test holds them equal), without its
/// generic loops. Only the lower triangle of `m` is read, as nalgebra reads it. The planar
/// arm's forward dynamics runs it 16 times a cycle, where nalgebra's took a tenth of the
/// lockstep.
#[inline]
pub fn cholesky_solve2(m: &Matrix<2>, b: &Vector<2>) -> Option<Vector<2>> {
    // nalgebra: a zero pivot, or one whose square root cannot be taken (negative, NaN), fails
    let root = |v: f64| (v > 0.0).then(|| v.sqrt());
    let l00 = root(m[(0, 0)])?;
    let l10 = m[(1, 0)] / l00;
    // column 1 less l10 × column 0 (an axpy with the factor −l10, scale 1)
    let l11 = root(-l10 * l10 * 1.0 + 1.0 * m[(1, 1)])?;
    // L y = b: forward substitution, each solved entry subtracted below it by an axpy
    let y0 = b[0] / l00;
    let y1 = (-y0 * l10 * 1.0 + 1.0 * b[1]) / l11;
    // Lᵀ x = y: back substitution, the dot product of what is below starting from 0
    let x1 = (y1 - 0.0) / l11;
    let x0 = (y0 - (0.0 + l10 * x1)) / l00;
    Some(Vector::<2>::new(x0, x1))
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

#[cfg(test)]
mod cholesky2_tests {
    use super::*;
    use proptest::prelude::*;

    fn bits(v: Option<Vector<2>>) -> Option<[u64; 2]> {
        v.map(|v| [v[0].to_bits(), v[1].to_bits()])
    }

    fn nalgebra(m: &Matrix<2>, b: &Vector<2>) -> Option<Vector<2>> {
        m.cholesky().map(|c| c.solve(b))
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(4096))]
        /// Bit for bit nalgebra's, on definite, indefinite and singular matrices alike.
        #[test]
        fn the_2x2_cholesky_solve_is_nalgebras_bit_for_bit(
            a in -5.0..20.0f64, c in -8.0..8.0f64, d in -5.0..20.0f64, upper in -8.0..8.0f64,
            b0 in -100.0..100.0f64, b1 in -100.0..100.0f64,
        ) {
            let m = Matrix::<2>::new(a, upper, c, d);
            let b = Vector::<2>::new(b0, b1);
            prop_assert_eq!(bits(cholesky_solve2(&m, &b)), bits(nalgebra(&m, &b)));
        }
    }

    #[test]
    fn zeros_nans_and_signed_zeros_fail_or_solve_as_nalgebra_does() {
        let specials = [0.0, -0.0, 1.0, -1.0, f64::NAN, f64::INFINITY, 1e-300, 4.0];
        for &a in &specials {
            for &c in &specials {
                for &d in &specials {
                    for b in [[0.0, -0.0], [-0.0, 0.0], [1.0, -2.0], [-0.0, -0.0]] {
                        let m = Matrix::<2>::new(a, 0.5, c, d);
                        let b = Vector::<2>::from(b);
                        assert_eq!(
                            bits(cholesky_solve2(&m, &b)),
                            bits(nalgebra(&m, &b)),
                            "{m} {b}"
                        );
                    }
                }
            }
        }
    }
}
