//! One row per cycle of what happened, TRUE values beside the controller's estimates, and its
//! CSV form (`signals.csv`). Lockstep and live runs write the same columns with the same meaning.
//!
//! The joint count n is a run-time value (≤ `MAX_JOINTS`): the columns are generated per joint,
//! `t, q1..qn, q1_ref..qn_ref, tau1..taun, m11_hat, m12_hat, … mnn_hat (upper triangle),
//! m11 … mnn, n1_hat..nn_hat, n1..nn, cond, m_rank, k, flags, epoch`.
//!
//! One name per quantity in code: `m_bar`, `n_bar` (the paper's M̄, N̄, as on the wire and in
//! the controller). The CSV keeps the `_hat` column names users' tools already read.

use crate::cycle::Cycle;
use protocol::{flags, MAX_JOINTS};
use std::io::Write;

mod fixed;
mod writer;
pub use writer::{CsvThread, LIVE_CSV_BATCH, SIM_CSV_BATCH};

/// Entries of the upper triangle of a `MAX_JOINTS × MAX_JOINTS` matrix.
pub const TRI: usize = MAX_JOINTS * (MAX_JOINTS + 1) / 2;

/// Index of (i, j), i ≤ j, in the row-wise upper triangle of an n × n matrix:
/// (0,0), (0,1), … (0,n−1), (1,1), … For n = 2: M11 → 0, M12 → 1, M22 → 2.
pub fn tri(n: usize, i: usize, j: usize) -> usize {
    let (i, j) = if i <= j { (i, j) } else { (j, i) };
    i * n - i * (i + 1) / 2 + j
}

/// One cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SignalRow {
    pub k: u64,
    /// t_k − t_0, s.
    pub t: f64,
    /// Joints in use.
    pub joints: usize,
    /// True joint positions at t_k.
    pub q: [f64; MAX_JOINTS],
    pub q_ref: [f64; MAX_JOINTS],
    /// Torque applied over [t_k, t_{k+1}).
    pub tau: [f64; MAX_JOINTS],
    /// Upper triangle of the M̄ the controller used ([`tri`]).
    pub m_bar: [f64; TRI],
    /// Upper triangle of the true M(q) at t_k.
    pub m: [f64; TRI],
    /// N̄ at the current sample.
    pub n_bar: [f64; MAX_JOINTS],
    /// True N at t_k.
    pub n: [f64; MAX_JOINTS],
    pub cond: f64,
    /// Directions of M̄ the estimator's window determined (0..=n; 0 without telemetry).
    pub m_rank: u32,
    /// Controller flags | plant flags.
    pub flags: u32,
    /// Plant parameter epoch.
    pub epoch: u64,
}

impl Default for SignalRow {
    fn default() -> Self {
        Self {
            k: 0,
            t: 0.0,
            joints: 2,
            q: [0.0; MAX_JOINTS],
            q_ref: [0.0; MAX_JOINTS],
            tau: [0.0; MAX_JOINTS],
            m_bar: [0.0; TRI],
            m: [0.0; TRI],
            n_bar: [0.0; MAX_JOINTS],
            n: [0.0; MAX_JOINTS],
            cond: 0.0,
            m_rank: 0,
            flags: 0,
            epoch: 0,
        }
    }
}

impl SignalRow {
    /// e = true q − q_ref, for joints 0..n (0 beyond).
    pub fn e(&self) -> [f64; MAX_JOINTS] {
        let mut e = [0.0; MAX_JOINTS];
        for j in 0..self.joints {
            e[j] = self.q[j] - self.q_ref[j];
        }
        e
    }

    /// Upper-triangle entries in use.
    pub fn tri_len(&self) -> usize {
        self.joints * (self.joints + 1) / 2
    }

    /// Sets M̄ and M from row-major `MAX_JOINTS`-stride matrices (wire layout).
    pub fn set_m_from_wire(tri_out: &mut [f64; TRI], n: usize, wire: &[f64]) {
        for i in 0..n {
            for j in i..n {
                tri_out[tri(n, i, j)] = wire[i * MAX_JOINTS + j];
            }
        }
    }
}

