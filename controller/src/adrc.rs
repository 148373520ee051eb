//! The extended state observer of active disturbance rejection control (Han; Gao 2003), a
//! model-free baseline.
//!
//! The arm is taken as q̈ = M̄⁻¹τ + f, M̄ a given inertia (ADRC: the constant diag(initial_m);
//! `n_source = "eso"`: the modulating-function estimate) and f everything else: the rest of
//! the dynamics, the coupling between joints, the error in M̄. Per joint, the linear ESO of
//! bandwidth ω_o estimates z = (q, q̇, f) from the measured q and the input acceleration
//! u = (M̄⁻¹τ)_j:
//!
//! ż = A z + B u + L (q − z1),  A = [[0,1,0],[0,0,1],[0,0,0]], B = [0, 1, 0]ᵀ,
//! L = [3ω_o, 3ω_o², ω_o³]ᵀ (all three observer poles at −ω_o),
//!
//! implemented as the current discrete ESO of Miklosovic, Radke and Gao (2006): predict with
//! the exact discretization for a held u, z⁻ = Φ z + Γ u, then correct with the new sample,
//! z = z⁻ + L (q − z⁻₁), with L placing the three poles of the error dynamics at β = e^{−ω_o Ts}:
//! L = [1 − β³, 3(1 − β)²(1 + β)/(2Ts), (1 − β)³/Ts²]. It is exact for a parabola (constant f,
//! held u): f̂ converges to f without bias. (A continuous ESO discretized with the sample held
//! over the period is not: it underestimated a constant acceleration by 25 % at ω_o = 100 rad/s.)
//! The controller then uses N̄ = −M̄·f̂, so that τ = M̄(v − f̂) cancels f: the same law as every
//! other scheme, with the disturbance from the observer.

use nalgebra::{Matrix3, Vector3};

/// One ESO per joint.
#[derive(Debug, Clone, Copy)]
pub struct Eso<const N: usize> {
    phi: Matrix3<f64>,
    gamma: Vector3<f64>,
    gain: Vector3<f64>,
    z: [Vector3<f64>; N],
    primed: bool,
}

/// Why an observer cannot be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EsoError {
    #[error("bandwidth must be finite and > 0 rad/s, got {0}")]
    Bandwidth(f64),
    #[error("the observer gains are not finite")]
    Singular,
}

impl<const N: usize> Eso<N> {
    /// `omega` the observer bandwidth (rad/s), `ts` the period.
    pub fn new(omega: f64, ts: f64) -> Result<Self, EsoError> {
        if !(omega.is_finite() && omega > 0.0) {
            return Err(EsoError::Bandwidth(omega));
        }
        let beta = (-omega * ts).exp();
        let gain = Vector3::new(
            1.0 - beta.powi(3),
            1.5 * (1.0 - beta).powi(2) * (1.0 + beta) / ts,
            (1.0 - beta).powi(3) / (ts * ts),
        );
        let phi = Matrix3::new(1.0, ts, 0.5 * ts * ts, 0.0, 1.0, ts, 0.0, 0.0, 1.0);
        let gamma = Vector3::new(0.5 * ts * ts, ts, 0.0);
        if !gain.iter().all(|g| g.is_finite()) {
            return Err(EsoError::Singular);
        }
        Ok(Self {
            phi,
            gamma,
            gain,
            z: [Vector3::zeros(); N],
            primed: false,
        })
    }

    /// Advances the observer over the last period, in which the input acceleration u was held,
    /// and corrects it with the new sample q; returns f̂ before the step. The first call starts
    /// the observer at rest at q.
    pub fn step(&mut self, q: &[f64; N], u: &[f64; N]) -> [f64; N] {
        if !self.primed {
            for j in 0..N {
                self.z[j] = Vector3::new(q[j], 0.0, 0.0);
            }
            self.primed = true;
        }
        let mut f = [0.0; N];
        for j in 0..N {
            f[j] = self.z[j][2];
            let pred = self.phi * self.z[j] + self.gamma * u[j];
            let next = pred + self.gain * (q[j] - pred[0]);
            self.z[j] = if next.iter().all(|v| v.is_finite()) {
                next
            } else {
                Vector3::new(q[j], 0.0, 0.0)
            };
        }
        f
    }

    /// Starts the observer at q, q̇ with disturbance f (a switch from another scheme).
    pub fn seed(&mut self, q: &[f64; N], qd: &[f64; N], f: &[f64; N]) {
        for j in 0..N {
            self.z[j] = Vector3::new(q[j], qd[j], f[j]);
        }
        self.primed = true;
    }

    /// The observer's current f̂ (after the last step).
    pub fn disturbance(&self) -> [f64; N] {
        std::array::from_fn(|j| self.z[j][2])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn estimates_a_constant_disturbance_acceleration() {
        // q̈ = τ/m + f with m = 2, f = −3 (gravity-like), τ = 1: the observer must find f
        let (m, f, ts) = (2.0, -3.0, 1e-3);
        let mut eso = Eso::<1>::new(100.0, ts).unwrap();
        let (mut q, mut qd) = (0.5, 0.0);
        eso.step(&[q], &[0.0]);
        for _ in 0..2000 {
            let tau = 1.0;
            // exact integration of q̈ = const over one period, then the new sample
            let a = tau / m + f;
            q += qd * ts + 0.5 * a * ts * ts;
            qd += a * ts;
            eso.step(&[q], &[tau / m]);
        }
        let fh = eso.disturbance()[0];
        assert!((fh - f).abs() < 1e-6, "{fh}");
    }

    #[test]
    fn refuses_bad_settings() {
        assert!(Eso::<1>::new(0.0, 1e-3).is_err());
        assert!(Eso::<1>::new(f64::NAN, 1e-3).is_err());
    }
}
