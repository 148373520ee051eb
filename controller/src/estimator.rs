//! Real-time estimation of the simplified model (paper §3.2, eqs. 7–10; docs/design.md §3), for any number
//! of joints N ≤ [`protocol::MAX_JOINTS`].
//!
//! Over a sliding window of W intervals (T = W·Ts), with s the LOCAL window time (s = 0 at the
//! oldest sample; absolute time would make N̄0 and N̄1 indistinguishable):
//!
//! τ(s) = M̄ q̈(s) + N̄0 + N̄1·s                                            (7)
//! ∫g τ = M̄ ∫g″ q + N̄0 ∫g + N̄1 ∫g·s     for every modulating function g    (9)
//!
//! Stacking (9) over the bank and the joints gives B = A·X (10) with X = [M̄ (upper triangle),
//! N̄0, N̄1]: (N² + 5N)/2 unknowns, 7 for two joints, 42 for seven.
//!
//! ## The factorized solve
//! Every joint's equations share one regressor row per function g,
//! φ_g = [∫g, ∫g·s, ∫g″q_1 … ∫g″q_N]; only the right-hand sides ∫gτ_j and the symmetry of M̄
//! couple the joints. So the stacked least squares min Σ_j ‖Φ x_j − b_j‖² (x_j = [N̄0_j, N̄1_j,
//! row j of M̄], M̄ symmetric) is solved exactly, not approximately, as:
//! 1. one Householder QR of the F×(N+2) matrix Φ (columns scaled to unit norm for the condition
//!    estimate; Householder QR is invariant to that scaling), applied to all N right-hand sides;
//! 2. the N̄ unknowns of each joint are eliminated (their 2×2 block of R is invertible), which
//!    leaves min ‖A M̄ − D‖_F over symmetric M̄, A the N×N block of R of the q columns;
//! 3. with the SVD A = U Σ Vᵀ that is min Σ_ij (σ_i M̃_ij − E_ij)² for M̃ = Vᵀ M̄ V symmetric and
//!    E = Uᵀ D V, solved entry-wise: M̃_ij = (σ_i E_ij + σ_j E_ji) / (σ_i² + σ_j²);
//! 4. back-substitution for N̄0_j, N̄1_j.
//!
//! A 7-joint window costs a 16×9 QR and a 7×7 SVD instead of a 112×42 QR; the answer is the same
//! least-squares solution (the unit tests compare it with the stacked solve). The QR and the small
//! SVD (one-sided Jacobi) are written here on fixed-capacity arrays because nalgebra sizes its
//! allocation-free decompositions by const generics, and N + 2 cannot be named for a const-generic
//! N on stable Rust; they are checked against nalgebra in the tests. Neither uses FMA, so results
//! are bit-reproducible on x86-64.
//!
//! The raw solution then moves the estimate by at most δ per parameter group ("bound the
//! estimation increase step"), and M̄ is kept positive definite by an eigenvalue floor. An
//! ill-conditioned or non-finite solve keeps the previous estimate. Before the first full window,
//! M̄ = diag(joint scale) (I without one, as in the paper) and N̄ = 0.
//!
//! The cycle allocates nothing: weights and ring buffers are sized at construction, and the
//! least-squares system lives in fixed-capacity arrays (at most [`MAX_FUNCS`] functions).

use crate::filter::LowPass;
use crate::mf::{Family, Weights};
use nalgebra::{SMatrix, SVector};
use protocol::flags;

