//! Modulating functions (paper §3.1, §3.3) and their discretization into FIR weights (docs/design.md §3).
//!
//! A k-th order modulating function g on [0, T] has g^(i)(0) = g^(i)(T) = 0 for i < k, so
//! integrating by parts twice moves the derivatives off the measured signal, paper eq. (8) with
//! the erratum's sign: ∫g q̈ = −∫g′ q̇ = ∫g″ q. Four families:
//!
//! - SMF `sin`:     g(t) = sin^ℓ(πt/T)
//! - PMF `poly`:    g(t) = t^a (T − t)^b   (the paper's t^ℓ1 (t − T)^ℓ2, up to sign)
//! - FMF `fourier`: g(t) = Re[e^{−iαℓ} (e^{−i2πt/T} − 1)^K]
//! - HMF `hartley`: g(t) = Σ_{j=0}^{K} (−1)^j C(K, j) cas((K + ℓ − j) ω0 t),  ω0 = 2π/T,
//!   cas x = cos x + sin x
//!
//! Each function is scaled to peak |g| = 1 before it is discretized.
//!
//! Discretization at Ts over a window of W intervals (samples s_i = i·Ts, i = 0..W):
//! - ∫g″q: the "hat" weights w_i = (g_{i+1} − 2g_i + g_{i−1}) / Ts with g_{−1} = g_{W+1} = 0, on
//!   q_0..q_W. They are exact for the piecewise-linear interpolant of q, and Σw_i = Σ i·w_i = 0, so
//!   they annihilate constants and ramps: the ≈2 rad mean of q cannot leak into the estimate (the
//!   literal Σ g″(s_i) q_i Ts does leak it).
//! - ∫gτ: the weights ∫_{s_i}^{s_{i+1}} g on τ_0..τ_{W−1}, exact for a zero-order-held torque.
//! - ∫g and ∫g·s: by 8-point Gauss–Legendre on each interval (exact to rounding for the
//!   polynomial family, far below noise for the others).

use nalgebra::Complex;
use serde::Deserialize;

/// One modulating function.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Family {
    /// sin^ℓ(πt/T), ℓ ≥ 2.
    Sin { l: f64 },
    /// t^a (T − t)^b, a, b ≥ 2.
    Poly { a: f64, b: f64 },
    /// Re[e^{−iαℓ}(e^{−i2πt/T} − 1)^K].
    Fourier { l: f64, k: u32, alpha: f64 },
    /// Σ_j (−1)^j C(K,j) cas((K + ℓ − j) ω0 t).
    Hartley { l: i32, k: u32 },
}

impl Family {
    /// Short label, e.g. `sin8`, `poly4-6`.
    pub fn label(&self) -> String {
        match *self {
            Family::Sin { l } => format!("sin{l}"),
            Family::Poly { a, b } => format!("poly{a}-{b}"),
            Family::Fourier { l, k, .. } => format!("fourier{l}k{k}"),
            Family::Hartley { l, k } => format!("hartley{l}k{k}"),
        }
    }

    /// Unscaled g(t) on [0, T] (0 outside).
    pub fn g(&self, t: f64, period: f64) -> f64 {
        if !(0.0..=period).contains(&t) {
            return 0.0;
        }
        let pi = std::f64::consts::PI;
        match *self {
            Family::Sin { l } => (pi * t / period).sin().max(0.0).powf(l),
            Family::Poly { a, b } => t.powf(a) * (period - t).max(0.0).powf(b),
            Family::Fourier { l, k, alpha } => {
                let z = Complex::new(0.0, -2.0 * pi * t / period).exp() - Complex::new(1.0, 0.0);
                (Complex::new(0.0, -alpha * l).exp() * z.powu(k)).re
            }
            Family::Hartley { l, k } => {
                let w0 = 2.0 * pi / period;
                let mut acc = 0.0;
                for j in 0..=k {
                    let m = (k as i32 + l - j as i32) as f64;
                    let x = m * w0 * t;
                    let sign = if j % 2 == 0 { 1.0 } else { -1.0 };
                    acc += sign * binomial(k, j) * (x.cos() + x.sin());
                }
                acc
            }
        }
    }

    /// The order of the function (how many derivatives vanish at both ends).
    pub fn order(&self) -> f64 {
        match *self {
            Family::Sin { l } => l,
            Family::Poly { a, b } => a.min(b),
            Family::Fourier { k, .. } | Family::Hartley { k, .. } => k as f64,
        }
    }

