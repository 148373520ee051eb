//! Commissioning: each joint's inertia scale found from the arm's own response before the loop
//! closes, as an industrial drive identifies its load inertia before it runs.
//!
//! A model-free controller still needs one number per joint with a unit: the order of the
//! joint's inertia, which sets how hard the law pushes (τ = M̄ a + N̄) and every default of the
//! estimator that has a unit (its start, floor, step bounds and equation weights). Real joint
//! inertias span six decades (a desktop wrist 1e-4 kg·m², an industrial shoulder 1e2), and no
//! fixed start is safe across them: too large, the law's gains at a light wrist are unstable
//! at 1 kHz; too small, a heavy shoulder sags under gravity until the estimate grows.
//!
//! So the loop starts by asking. Over blocks of L cycles (L the smallest power of two above the
//! joint count plus six), joint j's torque is a held base plus a probe A_j·c_j(k), c_j a zero-mean ±1
//! column of the L×L Sylvester–Hadamard matrix, a different column per joint. The acceleration
//! over each period is measured from the velocity, a_k = (q̇_{k+1} − q̇_k)/Ts, the response to
//! the torque held over it. Over a block, the codes are orthogonal to each other and to a
//! constant, so the correlation of a_j with joint j's own probe,
//!
//!   y_j = Σ_k a_jk d_jk / Σ_k d_jk²   (d_jk = the probe applied, k over the block),
//!
//! is (M⁻¹)_jj whatever the other joints' probes, the gravity pull and the coupling do, as long
//! as they are constant over the block; the same fit gives the off-diagonal (M⁻¹)_ji, and the
//! loop closes with the inverse of the whole measured M⁻¹. The amplitudes start tiny (1e-6 N·m, or 1e-6 of a
//! joint's effort rating where the description gives one), grow by at most ×30 a block while
//! the response is not yet measured above its noise, and jump to the amplitude that gives a
//! response of [`TARGET_RAD_S2`] once it is. A joint is done when a block at the amplitude it
//! chose measures y_j to 25 % with the response within a factor 4 of the target. The probe
//! never asks for more than [`MAX_RESPONSE_RAD_S2`] of the bound on the response that the
//! last block left open, so a large probe is never applied blind.
//!
//! Everything here is an acceleration (rad/s²) or a ratio: nothing depends on the arm's units.
//! Between blocks, the base torque holds the arm against gravity by time-delay estimation at
//! the block rate, τ_base += m̄ (a_demand − ā) with m̄ = 0.5/y_j for every joint already
//! measured, so the arm does not sag while the others are still being found.
//!
//! A probe moves the arm little: a response of 30 rad/s² held for at most L/2 periods moves a
//! joint by 0.5·30·(0.008 s)² ≈ 1e-3 rad, and the next half of the code brings it back. The
//! target is that high for dry friction: a probe of a few times a joint's friction reads it as
//! a heavier joint (at 10 rad/s², the xArm7's wrist was found ×4.9 its inertia; at 30, +12 %).
//! Noise-free, the finder is done after two to four blocks (24–48 cycles on the published
//! arms and the paper's, RESULTS.md's scale section); under velocity noise it averages more
//! blocks, at most [`MAX_BLOCKS`].
//!
//! Without a velocity sensor the controller's q̇ comes from a differentiator whose lag, at the
//! probes' frequencies, reads a joint many times heavier (the paper's arm 80×, and its loop then
//! diverged): the finder then takes q's own differences, v_k = (q_k − q_{k−1})/Ts, whose
//! difference is the mean acceleration of two periods, and fits it against the mean of the two
//! periods' probes ([`ScaleFinder::observe_positions`]). Those differences carry q's noise
//! times 1/Ts²: under the hp30 preset (0.033 rad high-passed) no probe within the response bound
//! is measured, and the loop closes with each joint bounded from its probe (near zero).
//!
//! Pure: no clock, no allocation, no panic; non-finite inputs are skipped.

use nalgebra::{SMatrix, SVector};

