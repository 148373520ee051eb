//! One controller cycle: sample k in, command k out (docs/design.md §1, §3–4).
//!
//! [`Controller::observe`] takes sample k (sanitizes it, fills gaps, feeds the window and
//! re-estimates); [`Controller::control`] evaluates eq. (3) at t_k. They are two calls so the
//! process shell can time the estimate + QR solve apart from the whole cycle; neither reads a
//! clock, allocates, or can panic on any input.

use crate::adrc::Eso;
use crate::config::{ControllerConfig, NSource, Scheme, VelocityConfig};
use crate::estimator::{Estimate, EstimateReport, Estimator, EstimatorSettings};
use crate::filter::LowPass;
use crate::law::{AdaptivePid, Gains, LawInput};
use crate::mf::expand;
use crate::velocity::Differentiator;
use dynamics::{Arm, Manipulator, Vector};
use nalgebra::{SMatrix, SVector};
use protocol::flags;
use scenario::trajectory::Trajectory;

fn finite_or_zero<const N: usize>(v: SVector<f64, N>) -> SVector<f64, N> {
    if v.iter().all(|x| x.is_finite()) {
        v
    } else {
        SVector::zeros()
    }
}

/// One sample as the controller sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observation<const N: usize> {
    pub k: u64,
    pub q: [f64; N],
    pub qd: [f64; N],
    pub tau: [f64; N],
}

/// Command k and everything telemetry reports about it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Output<const N: usize> {
    pub k: u64,
    pub tau: [f64; N],
    pub flags: u32,
    pub lost: u32,
    /// Samples observed since the last gap, this one included.
    pub after_gap: u32,
    pub q_ref: [f64; N],
    pub qd_ref: [f64; N],
    pub qdd_ref: [f64; N],
    pub e: [f64; N],
    pub m_bar: SMatrix<f64, N, N>,
    pub n_bar: SVector<f64, N>,
    pub cond: f64,
    pub residual: f64,
}

/// Why a `[controller]` section cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ControllerError {
    #[error("controller.{key}: {why}")]
    Invalid { key: &'static str, why: String },
}

fn invalid(key: &'static str, why: impl Into<String>) -> ControllerError {
    ControllerError::Invalid {
        key,
        why: why.into(),
    }
}

/// The controller state machine for N joints (1 ≤ N ≤ [`protocol::MAX_JOINTS`]).
#[derive(Debug, Clone)]
pub struct Controller<const N: usize> {
    scheme: Scheme,
    ts: f64,
    traj: Trajectory,
    est: Estimator<N>,
    law: AdaptivePid<N>,
    diff: Option<Differentiator<N>>,
    /// The computed-torque baseline's model (None for every model-free scheme).
    nominal: Option<Arm<N>>,
    last: Option<Observation<N>>,
    /// M̄ before the first estimate, and pid's fixed M̄.
    m0: SMatrix<f64, N, N>,
    pending_flags: u32,
    pending_lost: u32,
    /// Samples observed since the last gap (reset by each command).
    after_gap: u32,
    report: EstimateReport,
    /// Time-delay control: its N̄ filter, and the last command (k, τ).
    tdc_lp: Option<LowPass<N>>,
    last_cmd: Option<(u64, [f64; N])>,
    /// The observer of adrc and of n_source = "eso".
    eso: Option<Eso<N>>,
    n_source: NSource,
    /// N̄ from time-delay estimation or the observer (mf with n_source ≠ window).
    n_direct: Option<SVector<f64, N>>,
}

