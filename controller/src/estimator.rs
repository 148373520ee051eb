//! Real-time estimation of the simplified model (paper §3.2, eqs. 7–10; SPEC §5).
//!
//! Over a sliding window of W intervals (T = W·Ts), with s the LOCAL window time (s = 0 at the
//! oldest sample; absolute time would make N̄0 and N̄1 indistinguishable):
//!
//! τ(s) = M̄ q̈(s) + N̄0 + N̄1·s                                            (7)
//! ∫g τ = M̄ ∫g″ q + N̄0 ∫g + N̄1 ∫g·s     for every modulating function g    (9)
//!
//! Stacking (9) over the bank and the joints gives B = A·X (10) with X = [M̄ (upper triangle),
//! N̄0, N̄1]: (n² + 5n)/2 unknowns, 7 for two joints. Each cycle the columns of A are scaled to unit
//! norm and the least-squares problem is solved by Householder QR. The raw solution then moves
//! the estimate by at most δ per parameter group ("bound the estimation increase step"), and M̄
//! is kept positive definite by an eigenvalue floor. An ill-conditioned or non-finite solve keeps
//! the previous estimate. Before the first full window, M̄ = I and N̄ = 0.
//!
//! The cycle allocates nothing: weights and ring buffers are sized at construction, and the
//! least-squares system is a statically sized R×P matrix (R ≥ n·functions, unused rows zero).

use crate::mf::{Family, Weights};
use nalgebra::{Const, DimMin, SMatrix, SVector};
use protocol::flags;

/// Estimator settings (validated by [`Estimator::new`]).
#[derive(Debug, Clone, PartialEq)]
pub struct EstimatorSettings {
    /// Window length in intervals W (T = W·Ts).
    pub window: usize,
    /// Sample period, s.
    pub ts: f64,
    /// The modulating functions.
    pub bank: Vec<Family>,
    /// Largest change per cycle of each M̄ entry.
    pub step_m: f64,
    /// Largest change per cycle of each N̄0 entry, Nm.
    pub step_n0: f64,
    /// Largest change per cycle of each N̄1 entry, Nm/s.
    pub step_n1: f64,
    /// Smallest eigenvalue M̄ may have.
    pub eig_floor: f64,
    /// Above this condition number (of the column-scaled matrix) the solve is not used.
    pub max_cond: f64,
}

/// Why an estimator cannot be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EstimatorError {
    #[error("window must be at least 8 intervals, got {0}")]
    WindowTooShort(usize),
    #[error("{rows} equations (joints × functions) for {unknowns} unknowns: need at least as many equations")]
    Underdetermined { rows: usize, unknowns: usize },
    #[error(
        "{rows} equations exceed this build's capacity of {cap} (at most {max_funcs} functions)"
    )]
    TooManyRows {
        rows: usize,
        cap: usize,
        max_funcs: usize,
    },
    #[error("estimator sized for {p} unknowns, but {n} joints need {need}")]
    WrongSize { p: usize, n: usize, need: usize },
    #[error("{0} must be finite and > 0")]
    BadSetting(&'static str),
}

/// What one update did.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct EstimateReport {
    /// [`flags`] bits: WARMING_UP, ILL_CONDITIONED, NON_FINITE_SOLVE, STEP_CLIPPED, EIG_FLOOR.
    pub flags: u32,
    /// max|r_ii| / min|r_ii| of the column-scaled QR: a cheap lower bound of the 2-norm condition
    /// number (0 while warming up).
    pub cond: f64,
    /// ‖A x − b‖ / ‖b‖ of the raw least-squares solution.
    pub residual: f64,
}

/// The current estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate<const N: usize> {
    pub m: SMatrix<f64, N, N>,
    pub n0: SVector<f64, N>,
    pub n1: SVector<f64, N>,
}

impl<const N: usize> Estimate<N> {
    /// M̄ = I, N̄ = 0: what the paper uses before the first window.
    pub fn initial() -> Self {
        Self {
            m: SMatrix::identity(),
            n0: SVector::zeros(),
            n1: SVector::zeros(),
        }
    }
}