/// The probe response the finder aims at, rad/s².
pub const TARGET_RAD_S2: f64 = 30.0;
/// The largest response a probe may ask for, rad/s² (against the bound the last block left).
pub const MAX_RESPONSE_RAD_S2: f64 = 100.0;
/// Growth of a probe a block while its response is not measured yet.
pub const GROWTH: f64 = 30.0;
/// The start amplitude, N·m, where the description gives no effort rating.
pub const START_NM: f64 = 1e-6;
/// The largest probe where the description gives no effort rating, N·m: 100 rad/s² on a
/// 100 kg·m² joint. A joint that has not answered by then is reported unmeasured.
pub const MAX_PROBE_NM: f64 = 1e4;
/// The start amplitude as a fraction of the joint's effort rating where it is finite.
pub const START_OF_EFFORT: f64 = 1e-3;
/// The gravity hold's share of the found scale.
const HOLD_FACTOR: f64 = 0.8;
/// The relative standard error at which a joint's (M⁻¹)_jj is taken.
pub const REL_ERROR: f64 = 0.25;
/// Blocks after which the finder stops with what it has.
pub const MAX_BLOCKS: u32 = 24;
/// The torque limit per unit of found scale where the description gives no effort rating,
/// rad/s²: far above what tracking asks (the default gains at 0.1 rad of error ask 120 rad/s²),
/// a bound on what a fault can command.
pub const LIMIT_PER_SCALE: f64 = 1000.0;
/// The ridge on the friction columns, relative to their own sum of squares: where a probe
/// reverses a joint, the sign of its velocity follows the probe's code and dry friction cannot
/// be told from inertia within a block; the ridge then leaves it to the probe's column instead
/// of a near-singular split that rounding decides.
const RIDGE: f64 = 1e-3;
/// Significance of a response: |y|·√Σd² above this many noise standard deviations.
const Z: f64 = 4.0;

/// What the finder did, for the log and the report.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Found<const N: usize> {
    /// M at the start, the inverse of the measured response matrix M⁻¹ (symmetric positive
    /// definite; where that cannot be had, the diagonal 1/(M⁻¹)_jj): the M̄ the scheme starts
    /// from.
    pub m: SMatrix<f64, N, N>,
    /// Each joint's inertia scale, the diagonal of `m`, kg·m² (kg on a prismatic joint).
    pub scale: [f64; N],
    /// The cycles it took (from its first sample to the command that closes the loop).
    pub cycles: u32,
    /// The blocks it ran.
    pub blocks: u32,
    /// The largest probe applied per joint, N·m.
    pub peak_probe: [f64; N],
    /// Joints it could not measure within [`MAX_BLOCKS`] (taken from the last bound).
    pub unmeasured: u32,
}

/// The most regressors of a joint's fit: a constant, a ramp, one probe per joint, and the
/// joint's own velocity and its sign.
const COLS: usize = protocol::MAX_JOINTS + 4;

/// Sums over the samples since the last amplitude change, for the least squares of each joint
/// j, a_j(k) = c_j + r_j·k + Σ_i y_ji d_i(k) + b_j v̄_j(k) + f_j sign v̄_j(k) + noise: a
/// constant and a ramp (the arm's own drift over a block: gravity pulling it faster), every
/// joint's probe (the coupling carries the others' probes into a_j; fitted, the residual is the
/// noise, not the coupling), and the joint's own viscous and dry friction at its mean velocity
/// v̄ over the period. Dry friction matters most: where a probe reverses a joint at rest, the
/// friction flips with the probe's sign and, unfitted, reads as a heavier joint (a 0.1 kg·m²
/// wrist with 1 N·m of friction was found at 0.35).
#[derive(Debug, Clone, Copy)]
struct Sums<const N: usize> {
    n: usize,
    /// Joint j's XᵀX over its design's columns, in the top-left (N+4)².
    xx: [[[f64; COLS]; COLS]; N],
    /// Xᵀa_j and a_jᵀa_j per joint.
    xa: [[f64; COLS]; N],
    aa: [f64; N],
}

impl<const N: usize> Default for Sums<N> {
    fn default() -> Self {
        Self {
            n: 0,
            xx: [[[0.0; COLS]; COLS]; N],
            xa: [[0.0; COLS]; N],
            aa: [0.0; N],
        }
    }
}

/// A sign with 0 at 0, as friction has it.
fn sign0(v: f64) -> f64 {
    if v > 0.0 {
        1.0
    } else if v < 0.0 {
        -1.0
    } else {
        0.0
    }
}

