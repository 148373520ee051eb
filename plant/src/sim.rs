//! The plant as a pure state machine: true state, sensors, actuation rules and parameters.
//!
//! One cycle k (docs/design.md §1), driven by the caller:
//! 1. [`PlantSim::install`] any accepted parameter change (it holds from sample k on);
//! 2. [`PlantSim::measure`] sample k at t_k (q, q̇ now; τ of [t_{k−1}, t_k));
//! 3. [`PlantSim::advance`] with command k if it arrived within its budget, or `None`: the
//!    [`Actuator`] holds command k−1, and after K consecutive misses applies τ = −D q̇; then RK4
//!    over [t_k, t_{k+1}) with that torque held.
//!
//! The real-time process and the lockstep simulation both drive exactly this, so a real-time run
//! without misses follows the same trajectory as the lockstep run of the same seed.

use crate::integrator::rk4;
use crate::noise::SignalNoise;
use dynamics::{Manipulator, Matrix, Vector};
use protocol::flags;

pub use crate::param_set::{ParamSet, SIGNALS};
use crate::setup::PlantSetup;

/// The sample period, s. Fixed at 1 ms: the protocol, the estimator's weights and every report
/// assume it.
pub const TS: f64 = protocol::PERIOD_S;
/// The sample period, ns.
pub const TS_NS: u64 = protocol::PERIOD_NS;

/// What the sensors report at t_k.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measurement<const N: usize> {
    pub q: [f64; N],
    pub qd: [f64; N],
    /// Torque of [t_{k−1}, t_k).
    pub tau: [f64; N],
}

/// What is true at t_k.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthState<const N: usize> {
    pub q: Vector<N>,
    pub qd: Vector<N>,
    /// Torque applied over [t_{k−1}, t_k).
    pub tau: Vector<N>,
    pub m: Matrix<N>,
    pub n: Vector<N>,
}

/// The docs/design.md §1 rules for a command that is late or bad.
#[derive(Debug, Clone, Copy)]
pub struct Actuator<const N: usize> {
    held: [f64; N],
    consecutive: u32,
    max_misses: u32,
    total_misses: u64,
}

impl<const N: usize> Actuator<N> {
    pub fn new(max_misses: u32) -> Self {
        Self {
            held: [0.0; N],
            consecutive: 0,
            max_misses,
            total_misses: 0,
        }
    }

    /// The torque to apply given command k (None: missed its budget) and the measured q̇.
    pub fn decide(
        &mut self,
        cmd: Option<&[f64; N]>,
        qd_meas: &[f64; N],
        safe_damping: &[f64; N],
    ) -> ([f64; N], u32) {
        let mut fl = 0;
        match cmd {
            Some(c) if c.iter().all(|v| v.is_finite()) => {
                self.held = *c;
                self.consecutive = 0;
                return (self.held, 0);
            }
            Some(_) => fl |= flags::BAD_COMMAND | flags::MISSED,
            None => fl |= flags::MISSED,
        }
        self.consecutive = self.consecutive.saturating_add(1);
        self.total_misses += 1;
        if self.consecutive >= self.max_misses {
            let mut tau = [0.0; N];
            for j in 0..N {
                let v = if qd_meas[j].is_finite() {
                    qd_meas[j]
                } else {
                    0.0
                };
                tau[j] = -safe_damping[j] * v;
            }
            (tau, fl | flags::SAFE_TORQUE)
        } else {
            (self.held, fl)
        }
    }

    pub fn total_misses(&self) -> u64 {
        self.total_misses
    }
}

/// The simulated robot with its sensors.
#[derive(Debug, Clone)]
pub struct PlantSim<M, const N: usize> {
    params: ParamSet<M, N>,
    q: Vector<N>,
    qd: Vector<N>,
    tau_applied: Vector<N>,
    k: u64,
    epoch: u64,
    substeps: u32,
    sensors: [[SignalNoise; N]; 3],
    actuator: Actuator<N>,
    last_qd_meas: [f64; N],
    pending_flags: u32,
    effort: [f64; N],
    range: [[f64; 2]; N],
    /// MuJoCo stepping the arm instead of RK4 over `params.model` (None: built-in).
    #[cfg(feature = "mujoco")]
    mujoco: Option<Box<dynamics::mujoco::MjSim<N>>>,
}

