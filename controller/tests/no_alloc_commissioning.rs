//! Commissioning and the 7-joint cycle after it allocate nothing (its own binary: the counting
//! allocator is global, and tests of one binary run in parallel).

use controller::{Controller, ControllerConfig, Observation};
use plant::config::PlantConfig;
use plant::{PlantSetup, PlantSim, TS};
use scenario::trajectory::Trajectory;
use std::sync::atomic::Ordering;

use e2e::{ALLOCS, COUNTING};

#[global_allocator]
static GLOBAL: e2e::Counting = e2e::Counting;

/// Commissioning is part of the cycle too: the published Panda (no `initial_m`) at s = 0.01
/// and s = 100, counted from its first sample, probes, hold, the handover and the estimator
/// after it, with a lost sample now and then; with the measured velocity and without one (the
/// differentiator, commissioning from the positions' differences).
#[test]
fn commissioning_and_the_cycle_after_it_allocate_nothing_at_any_scale() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios");
    let text = std::fs::read_to_string(dir.join("published-franka_panda.toml")).unwrap();
    let file: toml::Table = toml::from_str(&text).unwrap();
    let traj_cfg: scenario::trajectory::TrajectoryConfig =
        file["trajectory"].clone().try_into().unwrap();
    let traj = Trajectory::new(&traj_cfg).unwrap();
    let diff: toml::Value = toml::from_str::<toml::Table>(
        "v = { source = \"differentiator\", cutoff_hz = 30, zeta = 0.8 }",
    )
    .unwrap()["v"]
        .clone();
    for (s, velocity) in [
        (0.01, None),
        (100.0, None),
        (0.01, Some(&diff)),
        (100.0, Some(&diff)),
    ] {
        let mut pc: PlantConfig = file["plant"].clone().try_into().unwrap();
        pc.mass_scale = Some(s);
        let arm = pc.arm_spec(&dir).unwrap().build::<7>().unwrap();
        let setup = PlantSetup::new(&pc, arm, &traj, 8.0, 3).unwrap();
        let mut plant = PlantSim::new(&setup);
        let mut table = file["controller"].as_table().unwrap().clone();
        if let Some(v) = velocity {
            table.insert("velocity".into(), v.clone());
        }
        let cfg: ControllerConfig = toml::Value::Table(table).try_into().unwrap();
        let mut ctrl = Controller::<7>::new(&cfg, &traj, TS, Some(setup.params.model)).unwrap();
        ALLOCS.store(0, Ordering::SeqCst);
        COUNTING.store(true, Ordering::SeqCst);
        let mut finite = true;
        for k in 0..2_000u64 {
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
            "s = {s}, velocity {velocity:?}: heap allocations"
        );
        assert!(finite);
        assert!(
            ctrl.commissioned().is_some(),
            "s = {s}: commissioning ran and ended"
        );
    }
}