impl<const N: usize> Sums<N> {
    /// One period: its accelerations, the probes applied over it and the mean velocities.
    fn add(&mut self, a: &[f64; N], d: &[f64; N], v: &[f64; N]) {
        let p = N + 4;
        for j in 0..N {
            let mut x = [0.0; COLS];
            x[0] = 1.0;
            x[1] = self.n as f64;
            x[2..2 + N].copy_from_slice(d);
            x[2 + N] = v[j];
            x[3 + N] = sign0(v[j]);
            let xx = &mut self.xx[j];
            for r in 0..p {
                for c in 0..p {
                    xx[r][c] += x[r] * x[c];
                }
            }
            for c in 0..p {
                self.xa[j][c] += x[c] * a[j];
            }
            self.aa[j] += a[j] * a[j];
        }
        self.n += 1;
    }

    /// Per joint j: (y_ji, the standard error of each) for every probe i (`amp` the amplitudes
    /// the probes were divided by), once the samples leave
    /// two degrees of freedom; None for a design that is singular (a probe that was zero).
    #[allow(clippy::type_complexity)]
    fn fit(&self, amp: &[f64; N]) -> [Option<([f64; N], [f64; N])>; N] {
        let p = N + 4;
        if self.n < p + 2 {
            return [None; N];
        }
        let dof = (self.n - p) as f64;
        std::array::from_fn(|j| {
            let m = &self.xx[j];
            if (0..N).any(|i| m[2 + i][2 + i] <= 0.0) {
                return None;
            }
            // Unused rows and columns as identity, so the fixed-size factorization is the p × p
            // one. The friction columns get a small ridge: a joint that never reverses has a
            // constant sign column, the constant's twin, which the ridge leaves to the constant.
            let xx = nalgebra::SMatrix::<f64, COLS, COLS>::from_fn(|r, c| {
                if r < p && c < p {
                    let ridge = if r == c && r >= 2 + N {
                        RIDGE * m[r][r] + 1e-300
                    } else {
                        0.0
                    };
                    m[r][c] + ridge
                } else if r == c {
                    1.0
                } else {
                    0.0
                }
            });
            let inv = xx.cholesky()?.inverse();
            let xa =
                nalgebra::SVector::<f64, COLS>::from_fn(
                    |c, _| {
                        if c < p {
                            self.xa[j][c]
                        } else {
                            0.0
                        }
                    },
                );
            let beta = inv * xa;
            let rss = (self.aa[j] - beta.dot(&xa)).max(0.0);
            // per N·m: the probes were fitted per unit of their amplitude
            let y: [f64; N] = std::array::from_fn(|i| beta[2 + i] / amp[i]);
            let se: [f64; N] =
                std::array::from_fn(|i| (rss / dof * inv[(2 + i, 2 + i)]).max(0.0).sqrt() / amp[i]);
            let ok = y.iter().chain(se.iter()).all(|v| v.is_finite());
            ok.then_some((y, se))
        })
    }
}

/// The scale finder's state for N joints.
#[derive(Debug, Clone, Copy)]
pub struct ScaleFinder<const N: usize> {
    ts: f64,
    /// Block length (a power of two above N).
    l: usize,
    /// The first cycle it commanded, and the block the last command was in.
    start_k: Option<u64>,
    block: u64,
    cycles: u32,
    blocks: u32,
    amp: [f64; N],
    /// The largest amplitude allowed per joint (half the effort rating; [`MAX_PROBE_NM`]
    /// without one).
    cap: [f64; N],
    base: [f64; N],
    sums: Sums<N>,
    /// The block's mean acceleration per joint (for the gravity hold).
    block_a: [f64; N],
    block_n: f64,
    /// The last whole block's mean acceleration (the probes are zero-mean over it).
    mean_a: [f64; N],
    /// The base torque held over that block.
    mean_base: [f64; N],
    /// The base of the last command.
    sent_base: [f64; N],
    /// The last fit's response of joint j to joint i's probe, (M⁻¹)_ji, and its standard error.
    resp: [[f64; N]; N],
    resp_se: [[f64; N]; N],
    y: [Option<f64>; N],
    done: [bool; N],
    peak: [f64; N],
    /// The last sample (k, velocity) and the probe commanded at the last command.
    /// The last sample taken: its k, its velocity, the torque applied over the period before
    /// it, and whether the velocity was a difference of positions.
    last: Option<(u64, [f64; N], [f64; N], bool)>,
    last_probe: [f64; N],
    finished: Option<Found<N>>,
}