/// A ring buffer written twice, so the last `len` values are always one contiguous slice.
#[derive(Debug, Clone)]
struct Ring {
    buf: Vec<f64>,
    len: usize,
    pos: usize,
}

impl Ring {
    fn new(len: usize) -> Self {
        Self {
            buf: vec![0.0; 2 * len],
            len,
            pos: 0,
        }
    }
    #[inline]
    fn push(&mut self, x: f64) {
        self.buf[self.pos] = x;
        self.buf[self.pos + self.len] = x;
        self.pos = (self.pos + 1) % self.len;
    }
    /// Oldest to newest.
    #[inline]
    fn window(&self) -> &[f64] {
        &self.buf[self.pos..self.pos + self.len]
    }
}

/// Dot product with four independent accumulators, so the compiler can keep the FIR bank in
/// SIMD registers (a single running sum is a serial dependency chain).
#[inline]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut acc = [0.0f64; 4];
    let mut ca = a.chunks_exact(4);
    let mut cb = b.chunks_exact(4);
    for (x, y) in (&mut ca).zip(&mut cb) {
        for i in 0..4 {
            acc[i] += x[i] * y[i];
        }
    }
    let tail: f64 = ca
        .remainder()
        .iter()
        .zip(cb.remainder())
        .map(|(x, y)| x * y)
        .sum();
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

/// Index of M̄_{jl} (j ≤ l) in the upper-triangle packing of X.
#[inline]
pub const fn sym_index(n: usize, j: usize, l: usize) -> usize {
    let (i, k) = if j <= l { (j, l) } else { (l, j) };
    i * n
        - i * i.saturating_sub(1) / 2
        - if i > 0 {
            (i * (i + 1)) / 2 - i * i.saturating_sub(1) / 2
        } else {
            0
        }
        + k
}

/// Number of unknowns for n joints: (n² + 5n)/2.
pub const fn unknowns(n: usize) -> usize {
    (n * n + 5 * n) / 2
}

/// The estimator for N joints, P = (N² + 5N)/2 unknowns, at most R equations.
#[derive(Debug, Clone)]
pub struct Estimator<const N: usize, const P: usize, const R: usize> {
    s: EstimatorSettings,
    funcs: usize,
    w2: Vec<f64>,
    wt: Vec<f64>,
    i0: Vec<f64>,
    i1: Vec<f64>,
    q: [Ring; N],
    tau: [Ring; N],
    pushed: usize,
    est: Estimate<N>,
    started: bool,
}

