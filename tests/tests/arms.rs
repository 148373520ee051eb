//! Published robot descriptions load and simulate exactly: every chain `plant` reduces a URDF
//! tree to is checked against Pinocchio (`clients/python/pin_reference.py`), an independent
//! rigid-body library that reads the same file itself and locks the same joints at the same
//! values (`buildReducedModel`). Compared: the joint names in order, M(q) (CRBA, armature
//! included), N(q, q̇) (RNEA plus damping and Coulomb friction), q̈ (ABA), and 0.5 s of
//! `plant simulate` (the real binary) against Pinocchio's ABA integrated by the same RK4
//! (12 substeps: the xArm7's published damping needs 10 to stay stable).
//!
//! Pinocchio lives in the Python client's venv (`clients/python/setup.sh`, which `.ci/run` runs);
//! without it these tests fail with that instruction.

use dynamics::{ChainOptions, ChainSpec, Manipulator, Matrix, Vector};
use e2e::*;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

fn root() -> PathBuf {
    repo_root()
}

fn python() -> PathBuf {
    venv_python()
}

/// One reduction of one file, as the command line and the library both take it.
struct Case {
    file: &'static str,
    args: &'static [&'static str],
    opts: ChainOptions,
    joints: usize,
}

fn model(file: &str) -> PathBuf {
    root().join("models").join(file)
}

/// `plant describe --json` of the case (the real binary), written to `dir`.
fn describe(c: &Case, dir: &Path) -> (PathBuf, serde_json::Value) {
    let out = run(
        "plant describe",
        Command::new(bin("plant"))
            .args(["describe", "--json", "--model"])
            .arg(model(c.file))
            .args(c.args),
        Duration::from_secs(20),
    );
    assert!(
        out.status.success(),
        "{}: {}",
        c.file,
        String::from_utf8_lossy(&out.stderr)
    );
    let path = dir.join(format!(
        "{}{}.json",
        c.file.replace('/', "_"),
        c.args.join("").replace(['-', '=', ',', '.'], "_")
    ));
    std::fs::write(&path, &out.stdout).unwrap();
    (path, serde_json::from_slice(&out.stdout).unwrap())
}

