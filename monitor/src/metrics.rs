//! Tracking quality from ground truth: e = true q − q_ref per joint, max and RMS after the
//! transient, per phase between parameter changes, settling after each change, and the
//! estimates against the truth (M̄ vs M(q), N̄ vs N).

use crate::signals::SignalRow;
use serde::Serialize;

/// Max and RMS of |e| per joint over some rows.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct ErrorStats {
    /// Per joint.
    pub max: Vec<f64>,
    pub rms: Vec<f64>,
    pub samples: usize,
}

impl ErrorStats {
    pub fn of<'a>(rows: impl Iterator<Item = &'a SignalRow>) -> Self {
        let mut acc = ErrAcc::default();
        rows.for_each(|r| acc.push(r));
        acc.stats()
    }

    /// The worst joint's max.
    pub fn worst_max(&self) -> f64 {
        self.max.iter().copied().fold(0.0, f64::max)
    }
    pub fn worst_rms(&self) -> f64 {
        self.rms.iter().copied().fold(0.0, f64::max)
    }
}

/// Tracking between two parameter changes (or the run's ends).
#[derive(Debug, Clone, Serialize)]
pub struct Phase {
    pub from_s: f64,
    pub to_s: f64,
    /// Judged part only (after judge_after_s).
    pub error: ErrorStats,
}

/// How the loop answered one parameter change.
#[derive(Debug, Clone, Serialize)]
pub struct ChangeResponse {
    pub k: u64,
    pub t_s: f64,
    /// Time after the change until |e| stays below the tolerance on both joints for the rest of
    /// the phase (None: it never does).
    pub settle_s: Option<f64>,
    /// Jump of the true M11 at the change.
    pub m11_jump: f64,
    /// Time for M̄11 to cover 50 % / 90 % of that jump.
    pub m11_t50_s: Option<f64>,
    pub m11_t90_s: Option<f64>,
    /// Max |e| in the 1 s after the change.
    pub max_e_after: f64,
}

/// The tracking summary of a run.
#[derive(Debug, Clone, Serialize)]
pub struct TrackingSummary {
    pub judge_after_s: f64,
    pub settle_tol_rad: f64,
    pub overall: ErrorStats,
    pub phases: Vec<Phase>,
    pub changes: Vec<ChangeResponse>,
    /// RMS over judged samples of ‖M̄ − M‖_F / ‖M‖_F.
    pub m_rel_err_rms: f64,
    pub m_rel_err_max: f64,
    /// RMS over judged samples of |N̄_j − N_j| per joint, Nm.
    pub n_err_rms: Vec<f64>,
    /// Non-finite, or |e| above 1 rad after the transient.
    pub diverged: bool,
    /// Judged cycles with telemetry by the rank of M̄ the estimator's window determined (index 0..=n; all at 0
    /// for a scheme that estimates no M̄).
    pub m_rank_cycles: Vec<u64>,
}

/// ‖M̄ − M‖_F / ‖M‖_F from the upper triangles (off-diagonal entries count twice).
fn m_rel_err(r: &SignalRow) -> f64 {
    let n = r.joints;
    let (mut num, mut den) = (0.0, 0.0);
    for i in 0..n {
        for j in i..n {
            let w = if i == j { 1.0 } else { 2.0 };
            let x = crate::signals::tri(n, i, j);
            num += w * (r.m_bar[x] - r.m[x]).powi(2);
            den += w * r.m[x].powi(2);
        }
    }
    (num / den).sqrt()
}

/// The rows tracking can be judged on: those with the controller's telemetry (a row without it
/// has no q_ref, see [`crate::signals::row_of`]).
pub fn judgeable(rows: &[SignalRow]) -> Vec<SignalRow> {
    rows.iter()
        .filter(|r| r.flags & protocol::flags::NO_TELEMETRY == 0)
        .copied()
        .collect()
}

/// Computes the summary. `change_ks` are the sequence numbers at which parameter changes held.
pub fn tracking(
    rows: &[SignalRow],
    judge_after_s: f64,
    change_ks: &[u64],
    settle_tol_rad: f64,
) -> TrackingSummary {
    let mut acc = TrackingAcc::new(judge_after_s, settle_tol_rad);
    let mut next = 0;
    for r in rows {
        while next < change_ks.len() && change_ks[next] <= r.k {
            acc.change(change_ks[next]);
            next += 1;
        }
        acc.push(r);
    }
    for &k in &change_ks[next..] {
        acc.change(k);
    }
    acc.finish()
}

/// Running max and sum of squares per joint.
#[derive(Debug, Clone, Default)]
struct ErrAcc {
    max: Vec<f64>,
    sq: Vec<f64>,
    samples: usize,
}