impl<const N: usize, const P: usize, const R: usize> Estimator<N, P, R>
where
    // QR of an R×P matrix (R ≥ P) for const-generic sizes; true of every concrete size.
    Const<R>: DimMin<Const<P>, Output = Const<P>>,
{
    pub fn new(s: EstimatorSettings) -> Result<Self, EstimatorError> {
        if P != unknowns(N) {
            return Err(EstimatorError::WrongSize {
                p: P,
                n: N,
                need: unknowns(N),
            });
        }
        if s.window < 8 {
            return Err(EstimatorError::WindowTooShort(s.window));
        }
        for (v, name) in [
            (s.ts, "ts"),
            (s.step_m, "step_bound.m"),
            (s.step_n0, "step_bound.n0"),
            (s.step_n1, "step_bound.n1"),
            (s.eig_floor, "eig_floor"),
            (s.max_cond, "max_cond"),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(EstimatorError::BadSetting(name));
            }
        }
        let rows = N * s.bank.len();
        if rows < P {
            return Err(EstimatorError::Underdetermined { rows, unknowns: P });
        }
        if rows > R {
            return Err(EstimatorError::TooManyRows {
                rows,
                cap: R,
                max_funcs: R / N,
            });
        }
        let w = s.window;
        let (mut w2, mut wt, mut i0, mut i1) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for f in &s.bank {
            let wf = Weights::new(*f, w, s.ts);
            w2.extend_from_slice(&wf.w2);
            wt.extend_from_slice(&wf.wt);
            i0.push(wf.i0);
            i1.push(wf.i1);
        }
        Ok(Self {
            funcs: s.bank.len(),
            w2,
            wt,
            i0,
            i1,
            q: std::array::from_fn(|_| Ring::new(w + 1)),
            tau: std::array::from_fn(|_| Ring::new(w)),
            pushed: 0,
            est: Estimate::initial(),
            started: false,
            s,
        })
    }

    pub fn settings(&self) -> &EstimatorSettings {
        &self.s
    }

    /// The window length T = W·Ts, s: N̄ at the current sample is N̄0 + N̄1·T.
    pub fn window_s(&self) -> f64 {
        self.s.window as f64 * self.s.ts
    }

    pub fn estimate(&self) -> &Estimate<N> {
        &self.est
    }

    /// N̄ at the newest sample: N̄0 + N̄1·T.
    pub fn n_now(&self) -> SVector<f64, N> {
        self.est.n0 + self.est.n1 * self.window_s()
    }

    /// Whether the window is full.
    pub fn ready(&self) -> bool {
        self.pushed > self.s.window
    }

    /// Adds sample k: q at t_k and τ of [t_{k−1}, t_k).
    #[inline]
    pub fn push(&mut self, q: &[f64; N], tau: &[f64; N]) {
        for j in 0..N {
            self.q[j].push(q[j]);
            self.tau[j].push(tau[j]);
        }
        self.pushed = self.pushed.saturating_add(1);
    }

    /// Builds the stacked system B = A X over the current window (unscaled, zero-padded).
    pub fn assemble(&self) -> (SMatrix<f64, R, P>, SVector<f64, R>) {
        let w = self.s.window;
        let nm = N * (N + 1) / 2;
        let mut a = SMatrix::<f64, R, P>::zeros();
        let mut b = SVector::<f64, R>::zeros();
        for f in 0..self.funcs {
            let w2 = &self.w2[f * (w + 1)..(f + 1) * (w + 1)];
            let wt = &self.wt[f * w..(f + 1) * w];
            let mut gq = [0.0; N];
            for (l, g) in gq.iter_mut().enumerate() {
                *g = dot(w2, self.q[l].window());
            }
            for j in 0..N {
                let row = f * N + j;
                for (l, g) in gq.iter().enumerate() {
                    a[(row, sym_index(N, j, l))] += g;
                }
                a[(row, nm + j)] = self.i0[f];
                a[(row, nm + N + j)] = self.i1[f];
                b[row] = dot(wt, self.tau[j].window());
            }
        }
        (a, b)
    }

    /// Re-estimates from the current window; returns what happened.
    pub fn update(&mut self) -> EstimateReport {
        if !self.ready() {
            return EstimateReport {
                flags: flags::WARMING_UP,
                cond: 0.0,
                residual: 0.0,
            };
        }
        let (a, b) = self.assemble();
        let (x, mut rep) = solve_scaled(a, b, self.s.max_cond);
        if let Some(x) = x {
            rep.flags |= self.bounded_step(&x);
        }
        rep
    }

    /// The finite-difference variant (what modulating functions buy, issue 6): the same model and
    /// solver, but one equation per joint at R/N samples spread evenly through the window,
    /// τ(s_i) = M̄ q̈_i + N̄0 + N̄1 s_i, with q̈_i = (q_{i+1} − 2q_i + q_{i−1}) / Ts² from the
    /// measured q and τ(s_i) the mean of the two held torques either side of s_i.
    pub fn update_fd(&mut self) -> EstimateReport {
        if !self.ready() {
            return EstimateReport {
                flags: flags::WARMING_UP,
                cond: 0.0,
                residual: 0.0,
            };
        }
        let w = self.s.window;
        let ts = self.s.ts;
        let nm = N * (N + 1) / 2;
        let points = (R / N).max(1);
        let mut a = SMatrix::<f64, R, P>::zeros();
        let mut b = SVector::<f64, R>::zeros();
        for p in 0..points {
            let i = 1 + p * (w - 2) / (points - 1).max(1);
            for j in 0..N {
                let row = p * N + j;
                for l in 0..N {
                    let q = self.q[l].window();
                    a[(row, sym_index(N, j, l))] += (q[i + 1] - 2.0 * q[i] + q[i - 1]) / (ts * ts);
                }
                a[(row, nm + j)] = 1.0;
                a[(row, nm + N + j)] = i as f64 * ts;
                let t = self.tau[j].window();
                b[row] = 0.5 * (t[i - 1] + t[i]);
            }
        }
        let (x, mut rep) = solve_scaled(a, b, self.s.max_cond);
        if let Some(x) = x {
            rep.flags |= self.bounded_step(&x);
        }
        rep
    }

    /// X ← X + clamp(X_raw − X, ±δ), then the eigenvalue floor on M̄.
    fn bounded_step(&mut self, x: &SVector<f64, P>) -> u32 {
        let mut fl = 0;
        let nm = N * (N + 1) / 2;
        let mut clip = |cur: &mut f64, raw: f64, d: f64| {
            let step = raw - *cur;
            if step.abs() > d {
                fl |= flags::STEP_CLIPPED;
            }
            *cur += step.clamp(-d, d);
        };
        for j in 0..N {
            for l in j..N {
                let mut v = self.est.m[(j, l)];
                clip(&mut v, x[sym_index(N, j, l)], self.s.step_m);
                self.est.m[(j, l)] = v;
                self.est.m[(l, j)] = v;
            }
            clip(&mut self.est.n0[j], x[nm + j], self.s.step_n0);
            clip(&mut self.est.n1[j], x[nm + N + j], self.s.step_n1);
        }
        self.started = true;
        if floor_eigenvalues(&mut self.est.m, self.s.eig_floor) {
            fl |= flags::EIG_FLOOR;
        }
        fl
    }

    /// Direct access for baselines that set the estimate themselves.
    pub fn set_estimate(&mut self, e: Estimate<N>) {
        self.est = e;
    }
}

