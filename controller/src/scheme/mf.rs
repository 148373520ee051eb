//! The paper's scheme: M̄, N̄0, N̄1 of τ = M̄ q̈ + N̄0 + N̄1 t re-estimated every cycle over a
//! sliding window with modulating functions (eq. (9), [`crate::estimator`]); the law uses M̄ and
//! N̄ = N̄0 + N̄1·T at the newest sample. N̄ may instead come from time-delay estimation or an
//! extended state observer with the estimated M̄ (`n_source`).

use super::shared::{d_eig_floor, d_max_cond, estimator, seed};
use super::{bad, Context, Observed, Part, SchemeError, Step, Terms};
use super::shared::{Prefilter, StepBound};
use crate::observation::Observation;
use crate::estimator::{Estimator, Regressor};
use crate::mf::{default_bank, BankEntry};
use serde::{Deserialize, Serialize};

/// `scheme = "mf"`.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct MfSettings {
    /// T, s: the window has T/Ts intervals.
    #[serde(default = "d_window")]
    pub window_s: f64,
    /// The modulating functions.
    #[serde(default = "default_bank")]
    pub bank: Vec<BankEntry>,
    /// Largest change of each estimate per cycle.
    #[serde(default)]
    pub step_bound: StepBound,
    /// Smallest eigenvalue of M̄ relative to diag(scale), the scale `initial_m` or what
    /// commissioning measured (0.25: a quarter of each joint's inertia).
    #[serde(default = "d_eig_floor")]
    pub eig_floor: f64,
    /// Above this condition number the window's M̄ is not used.
    #[serde(default = "d_max_cond")]
    pub max_cond: f64,
    /// M̄ is drawn toward the estimate in force in the directions the window determines poorly:
    /// a direction whose singular value is below `m_reg` × the window's largest keeps the
    /// previous M̄ ([`crate::estimator::solve_toward`]); 0: the plain least squares.
    #[serde(default = "d_m_reg")]
    pub m_reg: f64,
    /// Low-pass q and τ before the window; absent: the paper's unfiltered window.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub prefilter: Option<Prefilter>,
    /// `velocity` (−∫g′q̇ from the law's velocity, the default) or `position` (the paper's
    /// ∫g″q). The same integral (by parts); see [`d_regressor`] for why the default differs
    /// from the paper.
    #[serde(default = "d_regressor")]
    pub regressor: Regressor,
    /// Where N̄ comes from (the estimated M̄ is used in every case).
    #[serde(default)]
    pub n_source: NSource,
}

impl Default for MfSettings {
    fn default() -> Self {
        toml::from_str("").expect("defaults parse")
    }
}

/// Where the mf scheme's N̄ comes from: `n_source = { source = "window" }` (the paper: N̄0 +
/// N̄1·T of the window fit), `{ source = "tdc", filter_hz = 30 }` (time-delay estimation with the
/// estimated M̄, see [`super::shared::Tde`]) or `{ source = "eso", bandwidth = 200 }` (an extended
/// state observer with the estimated M̄, see [`super::shared::Observer`]). The default is
/// [`NSource::DEFAULT`], a TDE N̄ that takes over after one second.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, tag = "source", rename_all = "lowercase")]
pub enum NSource {
    /// (A struct variant, so that a setting of another source is refused here too.)
    Window {},
    Tdc {
        /// The low-pass on the TDE's N̄, Hz. Absent here and below: no filter, after_s 0,
        /// m_factor 1 (plain time-delay estimation), not [`NSource::DEFAULT`]'s values.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        filter_hz: Option<f64>,
        /// The window's N̄ until this long after the start (or a switch to mf), then the
        /// TDE's (default 0: from the start). Time-delay estimation is stable only while M̄
        /// stays below about 2 M, which M̄ = initial_m before the first estimates need not be.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        after_s: Option<f64>,
        /// While the TDE's N̄ is in force, the law and the TDE use this times the estimated M̄:
        /// a number in (0, 1] (default 1), or `"auto"`, chosen from the joint scale the
        /// estimator found when the TDE takes over ([`auto_m_factor`]). Below 1 it widens
        /// TDE's stability margin (0.5: M̄ up to 4 M), the classic choice of an inertia below
        /// the arm's for time-delay control, and softens the loop by as much. The telemetry's
        /// M̄ stays the estimate ([`super::Observed::m_estimate`]), not the law's.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        m_factor: Option<MFactor>,
    },
    Eso {
        #[serde(default = "super::shared::d_bandwidth")]
        bandwidth: f64,
    },
}

