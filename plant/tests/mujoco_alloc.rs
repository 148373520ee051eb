//! The plant's cycle with MuJoCo stepping it allocates nothing: `mj_step` and `mj_forward` work
//! in the model's preallocated data, and a payload change (`mj_setConst`) does too. Counted with
//! a counting global allocator (Rust's heap) and MuJoCo's own allocator hook (`mju_user_malloc`) over 3000 cycles that include a payload change, missed commands
//! (held, then the safe torque) and the truth read every cycle.
#![cfg(feature = "mujoco")]

use plant::config::PlantConfig;
use plant::{PlantSetup, PlantSim};
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

struct Counting;
static COUNTING: AtomicBool = AtomicBool::new(false);
static ALLOCS: AtomicU64 = AtomicU64::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        if COUNTING.load(Ordering::Relaxed) {
            ALLOCS.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        if COUNTING.load(Ordering::Relaxed) {
            ALLOCS.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.realloc(p, l, n) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn a_mujoco_plant_cycle_allocates_nothing() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let text = std::fs::read_to_string(root.join("scenarios/menagerie-panda_nohand.toml")).unwrap();
    let sc: toml::Table = toml::from_str(&text).unwrap();
    let traj: scenario::trajectory::TrajectoryConfig = sc["trajectory"].clone().try_into().unwrap();
    let traj = scenario::trajectory::Trajectory::new(&traj).unwrap();
    let mut pc: PlantConfig = sc["plant"].clone().try_into().unwrap();
    pc.noise.q.kind = plant::config::NoiseKindConfig::Hp30;
    let spec = pc.arm_spec(&root.join("scenarios")).unwrap();
    let arm = spec.build::<7>().unwrap();
    let setup = PlantSetup::new(&pc, arm, &traj, 8.0, 1)
        .unwrap()
        .on(spec.engine(), &pc);
    assert!(matches!(setup.engine, dynamics::Engine::Mujoco(_)));
    dynamics::mujoco::testing::count_allocations();
    let mut sim = PlantSim::new(&setup);
    let change = sim
        .params()
        .with(&[("payload.mass", 2.0), ("payload.com_z", 0.05)])
        .unwrap();
    let hold = [0.5; 7];
    for _ in 0..100 {
        sim.measure();
        sim.advance(Some(&hold));
    }
    COUNTING.store(true, Ordering::SeqCst);
    let mj_before = dynamics::mujoco::testing::allocations();
    assert!(mj_before > 0, "MuJoCo's allocations are not being counted");
    let mut m11 = 0.0;
    for k in 0..3000 {
        if k == 1000 {
            sim.install(change);
        }
        let (m, _) = sim.measure();
        let cmd = if (2000..2030).contains(&k) {
            None
        } else {
            Some([0.5 + 1e-3 * m.q[0]; 7])
        };
        sim.advance(cmd.as_ref());
        m11 += sim.truth().m[(0, 0)];
    }
    COUNTING.store(false, Ordering::SeqCst);
    let n = ALLOCS.load(Ordering::SeqCst);
    let mj = dynamics::mujoco::testing::allocations() - mj_before;
    println!(
        "3000 MuJoCo plant cycles: {n} Rust and {mj} MuJoCo allocations \
         (MuJoCo's before them: {mj_before}; sum of M11 {m11:.3})"
    );
    assert!(m11.is_finite());
    assert_eq!((n, mj), (0, 0), "the MuJoCo plant cycle allocated");
}
