//! Rest-to-rest reference trajectories through via points (docs/design.md §7).
//!
//! Joint j moves from via p_i to p_{i+1} over duration D_i with a polynomial blend
//! q(t) = p_i + (p_{i+1} − p_i)·s(τ), τ = (t − t_i)/D_i ∈ [0, 1], where s is
//! the quintic 10τ³ − 15τ⁴ + 6τ⁵ (zero velocity and acceleration at both ends) or the 7th-order
//! 35τ⁴ − 84τ⁵ + 70τ⁶ − 20τ⁷ (zero jerk too). Each joint has its own via times: if both joints
//! shared them, q̈1 and q̈2 would be proportional in every segment and M̄11, M̄12, M̄22 could not be
//! separated. Before the first via the reference rests at it; after the last, at the last.

use serde::Deserialize;

/// Polynomial order of each rest-to-rest segment.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Blend {
    #[default]
    Quintic,
    Septic,
}

/// One joint's via points and segment durations.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct JointPath {
    /// Via points, rad (at least one).
    pub vias: Vec<f64>,
    /// Duration of each segment, s (one fewer than vias).
    pub durations: Vec<f64>,
}

/// The `[trajectory]` section of a scenario.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TrajectoryConfig {
    #[serde(default)]
    pub blend: Blend,
    /// One path per joint.
    pub joints: Vec<JointPath>,
}

impl Default for TrajectoryConfig {
    /// The default 8 s trajectory of docs/design.md §7.
    fn default() -> Self {
        Self {
            blend: Blend::Quintic,
            joints: vec![
                JointPath {
                    vias: vec![1.5338, 0.30, 1.80, -0.20, 1.20, 0.00, 1.60, 0.80],
                    durations: vec![1.0, 1.3, 0.9, 1.2, 1.1, 1.4, 1.1],
                },
                JointPath {
                    vias: vec![2.0522, 0.80, 2.40, 0.50, 1.90, 0.20, 1.50, 1.00],
                    durations: vec![1.2, 0.8, 1.5, 1.0, 1.3, 1.2, 1.0],
                },
            ],
        }
    }
}

/// Why a trajectory cannot be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TrajectoryError {
    #[error("trajectory has no joints")]
    NoJoints,
    #[error("trajectory has {0} joints; at most {1} are supported")]
    TooManyJoints(usize, usize),
    #[error("joint {joint}: needs at least one via point")]
    NoVias { joint: usize },
    #[error("joint {joint}: {vias} via points need {} durations, got {durations}", vias - 1)]
    DurationCount {
        joint: usize,
        vias: usize,
        durations: usize,
    },
    #[error("joint {joint}: via {index} is not finite")]
    NonFiniteVia { joint: usize, index: usize },
    #[error("joint {joint}: duration {index} must be finite and > 0, got {value}")]
    BadDuration {
        joint: usize,
        index: usize,
        value: f64,
    },
}

/// Reference position, velocity and acceleration of every joint at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reference<const N: usize> {
    pub q: [f64; N],
    pub qd: [f64; N],
    pub qdd: [f64; N],
}

#[derive(Debug, Clone)]
struct Segment {
    t0: f64,
    duration: f64,
    from: f64,
    to: f64,
}

/// A validated trajectory, ready to evaluate without allocating.
#[derive(Debug, Clone)]
pub struct Trajectory {
    blend: Blend,
    joints: Vec<Vec<Segment>>,
    rest: Vec<f64>,
    end_time: f64,
}

/// Most joints a trajectory may have (the protocol's limit).
pub const MAX_TRAJECTORY_JOINTS: usize = 8;

impl Trajectory {
    pub fn new(cfg: &TrajectoryConfig) -> Result<Self, TrajectoryError> {
        if cfg.joints.is_empty() {
            return Err(TrajectoryError::NoJoints);
        }
        if cfg.joints.len() > MAX_TRAJECTORY_JOINTS {
            return Err(TrajectoryError::TooManyJoints(
                cfg.joints.len(),
                MAX_TRAJECTORY_JOINTS,
            ));
        }
        let mut joints = Vec::new();
        let mut rest = Vec::new();
        let mut end_time: f64 = 0.0;
        for (j, p) in cfg.joints.iter().enumerate() {
            if p.vias.is_empty() {
                return Err(TrajectoryError::NoVias { joint: j + 1 });
            }
            if p.durations.len() + 1 != p.vias.len() {
                return Err(TrajectoryError::DurationCount {
                    joint: j + 1,
                    vias: p.vias.len(),
                    durations: p.durations.len(),
                });
            }
            if let Some(i) = p.vias.iter().position(|v| !v.is_finite()) {
                return Err(TrajectoryError::NonFiniteVia {
                    joint: j + 1,
                    index: i + 1,
                });
            }
            let mut t = 0.0;
            let mut segs = Vec::new();
            for (i, &d) in p.durations.iter().enumerate() {
                if !(d.is_finite() && d > 0.0) {
                    return Err(TrajectoryError::BadDuration {
                        joint: j + 1,
                        index: i + 1,
                        value: d,
                    });
                }
                segs.push(Segment {
                    t0: t,
                    duration: d,
                    from: p.vias[i],
                    to: p.vias[i + 1],
                });
                t += d;
            }
            end_time = end_time.max(t);
            joints.push(segs);
            rest.push(p.vias[0]);
        }
        Ok(Self {
            blend: cfg.blend,
            joints,
            rest,
            end_time,
        })
    }

    /// Number of joints.
    pub fn joints(&self) -> usize {
        self.joints.len()
    }

    /// When the last joint reaches its last via, s.
    pub fn end_time(&self) -> f64 {
        self.end_time
    }