impl NSource {
    /// The default: `{ source = "tdc", filter_hz = 40, after_s = 1, m_factor = "auto" }`, the
    /// window's N̄ for the first second, then time-delay estimation with the estimated M̄ times
    /// a factor between 0.5 and 1 chosen from the joint scale found in that second
    /// ([`auto_m_factor`]).
    ///
    /// Measured over 48 cases, lockstep, seed 1: the six published arms of `models/published/`
    /// with their generated scenarios at armature 0.02, 0.1, 0.3 and 1 kg·m², noise-free and
    /// with 1 mrad of white noise on q. The default tracks 44 of them within 0.005 rad max |e|
    /// (worst 0.010 rad); the four others are the Z1 and the xArm7 at armature 0.02, where
    /// computed torque with the true model reaches 0.020 and 0.018 rad too (RESULTS.md's
    /// armature sweep).
    ///
    /// - Why the TDE: on an arm nobody tuned anything for, the window's N̄ (the paper's) lags
    ///   where every joint turns at once: 40 of the 48 cases (worst 0.029 rad, the Z1 at 0.02),
    ///   RMS e 2.7 × the default's (geometric mean over the cases).
    /// - Why 40 Hz: 60 Hz reaches 0.015–0.016 rad on the Panda at armature 0.02; 50 Hz tracks
    ///   as well as 40 (45 of 48, RMS e 0.92 ×) with less margin to that; 30 Hz is slower
    ///   (44 of 48, RMS e 1.15 ×, the Z1 at 0.02 0.019 rad).
    /// - Why the factor is chosen: with the joint scale commissioning measures, the floor sits
    ///   at a quarter of each joint's inertia, and `"auto"` comes out 1 in 44 of the 48 cases.
    ///   A fixed 1 does as well on them (46 of 48, worst 0.0099 rad); a fixed 0.5, which
    ///   halves the loop's stiffness, does worse (41 of 48, worst 0.020). What `"auto"` adds
    ///   is the case of a scale given too large: with `initial_m = 20` on every joint the floor lies
    ///   past every joint's inertia, `"auto"` takes 0.5, and the Panda and the xArm7 reach
    ///   0.011 and 0.0033 rad against 0.013 and 0.0044 with a fixed 1 (the UR5 0.0089 either
    ///   way).
    /// - These figures move with small changes: the bare Kinova's 0.0052 rad (docs/arms.md)
    ///   lies between 0.0037 and 0.0064 at filter_hz 36, 40, 44 × after_s 0.9, 1, 1.1.
    ///
    /// It costs the paper's 2-joint arm under its 30 dB noise, where the window's N̄ averages
    /// the noise better (RESULTS.md's `mf-v-tde` variant), so the paper's scenarios name
    /// `{ source = "window" }`, the paper's own estimator.
    pub const DEFAULT: NSource = NSource::Tdc {
        filter_hz: Some(40.0),
        after_s: Some(1.0),
        m_factor: Some(MFactor::Auto),
    };
}

/// `n_source.m_factor`: a fixed factor in (0, 1] or `"auto"` ([`auto_m_factor`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MFactor {
    Fixed(f64),
    Auto,
}

impl Serialize for MFactor {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            MFactor::Fixed(v) => s.serialize_f64(*v),
            MFactor::Auto => s.serialize_str("auto"),
        }
    }
}

