//! The model-free baselines' N̄ is what their definitions say, and on a joint whose inertia is
//! given exactly they find a constant load and track as eq. (3) with the true model does.

use controller::{Controller, ControllerConfig, Observation};
use scenario::trajectory::{Trajectory, TrajectoryConfig};

fn obs(k: u64, qd: [f64; 2], tau: [f64; 2]) -> Observation<2> {
    Observation {
        k,
        q: [0.1, -0.2],
        qd,
        tau,
    }
}

#[test]
fn tdc_takes_n_from_its_own_last_command_and_the_velocity_difference() {
    let traj = Trajectory::new(&TrajectoryConfig::default()).unwrap();
    // tdc_m_factor = 1: M̄ is initial_m itself (the default factor 0.5 halves it, below)
    let cfg: ControllerConfig =
        toml::from_str("scheme = \"tdc\"\ninitial_m = [3.0, 0.2]\ntdc_m_factor = 1.0").unwrap();
    let halved: ControllerConfig =
        toml::from_str("scheme = \"tdc\"\ninitial_m = [3.0, 0.2]").unwrap();
    let mut h = Controller::<2>::new(&halved, &traj, 1e-3, None).unwrap();
    h.observe(&obs(0, [0.0, 0.0], [7.0, 7.0]));
    let out = h.control();
    // the estimate it was given is what telemetry reports; the law uses half of it
    assert_eq!((out.m_bar[(0, 0)], out.m_bar[(1, 1)]), (3.0, 0.2));
    let mut c = Controller::<2>::new(&cfg, &traj, 1e-3, None).unwrap();
    c.observe(&obs(0, [0.0, 0.0], [7.0, 7.0]));
    let first = c.control();
    assert_eq!(
        first.n_bar.as_slice(),
        &[0.0, 0.0],
        "no previous sample: N̄ = 0"
    );
    assert_eq!(first.m_bar[(0, 0)], 3.0);
    assert_eq!(first.m_bar[(1, 1)], 0.2);
    // the measured τ (7, 7) is ignored: the torque applied over [t0, t1) is the command
    c.observe(&obs(1, [0.002, -0.001], [7.0, 7.0]));
    let out = c.control();
    let want = [
        first.tau[0] - 3.0 * 0.002 / 1e-3,
        first.tau[1] - 0.2 * -0.001 / 1e-3,
    ];
    for j in 0..2 {
        assert!(
            (out.n_bar[j] - want[j]).abs() < 1e-12,
            "{j}: {} vs {}",
            out.n_bar[j],
            want[j]
        );
    }
    // after a gap there is no command for k − 1: the measured τ, and q̈ over the whole gap
    c.observe(&obs(4, [0.005, -0.001], [2.0, -1.0]));
    let out = c.control();
    let want = [2.0 - 3.0 * 0.003 / 3e-3, -1.0 - 0.2 * 0.0];
    for j in 0..2 {
        assert!(
            (out.n_bar[j] - want[j]).abs() < 1e-12,
            "{j}: {} vs {}",
            out.n_bar[j],
            want[j]
        );
    }
}

#[test]
fn adrc_and_the_eso_source_give_finite_torques_and_refuse_a_bad_bandwidth() {
    // (what ADRC's N̄ must be is checked against a hand-derived case below)
    let traj = Trajectory::new(&TrajectoryConfig::default()).unwrap();
    for text in [
        "scheme = \"adrc\"\ninitial_m = [6.0, 0.35]",
        "regressor = \"velocity\"\nwindow_s = 0.05\nn_source = { source = \"eso\" }",
        "regressor = \"velocity\"\nwindow_s = 0.05\nn_source = { source = \"tdc\" }",
    ] {
        let cfg: ControllerConfig = toml::from_str(text).unwrap();
        let mut c = Controller::<2>::new(&cfg, &traj, 1e-3, None).unwrap();
        for k in 0..300 {
            let v = if k == 150 { f64::NAN } else { 1e-3 * k as f64 };
            c.observe(&Observation {
                k,
                q: [v, -v],
                qd: [1.0, -1.0],
                tau: [0.5, 0.1],
            });
            let out = c.control();
            assert!(out.tau.iter().all(|t| t.is_finite()), "{text}: k = {k}");
        }
    }
    let cfg: ControllerConfig = toml::from_str("scheme = \"adrc\"\nadrc_bandwidth = -1").unwrap();
    let err = Controller::<2>::new(&cfg, &traj, 1e-3, None).unwrap_err();
    assert!(err.to_string().contains("adrc_bandwidth"), "{err}");
}

