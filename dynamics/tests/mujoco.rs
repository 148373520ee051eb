//! MuJoCo's compiled model against the chain converted from it, and a URDF through MuJoCo's
//! import against the built-in chain: M(q) and N(q, q̇) at random states.
#![cfg(feature = "mujoco")]

use dynamics::mujoco::{prepare_mjcf, prepare_urdf, MjSim};
use dynamics::{ChainOptions, ChainSpec, Manipulator, Vector};
use std::path::{Path, PathBuf};
use std::sync::Arc;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// A deterministic pseudo-random stream in [-1, 1).
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((self.0 >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }
}

/// The largest relative difference of M and N over 20 random states. MuJoCo's N holds the
/// viscous damping (in qfrc_passive) but not the dry friction, which is a constraint force
/// there: the chain's Coulomb term is left out of its side.
fn compare<const N: usize>(chain: &ChainSpec, sim: &mut MjSim<N>, gravity: [f64; 3]) -> (f64, f64) {
    let c = chain.build::<N>(gravity).unwrap();
    let mut rng = Lcg(7);
    let (mut em, mut en) = (0.0f64, 0.0f64);
    for _ in 0..20 {
        let q = Vector::<N>::from_fn(|_, _| rng.next() * 1.5);
        let qd = Vector::<N>::from_fn(|_, _| rng.next() * 2.0);
        sim.set_state(&q, &qd);
        let (m, n) = sim.truth();
        let coulomb = Vector::<N>::from_fn(|i, _| c.links[i].friction * dynamics::sign0(qd[i]));
        let (mc, nc) = (c.mass(&q), c.n_vec(&q, &qd) - coulomb);
        em = em.max((m - mc).abs().max() / mc.abs().max());
        en = en.max((n - nc).abs().max() / nc.abs().max().max(1e-300));
    }
    (em, en)
}

#[test]
fn menagerie_chains_equal_mujoco_to_rounding() {
    for f in [
        "panda_nohand",
        "wx250s",
        "so101",
        "omy_3m",
        "flexiv_rizon4s",
    ] {
        let path = root().join(format!("models/menagerie/{f}.xml"));
        let (chain, prep) = prepare_mjcf(&path, &ChainOptions::default()).unwrap();
        let prep = Arc::new(prep);
        let g = prep.gravity();
        let n = chain.joints();
        let (em, en) = protocol::with_joints!(n, N => {
            let mut s = MjSim::<N>::new(&prep, &Vector::zeros(), &Vector::zeros(), 0);
            compare::<N>(&chain, &mut s, g)
        }, else panic!("{n}"));
        println!(
            "{f}: {n} joints, substeps {}, {}, M {em:.2e} N {en:.2e}; {:?}",
            prep.substeps, prep.integrator, prep.notes
        );
        assert!(em < 1e-14 && en < 1e-14, "{f}: M {em:e} N {en:e}");
    }
}

/// The six published URDFs through MuJoCo's own URDF import, reduced to the chain the built-in
/// engine reduces them to, with armature 0.1: M and N at 20 random states below 1e-14 relative
/// (docs/arms.md; the worst seen 2.5e-15).
#[test]
fn published_urdfs_in_mujoco_equal_the_built_in_chain() {
    let dir = root().join("models/published");
    let mut names: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "urdf"))
        .collect();
    names.sort();
    assert_eq!(names.len(), 6, "{names:?}");
    for path in names {
        let opts = ChainOptions {
            armature: dynamics::Armature::All(0.1),
            ..ChainOptions::default()
        };
        let chain = ChainSpec::load(&path, &opts).unwrap();
        let g = dynamics::DEFAULT_GRAVITY;
        let prep = Arc::new(prepare_urdf(&path, &chain, g).unwrap());
        let n = chain.joints();
        let (em, en) = protocol::with_joints!(n, N => {
            let mut s = MjSim::<N>::new(&prep, &Vector::zeros(), &Vector::zeros(), 4);
            compare::<N>(&chain, &mut s, g)
        }, else panic!("{n}"));
        println!(
            "{}: {n} joints, M {em:.2e} N {en:.2e}; {:?}",
            path.display(),
            prep.notes
        );
        assert!(
            em < 1e-14 && en < 1e-14,
            "{}: M {em:e} N {en:e}",
            path.display()
        );
    }
}

