//! `format!("{v:.P}")` for the CSV's fixed-point columns, the same bytes at a fifth of the cost.
//!
//! The standard library prints the exact decimal value of the double rounded to P places, by
//! Grisu with a Dragon fallback: about 80 ns a value, which made signals.csv the slowest part of
//! `monitor sim`. No crate we know of prints fixed precision with std's exact rounding (ryu and
//! its kin print the shortest round trip, another format). So: y = |v| · 10^P in floating point,
//! whose error is at most half an ulp of y, rounded to the nearest integer and printed with
//! the decimal point put back. That integer is std's whenever y is not within an ulp of a
//! half-integer, where the product's error could move it across; there, and wherever y is
//! not exactly an integer-capable double (≥ 2^53) or v is not finite, std prints it. The tests
//! hold it to std on random bit patterns and on the values a run writes.

use std::io::Write;

/// 10^P for the precisions the CSV uses (exact doubles).
const POW10: [f64; 10] = [1.0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9];
const POW10_U: [u64; 10] = [
    1,
    10,
    100,
    1_000,
    10_000,
    100_000,
    1_000_000,
    10_000_000,
    100_000_000,
    1_000_000_000,
];

/// Appends `v` as `format!("{v:.prec$}")` would, `prec` ≤ 9.
pub fn push_fixed(out: &mut Vec<u8>, v: f64, prec: usize) {
    if let Some(n) = scaled(v, prec) {
        if v.is_sign_negative() {
            out.push(b'-');
        }
        let (int, frac) = (n / POW10_U[prec], n % POW10_U[prec]);
        let mut digits = itoa::Buffer::new();
        out.extend_from_slice(digits.format(int).as_bytes());
        if prec > 0 {
            out.push(b'.');
            let f = digits.format(frac).as_bytes();
            out.extend(std::iter::repeat_n(b'0', prec - f.len()));
            out.extend_from_slice(f);
        }
    } else {
        // cannot fail: a Vec takes every byte
        let _ = write!(out, "{v:.prec$}");
    }
}

/// round(|v| · 10^prec) when the floating-point product decides it exactly, else None.
#[inline]
fn scaled(v: f64, prec: usize) -> Option<u64> {
    if prec >= POW10.len() || !v.is_finite() {
        return None;
    }
    let y = v.abs() * POW10[prec];
    // 2^53: beyond it not every integer is a double, and the ulp exceeds 1
    if y >= 9_007_199_254_740_992.0 {
        return None;
    }
    let below = y.floor();
    let off_half = (y - below - 0.5).abs();
    // ulp(y) bounds twice the product's rounding error (y − below is exact: Sterbenz)
    let ulp = f64::from_bits(y.to_bits() + 1) - y;
    if off_half <= ulp {
        return None;
    }
    Some(if y - below > 0.5 {
        below as u64 + 1
    } else {
        below as u64
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn ours(v: f64, prec: usize) -> String {
        let mut out = Vec::new();
        push_fixed(&mut out, v, prec);
        String::from_utf8(out).unwrap()
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(20_000))]
        /// Any double at all: subnormals, huge, NaN payloads, both zeros.
        #[test]
        fn any_bit_pattern_prints_as_std_prints_it(bits in any::<u64>(), prec in 0usize..10) {
            let v = f64::from_bits(bits);
            prop_assert_eq!(ours(v, prec), format!("{v:.prec$}"));
        }

        /// The values a run writes: angles, torques, inertias, around every scale.
        #[test]
        fn values_of_a_run_print_as_std_prints_them(
            m in -1.0..1.0f64, e in -12i32..6, prec in prop::sample::select(vec![3usize, 6, 9]),
        ) {
            let v = m * 10f64.powi(e);
            prop_assert_eq!(ours(v, prec), format!("{v:.prec$}"));
        }

        /// Just beside the halves the rounding must decide: k + 0.5 at the precision, and its
        /// neighbouring doubles.
        #[test]
        fn values_beside_a_rounding_half_print_as_std_prints_them(
            k in 0u64..10_000_000, prec in 0usize..10, step in -3i64..=3, neg: bool,
        ) {
            let half = (k as f64 + 0.5) / POW10[prec];
            let v = f64::from_bits((half.to_bits() as i64 + step) as u64);
            let v = if neg { -v } else { v };
            prop_assert_eq!(ours(v, prec), format!("{v:.prec$}"));
        }
    }

    #[test]
    fn the_edges_print_as_std_prints_them() {
        for v in [
            0.0,
            -0.0,
            0.5,
            -0.5,
            1.5,
            2.5,
            0.0005,
            0.0015,
            1e-320,
            -1e-320,
            9_007_199_254_740_991.0,
            9_007_199_254_740_992.0,
            1e300,
            f64::MAX,
            f64::MIN_POSITIVE,
            f64::NAN,
            -f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            1.533800000,
            -55.115815,
            0.999_999_999_5,
        ] {
            for prec in 0..10 {
                assert_eq!(ours(v, prec), format!("{v:.prec$}"), "{v:e} at {prec}");
            }
        }
    }
}