impl<M: Manipulator<N>, const N: usize> PlantSim<M, N> {
    pub fn new(setup: &PlantSetup<M, N>) -> Self {
        let sensors = std::array::from_fn(|s| {
            std::array::from_fn(|j| {
                SignalNoise::new(
                    setup.noise[s],
                    setup.params.noise_rms[s][j],
                    setup.seed,
                    (s * 16 + j) as u64 + 1,
                    1.0 / TS,
                )
            })
        });
        Self {
            params: setup.params,
            q: Vector::<N>::from(setup.q0),
            qd: Vector::<N>::from(setup.qd0),
            tau_applied: Vector::<N>::zeros(),
            k: 0,
            epoch: 0,
            substeps: setup.substeps,
            sensors,
            actuator: Actuator::new(setup.max_misses),
            last_qd_meas: setup.qd0,
            pending_flags: 0,
            effort: setup.effort,
            range: setup.range,
            #[cfg(feature = "mujoco")]
            mujoco: match &setup.engine {
                dynamics::Engine::Mujoco(p) => {
                    let mut mj = dynamics::mujoco::MjSim::new(
                        p,
                        &Vector::<N>::from(setup.q0),
                        &Vector::<N>::from(setup.qd0),
                        setup.substeps,
                    );
                    if let Some(c) = dynamics::arm::chain_of(&setup.params.model) {
                        mj.set_payload(&c.payload);
                        mj.set_joints(&c.links);
                    }
                    Some(Box::new(mj))
                }
                dynamics::Engine::BuiltIn => None,
            },
        }
    }

    /// "built-in" or "MuJoCo 3.17.0".
    pub fn engine_label(&self) -> String {
        #[cfg(feature = "mujoco")]
        if self.mujoco.is_some() {
            return format!("MuJoCo {}", dynamics::mujoco::VERSION);
        }
        "built-in".into()
    }

    /// The sequence number of the next sample.
    pub fn k(&self) -> u64 {
        self.k
    }
    pub fn epoch(&self) -> u64 {
        self.epoch
    }
    pub fn params(&self) -> &ParamSet<M, N> {
        &self.params
    }
    pub fn total_misses(&self) -> u64 {
        self.actuator.total_misses()
    }

    /// Installs an accepted parameter set; it holds from sample k on. Returns (epoch, k).
    pub fn install(&mut self, p: ParamSet<M, N>) -> (u64, u64) {
        self.params = p;
        #[cfg(feature = "mujoco")]
        if let (Some(mj), Some(c)) = (self.mujoco.as_mut(), dynamics::arm::chain_of(&p.model)) {
            mj.set_payload(&c.payload);
            mj.set_joints(&c.links);
        }
        for s in 0..3 {
            for j in 0..N {
                self.sensors[s][j].set_rms(p.noise_rms[s][j]);
            }
        }
        self.epoch += 1;
        self.pending_flags |= flags::PARAM_CHANGE;
        (self.epoch, self.k)
    }

    /// Sample k: what the sensors read at t_k (advances the noise streams by one).
    pub fn measure(&mut self) -> (Measurement<N>, u32) {
        let t = self.k as f64 * TS;
        if (0..N).any(|j| !(self.range[j][0]..=self.range[j][1]).contains(&self.q[j])) {
            self.pending_flags |= flags::OUT_OF_RANGE;
        }
        let mut m = Measurement {
            q: [0.0; N],
            qd: [0.0; N],
            tau: [0.0; N],
        };
        for j in 0..N {
            m.q[j] = self.sensors[0][j].apply(self.q[j], t);
            m.qd[j] = self.sensors[1][j].apply(self.qd[j], t);
            m.tau[j] = self.sensors[2][j].apply(self.tau_applied[j], t);
        }
        self.last_qd_meas = m.qd;
        (m, std::mem::take(&mut self.pending_flags))
    }

    /// The torque applied over the last interval integrated (command, held, or safe).
    pub fn applied_tau(&self) -> Vector<N> {
        self.tau_applied
    }

    /// The truth at t_k.
    pub fn truth(&self) -> TruthState<N> {
        #[cfg(feature = "mujoco")]
        if let Some(mj) = &self.mujoco {
            let (m, n) = mj.truth();
            return TruthState {
                q: self.q,
                qd: self.qd,
                tau: self.tau_applied,
                m,
                n,
            };
        }
        TruthState {
            q: self.q,
            qd: self.qd,
            tau: self.tau_applied,
            m: self.params.model.mass(&self.q),
            n: self.params.model.n_vec(&self.q, &self.qd),
        }
    }