impl ErrAcc {
    fn push(&mut self, r: &SignalRow) {
        let e = r.e();
        if self.max.len() < r.joints {
            self.max.resize(r.joints, 0.0);
            self.sq.resize(r.joints, 0.0);
        }
        for j in 0..r.joints {
            let a = if e[j].is_finite() {
                e[j].abs()
            } else {
                f64::INFINITY
            };
            self.max[j] = self.max[j].max(a);
            self.sq[j] += a * a;
        }
        self.samples += 1;
    }
    fn stats(&self) -> ErrorStats {
        ErrorStats {
            max: self.max.clone(),
            rms: if self.samples > 0 {
                self.sq
                    .iter()
                    .map(|v| (v / self.samples as f64).sqrt())
                    .collect()
            } else {
                Vec::new()
            },
            samples: self.samples,
        }
    }
}

/// The response to one change, accumulated over its phase.
#[derive(Debug, Clone)]
struct ChangeAcc {
    k: u64,
    /// The row before the change's first row, and the jump of M11 between them.
    before: Option<SignalRow>,
    jump: f64,
    rows: usize,
    had_bad: bool,
    /// First k after the last row out of tolerance.
    after_bad: Option<u64>,
    t50: Option<f64>,
    t90: Option<f64>,
    max_e_after: f64,
}

/// [`tracking`] one row at a time, in k order, with constant memory: what a monitor running for
/// hours keeps instead of its rows. A change is announced with [`TrackingAcc::change`] before
/// the first row at or after its k.
#[derive(Debug, Clone)]
pub struct TrackingAcc {
    judge_after_s: f64,
    tol: f64,
    overall: ErrAcc,
    /// (first k, judged error) of each phase.
    phases: Vec<(Option<u64>, ErrAcc)>,
    changes: Vec<ChangeAcc>,
    prev: Option<SignalRow>,
    last_k: Option<u64>,
    joints: Option<usize>,
    msq: f64,
    mmax: f64,
    nsq: Vec<f64>,
    mcount: usize,
    ranks: Vec<u64>,
}

impl TrackingAcc {
    pub fn new(judge_after_s: f64, settle_tol_rad: f64) -> Self {
        Self {
            judge_after_s,
            tol: settle_tol_rad,
            overall: ErrAcc::default(),
            phases: vec![(None, ErrAcc::default())],
            changes: Vec::new(),
            prev: None,
            last_k: None,
            joints: None,
            msq: 0.0,
            mmax: 0.0,
            nsq: Vec::new(),
            mcount: 0,
            ranks: Vec::new(),
        }
    }

    /// A parameter change held from sample k on.
    pub fn change(&mut self, k: u64) {
        self.phases.push((Some(k), ErrAcc::default()));
        self.changes.push(ChangeAcc {
            k,
            before: None,
            jump: 0.0,
            rows: 0,
            had_bad: false,
            after_bad: None,
            t50: None,
            t90: None,
            max_e_after: 0.0,
        });
    }

    pub fn push(&mut self, r: &SignalRow) {
        let ts = 1e-3;
        if self.phases[0].0.is_none() {
            self.phases[0].0 = Some(r.k);
        }
        let joints = *self.joints.get_or_insert(r.joints);
        let judged = r.t >= self.judge_after_s - 1e-12;
        if judged {
            self.overall.push(r);
            if let Some(p) = self.phases.last_mut() {
                p.1.push(r);
            }
            let m = m_rel_err(r);
            self.msq += m * m;
            self.mmax = self.mmax.max(m);
            if self.nsq.len() < joints {
                self.nsq.resize(joints, 0.0);
            }
            for j in 0..joints.min(r.joints) {
                let d = r.n_bar[j] - r.n[j];
                self.nsq[j] += d * d;
            }
            self.mcount += 1;
            if self.ranks.len() <= joints {
                self.ranks.resize(joints + 1, 0);
            }
            if r.flags & protocol::flags::NO_TELEMETRY == 0 {
                self.ranks[(r.m_rank as usize).min(joints)] += 1;
            }
        }
        let prev = self.prev;
        if let Some(c) = self.changes.last_mut() {
            let before = *c.before.get_or_insert(prev.unwrap_or(*r));
            if c.rows == 0 {
                c.jump = r.m[0] - before.m[0];
            }
            let e = r.e();
            let bad = e.iter().any(|e| !(e.abs() < self.tol));
            if bad {
                (c.had_bad, c.after_bad) = (true, None);
            } else if c.had_bad && c.after_bad.is_none() {
                c.after_bad = Some(r.k);
            }
            if c.jump.abs() >= 1e-9 {
                let frac = (r.m_bar[0] - before.m_bar[0]) / c.jump;
                let dt = (r.k - c.k) as f64 * ts;
                if c.t50.is_none() && frac >= 0.5 {
                    c.t50 = Some(dt);
                }
                if c.t90.is_none() && frac >= 0.9 {
                    c.t90 = Some(dt);
                }
            }
            if c.rows < 1000 {
                c.max_e_after = c
                    .max_e_after
                    .max(e.iter().map(|e| e.abs()).fold(0.0, f64::max));
            }
            c.rows += 1;
        }
        self.prev = Some(*r);
        self.last_k = Some(r.k);
    }

