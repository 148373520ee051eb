//! Causal Butterworth low-pass filters for the estimator's pre-filter.
//!
//! The simplified model τ = M̄ q̈ + N̄ is linear in (q, τ), so the same linear filter H applied to
//! both sides keeps it, wherever M̄ is nearly constant over the filter's memory:
//! H τ = M̄ (H q)″ + H N̄. The modulating functions then see H q and H τ. They are low-pass
//! themselves, but the shorter the window the more high frequency they pass, and the ω² of the
//! second derivative turns the paper's 173 Hz sinusoid on q (0.03 rad) into ~4·10⁴ rad/s² of
//! apparent acceleration. A 4th-order pre-filter cuts that by (f/fc)⁸ above its corner, which
//! lets a short window (small bias in fast segments) be used under noise.
//!
//! The price is delay: near DC the filter is a pure delay of [`LowPass::delay_samples`], so the
//! window's newest filtered sample describes the arm that long ago and N̄ is extrapolated over
//! it as well as over the window.
//!
//! Sections are RBJ biquads (bilinear transform with pre-warping), direct form II transposed,
//! with the Butterworth Q of each pair of poles. No FMA: bit-reproducible.

/// One second-order section.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Section {
    b: [f64; 3],
    a: [f64; 2],
}

/// Most sections a filter has (order 8).
const MAX_SECTIONS: usize = 4;

/// A Butterworth low-pass of even order 2..=8 and the state of N channels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LowPass<const N: usize> {
    sections: [Section; MAX_SECTIONS],
    count: usize,
    /// z[channel][section]
    z: [[[f64; 2]; MAX_SECTIONS]; N],
    primed: bool,
}

/// Why a filter cannot be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FilterError {
    #[error("cutoff must be in (0, {nyquist}) Hz, got {got}")]
    Cutoff { got: f64, nyquist: f64 },
    #[error("order must be 2, 4, 6 or 8, got {0}")]
    Order(usize),
}

impl<const N: usize> LowPass<N> {
    /// A Butterworth low-pass at `cutoff_hz` of `order` sampled every `ts` s.
    pub fn new(cutoff_hz: f64, order: usize, ts: f64) -> Result<Self, FilterError> {
        let nyquist = 0.5 / ts;
        if !(cutoff_hz.is_finite() && cutoff_hz > 0.0 && cutoff_hz < nyquist) {
            return Err(FilterError::Cutoff {
                got: cutoff_hz,
                nyquist,
            });
        }
        if !(2..=2 * MAX_SECTIONS).contains(&order) || !order.is_multiple_of(2) {
            return Err(FilterError::Order(order));
        }
        let count = order / 2;
        let mut sections = [Section::default(); MAX_SECTIONS];
        let w0 = 2.0 * std::f64::consts::PI * cutoff_hz * ts;
        let (s, c) = w0.sin_cos();
        for (k, sec) in sections.iter_mut().enumerate().take(count) {
            // Butterworth pole pair k: Q = 1 / (2 sin((2k + 1)π / (2·order)))
            let theta = (2 * k + 1) as f64 * std::f64::consts::PI / (2 * order) as f64;
            let q = 1.0 / (2.0 * theta.sin());
            let alpha = s / (2.0 * q);
            let a0 = 1.0 + alpha;
            *sec = Section {
                b: [(1.0 - c) / 2.0 / a0, (1.0 - c) / a0, (1.0 - c) / 2.0 / a0],
                a: [-2.0 * c / a0, (1.0 - alpha) / a0],
            };
        }
        Ok(Self {
            sections,
            count,
            z: [[[0.0; 2]; MAX_SECTIONS]; N],
            primed: false,
        })
    }

    /// Group delay at DC, in samples: Σ over sections of Σ n·bₙ/Σ bₙ − Σ n·aₙ/Σ aₙ (a₀ = 1).
    pub fn delay_samples(&self) -> f64 {
        self.sections[..self.count]
            .iter()
            .map(|s| {
                let sb = s.b[0] + s.b[1] + s.b[2];
                let sa = 1.0 + s.a[0] + s.a[1];
                (s.b[1] + 2.0 * s.b[2]) / sb - (s.a[0] + 2.0 * s.a[1]) / sa
            })
            .sum()
    }