/// Most modulating functions (equations per joint) an estimator takes; the default bank has 15.
pub const MAX_FUNCS: usize = 16;
/// Most columns of the shared regressor: N̄0, N̄1 and one per joint.
pub const MAX_COLS: usize = protocol::MAX_JOINTS + 2;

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
    /// Smallest eigenvalue M̄ may have, relative to the joint scale: M̄ ⪰ eig_floor·diag(joint_scale)
    /// (with no joint scale, the plain smallest eigenvalue).
    pub eig_floor: f64,
    /// Above this condition number (of the column-scaled shared regressor) the solve is not used.
    pub max_cond: f64,
    /// Regularization of M̄ toward the estimate in force, relative to the window's largest
    /// singular value ([`solve_toward`]); 0: the plain least squares.
    pub m_reg: f64,
    /// Scale of each joint (the diagonal of the initial M̄; empty: 1 for every joint). The step
    /// bounds are per unit of it: M̄_jl moves by at most step_m·√(s_j s_l) per cycle, N̄0_j and
    /// N̄1_j by step_n0·s_j and step_n1·s_j, so a 0.005 kg·m² wrist and a 1.5 kg·m² shoulder
    /// adapt at the same relative rate. It also weights joint j's equations by 1/s_j, so the
    /// residuals of a heavy joint's torques (tens of Nm) do not swamp a light joint's M̄ row
    /// through the symmetry of M̄.
    pub joint_scale: Vec<f64>,
    /// Butterworth low-pass (cutoff Hz, even order) applied to q and τ before the window
    /// ([`crate::filter`]); None: the paper's unfiltered window.
    pub prefilter: Option<(f64, usize)>,
    /// Where the M̄ columns come from: ∫g″q (the paper) or −∫g′q̇ from the velocity the
    /// controller has ([`Regressor`]).
    pub regressor: Regressor,
}

/// The signal the M̄ columns of the regressor are built from. Both are ∫g q̈ (g and g′ vanish
/// at the window's ends): ∫g″q = −∫g′q̇. The paper uses q only; a controller with a velocity
/// sensor can use it, which takes q's noise (amplified by the second derivative) out of the
/// regressor. With the differentiator as its velocity the second form is only a different
/// filter of the same q.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Regressor {
    #[default]
    Position,
    Velocity,
}

/// Why an estimator cannot be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EstimatorError {
    #[error("window must be at least 8 intervals, got {0}")]
    WindowTooShort(usize),
    #[error(
        "{functions} modulating functions for {joints} joints: need at least joints + 2 = {need} \
         (every joint's equations share one regressor of joints + 2 columns)"
    )]
    Underdetermined {
        functions: usize,
        joints: usize,
        need: usize,
    },
    #[error("{functions} modulating functions exceed the capacity of {cap}")]
    TooManyFunctions { functions: usize, cap: usize },
    #[error("{0} joints: the estimator drives 1 to {max}", max = protocol::MAX_JOINTS)]
    Joints(usize),
    #[error("{0} must be finite and > 0")]
    BadSetting(&'static str),
    #[error("prefilter: {0}")]
    Prefilter(#[from] crate::filter::FilterError),
}

/// What one update did.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct EstimateReport {
    /// [`flags`] bits: WARMING_UP, ILL_CONDITIONED, M_HELD, NON_FINITE_SOLVE, STEP_CLIPPED,
    /// EIG_FLOOR.
    pub flags: u32,
    /// max|r_ii| / min|r_ii| of the QR of the column-scaled shared regressor Φ: a cheap lower
    /// bound of its 2-norm condition number (0 while warming up).
    pub cond: f64,
    /// ‖A x − b‖ / ‖b‖ of the raw least-squares solution (of the whole stacked system).
    pub residual: f64,
    /// How many joint-space directions of M̄ the window determines (0..=N): N when the window
    /// is accepted whole (`cond` ≤ `max_cond`); otherwise the numerical rank, at `max_cond`, of
    /// the column-scaled q columns once the ∫g, ∫g·s columns are taken out, at most N − 1 (the
    /// solve is then ILL_CONDITIONED, or M_HELD). 0 while warming up.
    pub m_rank: u32,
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

/// All functions of the bank over one signal at once: `taps` is tap-major (MAX_FUNCS weights per
/// sample), so each sample is loaded once and the MAX_FUNCS accumulators stay in SIMD registers.
/// Summation order is fixed (tap by tap), so the result is bit-reproducible.
#[inline]
fn fir(taps: &[f64], x: &[f64]) -> [f64; MAX_FUNCS] {
    let mut acc = [0.0f64; MAX_FUNCS];
    for (row, &xi) in taps.chunks_exact(MAX_FUNCS).zip(x) {
        for f in 0..MAX_FUNCS {
            acc[f] += row[f] * xi;
        }
    }
    acc
}

/// Index of M̄_{jl} in the row-wise upper-triangle packing of the stacked unknowns X (used to
/// describe and test the stacked form of eq. (10); the solver itself never builds it).
#[inline]
pub const fn sym_index(n: usize, j: usize, l: usize) -> usize {
    let (i, k) = if j <= l { (j, l) } else { (l, j) };
    // rows 0..i hold n, n−1, …, n−i+1 entries
    i * n - i * i.saturating_sub(1) / 2 + k - i
}

/// Number of unknowns of the stacked system for n joints: (n² + 5n)/2.
pub const fn unknowns(n: usize) -> usize {
    (n * n + 5 * n) / 2
}

/// The least-squares system of one window in its shared form: Φ, column-major with columns
/// [∫g, ∫g·s, ∫g″q_1 … ∫g″q_N] over `rows` functions, and the N right-hand sides ∫gτ_j.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct System<const N: usize> {
    pub rows: usize,
    /// `phi[c][r]`: column c, equation r (entries past `rows` or N + 2 are zero).
    pub phi: [[f64; MAX_FUNCS]; MAX_COLS],
    /// `b[j][r]`: joint j, equation r.
    pub b: [[f64; MAX_FUNCS]; N],
}