/// The row of a joined cycle at run time `t`. A cycle without the controller's telemetry keeps
/// its truth (q, the applied torque, M, N) and has NaN in the controller's columns (q_ref, M̄, N̄,
/// cond) and the [`flags::NO_TELEMETRY`] bit, so `signals.csv` has one row per cycle.
pub fn row_of(c: &Cycle, t: f64) -> SignalRow {
    let g = &c.truth;
    let n = (g.n as usize).clamp(1, MAX_JOINTS);
    let nan = f64::NAN;
    let mut r = SignalRow {
        k: g.k,
        t,
        joints: n,
        q_ref: [nan; MAX_JOINTS],
        m_bar: [nan; TRI],
        n_bar: [nan; MAX_JOINTS],
        cond: nan,
        flags: g.flags | flags::NO_TELEMETRY,
        epoch: g.epoch,
        ..SignalRow::default()
    };
    r.q[..n].copy_from_slice(&g.q[..n]);
    r.tau[..n].copy_from_slice(&g.tau[..n]);
    r.n[..n].copy_from_slice(&g.n_vec[..n]);
    SignalRow::set_m_from_wire(&mut r.m, n, &g.m);
    if let Some(tel) = &c.telemetry {
        r.q_ref[..n].copy_from_slice(&tel.q_ref[..n]);
        r.n_bar[..n].copy_from_slice(&tel.n_bar[..n]);
        SignalRow::set_m_from_wire(&mut r.m_bar, n, &tel.m_bar);
        r.cond = tel.cond;
        r.m_rank = tel.m_rank;
        r.flags = g.flags | tel.flags;
    }
    r
}

/// The CSV header for n joints.
pub fn header(n: usize) -> String {
    let mut h = vec!["t".to_string()];
    h.extend((1..=n).map(|j| format!("q{j}")));
    h.extend((1..=n).map(|j| format!("q{j}_ref")));
    h.extend((1..=n).map(|j| format!("tau{j}")));
    for suffix in ["_hat", ""] {
        for i in 1..=n {
            for j in i..=n {
                h.push(format!("m{i}{j}{suffix}"));
            }
        }
    }
    h.extend((1..=n).map(|j| format!("n{j}_hat")));
    h.extend((1..=n).map(|j| format!("n{j}")));
    h.extend(["cond", "m_rank", "k", "flags", "epoch"].map(String::from));
    h.join(",")
}

/// Writes one row.
pub fn write_row(w: &mut impl Write, r: &SignalRow) -> std::io::Result<()> {
    let mut line = Vec::with_capacity(512);
    format_row(&mut line, r);
    w.write_all(&line)
}

/// Appends the CSV line of `r` (its newline included) to `line`: t to 3 places, q and q_ref to
/// 9, τ, M̄, M, N̄ and N to 6, cond as `{:.4e}`, then m_rank, k, flags and epoch.
pub fn format_row(line: &mut Vec<u8>, r: &SignalRow) {
    let n = r.joints;
    fixed::push_fixed(line, r.t, 3);
    for v in r.q[..n].iter().chain(&r.q_ref[..n]) {
        line.push(b',');
        fixed::push_fixed(line, *v, 9);
    }
    let tl = r.tri_len();
    for v in r.tau[..n]
        .iter()
        .chain(&r.m_bar[..tl])
        .chain(&r.m[..tl])
        .chain(&r.n_bar[..n])
        .chain(&r.n[..n])
    {
        line.push(b',');
        fixed::push_fixed(line, *v, 6);
    }
    // cannot fail: a Vec takes every byte
    let _ = write!(line, ",{:.4e}", r.cond);
    let mut digits = itoa::Buffer::new();
    for v in [r.m_rank as u64, r.k, r.flags as u64, r.epoch] {
        line.push(b',');
        line.extend_from_slice(digits.format(v).as_bytes());
    }
    line.push(b'\n');
}