/// Entry (k, j) of the L×L Sylvester–Hadamard matrix: (−1)^popcount(k & j).
fn hadamard(k: usize, j: usize) -> f64 {
    if (k & j).count_ones().is_multiple_of(2) {
        1.0
    } else {
        -1.0
    }
}

impl<const N: usize> ScaleFinder<N> {
    /// A finder for a period `ts`; `effort` the description's ratings (∞ where it has none).
    pub fn new(ts: f64, effort: &[f64; N]) -> Self {
        // at least two degrees of freedom left over a joint's N + 4 regressors
        let l = (N + 6).next_power_of_two();
        let rated = |e: f64| e.is_finite() && e > 0.0;
        Self {
            ts,
            l,
            start_k: None,
            block: 0,
            cycles: 0,
            blocks: 0,
            amp: std::array::from_fn(|j| {
                if rated(effort[j]) {
                    START_OF_EFFORT * effort[j]
                } else {
                    START_NM
                }
            }),
            cap: std::array::from_fn(|j| {
                if rated(effort[j]) {
                    0.5 * effort[j]
                } else {
                    MAX_PROBE_NM
                }
            }),
            base: [0.0; N],
            sums: Sums::<N>::default(),
            block_a: [0.0; N],
            block_n: 0.0,
            mean_a: [0.0; N],
            mean_base: [0.0; N],
            sent_base: [0.0; N],
            resp: [[0.0; N]; N],
            resp_se: [[f64::INFINITY; N]; N],
            y: [None; N],
            done: [false; N],
            peak: [0.0; N],
            last: None,
            last_probe: [0.0; N],
            finished: None,
        }
    }

    /// The block length, cycles.
    pub fn block_len(&self) -> usize {
        self.l
    }

    /// What was found, once the finder is done.
    pub fn found(&self) -> Option<&Found<N>> {
        self.finished.as_ref()
    }

    /// The current candidate scale per joint (1/y where measured, else 0): what telemetry
    /// reports as M̄ while commissioning.
    pub fn candidate(&self) -> [f64; N] {
        std::array::from_fn(|j| match self.y[j] {
            Some(y) if y > 0.0 => 1.0 / y,
            _ => 0.0,
        })
    }

    /// The base torque (the finder's N̄ in telemetry).
    pub fn base(&self) -> [f64; N] {
        self.base
    }

    /// Takes sample k: its velocity and the torque applied over the period before it
    /// (`applied`: the command for k − 1, or what the plant measured where it says it applied
    /// something else). Every sample, answered or not: the accelerations are per period.
    pub fn observe(&mut self, k: u64, qd: &[f64; N], applied: &[f64; N]) {
        self.observe_velocity(k, qd, applied, false);
    }

    /// As [`ScaleFinder::observe`], with `v` the mean velocity over the period before sample k,
    /// (q_k − q_{k−1})/Ts: what a controller without a velocity sensor has (a filtered
    /// differentiator lags the probes, which are at hundreds of hertz: a 30 Hz one reads the
    /// paper's arm 80× heavier). The difference of two such velocities is the mean of the two
    /// periods' accelerations, so the probe it is fitted against is the mean of theirs too.
    pub fn observe_positions(&mut self, k: u64, v: &[f64; N], applied: &[f64; N]) {
        self.observe_velocity(k, v, applied, true);
    }

    fn observe_velocity(&mut self, k: u64, qd: &[f64; N], applied: &[f64; N], mean: bool) {
        if self.finished.is_some() {
            return;
        }
        let finite = qd.iter().chain(applied).all(|v| v.is_finite());
        if !finite {
            return;
        }
        if let Some((pk, prev, prev_applied, prev_mean)) = self.last {
            if k == pk + 1 && prev_mean == mean {
                // the probes applied (the plant may have clipped them) over the base, per unit
                // of their amplitude, so the design is the same numbers at every scale of the
                // arm. From positions, the torque over both periods, against the base now: a
                // base step between them (the gravity hold, between blocks) is then in the
                // probe's column, not half in the acceleration and in no column.
                let d: [f64; N] = std::array::from_fn(|i| {
                    if self.last_probe[i] == 0.0 {
                        0.0
                    } else if mean {
                        (0.5 * (applied[i] + prev_applied[i]) - self.sent_base[i]) / self.amp[i]
                    } else {
                        (applied[i] - self.sent_base[i]) / self.amp[i]
                    }
                });
                let a: [f64; N] = std::array::from_fn(|j| (qd[j] - prev[j]) / self.ts);
                let v: [f64; N] = std::array::from_fn(|j| 0.5 * (qd[j] + prev[j]));
                self.sums.add(&a, &d, &v);
                for j in 0..N {
                    self.block_a[j] += a[j];
                }
                self.block_n += 1.0;
            }
        }
        self.last = Some((k, *qd, *applied, mean));
    }