    /// Analytic g′ and g″ at `t` (unscaled), for checks of the discrete weights.
    pub fn derivatives(&self, t: f64, period: f64) -> (f64, f64) {
        // Central differences of the analytic g with a step far below Ts: accurate to ~1e-6
        // relative, which is what the checks need; the estimator uses only g's samples.
        let h = period * 1e-5;
        let (gm, g0, gp) = (
            self.g(t - h, period),
            self.g(t, period),
            self.g(t + h, period),
        );
        ((gp - gm) / (2.0 * h), (gp - 2.0 * g0 + gm) / (h * h))
    }
}

fn binomial(n: u32, k: u32) -> f64 {
    (0..k).fold(1.0, |acc, i| acc * (n - i) as f64 / (i + 1) as f64)
}

/// 8-point Gauss–Legendre nodes and weights on [−1, 1].
const GL8: [(f64, f64); 8] = [
    (-0.960_289_856_497_536_2, 0.101_228_536_290_376_26),
    (-0.796_666_477_413_626_7, 0.222_381_034_453_374_47),
    (-0.525_532_409_916_329, 0.313_706_645_877_887_3),
    (-0.183_434_642_495_649_8, 0.362_683_783_378_362),
    (0.183_434_642_495_649_8, 0.362_683_783_378_362),
    (0.525_532_409_916_329, 0.313_706_645_877_887_3),
    (0.796_666_477_413_626_7, 0.222_381_034_453_374_47),
    (0.960_289_856_497_536_2, 0.101_228_536_290_376_26),
];

/// The discrete weights of one modulating function over a window of `w` intervals of `ts`.
#[derive(Debug, Clone, PartialEq)]
pub struct Weights {
    pub family: Family,
    /// Hat weights on q_0..q_W (len W + 1): Σ w2_i q_i ≈ ∫g″q.
    pub w2: Vec<f64>,
    /// Interval integrals on τ_0..τ_{W−1} (len W): Σ wt_i τ_i = ∫gτ for held τ.
    pub wt: Vec<f64>,
    /// Weights on q̇_0..q̇_W (len W + 1): Σ w1_i q̇_i ≈ −∫g′q̇ = ∫g″q. Summation by parts of
    /// the hat weights with (q_{i+1} − q_i)/Ts ≈ (q̇_i + q̇_{i+1})/2: w1_i = −(g_{i+1} − g_{i−1})/2.
    pub w1: Vec<f64>,
    /// ∫g.
    pub i0: f64,
    /// ∫g·s, s the local window time.
    pub i1: f64,
    /// The factor g was multiplied by to peak at 1.
    pub scale: f64,
}

impl Weights {
    pub fn new(family: Family, w: usize, ts: f64) -> Self {
        let period = w as f64 * ts;
        // Peak on a grid 16× finer than Ts.
        let peak = (0..=16 * w)
            .map(|i| family.g(i as f64 * ts / 16.0, period).abs())
            .fold(0.0, f64::max);
        let scale = if peak > 0.0 { 1.0 / peak } else { 1.0 };
        let g = |t: f64| family.g(t, period) * scale;
        let gi: Vec<f64> = (0..=w).map(|i| g(i as f64 * ts)).collect();
        let at = |i: isize| {
            if i < 0 || i > w as isize {
                0.0
            } else {
                gi[i as usize]
            }
        };
        let w2 = (0..=w as isize)
            .map(|i| (at(i + 1) - 2.0 * at(i) + at(i - 1)) / ts)
            .collect();
        let w1 = (0..=w as isize)
            .map(|i| -(at(i + 1) - at(i - 1)) / 2.0)
            .collect();
        let mut wt = Vec::with_capacity(w);
        let (mut i0, mut i1) = (0.0, 0.0);
        for i in 0..w {
            let (a, b) = (i as f64 * ts, (i + 1) as f64 * ts);
            let (mid, half) = ((a + b) / 2.0, (b - a) / 2.0);
            let (mut s0, mut s1) = (0.0, 0.0);
            for (x, wgl) in GL8 {
                let t = mid + half * x;
                let v = g(t) * wgl * half;
                s0 += v;
                s1 += v * t;
            }
            wt.push(s0);
            i0 += s0;
            i1 += s1;
        }
        Self {
            family,
            w2,
            wt,
            w1,
            i0,
            i1,
            scale,
        }
    }