impl<'de> Deserialize<'de> for MFactor {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl serde::de::Visitor<'_> for V {
            type Value = MFactor;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a number in (0, 1] or \"auto\"")
            }
            fn visit_f64<E: serde::de::Error>(self, v: f64) -> Result<MFactor, E> {
                Ok(MFactor::Fixed(v))
            }
            fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<MFactor, E> {
                Ok(MFactor::Fixed(v as f64))
            }
            fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<MFactor, E> {
                Ok(MFactor::Fixed(v as f64))
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<MFactor, E> {
                match v {
                    "auto" => Ok(MFactor::Auto),
                    _ => Err(E::invalid_value(serde::de::Unexpected::Str(v), &self)),
                }
            }
        }
        d.deserialize_any(V)
    }
}

/// The factor of `m_factor = "auto"`, from the estimator's [`Estimator::floor_margin`] r (the
/// smallest joint's found inertia over the eigenvalue floor's bound on it, min_j F_j /
/// (eig_floor·s_j)) when the TDE takes over: r/2, kept in [0.5, 1].
///
/// Why: the floor holds M̄ ⪰ eig_floor·diag(s) whatever the window says (s = `initial_m`, 1 by
/// default), and TDE is stable only while the law's M̄ stays below 2 M. On a light joint (a
/// wrist at low armature) the floor itself can bring the estimate near the joint's inertia,
/// and a factor f keeps f·eig_floor·s_j at half of F_j or less when f ≤ r/2: the margin of 4
/// that the fixed 0.5 gives M̄ = M. Where every joint is well above the floor (r ≥ 2) the law
/// uses the estimate itself, the loop as stiff as its gains say. Never below 0.5, the fixed
/// factor measured robust at armature 0.02 to 1; without a found scale (fewer than
/// [`crate::estimator::FIND_MIN_WINDOWS`] full-rank windows by then, as with `after_s = 0`)
/// 0.5. With `after_s` under a second the scale is that of the windows seen so far.
pub fn auto_m_factor(floor_margin: Option<f64>) -> f64 {
    match floor_margin {
        Some(r) if r.is_finite() && r > 0.0 => (0.5 * r).clamp(0.5, 1.0),
        _ => 0.5,
    }
}

