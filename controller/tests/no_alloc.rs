//! The 1 ms cycle allocates nothing: a counting global allocator over 10 000 cycles of
//! estimator + law (observe + control), with the plant library stepping the robot.

use controller::{Controller, ControllerConfig, Observation};
use plant::config::PlantConfig;
use plant::{PlantSetup, PlantSim, TS};
use scenario::trajectory::{Trajectory, TrajectoryConfig};
use std::sync::atomic::Ordering;

use e2e::{ALLOCS, COUNTING};

#[global_allocator]
static GLOBAL: e2e::Counting = e2e::Counting;

/// One test: the counter is global, so two tests in parallel threads would count each other.
#[test]
fn ten_thousand_cycles_allocate_nothing() {
    run_cycles("window_s = 0.2\nvelocity = { source = \"differentiator\" }");
    // the estimators beyond the paper, and time-delay control
    run_cycles("window_s = 0.05\nregressor = \"velocity\"\nprefilter = { cutoff_hz = 15 }");
    run_cycles("scheme = \"tdc\"\ninitial_m = [3.0, 0.2]\ntdc_filter_hz = 50");
    // every scheme, each switched to another mid-run (the switch itself must not allocate)
    for s in controller::Scheme::ALL {
        run_cycles(&format!(
            "scheme = \"{}\"\ninitial_m = [3.0, 0.2]",
            s.name()
        ));
    }
}

fn run_cycles(cfg_text: &str) {
    let traj = Trajectory::new(&TrajectoryConfig::default()).unwrap();
    let mut pc = PlantConfig::default();
    pc.noise.q.kind = plant::config::NoiseKindConfig::Hp30;
    pc.noise.tau.kind = plant::config::NoiseKindConfig::Hp30;
    let setup = PlantSetup::planar2(&pc, &traj, 10.0, 3).unwrap();
    let mut plant = PlantSim::new(&setup);
    let cfg: ControllerConfig = toml::from_str(cfg_text).unwrap();
    let mut ctrl = Controller::new(&cfg, &traj, TS, Some(setup.params.model)).unwrap();
    let new_params = setup.params.with(&[("ZZ1R", 8.0)]).unwrap();
    // a switch to another scheme at k = 7000, built before counting (as the settings thread
    // builds it off the cycle); the replaced controller is dropped after counting
    let other = if ctrl.scheme() == controller::Scheme::Adrc {
        "mf"
    } else {
        "adrc"
    };
    let mut next = ctrl
        .reconfigured(
            &ctrl
                .settings()
                .with(&format!("scheme = \"{other}\""))
                .unwrap(),
        )
        .unwrap();
    ALLOCS.store(0, Ordering::SeqCst);
    COUNTING.store(true, Ordering::SeqCst);
    let mut finite = true;
    for k in 0..10_000u64 {
        if k == 5000 {
            plant.install(new_params);
        }
        if k == 7000 {
            ctrl.take_over(&mut next);
        }
        let (m, _) = plant.measure();
        // every 997th sample is lost and every 1009th is corrupt: the fallbacks must not allocate either
        if k % 997 == 3 {
            plant.advance(None);
            continue;
        }
        let q = if k % 1009 == 7 {
            [f64::NAN, m.q[1]]
        } else {
            m.q
        };
        ctrl.observe(&Observation {
            k,
            q,
            qd: m.qd,
            tau: m.tau,
        });
        let out = ctrl.control();
        finite &= out.tau.iter().all(|v| v.is_finite());
        plant.advance(Some(&out.tau));
    }
    COUNTING.store(false, Ordering::SeqCst);
    drop(next);
    assert_eq!(
        ALLOCS.load(Ordering::SeqCst),
        0,
        "heap allocations inside the cycle"
    );
    assert!(finite);
}