/// Writes rows as CSV (the joint count of the first row; 2 for an empty run).
pub fn write_csv(w: &mut impl Write, rows: &[SignalRow]) -> std::io::Result<()> {
    let n = rows.first().map(|r| r.joints).unwrap_or(2);
    writeln!(w, "{}", header(n))?;
    for r in rows {
        if r.joints != n {
            return Err(std::io::Error::other(format!(
                "row k = {} has {} joints, the file {n}",
                r.k, r.joints
            )));
        }
        write_row(w, r)?;
    }
    Ok(())
}

/// `signals.csv` written as the rows come (a long run keeps no rows in memory): the header with
/// the first row, every row in the first row's joint count.
pub struct CsvStream<W: Write> {
    w: W,
    joints: Option<usize>,
    /// The line being formatted, kept so a row allocates nothing.
    line: Vec<u8>,
    pub rows: u64,
}

impl<W: Write> CsvStream<W> {
    pub fn new(w: W) -> Self {
        Self {
            w,
            joints: None,
            line: Vec::with_capacity(1024),
            rows: 0,
        }
    }

    pub fn push(&mut self, r: &SignalRow) -> std::io::Result<()> {
        let n = match self.joints {
            Some(n) => n,
            None => {
                writeln!(self.w, "{}", header(r.joints))?;
                *self.joints.insert(r.joints)
            }
        };
        if r.joints != n {
            return Err(std::io::Error::other(format!(
                "row k = {} has {} joints, the file {n}",
                r.k, r.joints
            )));
        }
        self.rows += 1;
        self.line.clear();
        format_row(&mut self.line, r);
        self.w.write_all(&self.line)
    }

    /// Flushes; a run without rows still gets its (2-joint) header, as [`write_csv`] writes it.
    pub fn finish(mut self) -> std::io::Result<W> {
        if self.joints.is_none() {
            writeln!(self.w, "{}", header(2))?;
        }
        self.w.flush()?;
        Ok(self.w)
    }
}

/// A `signals.csv` that does not read back.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CsvError {
    #[error("empty file")]
    Empty,
    #[error("unexpected header {0:?}")]
    Header(String),
    #[error("row {row}: {got} columns, expected {want}")]
    Columns { row: usize, got: usize, want: usize },
    #[error("row {row}: column {col} {text:?} is not a number")]
    Value {
        row: usize,
        col: usize,
        text: String,
    },
}

/// Reads `signals.csv` back (for tests and reports); the joint count comes from the header.
pub fn read_csv(text: &str) -> Result<Vec<SignalRow>, CsvError> {
    let mut lines = text.lines();
    let head = lines.next().ok_or(CsvError::Empty)?;
    let n = (1..=MAX_JOINTS)
        .find(|&n| header(n) == head)
        .ok_or_else(|| CsvError::Header(head.to_string()))?;
    let tl = n * (n + 1) / 2;
    let cols = 1 + 3 * n + 2 * tl + 2 * n + 5;
    let mut out = Vec::new();
    for (i, l) in lines.enumerate() {
        let v: Vec<&str> = l.split(',').collect();
        if v.len() != cols {
            return Err(CsvError::Columns {
                row: i + 1,
                got: v.len(),
                want: cols,
            });
        }
        let f = |j: usize| {
            v[j].parse::<f64>().map_err(|_| CsvError::Value {
                row: i + 1,
                col: j,
                text: v[j].to_string(),
            })
        };
        let mut r = SignalRow {
            joints: n,
            t: f(0)?,
            ..SignalRow::default()
        };
        let mut c = 1;
        for arr in [&mut r.q, &mut r.q_ref, &mut r.tau] {
            for a in arr.iter_mut().take(n) {
                *a = f(c)?;
                c += 1;
            }
        }
        for arr in [&mut r.m_bar, &mut r.m] {
            for a in arr.iter_mut().take(tl) {
                *a = f(c)?;
                c += 1;
            }
        }
        for arr in [&mut r.n_bar, &mut r.n] {
            for a in arr.iter_mut().take(n) {
                *a = f(c)?;
                c += 1;
            }
        }
        r.cond = f(c)?;
        let int = |j: usize| -> Result<u64, CsvError> {
            v[j].parse::<u64>().map_err(|_| CsvError::Value {
                row: i + 1,
                col: j,
                text: v[j].to_string(),
            })
        };
        let int32 = |j: usize| -> Result<u32, CsvError> {
            u32::try_from(int(j)?).map_err(|_| CsvError::Value {
                row: i + 1,
                col: j,
                text: v[j].to_string(),
            })
        };
        r.m_rank = int32(c + 1)?;
        r.k = int(c + 2)?;
        r.flags = int32(c + 3)?;
        r.epoch = int(c + 4)?;
        out.push(r);
    }
    Ok(out)
}