    /// Applies command k (None: it missed its budget) over [t_k, t_{k+1}); k ← k + 1.
    /// Returns the flags of what was applied (carried by sample k + 1).
    pub fn advance(&mut self, cmd: Option<&[f64; N]>) -> u32 {
        let (mut tau, mut fl) =
            self.actuator
                .decide(cmd, &self.last_qd_meas, &self.params.safe_damping);
        // The actuator delivers at most its rating, whatever was asked (the safe torque too).
        for j in 0..N {
            let lim = self.effort[j];
            if tau[j].abs() > lim {
                tau[j] = lim.copysign(tau[j]);
                fl |= flags::SATURATED;
            }
        }
        self.tau_applied = Vector::<N>::from(tau);
        self.integrate();
        // A state that blew up cannot be simulated on; freeze the robot rather than emit NaN.
        if !(self.q.iter().all(|v| v.is_finite()) && self.qd.iter().all(|v| v.is_finite())) {
            self.q = self.q.map(|v| if v.is_finite() { v } else { 0.0 });
            self.qd = Vector::<N>::zeros();
            #[cfg(feature = "mujoco")]
            if let Some(mj) = self.mujoco.as_mut() {
                mj.set_state(&self.q, &self.qd);
            }
        }
        self.k += 1;
        self.pending_flags |= fl;
        fl
    }
}