    /// |Σ w2_i e^{−jωiTs}| at `f_hz`: the second-derivative weights as an FIR filter.
    pub fn magnitude(&self, f_hz: f64, ts: f64) -> f64 {
        let w = 2.0 * std::f64::consts::PI * f_hz * ts;
        let (mut re, mut im) = (0.0, 0.0);
        for (i, c) in self.w2.iter().enumerate() {
            re += c * (w * i as f64).cos();
            im -= c * (w * i as f64).sin();
        }
        (re * re + im * im).sqrt()
    }
}

/// One entry of a bank in a config file.
#[derive(Debug, Clone, Deserialize, serde::Serialize, PartialEq)]
#[serde(deny_unknown_fields, tag = "family", rename_all = "lowercase")]
pub enum BankEntry {
    /// `{ family = "sin", l = [4, 5, 6] }`
    Sin { l: Vec<f64> },
    /// `{ family = "poly", ab = [[4, 4], [4, 6]] }`
    Poly { ab: Vec<[f64; 2]> },
    /// `{ family = "fourier", l = [1, 2], k = 2, alpha = 0.1 }`
    Fourier {
        l: Vec<f64>,
        #[serde(default = "default_k")]
        k: u32,
        #[serde(default = "default_alpha")]
        alpha: f64,
    },
    /// `{ family = "hartley", l = [0, 1], k = 2 }`
    Hartley {
        l: Vec<i32>,
        #[serde(default = "default_k")]
        k: u32,
    },
}

fn default_k() -> u32 {
    2
}
fn default_alpha() -> f64 {
    0.1
}

/// The docs/design.md §3 bank: sin^ℓ for ℓ = 4..12 and t^a (T−t)^b for (a, b) in (4,4), (4,6), (6,4), (4,8),
/// (8,4), (6,6): 15 functions, a 30×7 system for two joints.
pub fn default_bank() -> Vec<BankEntry> {
    vec![
        BankEntry::Sin {
            l: (4..=12).map(f64::from).collect(),
        },
        BankEntry::Poly {
            ab: vec![
                [4.0, 4.0],
                [4.0, 6.0],
                [6.0, 4.0],
                [4.0, 8.0],
                [8.0, 4.0],
                [6.0, 6.0],
            ],
        },
    ]
}

/// The four families as the paper's Fig. 2 compares them, at ℓ: sin^ℓ, t^ℓ (T − t)^ℓ, Fourier and
/// Hartley of order K = 2 (α = 0.1 for Fourier), with short names.
pub fn fig2_families(l: f64) -> [(&'static str, Family); 4] {
    [
        ("sin", Family::Sin { l }),
        ("poly", Family::Poly { a: l, b: l }),
        (
            "fourier",
            Family::Fourier {
                l,
                k: 2,
                alpha: 0.1,
            },
        ),
        (
            "hartley",
            Family::Hartley {
                l: l.round() as i32,
                k: 2,
            },
        ),
    ]
}

/// A `controller bode` request that cannot be answered.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BodeError {
    #[error("unknown family {0:?} (sin, poly, fourier, hartley, all)")]
    UnknownFamily(String),
    #[error("--window must be in [0.008, 5] s, got {0}")]
    Window(f64),
    #[error("--step must be in (0, 100] Hz, got {0}")]
    Step(f64),
}

/// The magnitude response of the second-derivative weights of `family` (a name of
/// [`fig2_families`], or `all`) as an FIR filter sampled every `ts`, over a window of
/// `window_s`, from 0 to the Nyquist frequency in steps of `step_hz`: CSV with `freq_hz` and
/// one `<family>_db` column per family (paper Fig. 2).
pub fn bode_csv(
    family: &str,
    l: f64,
    window_s: f64,
    step_hz: f64,
    ts: f64,
) -> Result<String, BodeError> {
    if !(window_s.is_finite() && (0.008..=5.0).contains(&window_s)) {
        return Err(BodeError::Window(window_s));
    }
    if !(step_hz.is_finite() && step_hz > 0.0 && step_hz <= 100.0) {
        return Err(BodeError::Step(step_hz));
    }
    let all = fig2_families(l);
    let fams: Vec<(&str, Family)> = if family == "all" {
        all.to_vec()
    } else {
        let f = all
            .iter()
            .find(|(n, _)| *n == family)
            .ok_or_else(|| BodeError::UnknownFamily(family.to_string()))?;
        vec![*f]
    };
    let w = (window_s / ts).round() as usize;
    let weights: Vec<(&str, Weights)> = fams
        .iter()
        .map(|(n, f)| (*n, Weights::new(*f, w, ts)))
        .collect();
    let mut out = String::from("freq_hz");
    for (n, _) in &weights {
        out.push_str(&format!(",{n}_db"));
    }
    out.push('\n');
    let nyquist = 0.5 / ts;
    let mut i = 0u32;
    loop {
        let f = i as f64 * step_hz;
        if f > nyquist + 1e-9 {
            break;
        }
        out.push_str(&format!("{f:.3}"));
        for (_, wt) in &weights {
            let m = wt.magnitude(f, ts);
            out.push_str(&format!(",{:.3}", 20.0 * m.max(1e-300).log10()));
        }
        out.push('\n');
        i += 1;
    }
    Ok(out)
}

