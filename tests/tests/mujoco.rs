//! MuJoCo as the plant engine, through the binaries: the two engines agree on published URDFs,
//! MJCF files go wherever a URDF goes, bad descriptions are refused before anything starts,
//! the controller tracks the Menagerie arms in MuJoCo with its defaults, and the Menagerie
//! Panda runs live as three processes as it does in lockstep.
//!
//! Built with `--features mujoco` (the README's test command); without it, the one test here
//! checks that a MuJoCo model is refused with the install command.

#[cfg(feature = "mujoco")]
use e2e::tmp;
use e2e::{bin, OutputWithin};
#[cfg(feature = "mujoco")]
use std::path::Path;
use std::path::PathBuf;
use std::process::Command;

fn root() -> PathBuf {
    e2e::repo_root()
}

#[cfg(not(feature = "mujoco"))]
#[test]
fn without_the_feature_an_mjcf_model_names_the_install_command() {
    let o = Command::new(bin("plant"))
        .args(["describe", "--model"])
        .arg(root().join("models/menagerie/panda_nohand.xml"))
        .output_within(60);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("clients/mujoco/install.sh") && err.contains("--features mujoco"),
        "{err}"
    );
}

/// A torque file of `n` joints, 1 s: 2 N·m sines, a phase per joint.
#[cfg(feature = "mujoco")]
fn torque_file(dir: &Path, n: usize) -> PathBuf {
    let mut s = String::from("t");
    for j in 1..=n {
        s.push_str(&format!(",tau{j}"));
    }
    s.push('\n');
    for i in 0..1000 {
        let t = i as f64 * 1e-3;
        s.push_str(&format!("{t:.3}"));
        for j in 0..n {
            s.push_str(&format!(",{:.6}", 2.0 * (3.0 * t + j as f64).sin()));
        }
        s.push('\n');
    }
    let p = dir.join(format!("tau{n}.csv"));
    std::fs::write(&p, s).unwrap();
    p
}

#[cfg(feature = "mujoco")]
fn simulate(model: &Path, torque: &Path, extra: &[&str]) -> Vec<Vec<f64>> {
    let o = Command::new(bin("plant"))
        .args(["simulate", "--model"])
        .arg(model)
        .arg("--torque")
        .arg(torque)
        .args(extra)
        .output_within(120);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout)
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect()
}

/// The published URDFs without dry friction (the built-in engine's Coulomb term and MuJoCo's
/// frictionloss constraint are different models): the same torque file for 1 s through the
/// built-in RK4 and through MuJoCo's URDF import and RK4, armature 0.1. The arms swing by
/// several radians; q agrees below 1e-11 rad (docs/arms.md; the worst seen 1.9e-13, the Panda on
/// an AMD EPYC, 5.3e-15 on another machine: the rounding of two libraries grows over the swing).
#[cfg(feature = "mujoco")]
#[test]
fn the_two_engines_agree_on_published_urdfs() {
    let dir = tmp("mj-engines");
    for (name, n) in [
        ("ur5", 6),
        ("ur10", 6),
        ("kinova_j2s6s200", 6),
        ("franka_panda", 7),
    ] {
        let model = root().join(format!("models/published/{name}.urdf"));
        let tau = torque_file(&dir, n);
        let a = simulate(&model, &tau, &["--armature", "0.1"]);
        let b = simulate(&model, &tau, &["--armature", "0.1", "--engine", "mujoco"]);
        assert_eq!((a.len(), b.len()), (1001, 1001), "{name}");
        let (mut dq, mut moved) = (0.0f64, 0.0f64);
        for (ra, rb) in a.iter().zip(&b) {
            for j in 1..=n {
                dq = dq.max((ra[j] - rb[j]).abs());
                moved = moved.max((ra[j] - a[0][j]).abs());
            }
        }
        println!("{name}: max |q_builtin − q_mujoco| {dq:.1e} rad over 1 s, motion {moved:.2} rad");
        assert!(dq < 1e-11, "{name}: {dq}");
        assert!(moved > 0.5, "{name}: the arm hardly moved ({moved} rad)");
    }
}