    /// Evaluates joint `j` at time `t` (s): (q, q̇, q̈).
    pub fn eval_joint(&self, j: usize, t: f64) -> (f64, f64, f64) {
        let segs = &self.joints[j];
        let Some(first) = segs.first() else {
            return (self.rest[j], 0.0, 0.0);
        };
        if !(t > first.t0) {
            // Also catches NaN: rest at the start rather than propagate it.
            return (first.from, 0.0, 0.0);
        }
        for s in segs {
            let tau = (t - s.t0) / s.duration;
            if tau <= 1.0 {
                let (p, dp, ddp) = blend(self.blend, tau);
                let delta = s.to - s.from;
                return (
                    s.from + delta * p,
                    delta * dp / s.duration,
                    delta * ddp / (s.duration * s.duration),
                );
            }
        }
        (segs[segs.len() - 1].to, 0.0, 0.0)
    }

    /// Evaluates the first `N` joints at time `t` (joints beyond the trajectory rest at 0).
    pub fn eval<const N: usize>(&self, t: f64) -> Reference<N> {
        let mut r = Reference {
            q: [0.0; N],
            qd: [0.0; N],
            qdd: [0.0; N],
        };
        for j in 0..N.min(self.joints()) {
            let (q, qd, qdd) = self.eval_joint(j, t);
            r.q[j] = q;
            r.qd[j] = qd;
            r.qdd[j] = qdd;
        }
        r
    }

    /// Writes joint positions, velocities and accelerations at `t` into the slices (len ≥ joints).
    pub fn eval_into(&self, t: f64, q: &mut [f64], qd: &mut [f64], qdd: &mut [f64]) {
        for j in 0..self.joints() {
            let (a, b, c) = self.eval_joint(j, t);
            q[j] = a;
            qd[j] = b;
            qdd[j] = c;
        }
    }
}

/// s(τ), s′(τ), s″(τ) of the blend.
fn blend(b: Blend, tau: f64) -> (f64, f64, f64) {
    let t = tau.clamp(0.0, 1.0);
    let t2 = t * t;
    let t3 = t2 * t;
    match b {
        Blend::Quintic => (
            t3 * (10.0 - 15.0 * t + 6.0 * t2),
            t2 * (30.0 - 60.0 * t + 30.0 * t2),
            t * (60.0 - 180.0 * t + 120.0 * t2),
        ),
        Blend::Septic => {
            let t4 = t3 * t;
            (
                t4 * (35.0 - 84.0 * t + 70.0 * t2 - 20.0 * t3),
                t3 * (140.0 - 420.0 * t + 420.0 * t2 - 140.0 * t3),
                t2 * (420.0 - 1680.0 * t + 2100.0 * t2 - 840.0 * t3),
            )
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_trajectory_hits_its_vias_at_rest() {
        let tr = Trajectory::new(&TrajectoryConfig::default()).unwrap();
        assert_eq!(tr.joints(), 2);
        assert!((tr.end_time() - 8.0).abs() < 1e-12);
        // joint 1 reaches via 2 (0.30) at t = 1.0; joint 2 reaches via 2 (0.80) at t = 1.2.
        let (q, qd, qdd) = tr.eval_joint(0, 1.0);
        assert!((q - 0.30).abs() < 1e-12 && qd.abs() < 1e-12 && qdd.abs() < 1e-9);
        let (q, _, _) = tr.eval_joint(1, 1.2);
        assert!((q - 0.80).abs() < 1e-12);
        assert_eq!(tr.eval::<2>(-1.0).q, [1.5338, 2.0522]);
        assert_eq!(tr.eval::<2>(100.0).q, [0.80, 1.00]);
    }

    #[test]
    fn derivatives_match_finite_differences() {
        for blend in [Blend::Quintic, Blend::Septic] {
            let cfg = TrajectoryConfig {
                blend,
                ..TrajectoryConfig::default()
            };
            let tr = Trajectory::new(&cfg).unwrap();
            let h = 1e-5;
            for &t in &[0.3, 1.7, 2.45, 5.01, 7.9] {
                for j in 0..2 {
                    let (q0, qd, qdd) = tr.eval_joint(j, t);
                    let (qm, qdm, _) = tr.eval_joint(j, t - h);
                    let (qp, qdp, _) = tr.eval_joint(j, t + h);
                    // central differences: error O(h²)
                    assert!(
                        ((qp - qm) / (2.0 * h) - qd).abs() < 1e-6,
                        "qd {blend:?} t={t}"
                    );
                    assert!(
                        ((qdp - qdm) / (2.0 * h) - qdd).abs() < 1e-4,
                        "qdd {blend:?} t={t}"
                    );
                    assert!(q0.is_finite());
                }
            }
        }
    }

    #[test]
    fn bad_configs_are_rejected_with_a_reason() {
        let mut cfg = TrajectoryConfig::default();
        cfg.joints[1].durations.pop();
        assert_eq!(
            Trajectory::new(&cfg).unwrap_err(),
            TrajectoryError::DurationCount {
                joint: 2,
                vias: 8,
                durations: 6
            }
        );
        let mut cfg = TrajectoryConfig::default();
        cfg.joints[0].durations[2] = -1.0;
        assert!(matches!(
            Trajectory::new(&cfg),
            Err(TrajectoryError::BadDuration {
                joint: 1,
                index: 3,
                ..
            })
        ));
        let mut cfg = TrajectoryConfig::default();
        cfg.joints[0].vias[0] = f64::NAN;
        assert!(matches!(
            Trajectory::new(&cfg),
            Err(TrajectoryError::NonFiniteVia { .. })
        ));
    }
}