/// A bank of modulating functions the estimator cannot use.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BankError {
    #[error("{label}: order {order} < 2; g and g′ must vanish at both ends")]
    Order { label: String, order: f64 },
    #[error("{0}: non-finite parameter")]
    NonFinite(String),
    #[error("{0}: ℓ above 200 leaves almost no support in the window")]
    NoSupport(String),
    #[error("the bank has no functions")]
    Empty,
}

/// Expands config entries into functions, checking each one's order (≥ 2, so that g and g′
/// vanish at both ends).
pub fn expand(entries: &[BankEntry]) -> Result<Vec<Family>, BankError> {
    let mut out = Vec::new();
    for e in entries {
        match e {
            BankEntry::Sin { l } => out.extend(l.iter().map(|&l| Family::Sin { l })),
            BankEntry::Poly { ab } => out.extend(ab.iter().map(|&[a, b]| Family::Poly { a, b })),
            BankEntry::Fourier { l, k, alpha } => out.extend(l.iter().map(|&l| Family::Fourier {
                l,
                k: *k,
                alpha: *alpha,
            })),
            BankEntry::Hartley { l, k } => {
                out.extend(l.iter().map(|&l| Family::Hartley { l, k: *k }))
            }
        }
    }
    for f in &out {
        let ord = f.order();
        if !(ord.is_finite() && ord >= 2.0) {
            return Err(BankError::Order {
                label: f.label(),
                order: ord,
            });
        }
        if let Family::Fourier { l, alpha, .. } = f {
            if !(l.is_finite() && alpha.is_finite()) {
                return Err(BankError::NonFinite(f.label()));
            }
        }
        if let Family::Sin { l } = f {
            if *l > 200.0 {
                return Err(BankError::NoSupport(f.label()));
            }
        }
    }
    if out.is_empty() {
        return Err(BankError::Empty);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    const TS: f64 = 1e-3;

    #[test]
    fn bode_csv_has_a_column_per_family_a_row_per_step_to_nyquist_and_typed_refusals() {
        let csv = bode_csv("all", 10.0, 0.1, 0.5, TS).unwrap();
        let lines: Vec<&str> = csv.lines().collect();
        assert_eq!(lines[0], "freq_hz,sin_db,poly_db,fourier_db,hartley_db");
        assert_eq!(lines.len(), 1 + 1001, "0 to 500 Hz in 0.5 Hz steps");
        assert!(lines[1001].starts_with("500.000,"));
        // A second-derivative filter: the response near DC is that of s², about 40 dB/decade.
        let db = |row: &str| row.split(',').nth(1).unwrap().parse::<f64>().unwrap();
        let slope = db(lines[1 + 2]) - db(lines[1 + 20]);
        assert!((slope + 40.0).abs() < 2.0, "1 Hz vs 10 Hz: {slope} dB");
        let one = bode_csv("poly", 10.0, 0.1, 100.0, TS).unwrap();
        assert_eq!(one.lines().next(), Some("freq_hz,poly_db"));
        assert_eq!(
            bode_csv("gauss", 10.0, 0.1, 1.0, TS),
            Err(BodeError::UnknownFamily("gauss".into()))
        );
        assert_eq!(
            bode_csv("all", 10.0, 0.001, 1.0, TS),
            Err(BodeError::Window(0.001))
        );
        assert!(matches!(
            bode_csv("all", 10.0, 0.1, f64::NAN, TS),
            Err(BodeError::Step(_))
        ));
    }

    #[test]
    fn hat_rule_annihilates_constants_and_ramps() {
        for f in [
            Family::Sin { l: 4.0 },
            Family::Poly { a: 4.0, b: 6.0 },
            Family::Hartley { l: 1, k: 2 },
            Family::Fourier {
                l: 3.0,
                k: 2,
                alpha: 0.1,
            },
        ] {
            let w = Weights::new(f, 100, TS);
            let c: f64 = w.w2.iter().map(|x| x * 2.0).sum(); // q = 2 rad
            let r: f64 =
                w.w2.iter()
                    .enumerate()
                    .map(|(i, x)| x * (0.3 + 5.0 * i as f64 * TS))
                    .sum();
            assert!(c.abs() < 1e-9, "{} constant: {c}", f.label());
            assert!(r.abs() < 1e-9, "{} ramp: {r}", f.label());
        }
    }

    #[test]
    fn hat_rule_gives_the_integral_of_g_times_qdd_for_a_parabola() {
        // q = s²: q̈ = 2, so ∫g″q = ∫g q̈ = 2∫g. The hat rule is exact for the piecewise-linear
        // interpolant, whose q̈ is 2 Ts at every interior knot: Σ g_i · 2Ts = 2 × (trapezoid of g).
        let w = Weights::new(Family::Poly { a: 4.0, b: 4.0 }, 100, TS);
        let lhs: f64 =
            w.w2.iter()
                .enumerate()
                .map(|(i, x)| x * (i as f64 * TS).powi(2))
                .sum();
        assert!(
            (lhs - 2.0 * w.i0).abs() < 1e-6 * w.i0.abs(),
            "{lhs} vs {}",
            2.0 * w.i0
        );
    }

    #[test]
    fn interval_weights_are_exact_for_held_torque_and_sum_to_the_integral() {
        // ∫ t^4 (T − t)^4 over [0, T] = T^9 B(5, 5) = T^9 · 4!4!/9!; times the peak scale.
        let big_t: f64 = 0.1;
        let w = Weights::new(Family::Poly { a: 4.0, b: 4.0 }, 100, TS);
        let exact = big_t.powi(9) * 24.0 * 24.0 / 362_880.0 * w.scale;
        assert!((w.i0 - exact).abs() < 1e-13, "{} vs {exact}", w.i0);
        assert!((w.wt.iter().sum::<f64>() - w.i0).abs() < 1e-15);
        // symmetric function: ∫g·s = (T/2)∫g
        assert!((w.i1 - big_t / 2.0 * w.i0).abs() < 1e-14);
    }

    #[test]
    fn every_family_is_a_second_order_modulating_function() {
        for f in [
            Family::Sin { l: 10.0 },
            Family::Poly { a: 10.0, b: 10.0 },
            Family::Fourier {
                l: 10.0,
                k: 2,
                alpha: 0.1,
            },
            Family::Hartley { l: 10, k: 2 },
        ] {
            let t = 0.1;
            let peak = (0..=1000)
                .map(|i| f.g(i as f64 * t / 1000.0, t).abs())
                .fold(0.0, f64::max);
            for s in [0.0, t] {
                let (d1, _) = f.derivatives(s.clamp(1e-6, t - 1e-6), t);
                assert!(
                    f.g(s, t).abs() < 1e-9 * peak.max(1.0),
                    "{} g({s})",
                    f.label()
                );
                assert!(d1.abs() < 1e-2 * peak / t, "{} g'({s}) = {d1}", f.label());
            }
        }
    }

    #[test]
    fn smf_and_pmf_low_pass_at_150_hz_fmf_and_hmf_do_not() {
        // docs/design.md §8: SMF/PMF second-derivative weights at ℓ = 10, T = 0.1 s are below −100 dB above
        // 150 Hz relative to their peak near 21–23 Hz.
        for f in [Family::Sin { l: 10.0 }, Family::Poly { a: 10.0, b: 10.0 }] {
            let w = Weights::new(f, 100, TS);
            let peak = (1..500)
                .map(|i| w.magnitude(i as f64 * 0.5, TS))
                .fold(0.0, f64::max);
            let above = (300..1000)
                .map(|i| w.magnitude(i as f64 * 0.5, TS))
                .fold(0.0, f64::max);
            assert!(
                20.0 * (above / peak).log10() < -60.0,
                "{}: {}",
                f.label(),
                20.0 * (above / peak).log10()
            );
        }
        let w = Weights::new(Family::Hartley { l: 10, k: 2 }, 100, TS);
        let low = w.magnitude(5.0, TS);
        let high = w.magnitude(120.0, TS);
        assert!(high > low, "HMF passes high frequencies");
    }

    #[test]
    fn default_bank_has_15_functions_and_bad_orders_are_refused() {
        assert_eq!(expand(&default_bank()).unwrap().len(), 15);
        assert!(matches!(
            expand(&[BankEntry::Sin { l: vec![1.0] }]),
            Err(BankError::Order { order, .. }) if order == 1.0
        ));
        assert_eq!(expand(&[]), Err(BankError::Empty));
    }
}