/// `plant describe`, `plant simulate` and `monitor scenario` take an MJCF file: the chain, the
/// welded fingers and the force limits of the WidowX 250 (its actuators' forcerange ±35 N·m),
/// what MuJoCo steps, and a scenario that loads.
#[cfg(feature = "mujoco")]
#[test]
fn mjcf_files_go_where_urdf_files_go() {
    let dir = tmp("mj-cli");
    let model = root().join("models/menagerie/wx250s.xml");
    let o = Command::new(bin("plant"))
        .args(["describe", "--json", "--model"])
        .arg(&model)
        .output_within(60);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let d: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let joints = d["joints"].as_array().unwrap();
    assert_eq!(joints.len(), 6);
    assert!(
        joints
            .iter()
            .all(|j| j["effort"] == 35.0 && j["armature"] == 0.1 && j["friction"] == 0.1),
        "{joints:?}"
    );
    let locked: Vec<&str> = d["locked"]
        .as_array()
        .unwrap()
        .iter()
        .map(|l| l["name"].as_str().unwrap())
        .collect();
    assert_eq!(locked, ["left_finger", "right_finger"]);
    assert_eq!(d["engine"]["name"], "MuJoCo 3.17.0");
    assert_eq!(d["engine"]["integrator"], "implicitfast");
    assert_eq!(d["engine"]["steps_per_ms"], 1);
    let notes = d["engine"]["notes"].to_string();
    assert!(
        notes.contains("7 actuator(s) are removed") && notes.contains("1 equality"),
        "{notes}"
    );
    // simulate: one row per period, finite
    let tau = torque_file(&dir, 6);
    let rows = simulate(&model, &tau, &[]);
    assert_eq!(rows.len(), 1001);
    assert!(rows.iter().flatten().all(|v| v.is_finite()));
    // scenario: written, and `monitor sim` runs it
    let scen = dir.join("wx.toml");
    let o = Command::new(bin("monitor"))
        .args(["scenario", "--model"])
        .arg(&model)
        .arg("--out")
        .arg(&scen)
        .output_within(60);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(&scen).unwrap();
    assert!(
        text.contains("wx250s.xml") && text.contains("scheme = \"mf\""),
        "{text}"
    );
}