/// A sample that says the plant clipped the last torque to its rating (or held another one)
/// feeds the scheme the measured torque instead of the command, and the law holds its
/// integral for that command: no wind-up against a limit the controller does not know.
#[test]
fn a_clipped_torque_is_taken_as_measured_and_holds_the_integral() {
    use protocol::flags;
    let traj = Trajectory::new(&TrajectoryConfig::default()).unwrap();
    let cfg: ControllerConfig =
        toml::from_str("scheme = \"tdc\"\ninitial_m = [3.0, 0.2]\ntdc_m_factor = 1.0").unwrap();
    for fl in [flags::SATURATED, flags::MISSED, flags::SAFE_TORQUE] {
        let mut c = Controller::<2>::new(&cfg, &traj, 1e-3, None).unwrap();
        c.observe(&obs(0, [0.0, 0.0], [7.0, 7.0]));
        let _ = c.control();
        // tdc's N̄ = τ_applied − M̄ q̈: with the plant's word that it applied something else, the
        // measured (2, −1) is what was applied
        c.observe_flagged(&obs(1, [0.002, -0.001], [2.0, -1.0]), fl);
        let out = c.control();
        let want = [2.0 - 3.0 * 0.002 / 1e-3, -1.0 - 0.2 * -0.001 / 1e-3];
        for j in 0..2 {
            assert!(
                (out.n_bar[j] - want[j]).abs() < 1e-12,
                "flag {fl}, joint {j}"
            );
        }
    }
    // pid: constant M̄ and N̄ = 0, so τ moves only with e, ė and ∫e. Two controllers see the
    // same samples with a constant error; the one told that its torque was clipped keeps ∫e
    // where it was, so its τ stays put while the other's integral term grows.
    // (initial_m given: M̄ = I from the first sample, no commissioning)
    let cfg: ControllerConfig = toml::from_str("scheme = \"pid\"\ninitial_m = [1.0, 1.0]").unwrap();
    let (mut free, mut held) = (
        Controller::<2>::new(&cfg, &traj, 1e-3, None).unwrap(),
        Controller::<2>::new(&cfg, &traj, 1e-3, None).unwrap(),
    );
    // with M̄ = I and the default triple pole at 20 (λi = 8000): τ_held − τ_free = λi Σ e·Ts
    // over the earlier flagged samples, exactly what the held integral did not keep
    let mut sum = 0.0;
    for k in 0..50 {
        let r = traj.eval::<2>(k as f64 * 1e-3);
        let o = Observation {
            k,
            q: [r.q[0] + 0.001, r.q[1] - 0.001],
            qd: r.qd,
            tau: [0.0, 0.0],
        };
        free.observe_flagged(&o, 0);
        held.observe_flagged(&o, if k > 0 { flags::SATURATED } else { 0 });
        let (f, h) = (free.control(), held.control());
        let want = 8000.0 * sum;
        assert!(
            (h.tau[0] - f.tau[0] - want).abs() <= 1e-9 * (1.0 + want.abs()),
            "k = {k}: held {} free {} want a difference of {want}",
            h.tau[0],
            f.tau[0]
        );
        // each command uses ∫e up to its own sample; the held law does not keep that step
        if k > 0 {
            sum += f.e[0] * 1e-3;
        }
    }
    assert!(sum.abs() > 1e-6, "the error was too small to tell: {sum}");
}