impl<M: Manipulator<N>, const N: usize> PlantSim<M, N> {
    /// One period with `tau_applied` held: MuJoCo's step, or RK4 over the model.
    fn integrate(&mut self) {
        #[cfg(feature = "mujoco")]
        if let Some(mj) = self.mujoco.as_mut() {
            (self.q, self.qd) = mj.step(&self.tau_applied);
            return;
        }
        rk4(
            &self.params.model,
            &mut self.q,
            &mut self.qd,
            &self.tau_applied,
            TS,
            self.substeps,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::PlantConfig;
    use dynamics::Arm;
    use dynamics::ParamError;
    use scenario::trajectory::{Trajectory, TrajectoryConfig};

    fn setup(cfg: &PlantConfig) -> PlantSetup<Arm<2>, 2> {
        let tr = Trajectory::new(&TrajectoryConfig::default()).unwrap();
        PlantSetup::planar2(cfg, &tr, 8.0, 1).unwrap()
    }

    #[test]
    fn snr_30db_gives_the_spec_noise_levels() {
        let mut cfg = PlantConfig::default();
        cfg.noise.q.kind = crate::config::NoiseKindConfig::Hp30;
        cfg.noise.tau.kind = crate::config::NoiseKindConfig::Hp30;
        let s = setup(&cfg);
        let [q, _, tau] = s.params.noise_rms;
        // docs/design.md §6: about 0.033 / 0.043 rad and 0.69 / 0.10 Nm for the default 8 s trajectory.
        assert!(
            (q[0] - 0.033).abs() < 0.002 && (q[1] - 0.043).abs() < 0.002,
            "{q:?}"
        );
        assert!(
            (tau[0] - 0.69).abs() < 0.04 && (tau[1] - 0.10).abs() < 0.01,
            "{tau:?}"
        );
    }

    #[test]
    fn rejected_changes_change_nothing_and_accepted_ones_hold_from_k() {
        let s = setup(&PlantConfig::default());
        let mut p = PlantSim::new(&s);
        assert!(s.params.with(&[("ZZ1R", f64::NAN)]).is_err());
        assert!(s.params.with(&[("ZZ1R", -1.0)]).is_err());
        assert!(matches!(
            s.params.with(&[("NOPE", 1.0)]),
            Err(ParamError::Unknown(..))
        ));
        assert!(
            s.params.with(&[("Q_NOISE_RMS1", 0.1)]).is_err(),
            "noise kind none"
        );
        // all or nothing: the valid first pair is not applied either
        assert!(s.params.with(&[("ZZ1R", 8.0), ("FV1", -1.0)]).is_err());
        for _ in 0..5 {
            p.measure();
            p.advance(Some(&[0.0, 0.0]));
        }
        let new = s.params.with(&[("zz1r", 8.0)]).unwrap();
        assert_eq!(new.get("ZZ1R"), Some(8.0));
        assert_eq!(p.install(new), (1, 5));
        let (_, fl) = p.measure();
        assert_ne!(fl & flags::PARAM_CHANGE, 0);
        assert_eq!(
            p.truth().m[(0, 0)] - s.params.model.mass(&p.truth().q)[(0, 0)],
            8.0 - 3.9
        );
    }

    #[test]
    fn the_default_safe_damping_is_each_joints_inertia_over_the_brake_time() {
        // The independent expectation: the planar arm's M(q0) in closed form (dynamics'
        // planar tests), over 50 ms; a heavier copy of the arm gets a proportionally stiffer brake.
        let s = setup(&PlantConfig::default());
        let m = s.params.model.mass(&Vector::<2>::from(s.q0));
        for j in 0..2 {
            assert_eq!(s.params.safe_damping[j], m[(j, j)] / 0.05);
        }
        assert!(s.params.safe_damping[0] > 4.0 * s.params.safe_damping[1]);
        let heavy = s
            .params
            .with(&[("ZZ1R", 10.0 * s.params.get("ZZ1R").unwrap())])
            .unwrap();
        assert_eq!(
            heavy.safe_damping, s.params.safe_damping,
            "set at start, not followed"
        );
        let mut cfg = PlantConfig::default();
        cfg.safety.safe_damping = Some(5.0);
        assert_eq!(setup(&cfg).params.safe_damping, [5.0, 5.0]);
        cfg.safety.safe_damping = Some(-1.0);
        let tr = Trajectory::new(&TrajectoryConfig::default()).unwrap();
        assert!(PlantSetup::planar2(&cfg, &tr, 8.0, 1).is_err());
        // SAFE_D sets every joint, SAFE_D<j> one
        let p = s.params.with(&[("SAFE_D", 3.0)]).unwrap();
        assert_eq!(p.safe_damping, [3.0, 3.0]);
        let p = p.with(&[("safe_d2", 7.0)]).unwrap();
        assert_eq!((p.get("SAFE_D1"), p.get("SAFE_D2")), (Some(3.0), Some(7.0)));
        assert!(p.with(&[("SAFE_D3", 1.0)]).is_err(), "no third joint");
        assert!(p.with(&[("SAFE_D1", -1.0)]).is_err());
        assert!(p.names().contains(&"SAFE_D2".to_string()));
    }

    #[test]
    fn misses_hold_then_fall_back_to_safe_torque_then_resume() {
        let mut a = Actuator::<2>::new(3);
        let qd = [1.0, -2.0];
        assert_eq!(a.decide(Some(&[5.0, 6.0]), &qd, &[2.0; 2]), ([5.0, 6.0], 0));
        assert_eq!(a.decide(None, &qd, &[2.0; 2]), ([5.0, 6.0], flags::MISSED));
        assert_eq!(
            a.decide(Some(&[f64::NAN, 0.0]), &qd, &[2.0; 2]),
            ([5.0, 6.0], flags::MISSED | flags::BAD_COMMAND)
        );
        assert_eq!(
            a.decide(None, &qd, &[2.0; 2]),
            ([-2.0, 4.0], flags::MISSED | flags::SAFE_TORQUE)
        );
        assert_eq!(a.decide(Some(&[1.0, 1.0]), &qd, &[2.0; 2]), ([1.0, 1.0], 0));
        assert_eq!(a.total_misses(), 3);
    }

    /// The actuator delivers at most its rating: a command beyond it moves the arm exactly as
    /// the rating itself does, the applied and the measured torque are the clipped ones, and
    /// the cycle is flagged; within the rating nothing changes.
    #[test]
    fn torque_beyond_the_rating_is_clipped_applied_measured_and_flagged() {
        let mut s = setup(&PlantConfig::default());
        s.effort = [1.0, 0.5];
        let (mut over, mut at) = (PlantSim::new(&s), PlantSim::new(&s));
        for _ in 0..50 {
            over.measure();
            at.measure();
            let fl = over.advance(Some(&[5.0, -3.0]));
            assert_ne!(fl & flags::SATURATED, 0);
            assert_eq!(at.advance(Some(&[1.0, -0.5])) & flags::SATURATED, 0);
            assert_eq!(over.applied_tau(), Vector::<2>::new(1.0, -0.5));
        }
        let (m, fl) = over.measure();
        assert_eq!(m.tau, [1.0, -0.5]);
        assert_ne!(
            fl & flags::SATURATED,
            0,
            "the sample after a clipped interval carries it"
        );
        assert_eq!(
            over.truth().q,
            at.truth().q,
            "the clipped command moved the arm differently"
        );
        assert!(over.truth().q[0] != s.q0[0], "the arm did not move");
    }

    #[test]
    fn measured_torque_is_the_one_of_the_previous_interval() {
        let s = setup(&PlantConfig::default());
        let mut p = PlantSim::new(&s);
        let (m0, _) = p.measure();
        assert_eq!(m0.tau, [0.0, 0.0]);
        p.advance(Some(&[1.5, -0.5]));
        let (m1, _) = p.measure();
        assert_eq!(m1.tau, [1.5, -0.5]);
    }
}