    /// The command for cycle k, with `demand` the acceleration the gravity hold steers toward
    /// (the controller asks for −λd q̇, to hold the arm where it is); None once done (the loop
    /// closes at this cycle: [`ScaleFinder::found`]). The probe's code row is k's place in its
    /// block, so a cycle the controller did not answer (a backlog) keeps the blocks in step
    /// with time.
    pub fn command(&mut self, k: u64, demand: &[f64; N]) -> Option<[f64; N]> {
        if self.finished.is_some() {
            return None;
        }
        let start = *self.start_k.get_or_insert(k);
        let since = k.saturating_sub(start);
        self.cycles = since.saturating_add(1).min(u32::MAX as u64) as u32;
        let block = since / self.l as u64;
        if block > self.block {
            self.block = block;
            self.end_block(demand);
            if self.done.iter().all(|d| *d) || self.blocks >= MAX_BLOCKS {
                self.finish();
                return None;
            }
        }
        let row = (since % self.l as u64) as usize;
        let mut tau = [0.0; N];
        self.sent_base = self.base;
        for j in 0..N {
            let p = self.amp[j] * hadamard(row, j + 1);
            self.last_probe[j] = p;
            self.peak[j] = self.peak[j].max(p.abs());
            tau[j] = self.base[j] + p;
        }
        Some(tau)
    }

    fn end_block(&mut self, demand: &[f64; N]) {
        self.blocks += 1;
        if self.block_n > 0.0 {
            self.mean_a = std::array::from_fn(|j| self.block_a[j] / self.block_n);
            self.mean_base = self.base;
        }
        let fits = self.sums.fit(&self.amp);
        for (j, f) in fits.iter().enumerate() {
            if let Some((y, se)) = f {
                self.resp[j] = *y;
                self.resp_se[j] = *se;
            }
        }
        // The gravity hold: time-delay estimation at the block rate with HOLD_FACTOR of the M
        // measured so far, on the block's mean acceleration (the probes are zero-mean over it).
        // With every joint measured, M is the inverse of the whole response matrix: a coupled
        // joint's own 1/(M⁻¹)_jj can be a quarter of M_jj (the UR10's shoulder lift), and a
        // hold on it alone corrects the sag that much more slowly.
        let whole = if self.y.iter().all(|y| y.is_some()) {
            self.inverse_response()
        } else {
            None
        };
        if let Some(m) = whole {
            let step = m * (SVector::from(*demand) - SVector::from(self.mean_a)) * HOLD_FACTOR;
            if step.iter().all(|v| v.is_finite()) {
                for j in 0..N {
                    self.base[j] += step[j];
                }
            }
        }
        let mut changed = false;
        for j in 0..N {
            let mean_a = self.mean_a[j];
            let fit = fits[j].map(|(y, se)| (y[j], se[j]));
            if let Some((y, se)) = fit {
                if y > 0.0 && y > Z * se {
                    self.y[j] = Some(y);
                }
            }
            // the gravity hold, joint by joint until every joint is measured (below)
            if let (Some(y), None) = (self.y[j], whole) {
                let step = HOLD_FACTOR / y * (demand[j] - mean_a);
                if step.is_finite() {
                    self.base[j] += step;
                }
            }
            if self.done[j] {
                continue;
            }
            let amp = self.amp[j];
            let next = match fit {
                Some((y, se)) if y > 0.0 && y > Z * se => {
                    let response = y * amp;
                    let precise = se / y < REL_ERROR;
                    let on_target =
                        response > 0.25 * TARGET_RAD_S2 && response < 4.0 * TARGET_RAD_S2;
                    let capped = amp >= self.cap[j];
                    if precise && (on_target || capped) {
                        self.done[j] = true;
                        amp
                    } else if on_target || capped {
                        // keep the amplitude and average more blocks
                        amp
                    } else if precise {
                        TARGET_RAD_S2 / y
                    } else {
                        // measured, not yet precisely: towards the target by at most ×100
                        (TARGET_RAD_S2 / y).clamp(amp / 100.0, amp * 100.0)
                    }
                }
                Some((y, se)) => {
                    // not measured yet: the response is at most |y| + Z·se per unit probe
                    let bound = (y.abs() + Z * se) * amp;
                    let room = if bound > 0.0 {
                        MAX_RESPONSE_RAD_S2 / bound
                    } else {
                        GROWTH
                    };
                    amp * room.clamp(1.0, GROWTH)
                }
                None => amp * GROWTH,
            };
            let next = next.min(self.cap[j]);
            changed |= next != amp;
            self.amp[j] = next;
        }
        if changed {
            self.sums = Sums::default();
        }
        self.block_a = [0.0; N];
        self.block_n = 0.0;
    }