/// mf with `n_source = { source = "tdc", after_s, m_factor }`: the window's N̄ and M̄ until
/// after_s, exactly as with the window source; from then on N̄ = τ_applied − m_factor·M̄ q̈ and
/// the law's M̄ is m_factor·M̄ (τ − N̄ is m_factor times the window source's), while the
/// reported M̄ stays the estimate. Out-of-range values are refused by name.
#[test]
fn mf_takes_the_tde_n_only_after_its_delay_and_with_its_m_factor() {
    let traj = Trajectory::new(&TrajectoryConfig::default()).unwrap();
    // (no torque limit in reach: the two laws hold their integrals alike)
    // (initial_m given: no commissioning; these samples do not answer its probes)
    let base =
        "regressor = \"velocity\"\nwindow_s = 0.02\ntorque_limit_nm = 1e9\ninitial_m = [1.0, 1.0]\n";
    let make = |n_source: &str| {
        let cfg: ControllerConfig = toml::from_str(&format!("{base}{n_source}")).unwrap();
        Controller::<2>::new(&cfg, &traj, 1e-3, None).unwrap()
    };
    let mut window = make("n_source = { source = \"window\" }");
    let mut tde = make("n_source = { source = \"tdc\", after_s = 0.04, m_factor = 0.5 }");
    let (mut prev_qd, mut prev_tau) = ([0.0, 0.0], [0.0, 0.0]);
    let mut switched = 0;
    for k in 0..80u64 {
        let x = k as f64 * 1e-3;
        let o = Observation {
            k,
            q: [(3.0 * x).sin(), (5.0 * x).cos()],
            qd: [3.0 * (3.0 * x).cos(), -5.0 * (5.0 * x).sin()],
            tau: [(7.0 * x).sin(), 0.5 * (2.0 * x).cos()],
        };
        window.observe(&o);
        tde.observe(&o);
        let (w, t) = (window.control(), tde.control());
        if k < 40 {
            // before after_s: the window source's N̄ and M̄, to the bit
            assert_eq!(t.n_bar, w.n_bar, "k = {k}");
            assert_eq!(t.m_bar, w.m_bar, "k = {k}");
        } else {
            switched += 1;
            // the same data, so the same estimate; the law uses half of it
            assert_eq!(t.m_bar, w.m_bar, "k = {k}");
            for j in 0..2 {
                let (law_t, law_w) = (t.tau[j] - t.n_bar[j], w.tau[j] - w.n_bar[j]);
                assert!(
                    (law_t - 0.5 * law_w).abs() < 1e-9 * (1.0 + law_w.abs()),
                    "k = {k}, joint {j}: M̄u {law_t} vs half the window's {law_w}"
                );
                let qdd = (o.qd[j] - prev_qd[j]) / 1e-3;
                let m_qdd: f64 = (0..2)
                    .map(|l| 0.5 * t.m_bar[(j, l)] * (o.qd[l] - prev_qd[l]) / 1e-3)
                    .sum();
                let want = prev_tau[j] - m_qdd;
                assert!(
                    (t.n_bar[j] - want).abs() < 1e-9 * (1.0 + want.abs()),
                    "k = {k}, joint {j}: {} vs {want} (q̈ {qdd})",
                    t.n_bar[j]
                );
            }
        }
        prev_qd = o.qd;
        prev_tau = [t.tau[0], t.tau[1]];
    }
    assert_eq!(switched, 40);
    for (bad, key) in [
        ("after_s = -1.0", "after_s"),
        ("after_s = 1e9", "after_s"),
        ("m_factor = 0.0", "m_factor"),
        ("m_factor = 1.5", "m_factor"),
    ] {
        let cfg: ControllerConfig =
            toml::from_str(&format!("{base}n_source = {{ source = \"tdc\", {bad} }}")).unwrap();
        let err = Controller::<2>::new(&cfg, &traj, 1e-3, None).unwrap_err();
        assert!(err.to_string().contains(key), "{bad}: {err}");
    }
}

