//! The adaptive PID computed-torque law, paper eq. (3):
//!
//! τ = M̄ (q̈_ref − λd ė − λp e − λi ∫₀ᵗ e) + N̄,   e = q − q_ref
//!
//! With M̄ = M and N̄ = N the closed loop is e⁽³⁾ + λd ë + λp ė + λi e = 0 (eq. 6); the gains place
//! the three poles of s³ + λd s² + λp s + λi. A triple pole at p gives λd = 3p, λp = 3p², λi = p³
//! (p = 20 rad/s: 60, 1200, 8000).
//!
//! A real controller also limits torque and keeps the integral from winding up: the integral is
//! clamped to ±`integral_limit`, and it does not grow in a cycle in which the torque saturates
//! (conditional integration).

use nalgebra::{SMatrix, SVector};

/// PID gains of eq. (3).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gains {
    pub lambda_d: f64,
    pub lambda_p: f64,
    pub lambda_i: f64,
}

/// Why gains are refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GainsError {
    #[error("gains must be finite and > 0, got λd={0}, λp={1}, λi={2}")]
    NonPositive(f64, f64, f64),
    #[error("s³ + {0}s² + {1}s + {2} is not Hurwitz (needs λd·λp > λi)")]
    Unstable(f64, f64, f64),
    #[error("pole must be finite and > 0, got {0}")]
    BadPole(f64),
}

impl Gains {
    /// Checked gains: positive, and s³ + λd s² + λp s + λi Hurwitz (Routh: λd λp > λi).
    pub fn new(lambda_d: f64, lambda_p: f64, lambda_i: f64) -> Result<Self, GainsError> {
        let ok = [lambda_d, lambda_p, lambda_i]
            .iter()
            .all(|v| v.is_finite() && *v > 0.0);
        if !ok {
            return Err(GainsError::NonPositive(lambda_d, lambda_p, lambda_i));
        }
        if lambda_d * lambda_p <= lambda_i {
            return Err(GainsError::Unstable(lambda_d, lambda_p, lambda_i));
        }
        Ok(Self {
            lambda_d,
            lambda_p,
            lambda_i,
        })
    }

    /// Triple pole at −p: (s + p)³ = s³ + 3p s² + 3p² s + p³.
    pub fn triple_pole(p: f64) -> Result<Self, GainsError> {
        if !(p.is_finite() && p > 0.0) {
            return Err(GainsError::BadPole(p));
        }
        Self::new(3.0 * p, 3.0 * p * p, p * p * p)
    }
}

/// Inputs of one evaluation of the law.
#[derive(Debug, Clone, Copy)]
pub struct LawInput<const N: usize> {
    pub e: [f64; N],
    pub ed: [f64; N],
    pub qdd_ref: [f64; N],
    pub m_bar: SMatrix<f64, N, N>,
    pub n_bar: SVector<f64, N>,
}

/// The law with its integral state.
#[derive(Debug, Clone, Copy)]
pub struct AdaptivePid<const N: usize> {
    gains: Gains,
    ts: f64,
    /// Per joint, N·m (N on a prismatic joint).
    torque_limit: [f64; N],
    integral_limit: f64,
    integral: [f64; N],
}

impl<const N: usize> AdaptivePid<N> {
    pub fn new(gains: Gains, ts: f64, torque_limit: f64, integral_limit: f64) -> Self {
        Self {
            gains,
            ts,
            torque_limit: [torque_limit; N],
            integral_limit,
            integral: [0.0; N],
        }
    }

    pub fn gains(&self) -> Gains {
        self.gains
    }

    /// Each joint's torque limit (a non-finite or non-positive entry: no limit on that joint).
    pub fn set_torque_limits(&mut self, limits: &[f64; N]) {
        for j in 0..N {
            let l = limits[j];
            self.torque_limit[j] = if l.is_finite() && l > 0.0 {
                l
            } else {
                f64::INFINITY
            };
        }
    }

    pub fn torque_limits(&self) -> [f64; N] {
        self.torque_limit
    }

    pub fn integral(&self) -> [f64; N] {
        self.integral
    }

    /// Sets ∫e (a bumpless switch), clamped to ±integral_limit; a non-finite entry keeps its
    /// old value.
    pub fn set_integral(&mut self, i: &[f64; N]) {
        for j in 0..N {
            if i[j].is_finite() {
                self.integral[j] = i[j].clamp(-self.integral_limit, self.integral_limit);
            }
        }
    }

    /// τ of eq. (3); `true` in the second place if a torque limit was hit. Never non-finite:
    /// a non-finite input gives τ = N̄ clipped (or 0).
    pub fn torque(&mut self, x: &LawInput<N>) -> ([f64; N], bool) {
        self.torque_holding(x, false)
    }