/// A malformed MJCF, a free joint, a ball joint on the chain, an unknown engine and a lock
/// MuJoCo cannot hold: each refused with its reason, by `plant describe` and by `monitor sim`,
/// which writes nothing.
#[cfg(feature = "mujoco")]
#[test]
fn bad_mjcf_descriptions_are_refused_before_anything_starts() {
    let dir = tmp("mj-bad");
    let arm = |joint2: &str| {
        format!(
            "<mujoco><worldbody><body name=\"a\"><joint name=\"j1\" axis=\"0 0 1\"/>\
             <inertial mass=\"1\" pos=\"0 0 0.1\" diaginertia=\"0.01 0.01 0.01\"/>\
             <body name=\"b\" pos=\"0 0 0.2\">{joint2}<inertial mass=\"1\" pos=\"0 0 0.1\" diaginertia=\"0.01 0.01 0.01\"/>\
             </body></body></worldbody></mujoco>"
        )
    };
    let cases: [(&str, String, &[&str], &str); 5] = [
        ("malformed", "<mujoco><worldbody><body>".into(), &[], "could not load"),
        (
            "free",
            arm("<joint name=\"j2\" axis=\"0 1 0\"/>").replace(
                "</worldbody>",
                "<body name=\"box\" pos=\"1 0 0\"><freejoint/><geom type=\"box\" size=\"0.1 0.1 0.1\"/></body></worldbody>",
            ).to_string(),
            &[],
            "free joint",
        ),
        ("ball", arm("<joint name=\"j2\" type=\"ball\"/>"), &[], "ball joint"),
        ("engine", arm("<joint name=\"j2\" axis=\"0 1 0\"/>"), &["--engine", "bullet"], "expected \"builtin\" or \"mujoco\""),
        ("lock", arm("<joint name=\"j2\" axis=\"0 1 0\"/>"), &["--lock", "j2=0.3"], "reference posture"),
    ];
    for (name, xml, extra, why) in cases {
        let f = dir.join(format!("{name}.xml"));
        std::fs::write(&f, xml).unwrap();
        let o = Command::new(bin("plant"))
            .args(["describe", "--model"])
            .arg(&f)
            .args(extra)
            .output_within(60);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{name}: {err}");
        assert!(err.contains(why), "{name}: {err}");
    }
    // a scenario naming the malformed file: monitor sim refuses it and writes nothing
    let scen = dir.join("bad.toml");
    std::fs::write(
        &scen,
        "duration_s = 1.0\n[plant]\nmodel = \"malformed.xml\"\n[controller]\nscheme = \"mf\"\n\
         [[trajectory.joints]]\nvias = [0.0, 0.1]\ndurations = [1.0]\n",
    )
    .unwrap();
    let out = dir.join("bad-run");
    let o = Command::new(bin("monitor"))
        .arg("sim")
        .arg(&scen)
        .arg("--out")
        .arg(&out)
        .output_within(60);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("malformed.xml") && err.contains("could not load"),
        "{err}"
    );
    assert!(!out.exists(), "a refused scenario left {}", out.display());
}

