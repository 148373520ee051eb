//! The same scenario from starts a nanoradian apart: how far one run's tracking figure holds.
//!
//! The lockstep is exact: a scenario gives the same figures to the last bit on every run. That
//! does not make a figure a property of the controller. A loop that estimates its model from its
//! own motion carries a nanoradian on to a visible change: the paper's arm reaches 0.0018 rad over
//! its first 2 s as written and 0.0024 with joint 2 started 1 nrad back; the bare Kinova j2s6s200
//! 0.0052 rad as written and 0.050 rad with joint 3 started 1 nrad on (docs/arms.md). Computed
//! torque, which estimates nothing, gives the same figure from every such start, and so does mf on
//! the paper's arm with `max_cond = 100`, which holds M̄ on nearly every window.
//! `monitor sim --starts N` runs the scenario again from N such starts and prints the spread, so
//! that a figure can be stated with its precision.

use super::lockstep::{self, NoisePath};
use crate::cycle::Cycle;
use crate::metrics::TrackingAcc;
use crate::scenario::{prepare_parsed, Prepared};
use crate::signals::SignalRow;
use ::scenario::ConfigError;

/// How far start i moves one joint, rad.
pub const NUDGE_RAD: f64 = 1e-9;

/// Start i: joint (i / 2) mod n, +[`NUDGE_RAD`] for even i and −[`NUDGE_RAD`] for odd i, times
/// 1 + ⌊i / 2n⌋ once every joint had both signs.
pub fn offset(joints: usize, i: usize) -> (usize, f64) {
    let n = joints.max(1);
    let sign = if i.is_multiple_of(2) { 1.0 } else { -1.0 };
    ((i / 2) % n, sign * NUDGE_RAD * (1 + i / (2 * n)) as f64)
}

/// The scenario with the plant's start (its `q0`, or where the reference starts) moved by
/// [`offset`]`(joints, i)`.
pub fn nudged(p: &Prepared, i: usize) -> Result<Prepared, ConfigError> {
    let mut file = p.file.clone();
    let mut q0 = file
        .plant
        .q0
        .clone()
        .unwrap_or_else(|| (0..p.joints).map(|j| p.traj.eval_joint(j, 0.0).0).collect());
    let (j, d) = offset(p.joints, i);
    q0[j] += d;
    file.plant.q0 = Some(q0);
    prepare_parsed(&p.path, file)
}

/// The worst joint's max |e| after the scenario's `judge_after_s`, lockstep, rows not kept.
pub fn worst_max_e(p: &Prepared) -> f64 {
    let mut acc = TrackingAcc::new(p.file.judge_after_s, 0.004);
    lockstep::run_streamed(p, NoisePath::Everywhere, &mut |_: &Cycle, r: &SignalRow| {
        acc.push(r)
    });
    acc.finish().overall.worst_max()
}

/// [`worst_max_e`] of [`nudged`] starts 0..n.
pub fn nudged_figures(p: &Prepared, n: usize) -> Result<Vec<f64>, ConfigError> {
    (0..n).map(|i| Ok(worst_max_e(&nudged(p, i)?))).collect()
}

/// Min, median and max of some runs' figures; a figure that is not finite (a diverged run)
/// counts as the largest.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Spread {
    pub runs: usize,
    pub min: f64,
    pub median: f64,
    pub max: f64,
}

impl Spread {
    pub fn of(values: &[f64]) -> Option<Spread> {
        let mut v: Vec<f64> = values
            .iter()
            .map(|x| if x.is_finite() { *x } else { f64::INFINITY })
            .collect();
        if v.is_empty() {
            return None;
        }
        v.sort_by(f64::total_cmp);
        let n = v.len();
        let median = if !n.is_multiple_of(2) {
            v[n / 2]
        } else {
            0.5 * (v[n / 2 - 1] + v[n / 2])
        };
        Some(Spread {
            runs: n,
            min: v[0],
            median,
            max: v[n - 1],
        })
    }

    /// How many of `values` exceed `limit` (a non-finite one does).
    pub fn over(values: &[f64], limit: f64) -> usize {
        values.iter().filter(|x| !(**x <= limit)).count()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn offsets_visit_every_joint_with_both_signs_then_grow() {
        let o: Vec<(usize, f64)> = (0..8).map(|i| offset(3, i)).collect();
        assert_eq!(
            o,
            vec![
                (0, 1e-9),
                (0, -1e-9),
                (1, 1e-9),
                (1, -1e-9),
                (2, 1e-9),
                (2, -1e-9),
                (0, 2e-9),
                (0, -2e-9)
            ]
        );
        assert_eq!(offset(0, 1), (0, -1e-9));
    }

    #[test]
    fn the_spread_is_min_median_max_and_a_diverged_run_is_the_largest() {
        assert_eq!(Spread::of(&[]), None);
        let s = Spread::of(&[0.3, 0.1, 0.2]).unwrap();
        assert_eq!((s.runs, s.min, s.median, s.max), (3, 0.1, 0.2, 0.3));
        let s = Spread::of(&[0.4, 0.1, 0.2, 0.3]).unwrap();
        assert!((s.median - 0.25).abs() < 1e-15);
        let s = Spread::of(&[0.1, f64::NAN, 0.2]).unwrap();
        assert_eq!((s.median, s.max), (0.2, f64::INFINITY));
        assert_eq!(Spread::over(&[0.004, 0.006, f64::NAN, 0.005], 0.005), 2);
    }

    #[test]
    fn a_nudged_scenario_starts_one_nanoradian_away() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .parent()
            .unwrap()
            .join("scenarios");
        let path = dir.join("paper-nominal-noisefree.toml");
        let p = crate::scenario::prepare(&path).unwrap();
        let q = p.traj.eval_joint(1, 0.0).0;
        let n = nudged(&p, 3).unwrap();
        let q0 = n.file.plant.q0.clone().unwrap();
        assert_eq!(q0[0], p.traj.eval_joint(0, 0.0).0);
        assert_eq!(q0[1], q - 1e-9);
        // a figure of the same order, not the same figure (the paper's arm over 2 s: 0.0018
        // as written, 0.0024 nudged)
        let mut short = p.clone();
        short.cycles = 2000;
        let mut short_n = n.clone();
        short_n.cycles = 2000;
        let (a, b) = (worst_max_e(&short), worst_max_e(&short_n));
        assert!(a.is_finite() && a > 0.0, "{a}");
        assert!(b > a / 3.0 && b < 3.0 * a, "{a} {b}");
    }
}