impl<const N: usize> Controller<N> {
    /// Builds a controller. `nominal` is the model of the computed-torque baseline and is
    /// required by it alone; the model-free schemes ignore it.
    pub fn new(
        cfg: &ControllerConfig,
        traj: &Trajectory,
        ts: f64,
        nominal: Option<Arm<N>>,
    ) -> Result<Self, ControllerError> {
        if cfg.scheme == Scheme::ComputedTorque && nominal.is_none() {
            return Err(invalid(
                "scheme",
                "computed-torque needs a nominal model (the scenario's [plant] model)",
            ));
        }
        if traj.joints() != N {
            return Err(invalid(
                "trajectory",
                format!(
                    "this controller drives {N} joints, the trajectory has {}",
                    traj.joints()
                ),
            ));
        }
        if !(cfg.window_s.is_finite() && cfg.window_s > 0.0) {
            return Err(invalid("window_s", "must be finite and > 0"));
        }
        let window = (cfg.window_s / ts).round() as usize;
        if (window as f64 * ts - cfg.window_s).abs() > 1e-9 {
            return Err(invalid(
                "window_s",
                format!(
                    "{} s is not a whole number of {} ms periods",
                    cfg.window_s,
                    ts * 1e3
                ),
            ));
        }
        if window > 5000 {
            return Err(invalid("window_s", "at most 5 s"));
        }
        let mut m0 = SMatrix::<f64, N, N>::identity();
        if let Some(d) = &cfg.initial_m {
            if d.len() != N || !d.iter().all(|v| v.is_finite() && *v > 0.0) {
                return Err(invalid(
                    "initial_m",
                    format!("needs {N} finite values > 0 (one per joint), got {d:?}"),
                ));
            }
            for j in 0..N {
                m0[(j, j)] = d[j];
            }
        }
        let bank = expand(&cfg.bank).map_err(|e| invalid("bank", e.to_string()))?;
        let est = Estimator::<N>::new(EstimatorSettings {
            window,
            ts,
            bank,
            step_m: cfg.step_bound.m,
            step_n0: cfg.step_bound.n0,
            step_n1: cfg.step_bound.n1,
            eig_floor: cfg.eig_floor,
            max_cond: cfg.max_cond,
            joint_scale: cfg.initial_m.clone().unwrap_or_default(),
            prefilter: cfg.prefilter.map(|p| (p.cutoff_hz, p.order)),
            regressor: cfg.regressor,
        })
        .map_err(|e| invalid("estimator", e.to_string()))?;
        let g = &cfg.gains;
        let gains = match (g.pole, g.lambda_d, g.lambda_p, g.lambda_i) {
            (None, None, None, None) => Gains::triple_pole(20.0),
            (Some(p), None, None, None) => Gains::triple_pole(p),
            (None, Some(d), Some(p), Some(i)) => Gains::new(d, p, i),
            _ => {
                return Err(invalid(
                    "gains",
                    "give either pole, or all of lambda_d, lambda_p, lambda_i",
                ))
            }
        }
        .map_err(|e| invalid("gains", e.to_string()))?;
        if !(cfg.torque_limit_nm.is_finite() && cfg.torque_limit_nm > 0.0) {
            return Err(invalid("torque_limit_nm", "must be finite and > 0"));
        }
        if !(cfg.integral_limit.is_finite() && cfg.integral_limit >= 0.0) {
            return Err(invalid("integral_limit", "must be finite and >= 0"));
        }
        let diff = match cfg.velocity {
            VelocityConfig::Measured => None,
            VelocityConfig::Differentiator { cutoff_hz, zeta } => Some(
                Differentiator::new(cutoff_hz, zeta, ts)
                    .map_err(|e| invalid("velocity", e.to_string()))?,
            ),
        };
        let tdc_lp = match cfg.tdc_filter_hz {
            Some(hz) => {
                Some(LowPass::new(hz, 2, ts).map_err(|e| invalid("tdc_filter_hz", e.to_string()))?)
            }
            None => None,
        };
        let n_source = if cfg.scheme == Scheme::Mf {
            cfg.n_source
        } else {
            NSource::Window
        };
        let eso = if cfg.scheme == Scheme::Adrc || n_source == NSource::Eso {
            Some(
                Eso::new(cfg.adrc_bandwidth, ts)
                    .map_err(|e| invalid("adrc_bandwidth", e.to_string()))?,
            )
        } else {
            None
        };
        Ok(Self {
            n_source,
            n_direct: None,
            eso,
            tdc_lp,
            last_cmd: None,
            scheme: cfg.scheme,
            ts,
            traj: traj.clone(),
            est,
            law: AdaptivePid::new(gains, ts, cfg.torque_limit_nm, cfg.integral_limit),
            diff,
            nominal,
            last: None,
            m0,
            pending_flags: 0,
            pending_lost: 0,
            after_gap: 0,
            report: EstimateReport::default(),
        })
    }

    pub fn scheme(&self) -> Scheme {
        self.scheme
    }

    pub fn estimator(&self) -> &Estimator<N> {
        &self.est
    }

