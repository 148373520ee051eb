//! What the live panel shows for an n-joint arm: one line per joint (e, M̄_jj against M_jj) and
//! a short history of each joint's |e| and of the sensor-to-actuator latency, for sparklines.
//! Pure: the shell samples the newest joined row a few times a second and draws what this says.

use crate::signals::{tri, SignalRow};
use std::collections::VecDeque;

/// How many samples each history keeps (one per panel refresh).
pub const HISTORY: usize = 60;

/// One joint's line.
#[derive(Debug, Clone, PartialEq)]
pub struct JointLine {
    /// 1-based.
    pub joint: usize,
    pub e: f64,
    pub m_bar: f64,
    pub m_true: f64,
    /// |e| over the last refreshes, oldest first, in µrad (sparkline heights).
    pub history_urad: Vec<u64>,
}

/// The panel's memory: the last [`HISTORY`] samples of each joint's |e| and of the latency.
#[derive(Debug, Clone, Default)]
pub struct PanelState {
    last: Option<SignalRow>,
    e_abs: Vec<VecDeque<f64>>,
    latency_us: VecDeque<f64>,
}

fn push(q: &mut VecDeque<f64>, v: f64) {
    if q.len() == HISTORY {
        q.pop_front();
    }
    q.push_back(v);
}

impl PanelState {
    /// One refresh: the newest row (if any arrived) and the newest sensor-to-actuator latency.
    pub fn sample(&mut self, row: Option<&SignalRow>, latency_us: Option<f64>) {
        if let Some(r) = row {
            let n = r.joints;
            self.e_abs.resize_with(n, VecDeque::new);
            let e = r.e();
            for j in 0..n {
                let v = e[j].abs();
                push(&mut self.e_abs[j], if v.is_finite() { v } else { 0.0 });
            }
            self.last = Some(*r);
        }
        if let Some(l) = latency_us.filter(|l| l.is_finite()) {
            push(&mut self.latency_us, l);
        }
    }

    /// Every joint's line, from the newest row (empty before the first).
    pub fn joints(&self) -> Vec<JointLine> {
        let Some(r) = &self.last else {
            return Vec::new();
        };
        let n = r.joints;
        let e = r.e();
        (0..n)
            .map(|j| JointLine {
                joint: j + 1,
                e: e[j],
                m_bar: r.m_bar[tri(n, j, j)],
                m_true: r.m[tri(n, j, j)],
                history_urad: self.e_abs[j].iter().map(|v| (v * 1e6) as u64).collect(),
            })
            .collect()
    }

    /// The latency history, µs, oldest first.
    pub fn latency_us(&self) -> Vec<u64> {
        self.latency_us.iter().map(|v| *v as u64).collect()
    }

    /// The newest row's condition estimate.
    pub fn cond(&self) -> Option<f64> {
        self.last.as_ref().map(|r| r.cond)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(n: usize, k: u64) -> SignalRow {
        let mut r = SignalRow {
            k,
            joints: n,
            ..SignalRow::default()
        };
        for j in 0..n {
            r.q[j] = 0.001 * (j as f64 + 1.0) * k as f64;
            r.q_ref[j] = 0.0;
            r.m_bar[tri(n, j, j)] = 1.0 + j as f64;
            r.m[tri(n, j, j)] = 2.0 + j as f64;
        }
        r
    }

    #[test]
    fn a_seven_joint_row_gives_seven_lines_with_the_diagonals() {
        let mut p = PanelState::default();
        assert!(p.joints().is_empty());
        for k in 0..100 {
            p.sample(Some(&row(7, k)), Some(50.0 + k as f64));
        }
        let lines = p.joints();
        assert_eq!(lines.len(), 7);
        // Joint 7 of row k = 99: e = 0.007 · 99 = 0.693 rad; M̄77 = 7, M77 = 8.
        let l = &lines[6];
        assert_eq!((l.joint, l.m_bar, l.m_true), (7, 7.0, 8.0));
        assert!((l.e - 0.693).abs() < 1e-12);
        // The history keeps the last 60 refreshes: |e| of k = 40..=99 in µrad.
        assert_eq!(l.history_urad.len(), HISTORY);
        assert_eq!(l.history_urad[0], (0.007 * 40.0 * 1e6) as u64);
        assert_eq!(p.latency_us().len(), HISTORY);
        assert_eq!(*p.latency_us().last().unwrap(), 149);
        // A refresh without a new row keeps the lines as they were.
        p.sample(None, None);
        assert_eq!(p.joints(), lines);
    }
}