    fn finish(&mut self) {
        let mut unmeasured = 0;
        let diag: [f64; N] = std::array::from_fn(|j| match self.y[j] {
            Some(y) if y > 0.0 && self.done[j] => 1.0 / y,
            Some(y) if y > 0.0 => {
                unmeasured += 1;
                1.0 / y
            }
            _ => {
                unmeasured += 1;
                // never measured: the probe moved it less than the target, so its inertia is
                // at least amp/target
                (self.amp[j] / TARGET_RAD_S2).max(f64::MIN_POSITIVE)
            }
        });
        let m = if unmeasured == 0 {
            self.inverse_response()
        } else {
            None
        }
        .unwrap_or_else(|| SMatrix::from_diagonal(&SVector::from(diag)));
        self.finished = Some(Found {
            m,
            scale: std::array::from_fn(|j| m[(j, j)]),
            cycles: self.cycles,
            blocks: self.blocks,
            peak_probe: self.peak,
            unmeasured,
        });
    }

    /// M from the measured M⁻¹: each off-diagonal pair (M⁻¹)_ji, (M⁻¹)_ij averaged by their
    /// precision (the heavier joint's probe moves the lighter one measurably, not the reverse),
    /// then inverted. None unless it is symmetric positive definite with a positive diagonal.
    fn inverse_response(&self) -> Option<SMatrix<f64, N, N>> {
        let y = SMatrix::<f64, N, N>::from_fn(|j, i| {
            if i == j {
                return self.resp[j][j];
            }
            let (a, b) = (self.resp[j][i], self.resp[i][j]);
            let (wa, wb) = (
                1.0 / self.resp_se[j][i].powi(2).max(1e-300),
                1.0 / self.resp_se[i][j].powi(2).max(1e-300),
            );
            (wa * a + wb * b) / (wa + wb)
        });
        let m = y.cholesky()?.inverse();
        let m = (m + m.transpose()) * 0.5;
        let ok = m.iter().all(|v| v.is_finite())
            && (0..N).all(|j| m[(j, j)] > 0.0)
            && m.cholesky().is_some();
        ok.then_some(m)
    }