    /// [`AdaptivePid::torque`], with the integral held (not advanced) when `hold`: the plant
    /// reported that it clipped the last torque to its rating, so integrating e further would
    /// only wind up a demand the actuator cannot deliver (conditional integration, the same rule
    /// as for the law's own torque limit).
    pub fn torque_holding(&mut self, x: &LawInput<N>, hold: bool) -> ([f64; N], bool) {
        let g = self.gains;
        let mut next = self.integral;
        for j in 0..N {
            next[j] = (next[j] + x.e[j] * self.ts).clamp(-self.integral_limit, self.integral_limit);
        }
        let mut v = SVector::<f64, N>::zeros();
        for j in 0..N {
            v[j] = x.qdd_ref[j] - g.lambda_d * x.ed[j] - g.lambda_p * x.e[j] - g.lambda_i * next[j];
        }
        let raw = x.m_bar * v + x.n_bar;
        let mut tau = [0.0; N];
        let mut saturated = false;
        for j in 0..N {
            let t = if raw[j].is_finite() {
                raw[j]
            } else if x.n_bar[j].is_finite() {
                x.n_bar[j]
            } else {
                0.0
            };
            if t.abs() > self.torque_limit[j] {
                saturated = true;
            }
            tau[j] = t.clamp(-self.torque_limit[j], self.torque_limit[j]);
        }
        if !saturated && !hold && next.iter().all(|v| v.is_finite()) {
            self.integral = next;
        }
        (tau, saturated)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn triple_pole_at_20_gives_60_1200_8000() {
        let g = Gains::triple_pole(20.0).unwrap();
        assert_eq!((g.lambda_d, g.lambda_p, g.lambda_i), (60.0, 1200.0, 8000.0));
        assert!(Gains::new(1.0, 1.0, 2.0).is_err());
        assert!(Gains::triple_pole(f64::NAN).is_err());
    }

    #[test]
    fn matches_eq3_written_out_by_hand() {
        let mut law = AdaptivePid::<2>::new(Gains::triple_pole(20.0).unwrap(), 1e-3, 1e6, 10.0);
        let x = LawInput {
            e: [0.01, -0.02],
            ed: [0.1, 0.05],
            qdd_ref: [1.5, -0.5],
            m_bar: SMatrix::<f64, 2, 2>::new(4.0, 0.5, 0.5, 0.25),
            n_bar: SVector::<f64, 2>::new(0.3, -0.1),
        };
        let (tau, sat) = law.torque(&x);
        assert!(!sat);
        // ∫e after one step: (1e-5, −2e-5)
        // v1 = 1.5 − 60·0.1 − 1200·0.01 − 8000·1e-5 = 1.5 − 6 − 12 − 0.08 = −16.58
        // v2 = −0.5 − 60·0.05 + 1200·0.02 + 8000·2e-5 = −0.5 − 3 + 24 + 0.16 = 20.66
        // τ1 = 4·(−16.58) + 0.5·20.66 + 0.3 = −66.32 + 10.33 + 0.3 = −55.69
        // τ2 = 0.5·(−16.58) + 0.25·20.66 − 0.1 = −8.29 + 5.165 − 0.1 = −3.225
        assert!(
            (tau[0] + 55.69).abs() < 1e-9 && (tau[1] + 3.225).abs() < 1e-9,
            "{tau:?}"
        );
        assert!((law.integral()[0] - 1e-5).abs() < 1e-18);
    }

    #[test]
    fn saturation_clips_and_freezes_the_integral() {
        let mut law = AdaptivePid::<1>::new(Gains::triple_pole(20.0).unwrap(), 1e-3, 10.0, 0.5);
        let x = LawInput {
            e: [1.0],
            ed: [0.0],
            qdd_ref: [0.0],
            m_bar: SMatrix::identity(),
            n_bar: SVector::zeros(),
        };
        let (tau, sat) = law.torque(&x);
        assert!(sat && tau[0] == -10.0);
        assert_eq!(law.integral(), [0.0]);
    }

    #[test]
    fn non_finite_input_never_gives_non_finite_torque() {
        let mut law = AdaptivePid::<2>::new(Gains::triple_pole(20.0).unwrap(), 1e-3, 100.0, 0.5);
        let x = LawInput {
            e: [f64::NAN, 0.0],
            ed: [0.0, f64::INFINITY],
            qdd_ref: [0.0; 2],
            m_bar: SMatrix::identity(),
            n_bar: SVector::zeros(),
        };
        let (tau, _) = law.torque(&x);
        assert!(tau.iter().all(|v| v.is_finite()));
        assert!(law.integral().iter().all(|v| v.is_finite()));
    }
}
