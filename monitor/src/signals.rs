//! One row per cycle of what happened, TRUE values beside the controller's estimates, and its
//! CSV form (`signals.csv`). Lockstep and live runs write the same columns with the same meaning.

use crate::join::Cycle;
use protocol::{flags, MAX_JOINTS};
use std::io::Write;

/// One cycle.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SignalRow {
    pub k: u64,
    /// t_k − t_0, s.
    pub t: f64,
    /// True joint positions at t_k.
    pub q: [f64; 2],
    pub q_ref: [f64; 2],
    /// Torque applied over [t_k, t_{k+1}).
    pub tau: [f64; 2],
    /// M̄11, M̄12, M̄22 the controller used.
    pub m_hat: [f64; 3],
    /// True M11, M12, M22 at t_k.
    pub m: [f64; 3],
    /// N̄ at the current sample.
    pub n_hat: [f64; 2],
    /// True N at t_k.
    pub n: [f64; 2],
    pub cond: f64,
    /// Controller flags | plant flags.
    pub flags: u32,
    /// Plant parameter epoch.
    pub epoch: u64,
}

impl SignalRow {
    /// e = true q − q_ref.
    pub fn e(&self) -> [f64; 2] {
        [self.q[0] - self.q_ref[0], self.q[1] - self.q_ref[1]]
    }
}

/// The row of a joined cycle at run time `t`. A cycle without the controller's telemetry keeps
/// its truth (q, the applied torque, M, N) and has NaN in the controller's columns (q_ref, M̄, N̄,
/// cond) and the [`flags::NO_TELEMETRY`] bit, so `signals.csv` has one row per cycle.
pub fn row_of(c: &Cycle, t: f64) -> SignalRow {
    let g = &c.truth;
    let nan = f64::NAN;
    let mut r = SignalRow {
        k: g.k,
        t,
        q: [g.q[0], g.q[1]],
        q_ref: [nan; 2],
        tau: [g.tau[0], g.tau[1]],
        m_hat: [nan; 3],
        m: [g.m[0], g.m[1], g.m[MAX_JOINTS + 1]],
        n_hat: [nan; 2],
        n: [g.n_vec[0], g.n_vec[1]],
        cond: nan,
        flags: g.flags | flags::NO_TELEMETRY,
        epoch: g.epoch,
    };
    if let Some(tel) = &c.telemetry {
        r.q_ref = [tel.q_ref[0], tel.q_ref[1]];
        r.m_hat = [tel.m_bar[0], tel.m_bar[1], tel.m_bar[MAX_JOINTS + 1]];
        r.n_hat = [tel.n_bar[0], tel.n_bar[1]];
        r.cond = tel.cond;
        r.flags = g.flags | tel.flags;
    }
    r
}

pub const HEADER: &str = "t,q1,q2,q1_ref,q2_ref,tau1,tau2,m11_hat,m12_hat,m22_hat,m11,m12,m22,n1_hat,n2_hat,n1,n2,cond,k,flags,epoch";

/// Writes rows as CSV.
pub fn write_csv(w: &mut impl Write, rows: &[SignalRow]) -> std::io::Result<()> {
    writeln!(w, "{HEADER}")?;
    for r in rows {
        writeln!(
            w,
            "{:.3},{:.9},{:.9},{:.9},{:.9},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.4e},{},{},{}",
            r.t, r.q[0], r.q[1], r.q_ref[0], r.q_ref[1], r.tau[0], r.tau[1], r.m_hat[0], r.m_hat[1], r.m_hat[2], r.m[0], r.m[1], r.m[2],
            r.n_hat[0], r.n_hat[1], r.n[0], r.n[1], r.cond, r.k, r.flags, r.epoch
        )?;
    }
    Ok(())
}

/// Reads `signals.csv` back (for tests and reports).
pub fn read_csv(text: &str) -> Result<Vec<SignalRow>, String> {
    let mut lines = text.lines();
    let header = lines.next().ok_or("empty file")?;
    if header != HEADER {
        return Err(format!("unexpected header {header:?}"));
    }
    let mut out = Vec::new();
    for (i, l) in lines.enumerate() {
        let v: Vec<&str> = l.split(',').collect();
        if v.len() != 21 {
            return Err(format!("row {}: {} columns", i + 1, v.len()));
        }
        let f = |j: usize| {
            v[j].parse::<f64>()
                .map_err(|_| format!("row {}: column {j} {:?}", i + 1, v[j]))
        };
        out.push(SignalRow {
            t: f(0)?,
            q: [f(1)?, f(2)?],
            q_ref: [f(3)?, f(4)?],
            tau: [f(5)?, f(6)?],
            m_hat: [f(7)?, f(8)?, f(9)?],
            m: [f(10)?, f(11)?, f(12)?],
            n_hat: [f(13)?, f(14)?],
            n: [f(15)?, f(16)?],
            cond: f(17)?,
            k: v[18].parse().map_err(|_| format!("row {}: k", i + 1))?,
            flags: v[19].parse().map_err(|_| format!("row {}: flags", i + 1))?,
            epoch: v[20].parse().map_err(|_| format!("row {}: epoch", i + 1))?,
        });
    }
    Ok(out)
}