/// Least squares min ‖A x − b‖ by Householder QR after scaling every column of A to unit norm
/// (so the condition number speaks of the data, not of units). Returns the solution, or None with
/// ILL_CONDITIONED / NON_FINITE_SOLVE set when it must not be used; the report carries the
/// condition-number estimate max|r_ii| / min|r_ii| and the relative residual.
pub fn solve_scaled<const P: usize, const R: usize>(
    mut a: SMatrix<f64, R, P>,
    mut b: SVector<f64, R>,
    max_cond: f64,
) -> (Option<SVector<f64, P>>, EstimateReport)
where
    Const<R>: DimMin<Const<P>, Output = Const<P>>,
{
    let mut rep = EstimateReport::default();
    let b_norm = b.norm();
    let mut scale = SVector::<f64, P>::zeros();
    for p in 0..P {
        let c = a.column(p).norm();
        scale[p] = if c > 0.0 && c.is_finite() { c } else { 1.0 };
        a.column_mut(p).unscale_mut(scale[p]);
    }
    if !(a.iter().all(|v| v.is_finite()) && b_norm.is_finite()) {
        rep.flags |= flags::NON_FINITE_SOLVE;
        return (None, rep);
    }
    let qr = a.qr();
    let r = qr.r();
    let (mut dmax, mut dmin) = (0.0f64, f64::INFINITY);
    for p in 0..P {
        let d = r[(p, p)].abs();
        dmax = dmax.max(d);
        dmin = dmin.min(d);
    }
    rep.cond = if dmin > 0.0 {
        dmax / dmin
    } else {
        f64::INFINITY
    };
    if !(rep.cond <= max_cond) {
        rep.flags |= flags::ILL_CONDITIONED;
        return (None, rep);
    }
    qr.q_tr_mul(&mut b);
    let y: SVector<f64, P> = b.fixed_rows::<P>(0).into_owned();
    let tail = if R > P { b.rows(P, R - P).norm() } else { 0.0 };
    rep.residual = if b_norm > 0.0 { tail / b_norm } else { 0.0 };
    let Some(xs) = r.solve_upper_triangular(&y) else {
        rep.flags |= flags::ILL_CONDITIONED;
        return (None, rep);
    };
    let x = xs.component_div(&scale);
    if !x.iter().all(|v| v.is_finite()) {
        rep.flags |= flags::NON_FINITE_SOLVE;
        return (None, rep);
    }
    (Some(x), rep)
}