    /// The computed-torque baseline follows a parameter change (lockstep: the plant's new
    /// parameters; live: the scenario's timeline entry, at the k the plant flags the change).
    pub fn set_nominal_model(&mut self, m: Arm<N>) {
        if self.nominal.is_some() {
            self.nominal = Some(m);
        }
    }

    /// Takes sample k. A sample with k not after the last one is stale and ignored (returns
    /// false). Non-finite entries are replaced by the last good value; missing samples are
    /// filled by holding the last one, so the window stays evenly spaced in time.
    pub fn observe(&mut self, obs: &Observation<N>) -> bool {
        let mut o = *obs;
        let mut fl = 0;
        let mut lost = 0u32;
        if let Some(last) = self.last {
            if o.k <= last.k {
                return false;
            }
            let gap = o.k - last.k - 1;
            if gap > 0 {
                fl |= flags::SEQ_GAP;
                lost = gap.min(u32::MAX as u64) as u32;
                let fill = gap.min(self.est.settings().window as u64 + 1);
                for _ in 0..fill {
                    self.est.push_full(&last.q, &last.qd, &last.tau);
                    if let Some(d) = self.diff.as_mut() {
                        d.step(&last.q);
                    }
                }
            }
        }
        let fallback = self.last.unwrap_or(Observation {
            k: o.k,
            q: self.traj.eval::<N>(0.0).q,
            qd: [0.0; N],
            tau: [0.0; N],
        });
        for j in 0..N {
            for (v, fb) in [
                (&mut o.q[j], fallback.q[j]),
                (&mut o.qd[j], fallback.qd[j]),
                (&mut o.tau[j], fallback.tau[j]),
            ] {
                if !v.is_finite() {
                    *v = fb;
                    fl |= flags::NON_FINITE_SAMPLE;
                }
            }
        }
        if let Some(d) = self.diff.as_mut() {
            o.qd = d.step(&o.q);
        }
        let prev = self.last;
        self.last = Some(o);
        // Accumulated until the next command: a batch read after a stall reports every sample
        // lost before it and every fallback taken in it (`monitor replay` relies on the count).
        self.pending_flags |= fl;
        self.pending_lost = self.pending_lost.saturating_add(lost);
        self.after_gap = if lost > 0 {
            1
        } else {
            self.after_gap.saturating_add(1)
        };
        self.report = match self.scheme {
            Scheme::Mf => {
                self.est.push_full(&o.q, &o.qd, &o.tau);
                let rep = self.est.update();
                let m = self.est.estimate().m;
                self.n_direct = match self.n_source {
                    NSource::Window => None,
                    NSource::Tdc => Some(self.tdc_n(&m, &o, prev.as_ref())),
                    NSource::Eso => Some(self.eso_n(&m, &o)),
                };
                rep
            }
            Scheme::Fd => {
                self.est.push_full(&o.q, &o.qd, &o.tau);
                self.est.update_fd()
            }
            Scheme::Pid => EstimateReport::default(),
            Scheme::Tdc | Scheme::Adrc => {
                let m = self.m0;
                let n = if self.scheme == Scheme::Tdc {
                    self.tdc_n(&m, &o, prev.as_ref())
                } else {
                    self.eso_n(&m, &o)
                };
                self.est.set_estimate(Estimate {
                    m,
                    n0: n,
                    n1: SVector::zeros(),
                });
                EstimateReport::default()
            }
            Scheme::ComputedTorque => {
                let (q, qd) = (Vector::<N>::from(o.q), Vector::<N>::from(o.qd));
                // new() refuses computed-torque without a model: the identity is never used.
                let (m, n) = match &self.nominal {
                    Some(model) => (model.mass(&q), model.n_vec(&q, &qd)),
                    None => (SMatrix::identity(), SVector::zeros()),
                };
                // N̄0 = N, N̄1 = 0, so N̄ at the current sample is N.
                self.est.set_estimate(Estimate {
                    m,
                    n0: n,
                    n1: SVector::zeros(),
                });
                EstimateReport::default()
            }
        };
        true
    }

    /// The torque applied over [t_{k−1}, t_k): the command for sample k − 1 when there was
    /// one, else (after a gap, or before the first command) the measured τ of sample k.
    fn applied(&self, o: &Observation<N>) -> SVector<f64, N> {
        match self.last_cmd {
            Some((k, t)) if k + 1 == o.k => SVector::from(t),
            _ => SVector::from(o.tau),
        }
    }

