//! One controller cycle: sample k in, command k out (docs/design.md §1, §3–4).
//!
//! [`Controller::observe`] takes sample k (sanitizes it, fills gaps, hands it to the scheme's
//! part, which re-estimates); [`Controller::control`] evaluates eq. (3) at t_k with the part's
//! M̄ and N̄. They are two calls so the process shell can time the estimate + QR solve apart
//! from the whole cycle; neither reads a clock, allocates, or can panic on any input.
//! [`Controller::reconfigured`] builds the controller for new settings (it allocates: call it
//! outside the cycle) and [`Controller::take_over`] switches to it at a cycle boundary without
//! a kick.

use crate::commission::{Found, ScaleFinder, LIMIT_PER_SCALE};
use crate::config::{ControllerConfig, VelocityConfig};
use crate::law::{AdaptivePid, Gains, LawInput};
use crate::scheme::{Context, Observed, Part, Scheme, Step, Terms};
use crate::velocity::Differentiator;
use dynamics::Arm;
use nalgebra::{SMatrix, SVector};
use protocol::flags;
use scenario::trajectory::Trajectory;

pub use crate::observation::Observation;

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
    /// The scheme's M̄ estimate ([`crate::scheme::Observed::m_estimate`]); the law's own M̄ differs
    /// only under mf's TDE N̄ with `m_factor` < 1 (m_factor times this).
    pub m_bar: SMatrix<f64, N, N>,
    /// The N̄ the law used.
    pub n_bar: SVector<f64, N>,
    pub cond: f64,
    pub residual: f64,
    /// Directions of M̄ the window determined (the estimator's; 0 for schemes that estimate none).
    pub m_rank: u32,
}

/// Why a `[controller]` section cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ControllerError {
    #[error("controller.{key}: {why}")]
    Invalid { key: &'static str, why: String },
    #[error("controller: {why}")]
    Settings { why: String },
}

pub(crate) fn invalid(key: &'static str, why: impl Into<String>) -> ControllerError {
    if key.is_empty() {
        return ControllerError::Settings { why: why.into() };
    }
    ControllerError::Invalid {
        key,
        why: why.into(),
    }
}

/// The controller state machine for N joints (1 ≤ N ≤ [`protocol::MAX_JOINTS`]).
#[derive(Debug, Clone)]
pub struct Controller<const N: usize> {
    cfg: ControllerConfig,
    ts: f64,
    traj: Trajectory,
    part: Box<dyn Part<N>>,
    law: AdaptivePid<N>,
    diff: Option<Differentiator<N>>,
    /// The scenario's model (computed torque's input; kept so a switch to it can be made).
    nominal: Option<Arm<N>>,
    last: Option<Observation<N>>,
    pending_flags: u32,
    pending_lost: u32,
    /// Samples observed since the last gap (reset by each command).
    after_gap: u32,
    /// What the scheme's last observe returned (its estimate's report and diagnostics).
    seen: Observed<N>,
    /// The last command (k, τ) and the terms it used.
    last_cmd: Option<(u64, [f64; N])>,
    /// The last sample said the plant did not apply the last command as sent (it clipped it to
    /// its rating, held an older one or applied the safe torque): the law holds its integral.
    plant_overrode: bool,
    last_terms: Option<Terms<N>>,
    /// The law's e, ė and q̈_ref of the last command (for a bumpless switch).
    last_input: Option<([f64; N], [f64; N], [f64; N])>,
    /// Each joint's inertia scale: `initial_m` as given, or what commissioning found (None
    /// while it runs).
    scale: Option<[f64; N]>,
    /// Commissioning, while it runs ([`crate::commission`]).
    finder: Option<ScaleFinder<N>>,
    /// What commissioning found, once it has.
    commissioned: Option<Found<N>>,
    /// The description's effort ratings (∞ where it has none, or without a description).
    effort: [f64; N],
    /// The torque applied over the last period (commissioning's input).
    applied: [f64; N],
}

