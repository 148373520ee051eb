//! The joint scale the controller finds from its own first second of estimates (the geometric
//! mean of the raw solve's diagonal over the windows that determined M̄ in full), against the
//! true diagonal of M(q0), on every shipped arm: the paper's, the hand-written 3-joint, Panda and
//! UR5 models, and the six published descriptions (armature 0.1 per joint, as they ship), each
//! with the controller its scenario ships (mf). It sets mf's default `m_factor` (the second
//! test); the gains, step bounds and floor still follow `initial_m`.
//!
//! The hand-written UR5 is run with armature 0.1 as well. Without it, its last two wrist joints
//! (0.0038 and 0.00013 kg·m² about their axes, beside 2.6 at the shoulder) are found at ×2.1
//! and ×22: a wrist that light is below what the window resolves.

use monitor::{scenario, signals, study::lockstep};
use std::path::Path;

#[test]
fn the_found_scale_is_within_a_factor_2_of_diag_m_q0_on_every_shipped_arm() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .join("scenarios");
    let mut worst: (f64, String) = (1.0, String::new());
    let mut outside = Vec::new();
    for name in [
        "paper-nominal-noisefree",
        "paper-nominal-hp30",
        "arm3-noisefree",
        "panda-noisefree",
        "ur5-noisefree",
        "published-franka_panda",
        "published-kinova_j2s6s200",
        "published-unitree_z1",
        "published-ur10",
        "published-ur5",
        "published-xarm7",
    ] {
        let path = dir.join(format!("{name}.toml"));
        let mut f = scenario::Scenario::load(&path).unwrap();
        f.duration_s = f.duration_s.min(2.0);
        if name == "ur5-noisefree" {
            f.plant.armature = Some(::scenario::ArmatureConfig::All(0.1));
        }
        let p = scenario::prepare_parsed(&path, f).unwrap();
        let r = lockstep::run(&p);
        let found = r
            .found_scale
            .unwrap_or_else(|| panic!("{name}: no scale found in the first second"));
        let first = &r.rows[0];
        let n = first.joints;
        assert_eq!(found.len(), n, "{name}");
        for (j, s) in found.iter().enumerate() {
            let truth = first.m[signals::tri(n, j, j)];
            let ratio = s / truth;
            eprintln!(
                "{name} joint {}: found {s:.4}, M(q0) {truth:.4}, ratio {ratio:.2}",
                j + 1
            );
            if !(0.5..=2.0).contains(&ratio) {
                outside.push(format!(
                    "{name} joint {}: found {s}, diag M(q0) {truth} (×{ratio:.2})",
                    j + 1
                ));
            }
            let off = ratio.max(1.0 / ratio);
            if off > worst.0 {
                worst = (off, format!("{name} joint {}", j + 1));
            }
        }
    }
    eprintln!("worst: ×{:.2} at {}", worst.0, worst.1);
    assert!(outside.is_empty(), "{outside:#?}");
}

/// mf's default `m_factor = "auto"` is decided from the found scale when the time-delay N̄ takes
/// over (1 s): 1 on the published arms as they ship (armature 0.1: every joint's found inertia
/// well above the eigenvalue floor's 0.05 kg·m²), 0.5 on the same arms at armature 0.02 (a
/// wrist then near the floor), and none for the paper's window N̄.
#[test]
fn the_default_m_factor_follows_the_found_scale() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .join("scenarios");
    let run = |name: &str, armature: Option<f64>, duration_s: f64| {
        let path = dir.join(format!("{name}.toml"));
        let mut f = scenario::Scenario::load(&path).unwrap();
        f.duration_s = duration_s;
        f.judge_after_s = 0.5;
        if let Some(a) = armature {
            f.plant.armature = Some(::scenario::ArmatureConfig::All(a));
        }
        lockstep::run(&scenario::prepare_parsed(&path, f).unwrap())
    };
    for name in ["published-franka_panda", "published-xarm7", "published-ur5"] {
        let shipped = run(name, None, 1.2);
        let found = shipped.found_scale.clone().expect(name);
        let margin = found.iter().fold(f64::INFINITY, |m, f| m.min(f / 0.05));
        assert!(margin >= 2.0, "{name}: margin {margin} ({found:?})");
        assert_eq!(shipped.m_factor, Some(1.0), "{name} as shipped");
        let light = run(name, Some(0.02), 1.2);
        let found = light.found_scale.clone().expect(name);
        let margin = found.iter().fold(f64::INFINITY, |m, f| m.min(f / 0.05));
        assert!(margin <= 1.0, "{name} at 0.02: margin {margin} ({found:?})");
        assert_eq!(light.m_factor, Some(0.5), "{name} at armature 0.02");
    }
    // before the TDE takes over nothing is decided; the paper's window N̄ has no factor
    assert!(run("published-ur5", None, 1.2).m_factor.is_some());
    assert_eq!(
        run("published-ur5", None, 0.9).m_factor,
        None,
        "decided before after_s"
    );
    assert_eq!(run("paper-nominal-noisefree", None, 1.2).m_factor, None);
}