/// max |e| after the scenario's judge time, worst joint, and the saturated cycles, from a
/// `monitor sim` of `text`.
#[cfg(feature = "mujoco")]
fn sim_max(dir: &Path, name: &str, text: &str) -> (f64, bool) {
    let scen = dir.join(format!("{name}.toml"));
    std::fs::write(&scen, text).unwrap();
    let out = dir.join(name);
    let o = Command::new(bin("monitor"))
        .args(["sim", "--no-plots"])
        .arg(&scen)
        .arg("--out")
        .arg(&out)
        .output_within(300);
    assert!(
        o.status.success(),
        "{name}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let s = e2e::summary(&out);
    let t = &s["tracking"];
    let max = t["overall"]["max"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap_or(f64::INFINITY))
        .fold(0.0f64, f64::max);
    (max, t["diverged"].as_bool().unwrap_or(false))
}

/// The five Menagerie arms in MuJoCo, lockstep, with `monitor scenario`'s scenarios (no
/// controller setting but the scheme): where computed torque with the true model tracks within
/// 0.005 rad, mf with its defaults does too, noise-free and with 1 mrad of white q noise; no
/// case diverges.
#[cfg(feature = "mujoco")]
#[test]
fn the_controller_tracks_the_menagerie_arms_in_mujoco_with_its_defaults() {
    let dir = tmp("mj-track");
    let mut feasible = 0;
    for arm in [
        "panda_nohand",
        "wx250s",
        "so101",
        "omy_3m",
        "flexiv_rizon4s",
    ] {
        let shipped =
            std::fs::read_to_string(root().join(format!("scenarios/menagerie-{arm}.toml")))
                .unwrap();
        let model = root().join(format!("models/menagerie/{arm}.xml"));
        let base = shipped.replace(
            &format!("model = \"../models/menagerie/{arm}.xml\""),
            &format!("model = {:?}", model.display().to_string()),
        );
        assert!(
            base.contains(&model.display().to_string()),
            "{arm}: the scenario's model line moved"
        );
        let n = base.matches("[[trajectory.joints]]").count();
        for noise in [false, true] {
            let with_noise = |t: &str| {
                if noise {
                    let rms = vec!["0.001"; n].join(", ");
                    t.replace(
                        "[controller]",
                        &format!(
                            "[plant.noise.q]\nkind = \"white\"\nrms = [{rms}]\n\n[controller]"
                        ),
                    )
                } else {
                    t.to_string()
                }
            };
            let tag = if noise { "1mrad" } else { "clean" };
            let (mf, mf_div) = sim_max(&dir, &format!("{arm}-mf-{tag}"), &with_noise(&base));
            let ct_text = base.replace("scheme = \"mf\"", "scheme = \"computed-torque\"");
            let (ct, ct_div) = sim_max(&dir, &format!("{arm}-ct-{tag}"), &with_noise(&ct_text));
            println!("{arm} ({tag}): mf {mf:.5} rad, computed torque {ct:.5} rad");
            assert!(!mf_div && mf.is_finite(), "{arm} ({tag}): mf diverged");
            if ct < 0.005 && !ct_div {
                feasible += 1;
                assert!(
                    mf < 0.005,
                    "{arm} ({tag}): mf {mf} where computed torque {ct}"
                );
            }
        }
    }
    assert!(
        feasible >= 5,
        "computed torque tracked only {feasible} of 10 cases"
    );
}

/// The Menagerie Panda live as three processes, with a 2 kg payload sent to the running plant
/// at 1.5 s: the change is acknowledged with its k and tracked through; the plant's step time
/// is a histogram of the report, one step for each cycle a command arrived; every row, every
/// column to the printed digit, is the lockstep's that follows the run (`monitor sim --as-run`:
/// its misses, the change at its k), misses or not; the replay of the recording gives every
/// command again. A run without a miss is also the plain lockstep's up to the change, and
/// tracks within 0.005 rad as the lockstep does, checked when one of 3 tries has none.
#[cfg(feature = "mujoco")]
#[test]
fn the_menagerie_panda_runs_live_in_mujoco_as_in_lockstep() {
    let _rt = e2e::rt_exclusive();
    let dir = tmp("mj-live");
    let model = root().join("models/menagerie/panda_nohand.xml");
    let dep = format!("mjl{}", std::process::id());
    let text = std::fs::read_to_string(root().join("scenarios/menagerie-panda_nohand.toml"))
        .unwrap()
        .replace("model = \"../models/menagerie/panda_nohand.xml\"", &format!("model = {:?}", model.display().to_string()))
        .replace("duration_s = 8.0", &format!("duration_s = 3.0\ndeployment = \"{dep}\""))
        + "\n[[timeline]]\nt = 1.5\nset = { \"payload.mass\" = 2.0, \"payload.com_z\" = 0.05, \"payload.ixx\" = 0.002, \"payload.iyy\" = 0.002, \"payload.izz\" = 0.002 }\n";
    assert!(
        text.contains(&dep) && text.contains(&model.display().to_string()),
        "the scenario's lines moved"
    );
    let scen = dir.join("panda.toml");
    std::fs::write(&scen, &text).unwrap();
    let sim = Command::new(bin("monitor"))
        .args(["sim", "--no-plots"])
        .arg(&scen)
        .arg("--out")
        .arg(dir.join("sim"))
        .output_within(300);
    assert!(
        sim.status.success(),
        "{}",
        String::from_utf8_lossy(&sim.stderr)
    );
    let b = e2e::signal_rows(&dir.join("sim"));
    assert_eq!(b.len(), 3000);
    // tracked through the payload: the worst error after the change, in lockstep (a live run
    // with misses applied stale torques; it is held to the figure when it has none)
    let worst_max = |d: &std::path::Path| {
        e2e::summary(d)["tracking"]["overall"]["max"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .fold(0.0, f64::max)
    };
    let lockstep_max = worst_max(&dir.join("sim"));
    assert!(
        lockstep_max < 0.005,
        "max |e| {lockstep_max} through the payload"
    );
    let mut misses_seen = Vec::new();
    for attempt in 0..3 {
        let live_dir = dir.join(format!("live{attempt}"));
        let live = Command::new(bin("monitor"))
            .args(["run", "--no-plots"])
            .arg(&scen)
            .arg("--out")
            .arg(&live_dir)
            .output_within(120);
        assert!(
            live.status.success(),
            "{}",
            String::from_utf8_lossy(&live.stderr)
        );
        let report = std::fs::read_to_string(live_dir.join("report.txt")).unwrap();
        // the change, acknowledged with its k (the launcher sends it at 1.5 s by its own clock:
        // it holds a few cycles either side)
        let ack: u64 = report
            .lines()
            .skip_while(|l| !l.starts_with("parameter changes"))
            .nth(1)
            .and_then(|l| l.trim().strip_prefix("k = "))
            .and_then(|l| l.split_whitespace().next())
            .and_then(|k| k.parse().ok())
            .unwrap_or_else(|| panic!("no acknowledged change in {report}"));
        assert!(
            (1450..1600).contains(&ack),
            "change acknowledged at k = {ack}"
        );
        // Every row, through any miss and the change at the k it was acknowledged, is the
        // lockstep's that follows the run (MuJoCo steps the same model in both).
        let followed = dir.join(format!("as-run{attempt}"));
        e2e::sim_as_run(&scen, &live_dir, &followed);
        let (rows, missed) = e2e::same_rows(&live_dir, &followed, "as run");
        assert_eq!(rows, 3000);
        let misses = e2e::summary(&live_dir)["deadline_misses"]["count"]
            .as_u64()
            .unwrap();
        assert_eq!(
            missed as u64, misses,
            "the rows' MISSED flags and the report's count"
        );
        // the plant's step time, measured in the run: one for every cycle a command arrived
        let step = report
            .lines()
            .find(|l| l.trim_start().starts_with("plant_step"))
            .unwrap_or_else(|| panic!("no plant_step in {report}"));
        let count: u64 = step.split_whitespace().nth(1).unwrap().parse().unwrap();
        assert_eq!(count + misses, 3000, "{step}");
        println!("{step}");
        // replay: every answered command again
        let o = Command::new(bin("monitor"))
            .arg("replay")
            .arg(&live_dir)
            .output_within(120);
        let out = String::from_utf8_lossy(&o.stdout);
        assert!(
            o.status.success(),
            "replay: {out}{}",
            String::from_utf8_lossy(&o.stderr)
        );
        let num = |key: &str| -> u64 {
            out.split(key)
                .next()
                .and_then(|a| a.rsplit(' ').next())
                .and_then(|n| n.parse().ok())
                .unwrap_or_else(|| panic!("{key:?} in {out}"))
        };
        assert_eq!(num(" differ"), 0, "{out}");
        assert_eq!(num(" commands compared"), num(" answered cycles"), "{out}");
        assert!(num(" commands compared") + misses >= 3000, "{out}");
        eprintln!("attempt {attempt}: all {rows} rows as run, {misses} misses");
        misses_seen.push(misses);
        if misses > 0 {
            continue;
        }
        // Without a miss, the rows before the change are the plain lockstep's too (it applies
        // the change at the scenario's t, the launcher at the k it was acknowledged).
        assert!(
            worst_max(&live_dir) < 0.005,
            "max |e| {} through the payload",
            worst_max(&live_dir)
        );
        let a = e2e::signal_rows(&live_dir);
        let clean = (ack as usize).min(1500);
        for (ra, rb) in a[..clean].iter().zip(&b) {
            assert_eq!(ra, rb, "plain lockstep: at t = {}", ra[0]);
        }
        eprintln!("and the first {clean} rows the plain lockstep's");
        return;
    }
    // every try was compared whole through its misses; the plain lockstep's identity with the
    // followed one without misses is held by the lockstep's as_run unit tests
    eprintln!("no run without a miss in 3 tries ({misses_seen:?} misses): compared as run only");
}