/// A payload and joint parameters hot-swapped into MuJoCo's model give the M and N of the
/// chain with the same parameters: 2 kg at 5 cm with its inertia on the Panda's last body,
/// joint 2's armature +0.5 and joint 7's damping ×3.
#[test]
fn hot_swapped_parameters_reach_mujocos_model() {
    let path = root().join("models/menagerie/panda_nohand.xml");
    let (chain, prep) = prepare_mjcf(&path, &ChainOptions::default()).unwrap();
    let prep = Arc::new(prep);
    let g = prep.gravity();
    let mut c = chain.build::<7>(g).unwrap();
    let names = c.param_names();
    for (name, v) in [
        ("payload.mass", 2.0),
        ("payload.com_x", 0.01),
        ("payload.com_z", 0.05),
        ("payload.ixx", 0.003),
        ("payload.iyy", 0.002),
        ("payload.izz", 0.001),
        ("payload.ixy", 0.0002),
        ("joint2.armature", 0.6),
        ("joint7.damping", 3.0),
    ] {
        let i = names.iter().position(|n| *n == name).unwrap();
        c.set_param_unchecked(i, v);
    }
    c.validate().unwrap();
    let mut s = MjSim::<7>::new(&prep, &Vector::zeros(), &Vector::zeros(), 0);
    let before = {
        s.set_state(&Vector::repeat(0.3), &Vector::zeros());
        s.truth().0
    };
    s.set_payload(&c.payload);
    s.set_joints(&c.links);
    let mut spec = chain.clone();
    spec.links = c.links.to_vec();
    let (em, en) = {
        // compare() builds the chain from a spec: carry the payload in by hand
        let mut rng = Lcg(11);
        let (mut em, mut en) = (0.0f64, 0.0f64);
        for _ in 0..20 {
            let q = Vector::<7>::from_fn(|_, _| rng.next() * 1.5);
            let qd = Vector::<7>::from_fn(|_, _| rng.next() * 2.0);
            s.set_state(&q, &qd);
            let (m, n) = s.truth();
            let coulomb = Vector::<7>::from_fn(|i, _| c.links[i].friction * dynamics::sign0(qd[i]));
            let (mc, nc) = (c.mass(&q), c.n_vec(&q, &qd) - coulomb);
            em = em.max((m - mc).abs().max() / mc.abs().max());
            en = en.max((n - nc).abs().max() / nc.abs().max());
        }
        (em, en)
    };
    s.set_state(&Vector::repeat(0.3), &Vector::zeros());
    let after = s.truth().0;
    println!(
        "payload and joints: M {em:.2e} N {en:.2e}; M22 {:.4} → {:.4}",
        before[(1, 1)],
        after[(1, 1)]
    );
    assert!(
        after[(1, 1)] > before[(1, 1)] + 0.5,
        "the armature did not reach MuJoCo"
    );
    assert!(em < 1e-14 && en < 1e-14, "M {em:e} N {en:e}");
}

/// Joints without names, a welded body between two moving ones, a joint away from its body's
/// origin and a non-zero reference posture: the chain still equals MuJoCo.
#[test]
fn unnamed_joints_welded_bodies_and_offsets_are_read_as_mujoco_compiles_them() {
    let xml = r#"<mujoco><option timestep="0.0005"/><worldbody>
      <body pos="0 0 0.1"><joint axis="0 0 1" ref="0.3"/>
        <inertial mass="2" pos="0.1 0 0" diaginertia="0.02 0.03 0.04"/>
        <body name="bracket" pos="0.2 0 0" euler="0.3 0 0">
          <inertial mass="0.5" pos="0 0.05 0" diaginertia="0.001 0.002 0.002"/>
          <body pos="0 0 0.1" quat="0.9 0.1 0.2 0.3"><joint axis="0 1 0" pos="0.05 0 0" armature="0.2" damping="0.7"/>
            <inertial mass="1" pos="0.2 0 0" quat="1 0.2 0 0" diaginertia="0.01 0.02 0.025"/>
            <body pos="0.3 0 0"><joint type="slide" axis="1 0 0"/>
              <inertial mass="0.3" pos="0 0 0" diaginertia="0.001 0.001 0.001"/>
            </body>
          </body>
        </body>
      </body></worldbody></mujoco>"#;
    let dir = std::env::temp_dir().join(format!("ramp-mj-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("unnamed.xml");
    std::fs::write(&path, xml).unwrap();
    let (chain, prep) = prepare_mjcf(&path, &ChainOptions::default()).unwrap();
    assert_eq!(chain.joints(), 3);
    assert_eq!(prep.substeps, 2, "0.5 ms divides 1 ms");
    let prep = Arc::new(prep);
    let g = prep.gravity();
    let mut s = MjSim::<3>::new(&prep, &Vector::zeros(), &Vector::zeros(), 0);
    let (em, en) = compare::<3>(&chain, &mut s, g);
    println!("unnamed: M {em:.2e} N {en:.2e}");
    assert!(em < 1e-14 && en < 1e-14, "M {em:e} N {en:e}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A simulation driven unstable (a torque of 1e200 N·m) makes MuJoCo warn: the warning is
/// counted with its text, not printed from the step and not appended to `MUJOCO_LOG.TXT` in
/// the working folder, as MuJoCo's own handler does.
#[test]
fn an_unstable_simulation_is_counted_not_printed_nor_logged_to_a_file() {
    let log = std::env::current_dir().unwrap().join("MUJOCO_LOG.TXT");
    let before = std::fs::metadata(&log).ok().map(|m| m.len());
    let (chain, prep) = prepare_mjcf(
        &root().join("models/menagerie/so101.xml"),
        &ChainOptions::default(),
    )
    .unwrap();
    assert_eq!(chain.joints(), 6);
    let prep = Arc::new(prep);
    let mut s = MjSim::<6>::new(&prep, &Vector::zeros(), &Vector::zeros(), 0);
    assert_eq!(
        dynamics::mujoco::warnings().0,
        0,
        "no warning before the torque"
    );
    for _ in 0..3 {
        s.step(&Vector::<6>::from_element(1e200));
    }
    let (n, first) = dynamics::mujoco::warnings();
    let first = first.unwrap_or_default();
    println!("{n} warning(s), the first: {first}");
    assert!(n >= 1, "MuJoCo gave no warning");
    assert!(first.contains("unstable"), "{first:?}");
    let line = dynamics::mujoco::warnings_line("plant").unwrap();
    assert!(line.starts_with("plant: MuJoCo warned "), "{line}");
    assert_eq!(
        std::fs::metadata(&log).ok().map(|m| m.len()),
        before,
        "{} was written",
        log.display()
    );
}