#[cfg(test)]
mod stream_tests {
    use super::*;

    #[test]
    fn the_stream_writes_what_write_csv_writes() {
        let rows: Vec<SignalRow> = (0..50)
            .map(|k| {
                let mut r = SignalRow {
                    k,
                    t: k as f64 * 1e-3,
                    joints: 3,
                    ..SignalRow::default()
                };
                r.q[2] = k as f64 * 0.25;
                r
            })
            .collect();
        let mut whole = Vec::new();
        write_csv(&mut whole, &rows).unwrap();
        let mut st = CsvStream::new(Vec::new());
        for r in &rows {
            st.push(r).unwrap();
        }
        assert_eq!(st.rows, 50);
        assert_eq!(st.finish().unwrap(), whole);
        let mut st = CsvStream::new(Vec::new());
        st.push(&rows[0]).unwrap();
        assert!(st
            .push(&SignalRow {
                joints: 2,
                ..rows[1]
            })
            .is_err());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_two_joint_header_is_the_documented_one() {
        assert_eq!(
            header(2),
            "t,q1,q2,q1_ref,q2_ref,tau1,tau2,m11_hat,m12_hat,m22_hat,m11,m12,m22,n1_hat,n2_hat,n1,n2,cond,m_rank,k,flags,epoch"
        );
        // 7 joints: 1 + 3·7 + 2·28 + 2·7 + 5 = 97 columns.
        assert_eq!(header(7).split(',').count(), 97);
    }

    #[test]
    fn upper_triangle_indices_run_row_wise() {
        assert_eq!([tri(2, 0, 0), tri(2, 0, 1), tri(2, 1, 1)], [0, 1, 2]);
        assert_eq!(tri(2, 1, 0), 1, "symmetric");
        // n = 3: (0,0) (0,1) (0,2) (1,1) (1,2) (2,2)
        assert_eq!([tri(3, 1, 1), tri(3, 1, 2), tri(3, 2, 2)], [3, 4, 5]);
        assert_eq!(tri(7, 6, 6), 27);
    }

    #[test]
    fn rows_round_trip_through_csv_for_2_and_7_joints() {
        for n in [2usize, 7] {
            let mut r = SignalRow {
                k: 12,
                t: 0.012,
                joints: n,
                cond: 1234.5,
                flags: 5,
                epoch: 1,
                ..SignalRow::default()
            };
            for j in 0..n {
                r.q[j] = 0.125 * j as f64;
                r.q_ref[j] = -0.25 * j as f64;
                r.tau[j] = j as f64;
                r.n_bar[j] = 2.0 * j as f64;
                r.n[j] = 3.0;
            }
            for i in 0..n * (n + 1) / 2 {
                r.m_bar[i] = i as f64 * 0.5;
                r.m[i] = i as f64;
            }
            let mut buf = Vec::new();
            write_csv(&mut buf, &[r, SignalRow { k: 13, ..r }]).unwrap();
            let back = read_csv(std::str::from_utf8(&buf).unwrap()).unwrap();
            assert_eq!(back.len(), 2);
            assert_eq!(back[0], r, "n = {n}");
            assert_eq!(back[1].k, 13);
        }
    }
}