impl<const N: usize> System<N> {
    pub fn zeros(rows: usize) -> Self {
        Self {
            rows,
            phi: [[0.0; MAX_FUNCS]; MAX_COLS],
            b: [[0.0; MAX_FUNCS]; N],
        }
    }
}

/// The estimator for N joints.
#[derive(Debug, Clone)]
pub struct Estimator<const N: usize> {
    s: EstimatorSettings,
    funcs: usize,
    /// ∫g″q weights, tap-major: (W + 1) × MAX_FUNCS.
    w2: Vec<f64>,
    /// ∫gτ weights, tap-major: W × MAX_FUNCS.
    wt: Vec<f64>,
    /// −∫g′q̇ weights, tap-major: (W + 1) × MAX_FUNCS (used with [`Regressor::Velocity`]).
    w1: Vec<f64>,
    qd: [Ring; N],
    i0: [f64; MAX_FUNCS],
    i1: [f64; MAX_FUNCS],
    q: [Ring; N],
    tau: [Ring; N],
    pushed: usize,
    est: Estimate<N>,
    /// Step bound of each M̄ entry, and of each joint's N̄0, N̄1.
    step_m: SMatrix<f64, N, N>,
    step_n: [(f64, f64); N],
    /// The joint scale s_j (`initial_m`, or 1): joint j's equations weigh 1/s_j (module docs
    /// of [`solve`]), and it scales the floor.
    weight: [f64; N],
    /// The pre-filter of q, q̇ and τ (the same filter on each), and its delay at DC in seconds
    /// (0 without one).
    lp: Option<[LowPass<N>; 3]>,
    delay_s: f64,
    /// The joint scale found from the windows themselves ([`Estimator::found_scale`]): Σ ln of
    /// the raw solve's diagonal over full-rank windows, their count, and the updates so far.
    found: ([f64; N], u32, u32),
    /// [`Estimator::found_scale`], recomputed when a window adds to `found`.
    found_scale: Option<[f64; N]>,
}

/// Updates after the first full window over which [`Estimator::found_scale`] looks (1 s).
pub const FIND_UPDATES: u32 = 1000;
/// Full-rank windows [`Estimator::found_scale`] needs before it gives a scale.
pub const FIND_MIN_WINDOWS: u32 = 50;

