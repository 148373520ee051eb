//! What a plant is built from: the validated model, its parameters, the sensors' noise and the
//! safety settings of a scenario ([`PlantSetup`]), checked once before the first cycle so that
//! [`crate::PlantSim`] cannot fail on them.

use crate::config::{NoiseConfig, PlantConfig};
use crate::noise::{NoiseKind, NoiseSpec};
use crate::param_set::{ParamSet, SIGNALS};
use dynamics::{Arm, Engine, Manipulator, ParamError, Planar2, Vector};
use protocol::PERIOD_S as TS;
use scenario::trajectory::Trajectory;

/// The time constant of the default safe torque: D_j = M_jj(q0) / this, so a joint alone
/// comes to rest in about this time, whatever the arm's scale. 50 ms is a drive's dynamic
/// brake: it stops a joint within a few tenths of a second without chattering (D·Ts/M = 0.02,
/// far inside the discrete damper's stability bound of 1).
pub const SAFE_BRAKE_TIME_S: f64 = 0.05;

/// The default safe-torque damping of each joint: its own inertia at `q0` over
/// [`SAFE_BRAKE_TIME_S`].
pub fn safe_damping_of<M: Manipulator<N>, const N: usize>(model: &M, q0: &[f64; N]) -> [f64; N] {
    let m = model.mass(&Vector::<N>::from(*q0));
    std::array::from_fn(|j| m[(j, j)].max(0.0) / SAFE_BRAKE_TIME_S)
}

/// A validated plant, ready to run: what [`PlantSim::new`] takes.
#[derive(Debug, Clone)]
pub struct PlantSetup<M, const N: usize> {
    pub params: ParamSet<M, N>,
    /// |τ_j| is clipped to effort_j before it is applied (∞: no limit).
    pub effort: [f64; N],
    /// Each joint's position range, reported when left ([−∞, ∞]: none).
    pub range: [[f64; 2]; N],
    pub noise: [NoiseSpec; 3],
    pub q0: [f64; N],
    pub qd0: [f64; N],
    pub substeps: u32,
    /// What the plant should say at start-up about its setup (e.g. too few substeps).
    pub notes: Vec<String>,
    pub max_misses: u32,
    pub budget_ns: u64,
    pub seed: u64,
    /// What steps the arm ([`Self::on`]; default the built-in RK4).
    pub engine: Engine,
}

/// Why a `[plant]` section cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum SetupError {
    #[error("plant.params: {0}")]
    Param(#[from] ParamError),
    #[error("plant.{key}: {why}")]
    Invalid { key: String, why: String },
}

fn invalid(key: &str, why: impl Into<String>) -> SetupError {
    SetupError::Invalid {
        key: key.into(),
        why: why.into(),
    }
}

/// The `[plant]` limits a setup refuses: a negative or non-finite safe damping, no misses
/// before the safe torque, a budget outside 1 µs..0.1 s, substeps outside 1..=1000.
fn check_limits(cfg: &PlantConfig) -> Result<(), SetupError> {
    if let Some(d) = cfg.safety.safe_damping {
        if !(d.is_finite() && d >= 0.0) {
            return Err(invalid("safety.safe_damping", "must be finite and >= 0"));
        }
    }
    if cfg.safety.max_misses == 0 {
        return Err(invalid("safety.max_misses", "must be >= 1"));
    }
    if !(1..=100_000).contains(&cfg.safety.budget_us) {
        return Err(invalid("safety.budget_us", "must be 1..=100000 µs"));
    }
    if let Some(s) = cfg.substeps {
        if !(1..=1000).contains(&s) {
            return Err(invalid("substeps", "must be 1..=1000"));
        }
    }
    Ok(())
}

/// The RMS of the clean reference signals over `duration_s`, per signal (q, q̇, and the
/// inverse-dynamics torque along the reference) and joint: what a noise's SNR is taken against.
fn clean_rms<const N: usize>(model: &Arm<N>, traj: &Trajectory, duration_s: f64) -> [[f64; N]; 3] {
    let steps = (duration_s / TS).round().max(1.0) as usize;
    let mut acc = [[0.0f64; N]; 3];
    for i in 0..steps {
        let r = traj.eval::<N>(i as f64 * TS);
        let tau = model.inverse(
            &Vector::<N>::from(r.q),
            &Vector::<N>::from(r.qd),
            &Vector::<N>::from(r.qdd),
        );
        for j in 0..N {
            acc[0][j] += r.q[j] * r.q[j];
            acc[1][j] += r.qd[j] * r.qd[j];
            acc[2][j] += tau[j] * tau[j];
        }
    }
    acc.map(|a| a.map(|s| (s / steps as f64).sqrt()))
}

