//! Where ė comes from: the plant's measured q̇, or a causal differentiator of the measured q.
//!
//! The differentiator is the state-variable filter ẍf = ω²(q − xf) − 2ζω ẋf, whose state ẋf is
//! q̇ low-passed at ω = 2π·cutoff: G(s) = ω² s / (s² + 2ζωs + ω²). It is discretized exactly
//! (zero-order hold on q) with a matrix exponential computed once.

use nalgebra::{Matrix2, Vector2};

/// One joint's differentiator state and the shared discrete system.
#[derive(Debug, Clone, Copy)]
pub struct Differentiator<const N: usize> {
    ad: Matrix2<f64>,
    bd: Vector2<f64>,
    x: [Vector2<f64>; N],
    primed: bool,
}

/// A differentiator that cannot be built.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum DifferentiatorError {
    #[error("cutoff_hz must be in (0, {nyquist}) Hz, got {got}")]
    Cutoff { nyquist: f64, got: f64 },
    #[error("zeta must be > 0, got {0}")]
    Zeta(f64),
}

impl<const N: usize> Differentiator<N> {
    /// `cutoff_hz` ω/2π, `zeta` damping, `ts` period.
    pub fn new(cutoff_hz: f64, zeta: f64, ts: f64) -> Result<Self, DifferentiatorError> {
        if !(cutoff_hz.is_finite() && cutoff_hz > 0.0 && cutoff_hz < 0.5 / ts) {
            return Err(DifferentiatorError::Cutoff {
                nyquist: 0.5 / ts,
                got: cutoff_hz,
            });
        }
        if !(zeta.is_finite() && zeta > 0.0) {
            return Err(DifferentiatorError::Zeta(zeta));
        }
        let w = 2.0 * std::f64::consts::PI * cutoff_hz;
        let a = Matrix2::new(0.0, 1.0, -w * w, -2.0 * zeta * w);
        let b = Vector2::new(0.0, w * w);
        let ad = (a * ts).exp();
        // Bd = A⁻¹ (Ad − I) B; A is invertible (det = ω²).
        // det A = ω² > 0 for the cutoffs accepted above, so the inverse exists.
        let inv = a.try_inverse().unwrap_or_else(Matrix2::zeros);
        let bd = inv * (ad - Matrix2::identity()) * b;
        Ok(Self {
            ad,
            bd,
            x: [Vector2::zeros(); N],
            primed: false,
        })
    }

    /// Feeds q_k; returns the velocity estimate at t_k. The first call starts the filter at rest
    /// at q_0 (no start-up transient from 0).
    pub fn step(&mut self, q: &[f64; N]) -> [f64; N] {
        if !self.primed {
            for j in 0..N {
                self.x[j] = Vector2::new(q[j], 0.0);
            }
            self.primed = true;
        }
        let mut out = [0.0; N];
        for j in 0..N {
            out[j] = self.x[j][1];
            let next = self.ad * self.x[j] + self.bd * q[j];
            self.x[j] = if next.iter().all(|v| v.is_finite()) {
                next
            } else {
                Vector2::new(q[j], 0.0)
            };
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tracks_the_slope_of_a_ramp() {
        let mut d = Differentiator::<1>::new(30.0, 0.8, 1e-3).unwrap();
        let mut v = [0.0];
        for k in 0..500 {
            v = d.step(&[0.7 * k as f64 * 1e-3]);
        }
        // the zero-order hold sees a staircase, whose sampled response ripples by ~0.3 %
        assert!((v[0] - 0.7).abs() < 0.005, "{v:?}");
    }

    #[test]
    fn attenuates_noise_at_173_hz() {
        let mut d = Differentiator::<1>::new(30.0, 0.8, 1e-3).unwrap();
        let mut peak: f64 = 0.0;
        for k in 0..4000 {
            let v = d.step(&[0.01 * (2.0 * std::f64::consts::PI * 173.0 * k as f64 * 1e-3).sin()]);
            if k > 1000 {
                peak = peak.max(v[0].abs());
            }
        }
        // a pure differentiator would give 0.01·2π·173 ≈ 10.9 rad/s
        assert!(peak < 0.5, "{peak}");
    }
}