impl<const N: usize> Estimator<N> {
    pub fn new(s: EstimatorSettings) -> Result<Self, EstimatorError> {
        if N == 0 || N > protocol::MAX_JOINTS {
            return Err(EstimatorError::Joints(N));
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
        let scale: [f64; N] = match s.joint_scale.len() {
            0 => [1.0; N],
            n if n == N && s.joint_scale.iter().all(|v| v.is_finite() && *v > 0.0) => {
                std::array::from_fn(|j| s.joint_scale[j])
            }
            _ => return Err(EstimatorError::BadSetting("joint_scale")),
        };
        let (step_m, step_n) = step_bounds(&s, &scale);
        let funcs = s.bank.len();
        if funcs < N + 2 {
            return Err(EstimatorError::Underdetermined {
                functions: funcs,
                joints: N,
                need: N + 2,
            });
        }
        if funcs > MAX_FUNCS {
            return Err(EstimatorError::TooManyFunctions {
                functions: funcs,
                cap: MAX_FUNCS,
            });
        }
        let lp = match s.prefilter {
            Some((hz, order)) => Some([LowPass::<N>::new(hz, order, s.ts)?; 3]),
            None => None,
        };
        let delay_s = lp.as_ref().map_or(0.0, |f| f[0].delay_samples() * s.ts);
        let w = s.window;
        let mut w2 = vec![0.0; (w + 1) * MAX_FUNCS];
        let mut wt = vec![0.0; w * MAX_FUNCS];
        let mut w1 = vec![0.0; (w + 1) * MAX_FUNCS];
        let (mut i0, mut i1) = ([0.0; MAX_FUNCS], [0.0; MAX_FUNCS]);
        for (f, fam) in s.bank.iter().enumerate() {
            let wf = Weights::new(*fam, w, s.ts);
            for (i, v) in wf.w2.iter().enumerate() {
                w2[i * MAX_FUNCS + f] = *v;
            }
            for (i, v) in wf.wt.iter().enumerate() {
                wt[i * MAX_FUNCS + f] = *v;
            }
            for (i, v) in wf.w1.iter().enumerate() {
                w1[i * MAX_FUNCS + f] = *v;
            }
            i0[f] = wf.i0;
            i1[f] = wf.i1;
        }
        Ok(Self {
            funcs,
            w2,
            wt,
            w1,
            qd: std::array::from_fn(|_| Ring::new(w + 1)),
            i0,
            i1,
            q: std::array::from_fn(|_| Ring::new(w + 1)),
            tau: std::array::from_fn(|_| Ring::new(w)),
            pushed: 0,
            // Before the first window M̄ is the joint scale (I without one: the paper's start).
            est: Estimate {
                m: SMatrix::from_diagonal(&SVector::from(scale)),
                ..Estimate::initial()
            },
            step_m,
            step_n,
            weight: scale,
            lp,
            delay_s,
            found: ([0.0; N], 0, 0),
            found_scale: None,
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

    /// N̄ at the newest sample: N̄0 + N̄1·(T + d), d the pre-filter's delay (0 without one).
    pub fn n_now(&self) -> SVector<f64, N> {
        self.est.n0 + self.est.n1 * (self.window_s() + self.delay_s)
    }

    /// The pre-filter's delay at DC, s (0 without one).
    pub fn delay_s(&self) -> f64 {
        self.delay_s
    }

    /// Whether the window is full.
    pub fn ready(&self) -> bool {
        self.pushed > self.s.window
    }

    /// Adds sample k: q at t_k and τ of [t_{k−1}, t_k) (no velocity: for the position
    /// regressor only; see [`Estimator::push_full`]).
    #[inline]
    pub fn push(&mut self, q: &[f64; N], tau: &[f64; N]) {
        self.push_full(q, &[0.0; N], tau);
    }

    /// Adds sample k: q and q̇ at t_k and τ of [t_{k−1}, t_k).
    #[inline]
    pub fn push_full(&mut self, q: &[f64; N], qd: &[f64; N], tau: &[f64; N]) {
        // q̇ only feeds the velocity regressor; the same filter keeps it consistent with q, τ
        let (q, qd, tau) = match self.lp.as_mut() {
            Some([fq, fqd, ft]) => (fq.step(q), fqd.step(qd), ft.step(tau)),
            None => (*q, *qd, *tau),
        };
        for j in 0..N {
            self.qd[j].push(qd[j]);
            self.q[j].push(q[j]);
            self.tau[j].push(tau[j]);
        }
        self.pushed = self.pushed.saturating_add(1);
    }

    /// The shared system of eq. (9) over the current window.
    pub fn assemble(&self) -> System<N> {
        let mut sys = System::zeros(self.funcs);
        sys.phi[0] = self.i0;
        sys.phi[1] = self.i1;
        for l in 0..N {
            sys.phi[2 + l] = match self.s.regressor {
                Regressor::Position => fir(&self.w2, self.q[l].window()),
                Regressor::Velocity => fir(&self.w1, self.qd[l].window()),
            };
        }
        for j in 0..N {
            sys.b[j] = fir(&self.wt, self.tau[j].window());
        }
        sys
    }

    /// Re-estimates from the current window; returns what happened.
    pub fn update(&mut self) -> EstimateReport {
        if !self.ready() {
            return warming_up();
        }
        let sys = self.assemble();
        self.use_solve(&sys)
    }

    /// The finite-difference variant (what modulating functions buy): the same model and
    /// solver, but one equation per joint at MAX_FUNCS samples spread evenly through the window,
    /// τ(s_i) = M̄ q̈_i + N̄0 + N̄1 s_i, with q̈_i = (q_{i+1} − 2q_i + q_{i−1}) / Ts² from the
    /// measured q and τ(s_i) the mean of the two held torques either side of s_i.
    pub fn update_fd(&mut self) -> EstimateReport {
        if !self.ready() {
            return warming_up();
        }
        let w = self.s.window;
        let ts = self.s.ts;
        let points = MAX_FUNCS;
        let mut sys = System::zeros(points);
        for p in 0..points {
            let i = 1 + p * (w - 2) / (points - 1);
            sys.phi[0][p] = 1.0;
            sys.phi[1][p] = i as f64 * ts;
            for l in 0..N {
                let q = self.q[l].window();
                sys.phi[2 + l][p] = (q[i + 1] - 2.0 * q[i] + q[i - 1]) / (ts * ts);
            }
            for j in 0..N {
                let t = self.tau[j].window();
                sys.b[j][p] = 0.5 * (t[i - 1] + t[i]);
            }
        }
        self.use_solve(&sys)
    }

    fn use_solve(&mut self, sys: &System<N>) -> EstimateReport {
        let (x, mut rep) = solve_toward(
            sys,
            self.s.max_cond,
            &self.weight,
            Some(&self.est.m),
            self.s.m_reg,
        );
        if self.found.2 < FIND_UPDATES {
            self.found.2 += 1;
            if let Some(x) = &x {
                let diag_ok = (0..N).all(|j| x.m[(j, j)] > 0.0 && x.m[(j, j)].is_finite());
                if rep.m_rank == N as u32 && rep.flags & flags::M_HELD == 0 && diag_ok {
                    for j in 0..N {
                        self.found.0[j] += x.m[(j, j)].ln();
                    }
                    self.found.1 += 1;
                    let (sum, n, _) = &self.found;
                    self.found_scale =
                        (*n >= FIND_MIN_WINDOWS).then(|| sum.map(|s| (s / *n as f64).exp()));
                }
            }
        }
        if let Some(x) = x {
            rep.flags |= self.bounded_step(&x);
        }
        rep
    }

    /// X ← X + clamp(X_raw − X, ±δ), then the eigenvalue floor on M̄.
    fn bounded_step(&mut self, x: &Estimate<N>) -> u32 {
        let mut fl = 0;
        let mut clip = |cur: &mut f64, raw: f64, d: f64| {
            let step = raw - *cur;
            if step.abs() > d {
                fl |= flags::STEP_CLIPPED;
            }
            *cur += step.clamp(-d, d);
        };
        // The bounds are per unit of each joint's scale, or of its current inertia estimate
        // where that has grown past the scale: a joint whose inertia grows along the motion
        // (a base joint as the arm reaches out: the bare Kinova's, 0.003 → 0.15 kg·m²) is
        // followed at the same relative rate.
        let grow: [f64; N] = std::array::from_fn(|j| {
            let g = self.est.m[(j, j)] / self.weight[j];
            if g.is_finite() {
                g.max(1.0)
            } else {
                1.0
            }
        });
        for j in 0..N {
            for l in j..N {
                let mut v = self.est.m[(j, l)];
                clip(
                    &mut v,
                    x.m[(j, l)],
                    self.step_m[(j, l)] * (grow[j] * grow[l]).sqrt(),
                );
                self.est.m[(j, l)] = v;
                self.est.m[(l, j)] = v;
            }
            clip(&mut self.est.n0[j], x.n0[j], self.step_n[j].0 * grow[j]);
            clip(&mut self.est.n1[j], x.n1[j], self.step_n[j].1 * grow[j]);
        }
        // The floor acts on S^-1/2 M̄ S^-1/2 (S = diag(joint_scale)): M̄ ⪰ eig_floor·S. Shifting
        // the unscaled spectrum would lift a 0.005 kg·m² wrist by whatever the shoulder's
        // off-diagonal entries demand (a live 7-joint run went from 0.005 to 0.7 and diverged).
        let r: [f64; N] = std::array::from_fn(|j| self.weight[j].sqrt());
        let mut scaled = SMatrix::<f64, N, N>::from_fn(|i, j| self.est.m[(i, j)] / (r[i] * r[j]));
        if floor_eigenvalues(&mut scaled, self.s.eig_floor) {
            fl |= flags::EIG_FLOOR;
            self.est.m = SMatrix::from_fn(|i, j| scaled[(i, j)] * r[i] * r[j]);
        }
        fl
    }

    /// Each joint's inertia order as the estimator's own first second finds it: the geometric
    /// mean of the raw solve's diagonal (before the step bound and the floor) over the windows
    /// that determined M̄ in full, among the first [`FIND_UPDATES`] updates. None until
    /// [`FIND_MIN_WINDOWS`] such windows were seen. It sets mf's `m_factor = "auto"`
    /// ([`Estimator::floor_margin`]); the gains, bounds and floor still follow `initial_m` (or 1).
    pub fn found_scale(&self) -> Option<[f64; N]> {
        self.found_scale
    }

    /// The smallest joint's found inertia over the eigenvalue floor's bound on it: min_j F_j /
    /// (eig_floor·s_j), F the [`Estimator::found_scale`], s the joint scale (`initial_m`, or
    /// 1). Below 1 the floor alone holds some joint's M̄ above its inertia. None until the scale
    /// is found.
    pub fn floor_margin(&self) -> Option<f64> {
        let f = self.found_scale()?;
        Some(
            (0..N)
                .map(|j| f[j] / (self.s.eig_floor * self.weight[j]))
                .fold(f64::INFINITY, f64::min),
        )
    }

    /// Sets the joint scale s (commissioning found it after the estimator was built): the
    /// equation weights, the step bounds and the floor follow it, and M̄ restarts at diag(s).
    /// Allocates nothing. Non-finite or non-positive entries leave everything as it was.
    pub fn set_joint_scale(&mut self, scale: &[f64; N]) {
        if !scale.iter().all(|v| v.is_finite() && *v > 0.0) {
            return;
        }
        (self.step_m, self.step_n) = step_bounds(&self.s, scale);
        self.weight = *scale;
        self.est.m = SMatrix::from_diagonal(&SVector::from(*scale));
    }

    /// Direct access for baselines that set the estimate themselves.
    pub fn set_estimate(&mut self, e: Estimate<N>) {
        self.est = e;
    }
}

/// The step bounds of settings `s` at joint scale `scale`: δ_m·√(s_j s_l) on M̄_jl, δ_n0·s_j
/// and δ_n1·s_j on joint j's N̄0 and N̄1 (a torque over an inertia is an acceleration, so the
/// settings are per unit of the joint's scale).
#[allow(clippy::type_complexity)]
fn step_bounds<const N: usize>(
    s: &EstimatorSettings,
    scale: &[f64; N],
) -> (SMatrix<f64, N, N>, [(f64, f64); N]) {
    (
        SMatrix::<f64, N, N>::from_fn(|j, l| s.step_m * (scale[j] * scale[l]).sqrt()),
        std::array::from_fn(|j| (s.step_n0 * scale[j], s.step_n1 * scale[j])),
    )
}

fn warming_up() -> EstimateReport {
    EstimateReport {
        flags: flags::WARMING_UP,
        cond: 0.0,
        residual: 0.0,
        m_rank: 0,
    }
}

mod solve;
pub use solve::*;

#[cfg(test)]
mod tests;
