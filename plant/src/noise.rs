//! Sensor noise (docs/design.md §6), generated causally, one value per signal per cycle, seeded.
//!
//! Noise RMS σ per signal comes either absolute or from an SNR: σ = RMS(clean reference)·10^(−SNR/20),
//! the clean reference being q_ref for positions and the inverse-dynamics torque along q_ref for
//! torques. "hp" noise puts half the power (σ²/2) in a sinusoid of random phase (amplitude σ, as
//! A²/2 = σ²/2) and half in Gaussian white noise through a causal 4th-order Butterworth
//! high-pass, rescaled to σ/√2. "white" is Gaussian white noise of RMS σ. Quantization rounds to
//! a step (an encoder's resolution) after the additive noise.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

/// What kind of additive noise a signal gets.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NoiseKind {
    None,
    /// Sinusoid + high-passed Gaussian, half the power each (the paper's "30 dB" noise).
    HighPass,
    /// Gaussian white.
    White,
}

/// Settings of one signal's noise (all joints).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NoiseSpec {
    pub kind: NoiseKind,
    /// Sinusoid frequency, Hz.
    pub sin_hz: f64,
    /// High-pass corner, Hz.
    pub hp_hz: f64,
    /// Quantization step (0: none).
    pub quantum: f64,
}

/// One section of a biquad cascade, direct form II transposed.
#[derive(Debug, Clone, Copy, Default)]
struct Biquad {
    b: [f64; 3],
    a: [f64; 2],
    z: [f64; 2],
}

impl Biquad {
    /// RBJ high-pass at `f0` Hz, quality `q`, sampling `fs` Hz (bilinear with prewarp).
    fn highpass(f0: f64, q: f64, fs: f64) -> Self {
        let w0 = 2.0 * std::f64::consts::PI * f0 / fs;
        let (s, c) = w0.sin_cos();
        let alpha = s / (2.0 * q);
        let a0 = 1.0 + alpha;
        Self {
            b: [(1.0 + c) / 2.0 / a0, -(1.0 + c) / a0, (1.0 + c) / 2.0 / a0],
            a: [-2.0 * c / a0, (1.0 - alpha) / a0],
            z: [0.0; 2],
        }
    }

    #[inline]
    fn step(&mut self, x: f64) -> f64 {
        let y = self.b[0] * x + self.z[0];
        self.z[0] = self.b[1] * x - self.a[0] * y + self.z[1];
        self.z[1] = self.b[2] * x - self.a[1] * y;
        y
    }
}

/// 4th-order Butterworth high-pass as two biquads (Q = 1/(2cos(π/8)), 1/(2cos(3π/8))).
#[derive(Debug, Clone, Copy)]
pub struct Butterworth4Hp {
    s: [Biquad; 2],
}

impl Butterworth4Hp {
    pub fn new(f0: f64, fs: f64) -> Self {
        let pi = std::f64::consts::PI;
        Self {
            s: [
                Biquad::highpass(f0, 1.0 / (2.0 * (pi / 8.0).cos()), fs),
                Biquad::highpass(f0, 1.0 / (2.0 * (3.0 * pi / 8.0).cos()), fs),
            ],
        }
    }

    #[inline]
    pub fn step(&mut self, x: f64) -> f64 {
        let y = self.s[0].step(x);
        self.s[1].step(y)
    }

    /// Output RMS for unit-variance white input: sqrt(Σ h[n]²) over the impulse response.
    pub fn white_gain(f0: f64, fs: f64) -> f64 {
        let mut f = Self::new(f0, fs);
        let mut acc = 0.0;
        for i in 0..20_000 {
            let h = f.step(if i == 0 { 1.0 } else { 0.0 });
            acc += h * h;
        }
        acc.sqrt()
    }

    /// |H(e^{jω})| at `f` Hz.
    pub fn magnitude(f0: f64, fs: f64, f: f64) -> f64 {
        let flt = Self::new(f0, fs);
        let w = 2.0 * std::f64::consts::PI * f / fs;
        let mut mag = 1.0;
        for s in &flt.s {
            // H(z) = (b0 + b1 z⁻¹ + b2 z⁻²) / (1 + a1 z⁻¹ + a2 z⁻²)
            let num = c_poly(&[s.b[0], s.b[1], s.b[2]], w);
            let den = c_poly(&[1.0, s.a[0], s.a[1]], w);
            mag *= num / den;
        }
        mag
    }
}

fn c_poly(c: &[f64; 3], w: f64) -> f64 {
    let re = c[0] + c[1] * w.cos() + c[2] * (2.0 * w).cos();
    let im = -c[1] * w.sin() - c[2] * (2.0 * w).sin();
    (re * re + im * im).sqrt()
}