    /// Time-delay estimation, N̄ = τ_{k−1} − M̄ q̈_{k−1} (see [`Scheme::Tdc`]): q̈ is the
    /// velocity difference over [t_{k−1}, t_k). Zero before the second sample or if not finite.
    fn tdc_n(
        &mut self,
        m: &SMatrix<f64, N, N>,
        o: &Observation<N>,
        prev: Option<&Observation<N>>,
    ) -> SVector<f64, N> {
        let Some(prev) = prev else {
            return SVector::zeros();
        };
        let dt = (o.k - prev.k) as f64 * self.ts;
        let qdd = SVector::<f64, N>::from_fn(|j, _| (o.qd[j] - prev.qd[j]) / dt);
        let mut h: [f64; N] = (self.applied(o) - m * qdd).into();
        if let Some(f) = self.tdc_lp.as_mut() {
            h = f.step(&h);
        }
        finite_or_zero(SVector::from(h))
    }

    /// The observer's N̄ = −M̄ f̂: advanced over [t_{k−1}, t_k) with q_k and the input
    /// acceleration M̄⁻¹τ_{k−1} (M̄ is positive definite: the estimator's floor, or initial_m).
    fn eso_n(&mut self, m: &SMatrix<f64, N, N>, o: &Observation<N>) -> SVector<f64, N> {
        let tau = self.applied(o);
        let u: [f64; N] = match m.cholesky() {
            Some(c) => c.solve(&tau).into(),
            None => [0.0; N],
        };
        let f = match self.eso.as_mut() {
            Some(eso) => {
                eso.step(&o.q, &u);
                eso.disturbance()
            }
            None => [0.0; N],
        };
        finite_or_zero(-(m * SVector::<f64, N>::from(f)))
    }

    /// Diagnostics (lockstep only, `monitor results`' error split): the law's next evaluation
    /// uses this q instead of the observed one, while the estimator keeps what it observed. A
    /// real-time process never calls it.
    pub fn set_law_q(&mut self, q: [f64; N]) {
        if let Some(last) = self.last.as_mut() {
            last.q = q;
        }
    }

    /// Command for the last observed sample.
    pub fn control(&mut self) -> Output<N> {
        let o = self.last.unwrap_or(Observation {
            k: 0,
            q: [0.0; N],
            qd: [0.0; N],
            tau: [0.0; N],
        });
        let t = o.k as f64 * self.ts;
        let r = self.traj.eval::<N>(t);
        let mut e = [0.0; N];
        let mut ed = [0.0; N];
        for j in 0..N {
            e[j] = o.q[j] - r.q[j];
            ed[j] = o.qd[j] - r.qd[j];
        }
        let (m_bar, n_bar) = match self.scheme {
            Scheme::Pid => (self.m0, SVector::zeros()),
            Scheme::Mf | Scheme::Fd => (
                self.est.estimate().m,
                self.n_direct.unwrap_or_else(|| self.est.n_now()),
            ),
            Scheme::ComputedTorque | Scheme::Tdc | Scheme::Adrc => {
                (self.est.estimate().m, self.est.estimate().n0)
            }
        };
        let (mut tau, sat) = self.law.torque(&LawInput {
            e,
            ed,
            qdd_ref: r.qdd,
            m_bar,
            n_bar,
        });
        let mut fl = self.pending_flags | self.report.flags;
        let lost = self.pending_lost;
        let after_gap = self.after_gap;
        (self.pending_flags, self.pending_lost, self.after_gap) = (0, 0, 0);
        if sat {
            fl |= flags::TORQUE_LIMIT;
        }
        if !tau.iter().all(|v| v.is_finite()) {
            tau = [0.0; N];
            fl |= flags::NON_FINITE_TORQUE;
        }
        self.last_cmd = Some((o.k, tau));
        Output {
            k: o.k,
            tau,
            flags: fl,
            lost,
            after_gap,
            q_ref: r.q,
            qd_ref: r.qd,
            qdd_ref: r.qdd,
            e,
            m_bar,
            n_bar,
            cond: self.report.cond,
            residual: self.report.residual,
        }
    }
}