    /// N̄ for the scheme that takes over: the last block's base torque less what the found M
    /// attributes to that block's mean acceleration (time-delay estimation of N at the
    /// handover, free of the probes, which are zero-mean over a block).
    pub fn handover_n(&self) -> SVector<f64, N> {
        let m = self.found().map_or(SMatrix::zeros(), |f| f.m);
        SVector::from(self.mean_base) - m * SVector::from(self.mean_a)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 2-joint coupled "arm" with constant M and a constant pull g: a = M⁻¹(τ − g).
    fn run<const N: usize>(m: nalgebra::SMatrix<f64, N, N>, g: [f64; N]) -> Found<N> {
        let mut f = ScaleFinder::<N>::new(1e-3, &[f64::INFINITY; N]);
        let minv = m.try_inverse().unwrap();
        let mut qd = [0.0; N];
        let mut applied = [0.0; N];
        for k in 0..2000 {
            f.observe(k, &qd, &applied);
            match f.command(k, &[0.0; N]) {
                Some(tau) => {
                    let a = minv * (SVector::from(tau) - SVector::from(g));
                    for j in 0..N {
                        qd[j] += a[j] * 1e-3;
                    }
                    applied = tau;
                }
                None => return *f.found().unwrap(),
            }
        }
        panic!("never done");
    }

    #[test]
    fn finds_the_inverse_diagonal_of_a_coupled_inertia_at_any_scale() {
        for s in [1e-4, 1.0, 300.0] {
            let m = nalgebra::Matrix2::new(4.0, 1.5, 1.5, 1.0) * s;
            // the whole M from the measured M⁻¹, at every scale
            let found = run(m, [9.81 * s, 2.0 * s]);
            assert!(((found.m - m).abs().max() / s) < 1e-6, "{s}: {found:?}");
            assert_eq!(found.scale, [found.m[(0, 0)], found.m[(1, 1)]]);
            assert_eq!(found.unmeasured, 0, "{s}: {found:?}");
            // noise-free: the jump block and one at the target amplitude, or a block or two more
            assert!(found.cycles <= 8 * 5 + 1, "{s}: {found:?}");
            // never a probe above 4× the target response: 1/(M⁻¹)_jj (det/M22 = 1.75 s,
            // det/M11 = 0.4375 s) × 40 rad/s²
            for (j, schur) in [1.75, 0.4375].into_iter().enumerate() {
                assert!(found.peak_probe[j] <= 4.0 * TARGET_RAD_S2 * schur * s * 1.01);
            }
        }
    }

    #[test]
    fn finds_the_same_inertia_from_positions_alone() {
        // no velocity sensor: the finder takes (q_k − q_{k−1})/Ts, q integrated exactly under
        // the held torque; fitted against the mean of two periods' probes it finds M as from
        // the velocity (against one period's probe alone it never measures joint 1 and ends
        // 100× off)
        for s in [1e-4, 1.0, 300.0] {
            let m = nalgebra::Matrix2::new(4.0, 1.5, 1.5, 1.0) * s;
            let g = [9.81 * s, 2.0 * s];
            let mut f = ScaleFinder::<2>::new(1e-3, &[f64::INFINITY; 2]);
            let minv = m.try_inverse().unwrap();
            let (mut q, mut qd, mut prev_q) = ([0.0; 2], [0.0; 2], [0.0; 2]);
            let mut applied = [0.0; 2];
            let mut found = None;
            for k in 0..2000u64 {
                if k > 0 {
                    let v: [f64; 2] = std::array::from_fn(|j| (q[j] - prev_q[j]) / 1e-3);
                    f.observe_positions(k, &v, &applied);
                }
                let Some(tau) = f.command(k, &[0.0; 2]) else {
                    found = f.found().copied();
                    break;
                };
                let a = minv * (SVector::from(tau) - SVector::from(g));
                prev_q = q;
                for j in 0..2 {
                    q[j] += qd[j] * 1e-3 + 0.5 * a[j] * 1e-6;
                    qd[j] += a[j] * 1e-3;
                }
                applied = tau;
            }
            let found = found.expect("done within 2000 cycles");
            assert!(((found.m - m).abs().max() / s) < 1e-6, "{s}: {found:?}");
            assert_eq!(found.unmeasured, 0, "{s}: {found:?}");
            assert!(found.cycles <= 8 * 5 + 1, "{s}: {found:?}");
        }
    }

    #[test]
    fn a_joint_that_does_not_move_is_bounded_by_its_rating() {
        let mut f = ScaleFinder::<1>::new(1e-3, &[10.0]);
        let mut out = None;
        for k in 0..10_000 {
            f.observe(k, &[0.0], &[0.0]);
            if f.command(k, &[0.0]).is_none() {
                out = f.found().copied();
                break;
            }
        }
        let found = out.expect("stops after MAX_BLOCKS");
        assert_eq!(found.blocks, MAX_BLOCKS);
        assert_eq!(found.unmeasured, 1);
        // the amplitude grew to the cap (half the rating) and no further
        assert!(found.peak_probe[0] <= 5.0 + 1e-12, "{found:?}");
    }

    #[test]
    fn non_finite_samples_are_skipped() {
        let mut f = ScaleFinder::<2>::new(1e-3, &[f64::INFINITY; 2]);
        for k in 0..100 {
            f.observe(k, &[f64::NAN, 0.0], &[0.0, f64::INFINITY]);
            if let Some(t) = f.command(k, &[0.0; 2]) {
                assert!(t.iter().all(|v| v.is_finite()));
            }
        }
    }
}