/// The RK4 substeps: the file's, else what the arm's stiffness needs at the start and at ten
/// points along the reference; a note where a given count is below that.
fn choose_substeps<const N: usize>(
    model: &Arm<N>,
    cfg: &PlantConfig,
    traj: &Trajectory,
    q0: &[f64; N],
    duration_s: f64,
) -> (u32, Vec<String>) {
    let postures: Vec<Vector<N>> = std::iter::once(Vector::<N>::from(*q0))
        .chain((0..10).map(|i| Vector::<N>::from(traj.eval::<N>(duration_s * i as f64 / 10.0).q)))
        .collect();
    let stable =
        crate::integrator::stable_substeps(model, &postures, TS, crate::config::DEFAULT_SUBSTEPS);
    let substeps = cfg.substeps.unwrap_or(stable);
    let mut notes = Vec::new();
    if substeps < stable {
        notes.push(format!(
            "substeps = {substeps} is below the {stable} this arm's damping over its inertia \
             needs for RK4 to stay stable; the simulation may blow up (and freeze)"
        ));
    }
    (substeps, notes)
}

impl<const N: usize> PlantSetup<Arm<N>, N> {
    /// Validates a `[plant]` section for `arm` (resolved from its `model`, see
    /// [`crate::config::PlantConfig::arm_spec`]). The SNR of noise is taken against the reference
    /// over `duration_s` (q_ref for positions and velocities, the inverse-dynamics torque along
    /// q_ref for torques).
    pub fn new(
        cfg: &PlantConfig,
        arm: Arm<N>,
        traj: &Trajectory,
        duration_s: f64,
        seed: u64,
    ) -> Result<Self, SetupError> {
        if traj.joints() != N {
            return Err(invalid(
                "model",
                format!("the model has {N} joints, the trajectory {}", traj.joints()),
            ));
        }
        let base = ParamSet {
            model: arm,
            noise_rms: [[0.0; N]; 3],
            noisy: [false; 3],
            safe_damping: [0.0; N],
        };
        check_limits(cfg)?;
        let pairs: Vec<(&str, f64)> = cfg.params.iter().map(|(k, v)| (k.as_str(), *v)).collect();
        let mut params = base.with(&pairs)?;

        let vecn =
            |key: &str, v: &Option<Vec<f64>>, dflt: [f64; N]| -> Result<[f64; N], SetupError> {
                match v {
                    None => Ok(dflt),
                    Some(v) if v.len() == N && v.iter().all(|x| x.is_finite()) => {
                        Ok(std::array::from_fn(|j| v[j]))
                    }
                    Some(v) => Err(invalid(key, format!("needs {N} finite values, got {v:?}"))),
                }
            };
        let r0 = traj.eval::<N>(0.0);
        let q0 = vecn("q0", &cfg.q0, r0.q)?;
        let qd0 = vecn("qd0", &cfg.qd0, r0.qd)?;
        params.safe_damping = match cfg.safety.safe_damping {
            Some(d) => [d; N],
            None => safe_damping_of(&params.model, &q0),
        };

        let clean_rms = clean_rms(&params.model, traj, duration_s);
        let sections = [&cfg.noise.q, &cfg.noise.qd, &cfg.noise.tau];
        let default_sin = [173.0, 173.0, 211.0];
        let mut noise = [NoiseSpec {
            kind: NoiseKind::None,
            sin_hz: 0.0,
            hp_hz: 150.0,
            quantum: 0.0,
        }; 3];
        for s in 0..3 {
            let key = format!("noise.{}", SIGNALS[s].to_lowercase());
            let (spec, rms) = noise_spec(&key, sections[s], clean_rms[s], default_sin[s])?;
            noise[s] = spec;
            params.noise_rms[s] = rms;
            params.noisy[s] = spec.kind != NoiseKind::None;
        }
        let (substeps, notes) = choose_substeps(&params.model, cfg, traj, &q0, duration_s);
        let (lo, hi) = params.model.position_range();
        let limits = params.model.effort_limits();
        Ok(Self {
            params,
            effort: std::array::from_fn(|j| {
                if cfg.effort_limit {
                    limits[j]
                } else {
                    f64::INFINITY
                }
            }),
            range: std::array::from_fn(|j| [lo[j], hi[j]]),
            noise,
            q0,
            qd0,
            substeps,
            notes,
            max_misses: cfg.safety.max_misses,
            budget_ns: cfg.safety.budget_us * 1000,
            seed,
            engine: Engine::BuiltIn,
        })
    }

