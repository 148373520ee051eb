//! The model-free baselines' N̄ is what their definitions say.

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
    let cfg: ControllerConfig = toml::from_str("scheme = \"tdc\"\ninitial_m = [3.0, 0.2]").unwrap();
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
