//! The paper's horizontal 2-joint planar arm (paper §4, docs/design.md §5), no gravity.
//!
//! X = [ZZ1R ZZ2 MX2 MY2 FV1 FC1 FV2 FC2] plus L, the length of link 1. With C2 = cos q2,
//! S2 = sin q2, c = C2·MX2 − S2·MY2 and h = L(C2·MY2 + S2·MX2):
//!
//! ```text
//! H11 = ZZ1R + ZZ2 + 2Lc    H12 = ZZ2 + Lc    H22 = ZZ2
//! C11 = −h q̇2   C12 = −h (q̇1 + q̇2)   C21 = h q̇1   C22 = 0      Q = 0
//! τf_j = FVj q̇j + FCj sign(q̇j)
//! ```
//!
//! det H = ZZ1R·ZZ2 − L²c², and c ranges over [−r, r] with r² = MX2² + MY2², so H is positive
//! definite for every q exactly when ZZ2 > 0 and ZZ1R·ZZ2 > L²(MX2² + MY2²).

use crate::model::{sign0, Manipulator, Matrix, ParamError, Vector};

/// Parameter names, in the paper's order, then L.
pub const PARAM_NAMES: [&str; 9] = ["ZZ1R", "ZZ2", "MX2", "MY2", "FV1", "FC1", "FV2", "FC2", "L"];

/// The 2-joint planar arm; `x` is X of the paper, `l` the length of link 1.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Planar2 {
    pub x: [f64; 8],
    pub l: f64,
}

impl Default for Planar2 {
    /// The paper's values, L = 1 m (the paper does not give L; docs/design.md §5).
    fn default() -> Self {
        Self {
            x: [3.9, 0.25, 0.45, 0.1, 0.3, 0.4, 0.15, 0.25],
            l: 1.0,
        }
    }
}

impl Planar2 {
    /// The same arm with every mass-like parameter (ZZ1R, ZZ2, MX2, MY2 and the frictions FV,
    /// FC) multiplied by `s`; L is a length and stays.
    pub fn scaled(mut self, s: f64) -> Self {
        for x in self.x.iter_mut() {
            *x *= s;
        }
        self
    }

    fn zz1r(&self) -> f64 {
        self.x[0]
    }
    fn zz2(&self) -> f64 {
        self.x[1]
    }
    fn mx2(&self) -> f64 {
        self.x[2]
    }
    fn my2(&self) -> f64 {
        self.x[3]
    }
}

impl Planar2 {
    /// H(q) from (sin q2, cos q2).
    #[inline]
    fn mass_at(&self, (s2, c2): (f64, f64)) -> Matrix<2> {
        let c = c2 * self.mx2() - s2 * self.my2();
        let h12 = self.zz2() + self.l * c;
        Matrix::<2>::new(
            self.zz1r() + self.zz2() + 2.0 * self.l * c,
            h12,
            h12,
            self.zz2(),
        )
    }

    /// C(q, q̇) from (sin q2, cos q2).
    #[inline]
    fn coriolis_at(&self, (s2, c2): (f64, f64), qd: &Vector<2>) -> Matrix<2> {
        let h = self.l * (c2 * self.my2() + s2 * self.mx2());
        Matrix::<2>::new(-h * qd[1], -h * (qd[0] + qd[1]), h * qd[0], 0.0)
    }
}