impl<const N: usize> Controller<N> {
    /// Builds a controller. `nominal` is the scenario's model: computed torque requires it,
    /// the model-free schemes never read it (it is kept for a switch to computed torque).
    pub fn new(
        cfg: &ControllerConfig,
        traj: &Trajectory,
        ts: f64,
        nominal: Option<Arm<N>>,
    ) -> Result<Self, ControllerError> {
        if traj.joints() != N {
            return Err(invalid(
                "trajectory",
                format!(
                    "this controller drives {N} joints, the trajectory has {}",
                    traj.joints()
                ),
            ));
        }
        let law_cfg = &cfg.law;
        let mut m0 = SMatrix::<f64, N, N>::identity();
        if let Some(d) = &law_cfg.initial_m {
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
        let effort: [f64; N] = match &nominal {
            Some(m) => {
                use dynamics::Manipulator;
                m.effort_limits().into()
            }
            None => [f64::INFINITY; N],
        };
        let scale: Option<[f64; N]> = law_cfg
            .initial_m
            .as_ref()
            .map(|d| std::array::from_fn(|j| d[j]));
        // computed torque has its model; every other scheme finds the scale it is not given
        let finder =
            (scale.is_none() && !cfg.kind().needs_model()).then(|| ScaleFinder::new(ts, &effort));
        let part = cfg
            .scheme
            .build::<N>(&Context {
                ts,
                m0: &m0,
                initial_m: law_cfg.initial_m.as_deref(),
                nominal: nominal.as_ref(),
            })
            .map_err(|e| invalid(e.key, e.why))?;
        let g = &law_cfg.gains;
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
        if let Some(l) = law_cfg.torque_limit_nm {
            if !(l.is_finite() && l > 0.0) {
                return Err(invalid("torque_limit_nm", "must be finite and > 0"));
            }
        }
        if !(law_cfg.integral_limit.is_finite() && law_cfg.integral_limit >= 0.0) {
            return Err(invalid("integral_limit", "must be finite and >= 0"));
        }
        let diff = match law_cfg.velocity {
            VelocityConfig::Measured => None,
            VelocityConfig::Differentiator { cutoff_hz, zeta } => Some(
                Differentiator::new(cutoff_hz, zeta, ts)
                    .map_err(|e| invalid("velocity", e.to_string()))?,
            ),
        };
        let mut law = AdaptivePid::new(gains, ts, f64::INFINITY, law_cfg.integral_limit);
        law.set_torque_limits(&torque_limits(
            law_cfg.torque_limit_nm,
            &effort,
            scale.as_ref(),
        ));
        Ok(Self {
            cfg: cfg.clone(),
            ts,
            traj: traj.clone(),
            part,
            law,
            diff,
            nominal,
            last: None,
            pending_flags: 0,
            pending_lost: 0,
            after_gap: 0,
            seen: Observed::default(),
            last_cmd: None,
            plant_overrode: false,
            last_terms: None,
            last_input: None,
            scale,
            finder,
            commissioned: None,
            effort,
            applied: [0.0; N],
        })
    }

    /// The settings it runs.
    pub fn settings(&self) -> &ControllerConfig {
        &self.cfg
    }

    /// A controller for `cfg` with this one's trajectory, period and model, validated as a
    /// whole; switch to it with [`Controller::take_over`]. Allocates: not for the cycle.
    pub fn reconfigured(&self, cfg: &ControllerConfig) -> Result<Self, ControllerError> {
        Self::new(cfg, &self.traj, self.ts, self.nominal)
    }

    /// Switches to `next` (built by [`Controller::reconfigured`]) at this cycle boundary,
    /// bumplessly: it keeps the last sample, the last command and the sample bookkeeping, the
    /// inertia scale (found or given, unless the change names `initial_m`), and its part
    /// starts from the current inertia estimate and N̄ ([`Part::start_from`]). Then the
    /// integral:
    /// - a part whose law M̄ is the one in force (mf, fd, adrc): the integral term M̄·λi·∫e
    ///   carries over (scaled to the new λi), and any N̄ the part did not take moves into it;
    /// - a part whose law M̄ differs from the one in force (tdc's factor): ∫e carries over and
    ///   its N̄ starts at τ − M̄ (a − λi ∫e), so the last sample's command continues;
    /// - a part whose terms are fixed (pid, computed torque, [`Part::fixed_terms`]): ∫e is set
    ///   so that the last sample's command under the new settings is the command that was
    ///   sent (back-calculation), so nothing jumps.
    ///
    /// ∫e stays within ±integral_limit. The velocity differentiator carries over when the new
    /// settings use the same one. After the call `next` holds the replaced controller, to be
    /// dropped outside the cycle. Allocates nothing.
    pub fn take_over(&mut self, next: &mut Self) {
        next.last = self.last;
        next.last_cmd = self.last_cmd;
        next.plant_overrode = self.plant_overrode;
        next.last_input = self.last_input;
        next.pending_flags = self.pending_flags;
        next.pending_lost = self.pending_lost;
        next.after_gap = self.after_gap;
        next.seen.report = self.seen.report;
        next.pending_flags |= flags::SETTINGS_CHANGE;
        next.applied = self.applied;
        next.effort = self.effort;
        if next.cfg.law.velocity == self.cfg.law.velocity {
            next.diff = self.diff;
        }
        // The scale carries over (found or given) unless the change names initial_m itself;
        // commissioning still running goes on under the new settings.
        let named =
            next.cfg.law.initial_m.is_some() && next.cfg.law.initial_m != self.cfg.law.initial_m;
        if !named {
            next.finder = self.finder;
            next.commissioned = self.commissioned;
            next.scale = self.scale;
            if let Some(s) = self.scale {
                next.part.set_scale(&s);
            }
        }
        next.law.set_torque_limits(&next.limits());
        if next.finder.is_some() {
            next.last_terms = self.last_terms;
            std::mem::swap(self, next);
            return;
        }
        // the model as it is now (a parameter change since `next` was built)
        next.nominal = self.nominal;
        if let Some(m) = &self.nominal {
            next.part.set_model(m);
        }
        let Some(old) = self.last_terms else {
            std::mem::swap(self, next);
            return;
        };
        // A switch starts from the inertia estimate in force (the scheme's own, before any
        // factor it applies in its law: mf's m_factor, tdc's), unless the change names
        // initial_m; the new scheme applies its own factor to it.
        let handed = Terms {
            m_bar: match (named, next.scale) {
                (true, Some(s)) => SMatrix::from_diagonal(&SVector::from(s)),
                _ => self.m_estimate(),
            },
            n_bar: old.n_bar,
        };
        next.part.start_from(&handed, self.last.as_ref());
        next.started_from(&handed.m_bar);
        let mut new = next.part.terms();
        let g = next.law.gains();
        let mut i = self.law.integral();
        let li_old = self.law.gains().lambda_i;
        match (
            next.part.fixed_terms(),
            self.last_cmd,
            self.last_input,
            new.m_bar.cholesky(),
        ) {
            (true, Some((_, tau)), Some((e, ed, qdd)), Some(c)) if g.lambda_i > 0.0 => {
                // τ = M̄ (a − λi ∫e) + N̄ with a = q̈_ref − λd ė − λp e: solve for ∫e
                let w = c.solve(&(SVector::from(tau) - new.n_bar));
                for j in 0..N {
                    let a = qdd[j] - g.lambda_d * ed[j] - g.lambda_p * e[j];
                    i[j] = (a - w[j]) / g.lambda_i;
                }
            }
            (false, Some((_, tau)), Some((e, ed, qdd)), _)
                if new.m_bar != old.m_bar && g.lambda_i > 0.0 =>
            {
                // The law's M̄ changes (a scheme that applies its own factor to the handed
                // estimate): ∫e carries over, and N̄ starts where the last command continues,
                // N̄ = τ − M̄ (a − λi ∫e). A scheme whose N̄ follows the applied torque (tdc)
                // then continues from it; otherwise M̄'s change times the demanded
                // acceleration would kick the arm.
                for v in i.iter_mut() {
                    *v *= li_old / g.lambda_i;
                }
                let v = SVector::<f64, N>::from_fn(|j, _| {
                    qdd[j] - g.lambda_d * ed[j] - g.lambda_p * e[j] - g.lambda_i * i[j]
                });
                let n_bar = SVector::from(tau) - new.m_bar * v;
                if n_bar.iter().all(|x| x.is_finite()) {
                    next.part.start_from(
                        &Terms {
                            m_bar: handed.m_bar,
                            n_bar,
                        },
                        self.last.as_ref(),
                    );
                    new = next.part.terms();
                }
            }
            (_, _, _, c) if g.lambda_i > 0.0 => {
                for v in i.iter_mut() {
                    *v *= li_old / g.lambda_i;
                }
                // τ has −M̄ λi ∫e + N̄: N̄'s drop ΔN is matched by ∫e += M̄⁻¹ ΔN / λi.
                if let Some(c) = c {
                    let d = c.solve(&(old.n_bar - new.n_bar)) / g.lambda_i;
                    for j in 0..N {
                        i[j] += d[j];
                    }
                }
            }
            _ => {}
        }
        next.law.set_integral(&i);
        next.last_terms = Some(new);
        std::mem::swap(self, next);
    }

    /// What commissioning found (None while it runs, and when the scale was given).
    pub fn commissioned(&self) -> Option<&Found<N>> {
        self.commissioned.as_ref()
    }

    /// Whether commissioning is still running (the loop not closed yet).
    pub fn commissioning(&self) -> bool {
        self.finder.is_some()
    }

    /// Each joint's inertia scale in force: `initial_m`, or what commissioning found.
    pub fn scale(&self) -> Option<[f64; N]> {
        self.scale
    }

    /// The plant does not saturate at the description's ratings (`[plant] effort_limit =
    /// false`): neither does the default torque limit.
    pub fn ignore_effort_ratings(&mut self) {
        self.effort = [f64::INFINITY; N];
        self.law.set_torque_limits(&self.limits());
        if let Some(f) = self.finder.as_mut() {
            *f = ScaleFinder::new(self.ts, &self.effort);
        }
    }

    /// The torque limit in force per joint, N·m (∞: none).
    pub fn torque_limits(&self) -> [f64; N] {
        self.law.torque_limits()
    }

    fn limits(&self) -> [f64; N] {
        torque_limits(
            self.cfg.law.torque_limit_nm,
            &self.effort,
            self.scale.as_ref(),
        )
    }

    /// Samples were lost since the last command (the next command's telemetry reports them as
    /// `lost`).
    pub fn gap_pending(&self) -> bool {
        self.pending_lost > 0
    }

    /// Each joint's inertia order as the scheme's own first second of estimates finds it (mf
    /// only). It sets mf's `m_factor = "auto"` ([`Controller::m_factor`]); the gains, bounds
    /// and floor still follow `initial_m` (or 1).
    pub fn found_scale(&self) -> Option<[f64; N]> {
        self.seen.found_scale
    }

    /// The factor on the estimated M̄ under mf's time-delay N̄ (None for other schemes and
    /// sources, and before `m_factor = "auto"` is decided).
    pub fn m_factor(&self) -> Option<f64> {
        self.seen.m_factor
    }

    /// The scheme's inertia estimate in force: what its last observe reported
    /// ([`Observed::m_estimate`]), else the law's M̄.
    fn m_estimate(&self) -> SMatrix<f64, N, N> {
        self.seen
            .m_estimate
            .unwrap_or_else(|| self.part.terms().m_bar)
    }

    /// After the part was started from `m` (a switch, the end of commissioning) and until its
    /// next observe, its estimate is `m` ([`Part::start_from`]); a scheme with fixed terms
    /// keeps its own.
    fn started_from(&mut self, m: &SMatrix<f64, N, N>) {
        self.seen.m_estimate = (!self.part.fixed_terms()).then_some(*m);
    }

    pub fn scheme(&self) -> Scheme {
        self.cfg.kind()
    }

    /// The scheme's estimation window, s (None for schemes without one).
    pub fn window_s(&self) -> Option<f64> {
        self.part.window_s()
    }

    /// The model follows a parameter change (lockstep: the plant's new parameters; live: the
    /// scenario's timeline entry, at the k the plant flags the change). Only computed torque
    /// reads it.
    pub fn set_nominal_model(&mut self, m: Arm<N>) {
        if self.nominal.is_some() {
            self.nominal = Some(m);
            self.part.set_model(&m);
        }
    }

    /// Takes sample k. A sample with k not after the last one is stale and ignored (returns
    /// false). Non-finite entries are replaced by the last good value; missing samples are
    /// filled by holding the last one, so the window stays evenly spaced in time.
    pub fn observe(&mut self, obs: &Observation<N>) -> bool {
        self.observe_flagged(obs, 0)
    }

    /// [`Controller::observe`] of a sample that carries the plant's `flags` about the torque
    /// applied over the interval before it. Where the plant says it did not apply the last
    /// command as sent ([`flags::SATURATED`]: clipped to the actuator's rating; [`flags::MISSED`]:
    /// an older command held; [`flags::SAFE_TORQUE`]), the estimator is fed the torque the
    /// sample measured, not the one requested, and the law holds its integral for the next
    /// command (no wind-up against a limit the controller does not know).
    pub fn observe_flagged(&mut self, obs: &Observation<N>, plant_flags: u32) -> bool {
        let overrode = plant_flags & (flags::SATURATED | flags::MISSED | flags::SAFE_TORQUE) != 0;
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
                // More than the longest window (5 s) of held samples changes nothing more.
                let fill = gap.min(5001);
                for _ in 0..fill {
                    self.part.hold(&last);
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
        self.plant_overrode = overrode;
        let applied = match self.last_cmd {
            Some((k, t)) if k + 1 == o.k && !overrode => SVector::from(t),
            _ => SVector::from(o.tau),
        };
        self.applied = applied.into();
        if let Some(f) = self.finder.as_mut() {
            match (&self.diff, &prev) {
                // no velocity sensor: the finder takes the positions' own differences
                (Some(_), Some(p)) if p.k + 1 == o.k => {
                    let v: [f64; N] = std::array::from_fn(|j| (o.q[j] - p.q[j]) / self.ts);
                    f.observe_positions(o.k, &v, &self.applied);
                }
                (Some(_), _) => {}
                (None, _) => f.observe(o.k, &o.qd, &self.applied),
            }
        }
        self.seen = self.part.observe(&Step {
            obs: &o,
            prev: prev.as_ref(),
            applied,
            ts: self.ts,
        });
        true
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
        if let Some(out) = self.commission(&o, &r, &e, &ed) {
            return out;
        }
        let terms = self.part.terms();
        let (m_bar, n_bar) = (terms.m_bar, terms.n_bar);
        self.last_terms = Some(terms);
        self.last_input = Some((e, ed, r.qdd));
        let (mut tau, sat) = self.law.torque_holding(
            &LawInput {
                e,
                ed,
                qdd_ref: r.qdd,
                m_bar,
                n_bar,
            },
            self.plant_overrode,
        );
        let mut fl = self.pending_flags | self.seen.report.flags;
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
            m_bar: self.m_estimate(),
            n_bar,
            cond: self.seen.report.cond,
            residual: self.seen.report.residual,
            m_rank: self.seen.report.m_rank,
        }
    }
}

/// The law's torque limit per joint: `torque_limit_nm` where given; else the description's
/// effort rating; else [`LIMIT_PER_SCALE`] × the joint's scale; else none.
fn torque_limits<const N: usize>(
    given: Option<f64>,
    effort: &[f64; N],
    scale: Option<&[f64; N]>,
) -> [f64; N] {
    std::array::from_fn(|j| match (given, scale) {
        (Some(l), _) => l,
        _ if effort[j].is_finite() && effort[j] > 0.0 => effort[j],
        (None, Some(s)) => LIMIT_PER_SCALE * s[j],
        (None, None) => f64::INFINITY,
    })
}

impl<const N: usize> Controller<N> {
    /// While commissioning runs: its command for the last sample (flagged
    /// [`flags::COMMISSIONING`]). On the sample where it finishes, the part takes the found
    /// scale and starts from the finder's hold, and None is returned: the law commands it.
    fn commission(
        &mut self,
        o: &Observation<N>,
        r: &scenario::trajectory::Reference<N>,
        e: &[f64; N],
        ed: &[f64; N],
    ) -> Option<Output<N>> {
        let f = self.finder.as_mut()?;
        let g = self.law.gains();
        // commissioning holds the arm where it is (it brakes its velocity); the reference is
        // the law's to follow once the loop closes, from wherever the arm started
        let demand: [f64; N] = std::array::from_fn(|j| -g.lambda_d * o.qd[j]);
        match f.command(o.k, &demand) {
            Some(mut tau) => {
                let lim = self.law.torque_limits();
                let mut fl = self.pending_flags | flags::COMMISSIONING;
                for j in 0..N {
                    if !tau[j].is_finite() {
                        tau[j] = 0.0;
                        fl |= flags::NON_FINITE_TORQUE;
                    }
                    if tau[j].abs() > lim[j] {
                        fl |= flags::TORQUE_LIMIT;
                    }
                    tau[j] = tau[j].clamp(-lim[j], lim[j]);
                }
                let terms = Terms {
                    m_bar: SMatrix::from_diagonal(&SVector::from(f.candidate())),
                    n_bar: SVector::from(f.base()),
                };
                let (lost, after_gap) = (self.pending_lost, self.after_gap);
                (self.pending_flags, self.pending_lost, self.after_gap) = (0, 0, 0);
                self.last_terms = Some(terms);
                self.last_input = Some((*e, *ed, r.qdd));
                self.last_cmd = Some((o.k, tau));
                Some(Output {
                    k: o.k,
                    tau,
                    flags: fl,
                    lost,
                    after_gap,
                    q_ref: r.q,
                    qd_ref: r.qd,
                    qdd_ref: r.qdd,
                    e: *e,
                    m_bar: terms.m_bar,
                    n_bar: terms.n_bar,
                    cond: 0.0,
                    residual: 0.0,
                    m_rank: 0,
                })
            }
            None => {
                let found = *f.found()?;
                let n_bar = f.handover_n();
                self.finder = None;
                if found.unmeasured > 0 {
                    self.pending_flags |= flags::SCALE_UNMEASURED;
                }
                self.commissioned = Some(found);
                self.scale = Some(found.scale);
                self.part.set_scale(&found.scale);
                self.part.start_from(
                    &Terms {
                        m_bar: found.m,
                        n_bar,
                    },
                    Some(o),
                );
                self.started_from(&found.m);
                self.law.set_torque_limits(&self.limits());
                None
            }
        }
    }
}
