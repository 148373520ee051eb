//! The 7-joint cycle allocates nothing (its own binary: the counting allocator is global, and
//! tests of one binary run in parallel).

use controller::{Controller, ControllerConfig, Observation};
use plant::config::PlantConfig;
use plant::{PlantSetup, PlantSim, TS};
use scenario::trajectory::Trajectory;
use std::sync::atomic::Ordering;

use e2e::{ALLOCS, COUNTING};

#[global_allocator]
static GLOBAL: e2e::Counting = e2e::Counting;

/// Seven joints (the Panda-class URDF arm, gravity, hp30 noise, a payload change): the n-joint
/// estimator, law and plant allocate nothing per cycle either.
#[test]
fn seven_joint_cycles_allocate_nothing() {
    let spec = dynamics::ArmSpec::resolve(
        "../models/panda.urdf",
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios"),
        None,
        &Default::default(),
        None,
    )
    .unwrap();
    let arm = spec.build::<7>().unwrap();
    let text = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../scenarios/panda-payload-noisefree.toml"),
    )
    .unwrap();
    let file: toml::Table = toml::from_str(&text).unwrap();
    let traj_cfg: scenario::trajectory::TrajectoryConfig =
        file["trajectory"].clone().try_into().unwrap();
    let traj = Trajectory::new(&traj_cfg).unwrap();
    let pc: PlantConfig = file["plant"].clone().try_into().unwrap();
    let setup = PlantSetup::new(&pc, arm, &traj, 8.0, 3).unwrap();
    let mut plant = PlantSim::new(&setup);
    let cfg: ControllerConfig = file["controller"].clone().try_into().unwrap();
    let mut ctrl = Controller::<7>::new(&cfg, &traj, TS, Some(setup.params.model)).unwrap();
    let new_params = setup.params.with(&[("payload.mass", 2.0)]).unwrap();
    COUNTING.store(true, Ordering::SeqCst);
    let mut finite = true;
    for k in 0..3_000u64 {
        if k == 1500 {
            plant.install(new_params);
        }
        let (m, _) = plant.measure();
        if k % 997 == 3 {
            plant.advance(None);
            continue;
        }
        ctrl.observe(&Observation {
            k,
            q: m.q,
            qd: m.qd,
            tau: m.tau,
        });
        let out = ctrl.control();
        finite &= out.tau.iter().all(|v| v.is_finite());
        plant.advance(Some(&out.tau));
    }
    COUNTING.store(false, Ordering::SeqCst);
    assert_eq!(
        ALLOCS.load(Ordering::SeqCst),
        0,
        "heap allocations inside the 7-joint cycle"
    );
    assert!(finite);
}