fn reference(c: &Case, desc: &Path, extra: &[String]) -> serde_json::Value {
    let out = run(
        "pin_reference.py",
        Command::new(python())
            .arg(root().join("clients/python/pin_reference.py"))
            .arg(model(c.file))
            .arg(desc)
            .args(["--states", "25"])
            .args(extra),
        Duration::from_secs(120),
    );
    assert!(
        out.status.success(),
        "{}: {}",
        c.file,
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

fn floats(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap_or_else(|| panic!("not a number: {x}")))
        .collect()
}

/// The largest difference of the chain's M, N and q̈ from Pinocchio's over the states, each
/// relative to the size of Pinocchio's value (and at least 1).
fn compare<const N: usize>(c: &Case, spec: &ChainSpec, refj: &serde_json::Value) -> [f64; 3] {
    let chain = spec.build::<N>(dynamics::DEFAULT_GRAVITY).unwrap();
    let mut worst = [0.0f64; 3];
    for s in refj["states"].as_array().unwrap() {
        let q = Vector::<N>::from_column_slice(&floats(&s["q"]));
        let qd = Vector::<N>::from_column_slice(&floats(&s["qd"]));
        let tau = Vector::<N>::from_column_slice(&floats(&s["tau"]));
        let m_ref = Matrix::<N>::from_row_iterator(
            s["m"]
                .as_array()
                .unwrap()
                .iter()
                .flat_map(|r| floats(r).into_iter()),
        );
        let n_ref = Vector::<N>::from_column_slice(&floats(&s["n"]));
        let a_ref = Vector::<N>::from_column_slice(&floats(&s["qdd"]));
        let rel = |d: f64, r: f64| d / r.max(1.0);
        worst[0] = worst[0].max(rel((chain.mass(&q) - m_ref).abs().max(), m_ref.abs().max()));
        worst[1] = worst[1].max(rel(
            (chain.n_vec(&q, &qd) - n_ref).abs().max(),
            n_ref.abs().max(),
        ));
        worst[2] = worst[2].max(rel(
            (chain.forward(&q, &qd, &tau) - a_ref).abs().max(),
            a_ref.abs().max(),
        ));
    }
    // docs/arms.md: "below 1e-14 relative" (the worst seen 3.2e-15, on arm3's q̈)
    assert!(
        worst[0] < 1e-14 && worst[1] < 1e-14 && worst[2] < 1e-14,
        "{} {:?}: ΔM {:.1e} ΔN {:.1e} Δq̈ {:.1e} (relative)",
        c.file,
        c.args,
        worst[0],
        worst[1],
        worst[2]
    );
    worst
}

fn check(c: &Case) {
    let dir = tmp(&format!(
        "arms-{}{}",
        c.file.replace('/', "_"),
        c.args.join("").replace(['-', '=', ',', '.'], "_")
    ));
    let (desc_path, desc) = describe(c, &dir);
    let names: Vec<String> = desc["joints"]
        .as_array()
        .unwrap()
        .iter()
        .map(|j| j["name"].as_str().unwrap().to_string())
        .collect();
    assert_eq!(names.len(), c.joints, "{} {:?}", c.file, c.args);
    // The library reduces the file as the binary described it.
    let spec = ChainSpec::load(&model(c.file), &c.opts).unwrap();
    assert_eq!(spec.joint_names, names);
    // 0.5 s of torques: a slow swing on every joint, so the state moves through the model.
    let n = c.joints;
    let mut csv = plant::offline::header(n) + "\n";
    for k in 0..500 {
        let t = k as f64 * 1e-3;
        let row: Vec<String> = (0..n)
            .map(|j| format!("{}", (6.0 * t + j as f64).sin()))
            .collect();
        csv += &format!("{t},{}\n", row.join(","));
    }
    let torque = dir.join("torque.csv");
    std::fs::write(&torque, csv).unwrap();
    let q0: Vec<String> = (0..n)
        .map(|j| format!("{}", 0.1 * (j as f64 + 1.0).sin()))
        .collect();
    let q0 = q0.join(",");
    let refj = reference(
        c,
        &desc_path,
        &[
            "--torque".into(),
            torque.display().to_string(),
            "--q0".into(),
            q0.clone(),
            "--substeps".into(),
            "12".into(),
        ],
    );
    let ref_names: Vec<String> = refj["joints"]
        .as_array()
        .unwrap()
        .iter()
        .map(|j| j.as_str().unwrap().to_string())
        .collect();
    assert_eq!(
        ref_names, names,
        "Pinocchio's reduced model has other joints"
    );
    let worst = protocol::with_joints!(n, N => compare::<N>(c, &spec, &refj), else unreachable!());
    // The real binary's simulation against Pinocchio's ABA + RK4.
    let out = run(
        "plant simulate",
        Command::new(bin("plant"))
            .args(["simulate", "--substeps", "12", "--model"])
            .arg(model(c.file))
            .args(c.args)
            .arg("--torque")
            .arg(&torque)
            .arg(format!("--q0={q0}")),
        Duration::from_secs(60),
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    let rows: Vec<Vec<f64>> = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').skip(1).map(|x| x.parse().unwrap()).collect())
        .collect();
    let traj = refj["trajectory"].as_array().unwrap();
    assert_eq!(rows.len(), traj.len());
    let mut dq = 0.0f64;
    for (mine, theirs) in rows.iter().zip(traj) {
        let theirs = floats(theirs);
        for j in 0..n {
            dq = dq.max((mine[j] - theirs[j]).abs());
        }
    }
    let travel: f64 = (0..n)
        .map(|j| (rows.last().unwrap()[j] - rows[0][j]).abs())
        .fold(0.0, f64::max);
    assert!(
        travel > 0.05,
        "{}: the arm barely moved ({travel} rad)",
        c.file
    );
    // docs/arms.md: "within 1e-13 rad" (the worst seen 6.4e-14, the Kinova)
    assert!(
        dq < 1e-13,
        "{} {:?}: q differs from Pinocchio's by {dq:.1e} rad over 0.5 s",
        c.file,
        c.args
    );
    eprintln!(
        "{} {:?}: {} joints, ΔM {:.1e} ΔN {:.1e} Δq̈ {:.1e}, Δq over 0.5 s {dq:.1e} rad (travel {travel:.2} rad)",
        c.file, c.args, n, worst[0], worst[1], worst[2]
    );
}

fn lock(pairs: &[(&str, f64)]) -> std::collections::BTreeMap<String, f64> {
    pairs.iter().map(|(n, v)| (n.to_string(), *v)).collect()
}

#[test]
fn trees_with_fixed_frames_reduce_to_pinocchios_chain() {
    // The UR5's base, tool0 and ee_link frames, the Kinova's fixed fingers and end-effector
    // frame, the xArm7's and the UR10's frames: merged, nothing locked.
    for (file, joints) in [
        ("published/ur5.urdf", 6),
        ("published/ur10.urdf", 6),
        ("published/kinova_j2s6s200.urdf", 6),
        ("published/xarm7.urdf", 7),
        ("published/unitree_z1.urdf", 7),
    ] {
        check(&Case {
            file,
            args: &[],
            opts: ChainOptions::default(),
            joints,
        });
    }
}

#[test]
fn a_gripper_locked_shut_by_default_or_open_by_lock_reduces_to_pinocchios_chain() {
    // Default: the fingers are locked at 0 (closed); the Panda's joints carry damping 0.003.
    check(&Case {
        file: "published/franka_panda.urdf",
        args: &[],
        opts: ChainOptions::default(),
        joints: 7,
    });
    check(&Case {
        file: "published/franka_panda.urdf",
        args: &[
            "--lock",
            "panda_finger_joint1=0.04,panda_finger_joint2=0.04",
        ],
        opts: ChainOptions {
            lock: lock(&[("panda_finger_joint1", 0.04), ("panda_finger_joint2", 0.04)]),
            ..Default::default()
        },
        joints: 7,
    });
}

#[test]
fn a_prismatic_joint_in_the_chain_matches_pinocchio() {
    // tip = the left finger: the chain runs through the prismatic finger joint (8 joints); the
    // right finger is locked (it mimics the left one at 0).
    check(&Case {
        file: "published/franka_panda.urdf",
        args: &["--tip", "panda_leftfinger"],
        opts: ChainOptions {
            tip: Some("panda_leftfinger".into()),
            ..Default::default()
        },
        joints: 8,
    });
}

#[test]
fn a_nearer_tip_and_a_locked_chain_joint_match_pinocchio() {
    // tip = wrist_2_link: wrist 3 and beyond are locked and merged (5 joints).
    check(&Case {
        file: "published/ur5.urdf",
        args: &["--tip", "wrist_2_link"],
        opts: ChainOptions {
            tip: Some("wrist_2_link".into()),
            ..Default::default()
        },
        joints: 5,
    });
    // elbow locked at −1.2 on the way: the chain skips it (5 joints).
    check(&Case {
        file: "published/ur5.urdf",
        args: &["--lock", "elbow_joint=-1.2"],
        opts: ChainOptions {
            lock: lock(&[("elbow_joint", -1.2)]),
            ..Default::default()
        },
        joints: 5,
    });
}

#[test]
fn armature_matches_pinocchios() {
    check(&Case {
        file: "published/ur5.urdf",
        args: &["--armature", "0.1"],
        opts: ChainOptions {
            armature: dynamics::Armature::All(0.1),
            ..Default::default()
        },
        joints: 6,
    });
    check(&Case {
        file: "published/kinova_j2s6s200.urdf",
        args: &["--armature", "0.5,0.4,0.3,0.2,0.1,0.05"],
        opts: ChainOptions {
            armature: dynamics::Armature::PerJoint(vec![0.5, 0.4, 0.3, 0.2, 0.1, 0.05]),
            ..Default::default()
        },
        joints: 6,
    });
}

#[test]
fn damping_and_coulomb_friction_match_pinocchios() {
    // arm3: damping 0.2 / 0.1 and friction 0.1 on its joints, tilted axes, a fixed flange.
    check(&Case {
        file: "arm3.urdf",
        args: &[],
        opts: ChainOptions::default(),
        joints: 3,
    });
}

fn flagged(rows: &[Vec<String>], head: &[String], bit: u32) -> Vec<u64> {
    let (ik, ifl) = (
        head.iter().position(|h| h == "k").unwrap(),
        head.iter().position(|h| h == "flags").unwrap(),
    );
    rows.iter()
        .filter(|r| r[ifl].parse::<u32>().unwrap() & bit != 0)
        .map(|r| r[ik].parse().unwrap())
        .collect()
}

/// arm3 with joint 2's rating cut to 8 N·m (gravity alone needs more at the reference's
/// postures) and joint 1's range cut to ±0.2 rad (the reference goes to ±0.5): the plant clips
/// and flags, and the report counts exactly the flagged cycles from the first one, live (three
/// processes) and in lockstep.
#[test]
fn a_saturated_torque_and_a_joint_out_of_range_are_flagged_and_counted() {
    let dir = tmp("arms-saturation");
    let urdf = std::fs::read_to_string(model("arm3.urdf")).unwrap();
    let mut n = 0;
    let cut: String = urdf
        .lines()
        .map(|l| {
            if l.contains("<limit ") {
                n += 1;
                match n {
                    1 => l.replace(
                        r#"lower="-6.283" upper="6.283""#,
                        r#"lower="-0.2" upper="0.2""#,
                    ),
                    2 => l.replace(r#"effort="150""#, r#"effort="8""#),
                    _ => l.to_string(),
                }
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    assert_eq!(n, 3);
    std::fs::write(dir.join("arm3-cut.urdf"), cut).unwrap();
    let shipped = std::fs::read_to_string(root().join("scenarios/arm3-noisefree.toml")).unwrap();
    let dep = deployment("saturation");
    let text = shipped
        .replace("../models/arm3.urdf", "arm3-cut.urdf")
        .replace("effort_limit = false", "effort_limit = true")
        // the controller's own limit above the cut rating (by default it takes the rating
        // and clips first): the plant clips, and says so
        .replace("[controller]", "[controller]\ntorque_limit_nm = 1000.0")
        .replace(
            "duration_s = 8.0",
            &format!("duration_s = 2.0\ndeployment = \"{dep}\""),
        );
    let scen = scenario(&dir, "saturation", &text);
    let mut counts = Vec::new();
    for live in [false, true] {
        let out = dir.join(if live { "live" } else { "sim" });
        let o = if live {
            let mut m = spawn_monitor_run(&scen, &out, Duration::from_secs(60));
            m.wait()
        } else {
            run(
                "monitor sim",
                Command::new(bin("monitor"))
                    .args(["sim", "--no-plots"])
                    .arg(&scen)
                    .arg("--out")
                    .arg(&out),
                Duration::from_secs(60),
            )
        };
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let s = summary(&out);
        let head = signal_header(&out);
        let rows = signal_rows(&out);
        let body = &rows[..];
        for (key, bit) in [
            ("saturated", protocol::flags::SATURATED),
            ("out_of_range", protocol::flags::OUT_OF_RANGE),
        ] {
            let ks = flagged(body, &head, bit);
            let ev = &s["events"][key];
            assert!(
                ks.len() > 50,
                "{key} ({}): only {} flagged cycles",
                if live { "live" } else { "sim" },
                ks.len()
            );
            assert_eq!(ev["cycles"].as_u64(), Some(ks.len() as u64), "{key}: {ev}");
            assert_eq!(ev["first_k"].as_u64(), Some(ks[0]), "{key}: {ev}");
            counts.push(ks.len());
        }
        let report = std::fs::read_to_string(out.join("report.txt")).unwrap();
        assert!(
            report.contains("torque saturated") && report.contains("out of range"),
            "{report}"
        );
    }
    eprintln!(
        "saturated / out of range cycles: sim {:?}, live {:?}",
        &counts[..2],
        &counts[2..]
    );
}