impl Manipulator<2> for Planar2 {
    fn param_names(&self) -> &'static [&'static str] {
        &PARAM_NAMES
    }

    fn param(&self, index: usize) -> f64 {
        if index < 8 {
            self.x[index]
        } else {
            self.l
        }
    }

    fn set_param_unchecked(&mut self, index: usize, value: f64) {
        if index < 8 {
            self.x[index] = value;
        } else {
            self.l = value;
        }
    }

    fn validate(&self) -> Result<(), ParamError> {
        for (i, name) in PARAM_NAMES.iter().enumerate() {
            let v = self.param(i);
            if !v.is_finite() {
                return Err(ParamError::NonFinite {
                    name: name.to_string(),
                    value: v,
                });
            }
        }
        let range = |i: usize, why: &str| ParamError::OutOfRange {
            name: PARAM_NAMES[i].into(),
            value: self.param(i),
            why: why.into(),
        };
        if self.zz1r() <= 0.0 {
            return Err(range(0, "an inertia must be > 0"));
        }
        if self.zz2() <= 0.0 {
            return Err(range(1, "an inertia must be > 0"));
        }
        for i in 4..8 {
            if self.x[i] < 0.0 {
                return Err(range(i, "friction coefficients must be >= 0"));
            }
        }
        if self.l <= 0.0 {
            return Err(range(8, "link length must be > 0"));
        }
        let r2 = self.mx2() * self.mx2() + self.my2() * self.my2();
        let worst_det = self.zz1r() * self.zz2() - self.l * self.l * r2;
        if worst_det <= 0.0 {
            return Err(ParamError::NotPositiveDefinite(format!(
                "need ZZ1R·ZZ2 > L²(MX2² + MY2²), have {:.6} <= {:.6}",
                self.zz1r() * self.zz2(),
                self.l * self.l * r2
            )));
        }
        Ok(())
    }

    fn mass(&self, q: &Vector<2>) -> Matrix<2> {
        self.mass_at(q[1].sin_cos())
    }

    fn coriolis(&self, q: &Vector<2>, qd: &Vector<2>) -> Matrix<2> {
        self.coriolis_at(q[1].sin_cos(), qd)
    }

    fn gravity(&self, _q: &Vector<2>) -> Vector<2> {
        Vector::<2>::zeros()
    }

    /// The trait's q̈ = M⁻¹ (τ − N) by Cholesky, operation for operation (so bit for bit the
    /// same: a test holds them equal), with the one sin/cos of q2 shared by M and C, and
    /// nalgebra's generic C q̇ product and 2 × 2 Cholesky solve written out in its order
    /// ([`crate::model::cholesky_solve2`]): the integrator calls this 4× per substep.
    fn forward(&self, q: &Vector<2>, qd: &Vector<2>, tau: &Vector<2>) -> Vector<2> {
        let sc = q[1].sin_cos();
        let c = self.coriolis_at(sc, qd);
        // nalgebra's C q̇: column 0 scaled by q̇1 (alpha = 1), then column 1 by an axpy
        let cqd = |i: usize| 1.0 * c[(i, 1)] * qd[1] + 1.0 * (1.0 * c[(i, 0)] * qd[0]);
        let (g, f) = (self.gravity(q), self.friction(qd));
        let rhs = Vector::<2>::new(
            tau[0] - ((cqd(0) + g[0]) + f[0]),
            tau[1] - ((cqd(1) + g[1]) + f[1]),
        );
        crate::model::cholesky_solve2(&self.mass_at(sc), &rhs).unwrap_or_else(Vector::<2>::zeros)
    }

    fn friction(&self, qd: &Vector<2>) -> Vector<2> {
        Vector::<2>::new(
            self.x[4] * qd[0] + self.x[5] * sign0(qd[0]),
            self.x[6] * qd[1] + self.x[7] * sign0(qd[1]),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn frictionless() -> Planar2 {
        let mut m = Planar2::default();
        for i in 4..8 {
            m.x[i] = 0.0;
        }
        m
    }

    proptest! {
        /// The lockstep's and the live plant's figures rest on these bits.
        #[test]
        fn forward_dynamics_is_the_generic_path_bit_for_bit_anywhere(
            zz1r in 0.5..10.0f64, mx2 in -0.6..0.6f64, my2 in -0.3..0.3f64,
            fv in prop::sample::select(vec![0.0, 0.01, 1.3]), fc in prop::sample::select(vec![0.0, 0.2]),
            q1 in -7.0..7.0f64, q2 in -7.0..7.0f64,
            v1 in prop::sample::select(vec![-3.0, -0.0, 0.0, 1e-9, 2.5]), v2 in -4.0..4.0f64,
            t1 in -80.0..80.0f64, t2 in -40.0..40.0f64,
        ) {
            let m = Planar2 { x: [zz1r, 0.25, mx2, my2, fv, fc, fv, fc], ..Planar2::default() };
            let (q, qd, tau) = (Vector::<2>::new(q1, q2), Vector::<2>::new(v1, v2), Vector::<2>::new(t1, t2));
            let generic = match m.mass(&q).cholesky() {
                Some(ch) => ch.solve(&(tau - m.n_vec(&q, &qd))),
                None => Vector::<2>::zeros(),
            };
            let ours = m.forward(&q, &qd, &tau);
            prop_assert_eq!([ours[0].to_bits(), ours[1].to_bits()], [generic[0].to_bits(), generic[1].to_bits()]);
        }

        #[test]
        fn mass_is_symmetric_positive_definite(q1 in -10.0..10.0f64, q2 in -10.0..10.0f64) {
            let m = Planar2::default().mass(&Vector::<2>::new(q1, q2));
            prop_assert!((m[(0, 1)] - m[(1, 0)]).abs() < 1e-15);
            let eig = m.symmetric_eigenvalues();
            prop_assert!(eig.min() > 0.0, "eigenvalues {eig:?}");
        }

        #[test]
        fn mdot_minus_2c_is_skew(q1 in -4.0..4.0f64, q2 in -4.0..4.0f64, v1 in -3.0..3.0f64, v2 in -3.0..3.0f64,
                                 x1 in -1.0..1.0f64, x2 in -1.0..1.0f64) {
            let model = Planar2::default();
            let q = Vector::<2>::new(q1, q2);
            let qd = Vector::<2>::new(v1, v2);
            // Ṁ = dM/dt along q̇, by central difference: (M(q + h q̇) − M(q − h q̇)) / 2h.
            let h = 1e-6;
            let mdot = (model.mass(&(q + qd * h)) - model.mass(&(q - qd * h))) / (2.0 * h);
            let s = mdot - model.coriolis(&q, &qd) * 2.0;
            prop_assert!((s + s.transpose()).norm() < 1e-6, "S + Sᵀ = {}", s + s.transpose());
            let x = Vector::<2>::new(x1, x2);
            prop_assert!(x.dot(&(s * x)).abs() < 1e-6);
        }
    }

    #[test]
    fn forward_dynamics_is_the_generic_cholesky_solve_bit_for_bit() {
        let m = Planar2::default();
        for (q, qd, tau) in [
            ([0.3, 1.1], [0.7, -0.4], [2.0, -1.0]),
            ([-2.0, 2.9], [-1.5, 3.0], [0.0, 0.5]),
            ([1.5338, 2.0522], [0.0069, 0.0492], [44.8, 24.2]),
            ([0.0, -0.7], [0.0, 0.0], [-55.1, -4.8]),
        ] {
            let (q, qd, tau) = (
                Vector::<2>::from(q),
                Vector::<2>::from(qd),
                Vector::<2>::from(tau),
            );
            let generic = m
                .mass(&q)
                .cholesky()
                .unwrap()
                .solve(&(tau - m.n_vec(&q, &qd)));
            // the same bits: the lockstep and the live plant's figures rest on it
            assert_eq!(m.forward(&q, &qd, &tau), generic);
        }
    }

    #[test]
    fn paper_values_and_payload_are_valid_and_bad_ones_are_not() {
        let mut m = Planar2::default();
        assert!(m.validate().is_ok());
        m.x[0] = 8.0;
        assert!(m.validate().is_ok());
        m.x[0] = f64::NAN;
        assert!(matches!(m.validate(), Err(ParamError::NonFinite { .. })));
        m.x[0] = 0.1; // 0.1·0.25 = 0.025 < 1·(0.45² + 0.1²) = 0.2125
        assert!(matches!(
            m.validate(),
            Err(ParamError::NotPositiveDefinite(_))
        ));
        let mut m = Planar2::default();
        m.x[5] = -0.1;
        assert!(matches!(m.validate(), Err(ParamError::OutOfRange { .. })));
    }

    #[test]
    fn n_vec_is_written_out_by_hand() {
        let m = Planar2::default();
        let q = Vector::<2>::new(0.3, 1.1);
        let qd = Vector::<2>::new(0.7, -0.4);
        let (s2, c2) = (1.1f64.sin(), 1.1f64.cos());
        let h = 1.0 * (c2 * 0.1 + s2 * 0.45);
        // N1 = −h q̇2 q̇1 − h (q̇1 + q̇2) q̇2 + FV1 q̇1 + FC1 sign(q̇1)
        let n1 = -h * -0.4 * 0.7 - h * (0.7 - 0.4) * -0.4 + 0.3 * 0.7 + 0.4;
        // N2 = h q̇1² + FV2 q̇2 + FC2 sign(q̇2)
        let n2 = h * 0.7 * 0.7 + 0.15 * -0.4 - 0.25;
        let n = m.n_vec(&q, &qd);
        assert!(
            (n[0] - n1).abs() < 1e-14 && (n[1] - n2).abs() < 1e-14,
            "{n}"
        );
        let _ = frictionless();
    }
}

#[cfg(test)]
mod with_params_tests {
    use super::*;
    use crate::model::with_model_params;

    #[test]
    fn model_params_are_set_others_skipped_and_bad_values_refused() {
        let base = Planar2::default();
        let (m, skipped) =
            with_model_params(&base, &[("ZZ1R", 8.0), ("Q_NOISE_RMS1", 0.1)]).unwrap();
        assert_eq!(m.param(m.param_index("ZZ1R").unwrap()), 8.0);
        assert_eq!(skipped, vec!["Q_NOISE_RMS1"]);
        assert!(matches!(
            with_model_params(&base, &[("ZZ1R", f64::NAN)]),
            Err(ParamError::NonFinite { .. })
        ));
        // ZZ1R·ZZ2 = 0.1·0.25 = 0.025 < L²(MX2² + MY2²) = 0.2125: M(q) not PD for every q.
        assert!(matches!(
            with_model_params(&base, &[("ZZ1R", 0.1)]),
            Err(ParamError::NotPositiveDefinite(_))
        ));
    }
}