    /// Filters one sample of every channel. The first call starts every section at rest at
    /// that input (no transient from 0); a non-finite state restarts the channel the same way.
    #[inline]
    pub fn step(&mut self, x: &[f64; N]) -> [f64; N] {
        if !self.primed {
            self.reset_to(x);
        }
        let mut out = [0.0; N];
        for (j, o) in out.iter_mut().enumerate() {
            let mut v = x[j];
            for (sec, z) in self.sections[..self.count].iter().zip(&mut self.z[j]) {
                let y = sec.b[0] * v + z[0];
                z[0] = sec.b[1] * v - sec.a[0] * y + z[1];
                z[1] = sec.b[2] * v - sec.a[1] * y;
                v = y;
            }
            if v.is_finite() {
                *o = v;
            } else {
                self.rest_channel(j, x[j]);
                *o = if x[j].is_finite() { x[j] } else { 0.0 };
            }
        }
        out
    }

    /// Every channel at rest at x, as if x had always been the input.
    pub fn settle(&mut self, x: &[f64; N]) {
        self.reset_to(x);
    }

    fn reset_to(&mut self, x: &[f64; N]) {
        for (j, v) in x.iter().enumerate() {
            self.rest_channel(j, *v);
        }
        self.primed = true;
    }

    /// Steady state for a constant input x (unit DC gain): z1 = (b2 − a2)x, z0 = (b1 − a1)x + z1.
    fn rest_channel(&mut self, j: usize, x: f64) {
        let x = if x.is_finite() { x } else { 0.0 };
        for (sec, z) in self.sections[..self.count].iter().zip(&mut self.z[j]) {
            z[1] = (sec.b[2] - sec.a[1]) * x;
            z[0] = (sec.b[1] - sec.a[0]) * x + z[1];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn gain(f: &mut LowPass<1>, hz: f64) -> f64 {
        let mut peak: f64 = 0.0;
        for k in 0..6000 {
            let y = f.step(&[(2.0 * PI * hz * k as f64 * 1e-3).sin()])[0];
            if k > 3000 {
                peak = peak.max(y.abs());
            }
        }
        peak
    }

    #[test]
    fn minus_3db_at_the_corner_and_order_times_6db_per_octave_above() {
        for order in [2, 4, 8] {
            let mut f = LowPass::<1>::new(40.0, order, 1e-3).unwrap();
            let g = gain(&mut f, 40.0);
            assert!((20.0 * g.log10() + 3.01).abs() < 0.1, "order {order}: {g}");
        }
        let mut f = LowPass::<1>::new(40.0, 4, 1e-3).unwrap();
        // 173 Hz is > 2 octaves above 40 Hz: 4th order gives at least 24 dB per octave
        assert!(20.0 * gain(&mut f, 173.0).log10() < -50.0);
        let mut f = LowPass::<1>::new(40.0, 4, 1e-3).unwrap();
        assert!((gain(&mut f, 1.0) - 1.0).abs() < 1e-3);
    }

    #[test]
    fn starts_at_rest_and_delays_a_ramp_by_its_group_delay() {
        let mut f = LowPass::<2>::new(40.0, 4, 1e-3).unwrap();
        let y = f.step(&[0.7, -2.0]);
        assert!(
            (y[0] - 0.7).abs() < 1e-12 && (y[1] + 2.0).abs() < 1e-12,
            "no start-up transient: {y:?}"
        );
        let d = f.delay_samples();
        assert!(d > 5.0 && d < 15.0, "{d}");
        let mut y = [0.0; 2];
        let mut x = 0.0;
        for k in 0..2000 {
            x = 0.7 + 0.01 * k as f64;
            y = f.step(&[x, -2.0]);
        }
        // a ramp of slope 0.01 per sample lags by slope × delay
        assert!(
            ((x - y[0]) / 0.01 - d).abs() < 1e-6,
            "{} vs {d}",
            (x - y[0]) / 0.01
        );
        assert!((y[1] + 2.0).abs() < 1e-12);
    }

    #[test]
    fn refuses_bad_settings_and_recovers_from_non_finite_input() {
        assert!(LowPass::<1>::new(0.0, 4, 1e-3).is_err());
        assert!(LowPass::<1>::new(500.0, 4, 1e-3).is_err());
        assert!(LowPass::<1>::new(40.0, 3, 1e-3).is_err());
        assert!(LowPass::<1>::new(40.0, 10, 1e-3).is_err());
        let mut f = LowPass::<1>::new(40.0, 4, 1e-3).unwrap();
        f.step(&[1.0]);
        let y = f.step(&[f64::NAN]);
        assert!(y[0].is_finite(), "{y:?}");
        let y = f.step(&[1.0]);
        assert!(y[0].is_finite());
    }
}