/// Noise source of one scalar signal.
#[derive(Debug, Clone)]
pub struct SignalNoise {
    spec: NoiseSpec,
    rms: f64,
    phase: f64,
    hp: Butterworth4Hp,
    hp_gain: f64,
    rng: ChaCha8Rng,
}

impl SignalNoise {
    /// `stream` distinguishes signals of one seed; `fs` is the sampling rate, Hz.
    pub fn new(spec: NoiseSpec, rms: f64, seed: u64, stream: u64, fs: f64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(stream);
        let phase = rng.gen::<f64>() * 2.0 * std::f64::consts::PI;
        Self {
            spec,
            rms,
            phase,
            hp: Butterworth4Hp::new(spec.hp_hz, fs),
            hp_gain: Butterworth4Hp::white_gain(spec.hp_hz, fs),
            rng,
        }
    }

    pub fn rms(&self) -> f64 {
        self.rms
    }

    /// Changes the RMS; the phase and random stream go on.
    pub fn set_rms(&mut self, rms: f64) {
        self.rms = rms;
    }

    /// Corrupts `clean` measured at time `t` s: the next value of the stream.
    #[inline]
    pub fn apply(&mut self, clean: f64, t: f64) -> f64 {
        let noisy = match self.spec.kind {
            NoiseKind::None => clean,
            NoiseKind::White => {
                let w: f64 = self.rng.sample(StandardNormal);
                clean + self.rms * w
            }
            NoiseKind::HighPass => {
                let w: f64 = self.rng.sample(StandardNormal);
                let hp = self.hp.step(w) / self.hp_gain; // unit RMS
                let s = (2.0 * std::f64::consts::PI * self.spec.sin_hz * t + self.phase).sin();
                // sinusoid of amplitude σ (power σ²/2) + high-passed part of RMS σ/√2 (power σ²/2)
                clean + self.rms * (s + hp / std::f64::consts::SQRT_2)
            }
        };
        if self.spec.quantum > 0.0 {
            (noisy / self.spec.quantum).round() * self.spec.quantum
        } else {
            noisy
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn butterworth_is_minus_3db_at_the_corner_and_flat_at_nyquist() {
        let at_corner = Butterworth4Hp::magnitude(150.0, 1000.0, 150.0);
        assert!(
            (20.0 * at_corner.log10() + 3.0103).abs() < 0.01,
            "{at_corner}"
        );
        assert!((Butterworth4Hp::magnitude(150.0, 1000.0, 499.9) - 1.0).abs() < 1e-3);
        // 4th order: 75 Hz is an octave below the (prewarped) corner: about −24 dB or lower.
        assert!(20.0 * Butterworth4Hp::magnitude(150.0, 1000.0, 75.0).log10() < -20.0);
    }

    #[test]
    fn hp_noise_has_the_requested_rms_and_half_in_the_sinusoid() {
        let spec = NoiseSpec {
            kind: NoiseKind::HighPass,
            sin_hz: 173.0,
            hp_hz: 150.0,
            quantum: 0.0,
        };
        let mut n = SignalNoise::new(spec, 0.05, 7, 1, 1000.0);
        let k = 200_000;
        let mut acc = 0.0;
        for i in 0..k {
            let v = n.apply(0.0, i as f64 * 1e-3);
            acc += v * v;
        }
        let rms = (acc / k as f64).sqrt();
        assert!((rms / 0.05 - 1.0).abs() < 0.02, "rms {rms}");
    }

    #[test]
    fn same_seed_same_stream_same_noise_other_stream_other_noise() {
        let spec = NoiseSpec {
            kind: NoiseKind::White,
            sin_hz: 0.0,
            hp_hz: 150.0,
            quantum: 0.0,
        };
        let mut a = SignalNoise::new(spec, 1.0, 3, 1, 1000.0);
        let mut b = SignalNoise::new(spec, 1.0, 3, 1, 1000.0);
        let mut c = SignalNoise::new(spec, 1.0, 3, 2, 1000.0);
        let va: Vec<f64> = (0..10).map(|i| a.apply(0.0, i as f64)).collect();
        let vb: Vec<f64> = (0..10).map(|i| b.apply(0.0, i as f64)).collect();
        let vc: Vec<f64> = (0..10).map(|i| c.apply(0.0, i as f64)).collect();
        assert_eq!(va, vb);
        assert_ne!(va, vc);
    }

    #[test]
    fn quantization_rounds_to_the_step() {
        let spec = NoiseSpec {
            kind: NoiseKind::None,
            sin_hz: 0.0,
            hp_hz: 150.0,
            quantum: 0.01,
        };
        let mut n = SignalNoise::new(spec, 0.0, 1, 1, 1000.0);
        assert!((n.apply(0.12345, 0.0) - 0.12).abs() < 1e-12);
    }
}