    /// This setup stepped by `engine` (the arm's, [`dynamics::ArmSpec::engine`]). An MJCF file
    /// in MuJoCo steps at its own timestep split to divide 1 ms, unless `substeps` is given in
    /// `cfg`; a URDF in MuJoCo keeps the RK4 substeps found here.
    pub fn on(mut self, engine: Engine, cfg: &PlantConfig) -> Self {
        #[cfg(feature = "mujoco")]
        if let Engine::Mujoco(p) = &engine {
            if !p.from_urdf() && cfg.substeps.is_none() {
                self.substeps = p.substeps;
                // The RK4 stability note is about the built-in integrator.
                self.notes.retain(|n| !n.contains("RK4"));
            }
            self.notes.extend(p.notes.iter().cloned());
            self.notes.push(format!(
                "engine: MuJoCo {} ({}, {} step(s) of {:.4} ms a period; joint limits {}; {} contact geom(s))",
                dynamics::mujoco::VERSION,
                p.integrator,
                self.substeps,
                TS * 1e3 / self.substeps as f64,
                if p.limits { "in force" } else { "off" },
                p.contacts
            ));
        }
        let _ = cfg;
        self.engine = engine;
        self
    }
}

impl PlantSetup<Arm<2>, 2> {
    /// The paper's planar arm from a `[plant]` section (its `model` must be `planar2`).
    pub fn planar2(
        cfg: &PlantConfig,
        traj: &Trajectory,
        duration_s: f64,
        seed: u64,
    ) -> Result<Self, SetupError> {
        if !cfg.model.eq_ignore_ascii_case("planar2") {
            return Err(invalid("model", format!("{:?} is not planar2", cfg.model)));
        }
        let arm = Arm::planar2(Planar2::default()).expect("N = 2");
        Self::new(cfg, arm, traj, duration_s, seed)
    }
}

fn noise_spec<const N: usize>(
    key: &str,
    c: &NoiseConfig,
    clean_rms: [f64; N],
    default_sin: f64,
) -> Result<(NoiseSpec, [f64; N]), SetupError> {
    use crate::config::NoiseKindConfig as K;
    let (kind, preset_snr) = match c.kind {
        K::None => (NoiseKind::None, None),
        K::Hp => (NoiseKind::HighPass, None),
        K::White => (NoiseKind::White, None),
        K::Hp30 => (NoiseKind::HighPass, Some(30.0)),
        K::W30 => (NoiseKind::White, Some(30.0)),
    };
    let sin_hz = c.sin_hz.unwrap_or(default_sin);
    if !(sin_hz.is_finite() && sin_hz > 0.0 && sin_hz < 500.0) {
        return Err(invalid(&format!("{key}.sin_hz"), "must be in (0, 500) Hz"));
    }
    if !(c.hp_hz.is_finite() && c.hp_hz > 0.0 && c.hp_hz < 500.0) {
        return Err(invalid(&format!("{key}.hp_hz"), "must be in (0, 500) Hz"));
    }
    if !(c.quantum.is_finite() && c.quantum >= 0.0) {
        return Err(invalid(
            &format!("{key}.quantum"),
            "must be finite and >= 0",
        ));
    }
    let spec = NoiseSpec {
        kind,
        sin_hz,
        hp_hz: c.hp_hz,
        quantum: c.quantum,
    };
    if kind == NoiseKind::None {
        if c.snr_db.is_some() || c.rms.is_some() {
            return Err(invalid(key, "kind = \"none\" takes neither snr_db nor rms"));
        }
        return Ok((spec, [0.0; N]));
    }
    let rms = match (c.snr_db.or(preset_snr), &c.rms) {
        (Some(_), Some(_)) if c.snr_db.is_some() => {
            return Err(invalid(key, "give snr_db or rms, not both"))
        }
        (_, Some(r)) => {
            if r.len() != N || !r.iter().all(|x| x.is_finite() && *x >= 0.0) {
                return Err(invalid(
                    &format!("{key}.rms"),
                    format!("needs {N} finite values >= 0, got {r:?}"),
                ));
            }
            std::array::from_fn(|j| r[j])
        }
        (Some(snr), None) => {
            if !(snr.is_finite() && (-20.0..=200.0).contains(&snr)) {
                return Err(invalid(
                    &format!("{key}.snr_db"),
                    format!("must be in [-20, 200] dB, got {snr}"),
                ));
            }
            clean_rms.map(|r| r * 10f64.powf(-snr / 20.0))
        }
        (None, None) => return Err(invalid(key, "noise needs snr_db or rms")),
    };
    Ok((spec, rms))
}
