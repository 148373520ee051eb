//! `plant simulate`: an offline check of a model, no noise, no IPC. A torque file (rows
//! `t,tau1..taun`, one per 1 ms period, held over it) is integrated by RK4 from (q0, q̇0), and the
//! state is written as `t,q1..qn,qd1..qdn`: the initial state first, then after each period.
//! Exactly the integrator and model the plant process runs.

use crate::integrator::rk4;
use dynamics::{Manipulator, Vector};
use std::fmt::Write as _;

/// Why a torque file or an initial state cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum OfflineError {
    #[error("empty torque file")]
    Empty,
    #[error("header must be {want}, got {got:?}")]
    Header { want: String, got: String },
    #[error("line {line}: expected {n} finite numbers {want}, got {got:?}")]
    Row {
        line: usize,
        n: usize,
        want: String,
        got: String,
    },
    #[error("{what}: {n} values given, the model has {joints} joints")]
    Length {
        what: &'static str,
        n: usize,
        joints: usize,
    },
    #[error("{what}: non-finite value")]
    NonFinite { what: &'static str },
}

/// `t,tau1..taun`.
pub fn header(n: usize) -> String {
    std::iter::once("t".to_string())
        .chain((1..=n).map(|j| format!("tau{j}")))
        .collect::<Vec<_>>()
        .join(",")
}

/// Parses a torque file for n joints into rows of n torques.
pub fn parse_torques(text: &str, n: usize) -> Result<Vec<Vec<f64>>, OfflineError> {
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let (_, head) = lines.next().ok_or(OfflineError::Empty)?;
    let want = header(n);
    let got: Vec<&str> = head.split(',').map(str::trim).collect();
    if got.join(",") != want {
        return Err(OfflineError::Header {
            want,
            got: head.to_string(),
        });
    }
    let mut rows = Vec::new();
    for (lineno, l) in lines {
        let v: Option<Vec<f64>> = l.split(',').map(|x| x.trim().parse::<f64>().ok()).collect();
        match v {
            Some(v) if v.len() == n + 1 && v.iter().all(|x| x.is_finite()) => {
                rows.push(v[1..].to_vec())
            }
            _ => {
                return Err(OfflineError::Row {
                    line: lineno + 1,
                    n: n + 1,
                    want: want.clone(),
                    got: l.to_string(),
                })
            }
        }
    }
    Ok(rows)
}

/// An initial state from the command line (None: zeros).
pub fn initial<const N: usize>(
    what: &'static str,
    v: Option<&[f64]>,
) -> Result<Vector<N>, OfflineError> {
    match v {
        None => Ok(Vector::<N>::zeros()),
        Some(v) if v.len() != N => Err(OfflineError::Length {
            what,
            n: v.len(),
            joints: N,
        }),
        Some(v) if !v.iter().all(|x| x.is_finite()) => Err(OfflineError::NonFinite { what }),
        Some(v) => Ok(Vector::<N>::from_column_slice(v)),
    }
}

/// Steps any engine over the torque rows (`step` applies one row for one period and returns
/// the state at its end); returns the CSV text.
pub fn simulate_by<const N: usize>(
    q: Vector<N>,
    qd: Vector<N>,
    torques: &[Vec<f64>],
    ts: f64,
    mut step: impl FnMut(&Vector<N>) -> (Vector<N>, Vector<N>),
) -> String {
    let mut out = state_header(N);
    push_row(&mut out, 0.0, &q, &qd);
    for (i, row) in torques.iter().enumerate() {
        let (q, qd) = step(&Vector::<N>::from_column_slice(row));
        push_row(&mut out, (i + 1) as f64 * ts, &q, &qd);
    }
    out
}

fn state_header(n: usize) -> String {
    let mut out = std::iter::once("t".to_string())
        .chain((1..=n).map(|j| format!("q{j}")))
        .chain((1..=n).map(|j| format!("qd{j}")))
        .collect::<Vec<_>>()
        .join(",");
    out.push('\n');
    out
}

fn push_row<const N: usize>(out: &mut String, t: f64, q: &Vector<N>, qd: &Vector<N>) {
    let _ = write!(out, "{t:.6}");
    for v in q.iter().chain(qd.iter()) {
        let _ = write!(out, ",{v:.15e}");
    }
    out.push('\n');
}

/// Integrates `model` over the torque rows with RK4; returns the CSV text.
pub fn simulate<M: Manipulator<N>, const N: usize>(
    model: &M,
    mut q: Vector<N>,
    mut qd: Vector<N>,
    torques: &[Vec<f64>],
    ts: f64,
    substeps: u32,
) -> String {
    simulate_by(q, qd, torques, ts, |tau| {
        rk4(model, &mut q, &mut qd, tau, ts, substeps);
        (q, qd)
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use dynamics::Planar2;

    #[test]
    fn torque_files_are_checked_per_joint_count() {
        let ok = parse_torques("t,tau1,tau2,tau3\n0,1,2,3\n0.001,-1,-2,-3\n", 3).unwrap();
        assert_eq!(ok, vec![vec![1.0, 2.0, 3.0], vec![-1.0, -2.0, -3.0]]);
        assert!(matches!(
            parse_torques("t,tau1,tau2\n", 3),
            Err(OfflineError::Header { .. })
        ));
        assert!(matches!(
            parse_torques("t,tau1,tau2\n0,1\n", 2),
            Err(OfflineError::Row { line: 2, .. })
        ));
        assert!(matches!(
            parse_torques("t,tau1\n0,nan\n", 1),
            Err(OfflineError::Row { .. })
        ));
        assert!(matches!(
            initial::<2>("--q0", Some(&[1.0])),
            Err(OfflineError::Length { .. })
        ));
    }

    #[test]
    fn the_first_row_is_the_initial_state_then_one_per_period() {
        let p = Planar2::default();
        let out = simulate(
            &p,
            Vector::<2>::new(-0.4, 0.2),
            Vector::<2>::zeros(),
            &vec![vec![1.0, 0.0]; 3],
            1e-3,
            4,
        );
        let lines: Vec<&str> = out.lines().collect();
        assert_eq!(lines[0], "t,q1,q2,qd1,qd2");
        assert_eq!(lines.len(), 5);
        let first: Vec<f64> = lines[1].split(',').map(|x| x.parse().unwrap()).collect();
        assert_eq!(first, vec![0.0, -0.4, 0.2, 0.0, 0.0]);
        let last: Vec<f64> = lines[4].split(',').map(|x| x.parse().unwrap()).collect();
        assert!((last[0] - 0.003).abs() < 1e-12 && last[3] > 0.0, "{last:?}");
    }
}