impl Default for NSource {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// T = 0.05 s, half the paper's 0.1 s: over a shorter window the simplified model (constant
/// M̄, affine N̄) is closer to the arm's, and the velocity regressor keeps a short window usable
/// under noise. Lockstep, seed 1, the published arms of `models/published/` with their
/// generated scenarios (armature 0.1), noise-free, position form: max |e| on the Panda, Z1 and
/// xArm7 0.00046 / 0.0054 / 0.0034 rad at 0.05 s against 0.0011 / 0.011 / 0.0073 at 0.1 s; the
/// velocity form at 0.05 s with the window's N̄ 0.00026–0.0095 on all six, with the defaults'
/// time-delay N̄ 0.00008–0.0021 (RESULTS.md, "Other arms").
fn d_window() -> f64 {
    0.05
}

/// The velocity regressor by default: the paper's position form passes q's noise through g″, and
/// with 1 mrad of white noise on q the position form drives four of the six published arms
/// (Panda, UR5, UR10, Kinova) to 0.2–0.4 rad against their actuator limits (it diverged, to
/// 5–11 rad, before the law held its integral under saturation) where the velocity form tracks
/// those four within 0.001 rad (RESULTS.md, "Other arms"). Every arm this stack drives reports q̇ (`velocity = { source = "measured" }`,
/// the law's default); without a velocity sensor the law's differentiated q̇ is used, and the
/// velocity form is then a different filter of the same q. `regressor = "position"` is the
/// paper's scheme exactly, and what the paper's scenarios set.
fn d_regressor() -> Regressor {
    Regressor::Velocity
}
/// 0 (the plain least squares) by default. Lockstep, seed 1, with the window's N̄, `m_reg = 0.01`
/// lowered RMS e on most published arms (the UR5 4×, the Z1's max |e| 0.0095 → 0.0025 rad; with
/// the default time-delay N̄ it lowers the xArm7's and raises the Z1's, 0.00097 → 0.0016 rad,
/// and it reaches 0.38 rad at armature 0.02, RESULTS.md's sweep) but not on all, and
/// not monotonically (the UR10: 0.0003 rad at 0, 0.0006 at 0.01, 0.008 at 0.005, 0.04 at 0.1),
/// and over 10 seeds it raised the paper's payload scenario under hp30 from 0.0038 to 0.0042 rad
/// mean max |e| (a payload step is learned more slowly where the window sees it poorly).
/// RESULTS.md has it as the `mf-v-reg` variant and as a row per published arm.
fn d_m_reg() -> f64 {
    0.0
}

/// The other N̄ sources of mf.
#[derive(Debug, Clone)]
enum Direct<const N: usize> {
    Window,
    Tdc {
        tde: super::shared::Tde<N>,
        /// The cycle after which its N̄ is used.
        from: u64,
        /// M̄'s factor from then on.
        m_factor: f64,
        /// `m_factor = "auto"` not yet decided: [`auto_m_factor`] when the TDE takes over.
        auto: bool,
    },
    Eso(super::shared::Observer<N>),
}

/// The mf part.
#[derive(Debug, Clone)]
pub struct ModulatingFunctions<const N: usize> {
    est: Estimator<N>,
    direct: Direct<N>,
    n_direct: Option<nalgebra::SVector<f64, N>>,
    /// Cycles observed since the start (or the switch to this part).
    cycles: u64,
}

impl<const N: usize> ModulatingFunctions<N> {
    pub fn new(s: &MfSettings, cx: &Context<N>) -> Result<Self, SchemeError> {
        let est = estimator(
            cx,
            s.window_s,
            &s.bank,
            &s.step_bound,
            s.eig_floor,
            s.max_cond,
            s.m_reg,
            s.prefilter,
            s.regressor,
        )?;
        let direct = match s.n_source {
            NSource::Window {} => Direct::Window,
            NSource::Tdc {
                filter_hz,
                after_s,
                m_factor,
            } => {
                let after = after_s.unwrap_or(0.0);
                if !(after.is_finite() && (0.0..=3600.0).contains(&after)) {
                    return Err(bad("n_source.after_s", "must be 0..=3600 s"));
                }
                let (factor, auto) = match m_factor.unwrap_or(MFactor::Fixed(1.0)) {
                    MFactor::Fixed(f) => (f, false),
                    // until it is decided, the TDE runs (to settle its filter) with the rule's
                    // lowest factor, 0.5
                    MFactor::Auto => (auto_m_factor(None), true),
                };
                if !(factor > 0.0 && factor <= 1.0) {
                    return Err(bad("n_source.m_factor", "must be in (0, 1] or \"auto\""));
                }
                Direct::Tdc {
                    tde: super::shared::Tde::new(filter_hz, cx.ts)
                        .map_err(|e| bad("n_source.filter_hz", e.to_string()))?,
                    from: (after / cx.ts).round() as u64,
                    m_factor: factor,
                    auto,
                }
            }
            NSource::Eso { bandwidth } => Direct::Eso(
                super::shared::Observer::new(bandwidth, cx.ts)
                    .map_err(|e| bad("n_source.bandwidth", e.to_string()))?,
            ),
        };
        Ok(Self {
            est,
            direct,
            n_direct: None,
            cycles: 0,
        })
    }
}

impl<const N: usize> Part<N> for ModulatingFunctions<N> {
    fn observe(&mut self, s: &Step<N>) -> Observed<N> {
        self.cycles = self.cycles.saturating_add(1);
        let o = s.obs;
        self.est.push_full(&o.q, &o.qd, &o.tau);
        let rep = self.est.update();
        let m = self.est.estimate().m;
        self.n_direct = match &mut self.direct {
            Direct::Window => None,
            Direct::Tdc {
                tde,
                from,
                m_factor,
                auto,
            } => {
                if *auto && self.cycles > *from {
                    *m_factor = auto_m_factor(self.est.floor_margin());
                    *auto = false;
                }
                // run from the start, so its filter is settled when it takes over
                let n = tde.n_bar(&(m * *m_factor), s);
                (self.cycles > *from).then_some(n)
            }
            Direct::Eso(e) => Some(e.n_bar(&m, s)),
        };
        let m_factor = match &self.direct {
            Direct::Tdc {
                m_factor,
                auto: false,
                ..
            } => Some(*m_factor),
            _ => None,
        };
        Observed {
            report: rep,
            // the estimate, which the law scales by m_factor while a time-delay N̄ is in force
            m_estimate: Some(m),
            found_scale: self.est.found_scale(),
            m_factor,
        }
    }