/// A decoupled double integrator M q̈ = τ − N with a constant load N, held over each 1 ms: the
/// exact plant of a joint whose inertia is known. Returns the max |e| after 1 s and the last
/// N̄ of the controller `cfg` driving it, or of eq. (3) with the true M and N written out here
/// (`None`): the loop every model-free scheme should reach once its N̄ has converged.
fn double_integrator(cfg: Option<&ControllerConfig>, m: [f64; 2], n: [f64; 2]) -> (f64, [f64; 2]) {
    let traj = Trajectory::new(&TrajectoryConfig::default()).unwrap();
    let ts = 1e-3;
    let (mut q, mut qd, mut applied) = ([0.0f64; 2], [0.0f64; 2], [0.0f64; 2]);
    let mut c = cfg.map(|cfg| Controller::<2>::new(cfg, &traj, ts, None).unwrap());
    let (ld, lp, li) = (60.0, 1200.0, 8000.0); // the default triple pole at 20 rad/s
    let mut integral = [0.0f64; 2];
    let (mut worst, mut n_bar) = (0.0f64, [0.0; 2]);
    for k in 0..4000u64 {
        let t = k as f64 * ts;
        let r = traj.eval::<2>(t);
        let tau = match c.as_mut() {
            Some(c) => {
                c.observe(&Observation {
                    k,
                    q,
                    qd,
                    tau: applied,
                });
                let out = c.control();
                n_bar = [out.n_bar[0], out.n_bar[1]];
                out.tau
            }
            None => std::array::from_fn(|j| {
                let e = r.q[j] - q[j];
                integral[j] += e * ts;
                m[j] * (r.qdd[j] + ld * (r.qd[j] - qd[j]) + lp * e + li * integral[j]) + n[j]
            }),
        };
        if t >= 1.0 {
            worst = (0..2).map(|j| (r.q[j] - q[j]).abs()).fold(worst, f64::max);
        }
        for j in 0..2 {
            let a = (tau[j] - n[j]) / m[j];
            q[j] += qd[j] * ts + 0.5 * a * ts * ts;
            qd[j] += a * ts;
        }
        applied = tau;
    }
    (worst, n_bar)
}

/// An expectation derived by hand, not from this code's own figures: on a joint whose inertia
/// the scheme is given exactly, a constant load is the whole of N, so ADRC's observer, TDC's
/// time-delay estimate must find it (to 1e-9), and the loop must track as eq. (3)
/// with the true model does (written out in [`double_integrator`]).
#[test]
fn with_the_inertia_given_each_scheme_finds_a_constant_load_and_tracks_as_the_true_model() {
    let (m, n) = ([6.0, 0.35], [5.0, -0.7]);
    let (exact, _) = double_integrator(None, m, n);
    eprintln!("eq. (3) with the true M and N: max |e| {exact:.2e} rad after 1 s");
    assert!(exact < 1e-3, "the reference loop itself: {exact}");
    for text in [
        "scheme = \"adrc\"\ninitial_m = [6.0, 0.35]",
        "scheme = \"tdc\"\ninitial_m = [6.0, 0.35]\ntdc_m_factor = 1.0",
    ] {
        let cfg: ControllerConfig = toml::from_str(text).unwrap();
        let (e, n_bar) = double_integrator(Some(&cfg), m, n);
        eprintln!("{text:?}: max |e| {e:.2e} rad, N̄ {n_bar:?}");
        for j in 0..2 {
            assert!(
                (n_bar[j] - n[j]).abs() < 1e-9 * n[j].abs(),
                "{text}: N̄{j} = {} for a load of {}",
                n_bar[j],
                n[j]
            );
        }
        // the same loop once N̄ has converged: the same error to 1 % (5.46e-5 rad both here)
        assert!(
            (e - exact).abs() < 0.01 * exact,
            "{text}: max |e| {e} against the true model's {exact}"
        );
    }
}