/// Keeps the symmetric `m` positive definite with smallest eigenvalue at least `floor`; true if
/// it had to change it.
///
/// A Cholesky factorization of M − floor·I succeeds iff every eigenvalue exceeds the floor: the
/// cheap check that passes on almost every cycle. When it fails, λ_min is found by bisection on
/// the same Cholesky test (to 1e-9 relative) and the spectrum is shifted, M ← M + (floor − λ_min)·I,
/// which keeps the eigenvectors and lifts λ_min exactly to the floor. (A full symmetric
/// eigendecomposition would clip only the small eigenvalues, but nalgebra's cannot be written for
/// a const-generic N; the shift differs from the clip only in the large eigenvalues, by at most
/// floor − λ_min.)
pub fn floor_eigenvalues<const N: usize>(m: &mut SMatrix<f64, N, N>, floor: f64) -> bool {
    let eye = SMatrix::<f64, N, N>::identity();
    if (*m - eye * floor).cholesky().is_some() {
        return false;
    }
    if !m.iter().all(|v| v.is_finite()) {
        *m = eye;
        return true;
    }
    // λ_min ∈ [lo, hi]: hi = min diagonal entry (Rayleigh quotient), lo = hi − ‖M‖_F (Weyl).
    let hi0 = (0..N).map(|i| m[(i, i)]).fold(f64::INFINITY, f64::min);
    let (mut lo, mut hi) = (hi0 - m.norm() - 1.0, hi0);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if (*m - eye * mid).cholesky().is_some() {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo <= 1e-9 * (1.0 + hi.abs()) {
            break;
        }
    }
    *m += eye * (floor - lo);
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mf::{default_bank, expand};
    use nalgebra::DMatrix;

    /// Pushes one window of q (two distinct multi-sine joints) and the minimum-norm torque that
    /// makes the discretized eq. (10) hold exactly for M̄ = `m_true`, N̄0, N̄1.
    fn feed_consistent(
        est: &mut Estimator<2, 7, 64>,
        w: usize,
        m_true: &SMatrix<f64, 2, 2>,
        n0: [f64; 2],
        n1: [f64; 2],
    ) {
        let q: Vec<[f64; 2]> = (0..=w)
            .map(|i| {
                let t = i as f64 * 1e-3;
                [
                    1.0 + 0.8 * (9.0 * t).sin() + 0.3 * (23.0 * t).cos(),
                    2.0 - 0.5 * (13.0 * t).sin() + 0.2 * (31.0 * t).sin(),
                ]
            })
            .collect();
        let fcount = est.funcs;
        let wt = DMatrix::from_fn(fcount, w, |f, i| est.wt[f * w + i]);
        let gq = |f: usize, l: usize| {
            (0..=w)
                .map(|i| est.w2[f * (w + 1) + i] * q[i][l])
                .sum::<f64>()
        };
        let mut taus = [vec![0.0; w], vec![0.0; w]];
        for j in 0..2 {
            let rhs = nalgebra::DVector::from_fn(fcount, |f, _| {
                m_true[(j, 0)] * gq(f, 0)
                    + m_true[(j, 1)] * gq(f, 1)
                    + n0[j] * est.i0[f]
                    + n1[j] * est.i1[f]
            });
            // minimum-norm τ with WT·τ = rhs, via QR of WTᵀ = QR: τ = Q R⁻ᵀ rhs (better conditioned
            // than the normal equations).
            let qr = wt.transpose().qr();
            let y = qr.r().transpose().solve_lower_triangular(&rhs).unwrap();
            let t = qr.q() * y;
            assert!(
                (&wt * &t - &rhs).norm() < 1e-12 * rhs.norm(),
                "consistent torque"
            );
            taus[j] = t.iter().copied().collect();
        }
        // push q_0 with an unused torque, then q_i with τ of [t_{i−1}, t_i)
        est.push(&q[0], &[0.0, 0.0]);
        for i in 1..=w {
            est.push(&q[i], &[taus[0][i - 1], taus[1][i - 1]]);
        }
    }

    #[test]
    fn the_step_bound_clips_each_entry_to_delta_per_cycle_and_says_so() {
        // Excited, consistent data for M̄ = [4.4 0.6; 0.6 0.25]: the raw solve is that M̄, but
        // from M̄ = I each entry may move by δ = 0.02 only: M11 1 → 1.02, M12 0 → 0.02,
        // M22 1 → 0.98; N̄0 by 0.5 at most (1.3 → 0.5, −0.4 stays −0.4).
        let w = 100;
        let mut s = settings(w);
        (s.step_m, s.step_n0, s.step_n1) = (0.02, 0.5, 10.0);
        let mut est = Estimator::<2, 7, 64>::new(s).unwrap();
        let m_true = SMatrix::<f64, 2, 2>::new(4.4, 0.6, 0.6, 0.25);
        feed_consistent(&mut est, w, &m_true, [1.3, -0.4], [-7.0, 2.5]);
        let rep = est.update();
        assert_ne!(rep.flags & flags::STEP_CLIPPED, 0, "{rep:?}");
        assert_eq!(
            rep.flags & (flags::ILL_CONDITIONED | flags::NON_FINITE_SOLVE),
            0
        );
        let e = est.estimate();
        let close = |a: f64, b: f64| (a - b).abs() < 1e-9;
        assert!(
            close(e.m[(0, 0)], 1.02) && close(e.m[(0, 1)], 0.02),
            "{}",
            e.m
        );
        assert!(
            close(e.m[(1, 0)], 0.02) && close(e.m[(1, 1)], 0.98),
            "{}",
            e.m
        );
        assert!(close(e.n0[0], 0.5) && close(e.n0[1], -0.4), "{:?}", e.n0);
        // Within δ = 10 from 0, so not clipped: the raw solve (exact to the solver's rounding).
        let near = |a: f64, b: f64| (a - b).abs() < 1e-6;
        assert!(near(e.n1[0], -7.0) && near(e.n1[1], 2.5), "{:?}", e.n1);
    }

    fn settings(window: usize) -> EstimatorSettings {
        EstimatorSettings {
            window,
            ts: 1e-3,
            bank: expand(&default_bank()).unwrap(),
            step_m: 1e9,
            step_n0: 1e9,
            step_n1: 1e9,
            eig_floor: 1e-6,
            max_cond: 1e12,
        }
    }

    #[test]
    fn symmetric_packing_for_two_and_three_joints() {
        assert_eq!(
            [
                sym_index(2, 0, 0),
                sym_index(2, 0, 1),
                sym_index(2, 1, 0),
                sym_index(2, 1, 1)
            ],
            [0, 1, 1, 2]
        );
        let idx: Vec<usize> = (0..3)
            .flat_map(|j| (j..3).map(move |l| sym_index(3, j, l)))
            .collect();
        assert_eq!(idx, vec![0, 1, 2, 3, 4, 5]);
        assert_eq!(unknowns(2), 7);
        assert_eq!(unknowns(7), 42);
    }

    /// Data that satisfy the discretized eq. (10) exactly: smooth q samples, and for each joint
    /// the minimum-norm held torque whose interval-weighted integrals equal
    /// M̄ ∫g″q + N̄0 ∫g + N̄1 ∫g·s for every function of the bank.
    #[test]
    fn recovers_m_and_n_exactly_from_consistent_data() {
        let w = 100;
        let mut est = Estimator::<2, 7, 64>::new(settings(w)).unwrap();
        let m_true = SMatrix::<f64, 2, 2>::new(4.4, 0.6, 0.6, 0.25);
        let n0 = [1.3, -0.4];
        let n1 = [-7.0, 2.5];
        feed_consistent(&mut est, w, &m_true, n0, n1);
        assert!(est.ready());
        let rep = est.update();
        assert_eq!(
            rep.flags & (flags::ILL_CONDITIONED | flags::NON_FINITE_SOLVE),
            0,
            "{rep:?}"
        );
        let e = est.estimate();
        let rel = |a: f64, b: f64| (a - b).abs() / b.abs();
        for (j, l) in [(0, 0), (0, 1), (1, 1)] {
            assert!(
                rel(e.m[(j, l)], m_true[(j, l)]) < 1e-6,
                "M{j}{l} {} vs {}",
                e.m[(j, l)],
                m_true[(j, l)]
            );
        }
        for j in 0..2 {
            assert!(rel(e.n0[j], n0[j]) < 1e-6, "N0 {} vs {}", e.n0[j], n0[j]);
            assert!(rel(e.n1[j], n1[j]) < 1e-6, "N1 {} vs {}", e.n1[j], n1[j]);
        }
        assert!(rep.residual < 1e-9, "{}", rep.residual);
    }

    #[test]
    fn identity_before_the_first_full_window_and_bounded_steps_after() {
        let mut s = settings(50);
        s.step_m = 0.02;
        let mut est = Estimator::<2, 7, 64>::new(s).unwrap();
        for i in 0..50 {
            est.push(&[i as f64 * 1e-3, 0.0], &[1.0, 1.0]);
            assert_eq!(est.update().flags, flags::WARMING_UP);
            assert_eq!(est.estimate().m, SMatrix::<f64, 2, 2>::identity());
        }
        // constant torque and a ramp in q: no excitation of M̄ (hat rule gives 0), so the raw
        // solve may do anything, but no entry of M̄ may move by more than 0.02 in one cycle.
        for i in 50..60 {
            let before = est.estimate().m;
            est.push(&[i as f64 * 1e-3, 0.0], &[1.0, 1.0]);
            let _ = est.update();
            let d = est.estimate().m - before;
            assert!(d.iter().all(|v| v.abs() <= 0.02 + 1e-12), "{d}");
        }
    }

    #[test]
    fn a_window_without_excitation_is_ill_conditioned_and_keeps_the_estimate() {
        let mut est = Estimator::<2, 7, 64>::new(settings(50)).unwrap();
        for _ in 0..60 {
            est.push(&[1.0, 2.0], &[0.5, 0.1]);
        }
        let rep = est.update();
        assert_ne!(rep.flags & flags::ILL_CONDITIONED, 0, "{rep:?}");
        assert_eq!(est.estimate(), &Estimate::initial());
    }

    #[test]
    fn non_finite_samples_never_reach_the_estimate() {
        let mut est = Estimator::<2, 7, 64>::new(settings(50)).unwrap();
        for i in 0..60 {
            let v = if i == 55 {
                f64::NAN
            } else {
                (i as f64 * 0.05).sin()
            };
            est.push(&[v, v * 0.5], &[v, 1.0]);
        }
        let rep = est.update();
        assert_ne!(rep.flags & flags::NON_FINITE_SOLVE, 0, "{rep:?}");
        assert!(est.estimate().m.iter().all(|v| v.is_finite()));
    }

    #[test]
    fn eigen_floor_lifts_an_indefinite_matrix() {
        let mut m = SMatrix::<f64, 2, 2>::new(1.0, 2.0, 2.0, 1.0); // eigenvalues 3, −1
        assert!(floor_eigenvalues(&mut m, 0.05));
        let e = m.symmetric_eigenvalues();
        // shifted by 1.05: eigenvalues 4.05 and 0.05
        assert!(
            (e.min() - 0.05).abs() < 1e-8 && (e.max() - 4.05).abs() < 1e-8,
            "{e}"
        );
        assert!(!floor_eigenvalues(&mut m, 0.01));
    }

    #[test]
    fn too_few_functions_is_an_error() {
        let mut s = settings(50);
        s.bank.truncate(3);
        assert!(matches!(
            Estimator::<2, 7, 64>::new(s),
            Err(EstimatorError::Underdetermined {
                rows: 6,
                unknowns: 7
            })
        ));
    }
}