    fn hold(&mut self, last: &Observation<N>) {
        self.est.push_full(&last.q, &last.qd, &last.tau);
    }

    fn set_scale(&mut self, scale: &[f64; N]) {
        self.est.set_joint_scale(scale);
    }

    fn terms(&self) -> Terms<N> {
        let factor = match (&self.direct, self.n_direct) {
            (Direct::Tdc { m_factor, .. }, Some(_)) => *m_factor,
            _ => 1.0,
        };
        Terms {
            m_bar: self.est.estimate().m * factor,
            n_bar: self.n_direct.unwrap_or_else(|| self.est.n_now()),
        }
    }

    fn start_from(&mut self, t: &Terms<N>, last: Option<&Observation<N>>) {
        seed(&mut self.est, t);
        match &mut self.direct {
            Direct::Window => {}
            Direct::Tdc { tde, .. } => tde.start_from(t),
            Direct::Eso(e) => e.start_from(t, last),
        }
        self.cycles = 0;
        self.n_direct = match self.direct {
            Direct::Window | Direct::Tdc { from: 1.., .. } => None,
            _ => Some(t.n_bar),
        };
    }

    fn window_s(&self) -> Option<f64> {
        Some(self.est.window_s())
    }
}


impl super::Settings for MfSettings {
    fn build<const N: usize>(
        &self,
        cx: &super::Context<N>,
    ) -> Result<Box<dyn super::Part<N>>, super::SchemeError> {
        Ok(Box::new(ModulatingFunctions::new(self, cx)?))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn auto_m_factor_is_half_the_floor_margin_kept_in_half_to_one() {
        for (margin, want) in [
            (Some(10.0), 1.0),
            (Some(2.0), 1.0),
            (Some(1.6), 0.8),
            (Some(1.0), 0.5),
            (Some(0.3), 0.5),
            (None, 0.5),
            (Some(f64::NAN), 0.5),
            (Some(f64::INFINITY), 0.5),
            (Some(-1.0), 0.5),
            (Some(0.0), 0.5),
        ] {
            assert_eq!(auto_m_factor(margin), want, "{margin:?}");
        }
    }

    #[test]
    fn m_factor_is_a_number_or_auto_and_nothing_else() {
        let parse = |v: &str| {
            toml::from_str::<MfSettings>(&format!(
                "n_source = {{ source = \"tdc\", m_factor = {v} }}"
            ))
        };
        let factor = |v: &str| match parse(v).unwrap().n_source {
            NSource::Tdc { m_factor, .. } => m_factor,
            other => panic!("{other:?}"),
        };
        assert_eq!(factor("\"auto\""), Some(MFactor::Auto));
        assert_eq!(factor("0.5"), Some(MFactor::Fixed(0.5)));
        assert_eq!(factor("1"), Some(MFactor::Fixed(1.0)));
        for bad in ["\"Auto\"", "\"found\"", "true", "[0.5]"] {
            let e = parse(bad).unwrap_err().to_string();
            assert!(e.contains("a number in (0, 1] or \"auto\""), "{bad}: {e}");
        }
        // the default is auto, and it round-trips through its TOML form
        assert_eq!(MfSettings::default().n_source, NSource::DEFAULT);
        let text = toml::to_string(&MfSettings::default()).unwrap();
        assert!(text.contains("m_factor = \"auto\""), "{text}");
        assert_eq!(
            toml::from_str::<MfSettings>(&text).unwrap(),
            MfSettings::default()
        );
        let fixed = toml::to_string(&parse("0.25").unwrap()).unwrap();
        assert!(fixed.contains("m_factor = 0.25"), "{fixed}");
    }
}