    pub fn finish(&self) -> TrackingSummary {
        let ts = 1e-3;
        let end_k = self.last_k.map(|k| k + 1).unwrap_or(0);
        let first = self.phases[0].0.unwrap_or(0);
        let mut phases = Vec::new();
        for (i, (from, err)) in self.phases.iter().enumerate() {
            let a = from.unwrap_or(first);
            let b = self.phases.get(i + 1).and_then(|p| p.0).unwrap_or(end_k);
            phases.push(Phase {
                from_s: a as f64 * ts,
                to_s: b as f64 * ts,
                error: err.stats(),
            });
        }
        let changes = self
            .changes
            .iter()
            .filter(|c| c.rows > 0)
            .map(|c| ChangeResponse {
                k: c.k,
                t_s: c.k as f64 * ts,
                settle_s: match (c.had_bad, c.after_bad) {
                    (false, _) => Some(0.0),
                    (true, Some(k)) => Some((k - c.k) as f64 * ts),
                    (true, None) => None,
                },
                m11_jump: c.jump,
                m11_t50_s: c.t50,
                m11_t90_s: c.t90,
                max_e_after: c.max_e_after,
            })
            .collect();
        let overall = self.overall.stats();
        let cnt = self.mcount.max(1) as f64;
        let diverged = !overall.worst_max().is_finite() || overall.worst_max() > 1.0;
        TrackingSummary {
            judge_after_s: self.judge_after_s,
            settle_tol_rad: self.tol,
            overall,
            phases,
            changes,
            m_rel_err_rms: (self.msq / cnt).sqrt(),
            m_rel_err_max: self.mmax,
            n_err_rms: self.nsq.iter().map(|v| (v / cnt).sqrt()).collect(),
            diverged,
            m_rank_cycles: self.ranks.clone(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(k: u64, e: [f64; 2], m11_hat: f64, m11: f64) -> SignalRow {
        let mut r = SignalRow {
            k,
            t: k as f64 * 1e-3,
            ..Default::default()
        };
        r.q[..2].copy_from_slice(&[1.0 + e[0], 2.0 + e[1]]);
        r.q_ref[..2].copy_from_slice(&[1.0, 2.0]);
        r.m_bar[..3].copy_from_slice(&[m11_hat, 0.5, 0.25]);
        r.m[..3].copy_from_slice(&[m11, 0.5, 0.25]);
        r
    }

    #[test]
    fn max_and_rms_are_computed_after_the_transient_only() {
        // e1 = 0.5 for k < 500 (transient), then ±0.003 alternating; e2 = 0.001
        let rows: Vec<SignalRow> = (0..1000)
            .map(|k| {
                row(
                    k,
                    [
                        if k < 500 {
                            0.5
                        } else if k % 2 == 0 {
                            0.003
                        } else {
                            -0.003
                        },
                        0.001,
                    ],
                    4.0,
                    4.0,
                )
            })
            .collect();
        let s = tracking(&rows, 0.5, &[], 0.004);
        assert_eq!(s.overall.samples, 500);
        assert!((s.overall.max[0] - 0.003).abs() < 1e-12);
        assert!((s.overall.rms[0] - 0.003).abs() < 1e-12);
        assert!((s.overall.rms[1] - 0.001).abs() < 1e-12);
        assert!(!s.diverged);
    }

    #[test]
    fn settling_and_m11_rise_times_after_a_step() {
        // change at k = 1000: true M11 4 → 8; M̄11 ramps by 0.01 per cycle (400 cycles to 8);
        // |e| = 0.01 for 300 cycles after the change, then 0.001.
        let rows: Vec<SignalRow> = (0..3000)
            .map(|k| {
                let (m, mh, e) = if k < 1000 {
                    (4.0, 4.0, 0.001)
                } else {
                    let d = (k - 1000) as f64;
                    (
                        8.0,
                        (4.0 + 0.01 * d).min(8.0),
                        if d < 300.0 { 0.01 } else { 0.001 },
                    )
                };
                row(k, [e, 0.0], mh, m)
            })
            .collect();
        let s = tracking(&rows, 0.5, &[1000], 0.004);
        let c = &s.changes[0];
        assert_eq!(c.settle_s, Some(0.3));
        assert_eq!(c.m11_t50_s, Some(0.2)); // 0.01·200 = 2 = 50 % of 4
                                            // 0.01·360 = 3.6 (rounding may put it one cycle later)
        assert!(
            (c.m11_t90_s.unwrap() - 0.36).abs() <= 0.0011,
            "{:?}",
            c.m11_t90_s
        );
        assert_eq!(s.phases.len(), 2);
        assert!((s.phases[1].error.max[0] - 0.01).abs() < 1e-12);
    }

    #[test]
    fn a_nan_error_is_divergence() {
        let mut rows: Vec<SignalRow> = (0..1000).map(|k| row(k, [0.0, 0.0], 4.0, 4.0)).collect();
        rows[800].q[0] = f64::NAN;
        assert!(tracking(&rows, 0.5, &[], 0.004).diverged);
    }
}
