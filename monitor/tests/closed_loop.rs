//! Closed-loop lockstep runs of every shipped scenario (the plant and controller libraries, the
//! cycle of docs/design.md §1, deterministic for the file's seed): the paper's scheme tracks within a stated bound,
//! its M̄ follows M(q) after each payload change, and it beats PID without a model on the same
//! task. A sign error in the law or a disconnected estimator fails here.
//!
//! Most bounds are the seed-1 figures of this code (`monitor sim scenarios/NAME.toml`) with a
//! margin of about 1.5–2×, written beside each assertion: they catch a regression, not a claim.
//! The claims are held apart: the README's 10-seed hp30 figures at their printed precision and
//! the paper's bounds on them ([`the_readme_hp30_means_over_ten_seeds_are_what_ten_seeds_give`]);
//! the baselines against a hand-derived case in `controller/tests/baselines.rs`.

use controller::Scheme;
use monitor::metrics::{self, TrackingSummary};
use monitor::{scenario, study::lockstep};
use std::path::{Path, PathBuf};

fn file(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .join("scenarios")
        .join(format!("{name}.toml"))
}

/// Tracking of `name` with its own controller, and with PID (M̄ = I, N̄ = 0) instead.
fn run(name: &str) -> (TrackingSummary, TrackingSummary) {
    let path = file(name);
    let track = |scheme: Option<Scheme>| {
        let mut f = scenario::Scenario::load(&path).unwrap();
        if let Some(s) = scheme {
            f.controller = f.controller.with_scheme(s);
        }
        let p = scenario::prepare_parsed(&path, f).unwrap();
        let r = lockstep::run(&p);
        let ks: Vec<u64> = r.changes.iter().map(|c| c.0).collect();
        assert_eq!(r.rows.len() as u64, p.cycles);
        metrics::tracking(&r.rows, p.file.judge_after_s, &ks, 0.004)
    };
    (track(None), track(Some(Scheme::Pid)))
}

fn check(name: &str, bound: f64, vs_pid: f64) -> TrackingSummary {
    let (mf, pid) = run(name);
    let (e, e_pid) = (mf.overall.worst_max(), pid.overall.worst_max());
    eprintln!(
        "{name}: max |e| {e:.5} rad (PID {e_pid:.5}), M̄ rel. err RMS {:.3}",
        mf.m_rel_err_rms
    );
    assert!(!mf.diverged, "{name} diverged");
    assert!(e < bound, "{name}: max |e| {e} ≥ {bound}");
    assert!(
        e < vs_pid * e_pid,
        "{name}: {e} is not below {vs_pid} × PID's {e_pid}"
    );
    mf
}

#[test]
fn noise_free_scenarios_track_well_below_pid() {
    // seed-1 max |e|: nominal 0.0025, initial condition 0.0022 (after 1 s), payload 0.0094
    // (a single-run maximum: another rounding of the same least squares moves it to about
    // 0.006, RESULTS.md); PID without a model: 0.034 / 0.056 / 0.142.
    // PID has the scale commissioning found (not M̄ = I): 0.019 / 0.032 / 0.023 at seed 1.
    // The paper's form noise-free at seed 1: nominal 0.0043 (the independent reference
    // simulation of docs/design.md: 0.0020; its payload 0.0047, initial condition 0.0050).
    let nominal = check("paper-nominal-noisefree", 0.005, 0.3);
    check("paper-initial-condition-noisefree", 0.006, 0.3);
    let payload = check("paper-payload-noisefree", 0.015, 0.4);
    // Without noise the estimate is close to the truth: RMS of ‖M̄ − M‖/‖M‖ within 15 %
    // (0.110 at seed 1, the paper's form: RESULTS.md's paper-nominal none mf row; the
    // velocity form's is 0.057).
    assert!(nominal.m_rel_err_rms < 0.15, "{}", nominal.m_rel_err_rms);
    // M̄11 follows each payload step (+4.1 at 2 s, −3.0 at 5 s): 50 % in 0.20 / 0.11 s and
    // 90 % in 0.35 / 0.18 s at seed 1.
    assert_eq!(payload.changes.len(), 2);
    for c in &payload.changes {
        let t50 = c.m11_t50_s.expect("M̄11 reached half the jump");
        let t90 = c.m11_t90_s.expect("M̄11 reached 90 % of the jump");
        assert!(
            t50 < 0.35 && t90 < 0.6,
            "change at {}: {t50} / {t90} s",
            c.t_s
        );
    }
}

/// The paper's own scheme on a shipped noisy scenario: the position regressor, T = 0.2 s.
fn paper_scheme(name: &str, noise: Option<&str>) -> TrackingSummary {
    let path = file(name);
    let mut f = scenario::Scenario::load(&path).unwrap();
    f.controller = f
        .controller
        .with("regressor = \"position\"\nwindow_s = 0.2")
        .unwrap();
    if let Some(n) = noise {
        let kind: plant::config::NoiseKindConfig =
            toml::Value::String(n.into()).try_into().unwrap();
        f.plant.noise.q.kind = kind;
        f.plant.noise.tau.kind = kind;
    }
    let p = scenario::prepare_parsed(&path, f).unwrap();
    let r = lockstep::run(&p);
    let ks: Vec<u64> = r.changes.iter().map(|c| c.0).collect();
    metrics::tracking(&r.rows, p.file.judge_after_s, &ks, 0.004)
}

#[test]
fn hp30_scenarios_track_and_beat_pid() {
    // The shipped hp30 scenarios use the velocity regressor, T = 0.05 s. Seed-1 max
    // |e|: nominal 0.00118, initial condition 0.00086, payload 0.00392 (10-seed means in
    // RESULTS.md: 0.0012 / 0.0010 / 0.0038; the target < 0.004 each, worst < 0.006).
    // PID 0.034 / 0.056 / 0.142.
    // PID with the found scale: 0.019 / 0.033 / 0.023 at seed 1.
    let nominal = check("paper-nominal-hp30", 0.0025, 0.1);
    check("paper-initial-condition-hp30", 0.0025, 0.1);
    let payload = check("paper-payload-hp30", 0.006, 0.2);
    // The first step is re-estimated (seed 1: 50 % in 0.18 s, 90 % in 0.26 s).
    let c = &payload.changes[0];
    let (t50, t90) = (c.m11_t50_s.unwrap(), c.m11_t90_s.unwrap());
    assert!(t50 < 0.3 && t90 < 0.4, "{t50} / {t90}");
    // The paper's scheme on the same files stays selectable and stays behind: seed 1 nominal
    // 0.0064, payload 0.0354 (RESULTS.md: mean 0.0127 / 0.0246). Not reproducing the paper's
    // < 0.004 is the finding; beating it is the claim checked here.
    for (name, shipped) in [
        ("paper-nominal-hp30", nominal.overall.worst_max()),
        ("paper-payload-hp30", payload.overall.worst_max()),
    ] {
        let paper = paper_scheme(name, None).overall.worst_max();
        eprintln!("{name}: the paper's scheme {paper:.5}, shipped {shipped:.5}");
        assert!(
            paper > 2.0 * shipped,
            "{name}: paper's scheme {paper} vs shipped {shipped}"
        );
    }
}

#[test]
fn white_noise_no_longer_diverges_with_the_velocity_regressor() {
    // w30 made the paper's scheme diverge in 29 of 30 runs (RESULTS.md); the shipped estimator
    // under w30 (seed 1): max |e| 0.0176 on payload (computed torque with the true model 0.0167).
    let path = file("paper-payload-hp30");
    let mut f = scenario::Scenario::load(&path).unwrap();
    let kind: plant::config::NoiseKindConfig =
        toml::Value::String("w30".into()).try_into().unwrap();
    f.plant.noise.q.kind = kind;
    f.plant.noise.tau.kind = kind;
    let p = scenario::prepare_parsed(&path, f).unwrap();
    let r = lockstep::run(&p);
    let ks: Vec<u64> = r.changes.iter().map(|c| c.0).collect();
    let t = metrics::tracking(&r.rows, p.file.judge_after_s, &ks, 0.004);
    eprintln!(
        "payload w30, velocity regressor: {:.5}",
        t.overall.worst_max()
    );
    assert!(!t.diverged);
    assert!(t.overall.worst_max() < 0.03, "{}", t.overall.worst_max());
    let paper = paper_scheme("paper-payload-hp30", Some("w30"));
    eprintln!(
        "payload w30, the paper's scheme: {:.5}",
        paper.overall.worst_max()
    );
    assert!(
        paper.overall.worst_max() > 0.1,
        "the paper's scheme under w30 was expected to fail"
    );
}

/// Tracking of a URDF arm: (max, RMS) of the worst joint for its own controller and for PID
/// with the same M̄ scale (`initial_m`) and N̄ = 0.
fn arm(name: &str) -> ((f64, f64), (f64, f64)) {
    let (mf, pid) = run(name);
    assert!(!mf.diverged, "{name} diverged");
    let rms = |t: &TrackingSummary| t.overall.rms.iter().copied().fold(0.0f64, f64::max);
    let r = (
        (mf.overall.worst_max(), rms(&mf)),
        (pid.overall.worst_max(), rms(&pid)),
    );
    eprintln!(
        "{name}: mf max {:.5} RMS {:.6}; pid max {:.5} RMS {:.6}",
        r.0 .0, r.0 .1, r.1 .0, r.1 .1
    );
    r
}

#[test]
fn urdf_arms_of_three_and_seven_joints_track_with_the_model_free_controller() {
    // seed 1: arm3 max 0.00202 (PID 0.00489); RMS 0.00042 (PID 0.00152).
    let ((e, rms), (_, rms_pid)) = arm("arm3-noisefree");
    assert!(e < 0.003, "arm3: max |e| {e}");
    assert!(rms < 0.35 * rms_pid, "arm3: RMS {rms} vs PID {rms_pid}");
    // seed 1: panda (7 joints, gravity) max 0.0146 on joint 7 (PID 0.0196); RMS 0.0029 (PID
    // 0.0087). A 0.01 rad max is not met; the RMS is 3× below PID's.
    let ((e, rms), (_, rms_pid)) = arm("panda-noisefree");
    assert!(e < 0.02, "panda: max |e| {e}");
    assert!(rms < 0.35 * rms_pid, "panda: RMS {rms} vs PID {rms_pid}");
    // hp30 (velocity regressor, T = 0.05 s), seed 1: 3 seeds gave max 0.0084, RMS 0.0023
    // against PID 0.0187 / 0.0087; the paper's scheme (T = 0.2 s) 0.063, worse than PID.
    let ((e, rms), (e_pid, rms_pid)) = arm("panda-hp30");
    assert!(
        e < 0.015 && e < e_pid,
        "panda hp30: max |e| {e} (PID {e_pid})"
    );
    assert!(
        rms < 0.5 * rms_pid,
        "panda hp30: RMS {rms} vs PID {rms_pid}"
    );
}

/// The published UR5 with armature 0.1 (`monitor scenario`'s file): computed torque with the
/// true model tracks it (which it could not before the armature: the hand-written ur5 rows of
/// RESULTS.md diverge even so), and the model-free controller with its defaults tracks it
/// without diverging. Seed-1 figures (RESULTS.md): computed torque 0.00002 rad, mf 0.0015 rad
/// (0.046 while an ill-conditioned window froze N̄ too), PID 0.020; bounds about 2× above.
#[test]
fn the_published_ur5_with_armature_is_tracked_by_computed_torque_then_model_free() {
    let path = file("published-ur5");
    let track = |scheme: Scheme| {
        let mut f = scenario::Scenario::load(&path).unwrap();
        f.controller = f.controller.with_scheme(scheme);
        let p = scenario::prepare_parsed(&path, f).unwrap();
        let r = lockstep::run(&p);
        metrics::tracking(&r.rows, p.file.judge_after_s, &[], 0.004)
    };
    let ct = track(Scheme::ComputedTorque);
    assert!(
        !ct.diverged && ct.overall.worst_max() < 1e-4,
        "{:?}",
        ct.overall
    );
    let mf = track(Scheme::Mf);
    assert!(!mf.diverged, "mf diverged");
    assert!(mf.overall.worst_max() < 0.003, "{:?}", mf.overall);
}

/// Every published arm (`monitor scenario --armature 0.1`, no controller setting but the
/// scheme), noise-free and with 1 mrad RMS of white noise on q: the model-free controller with
/// its defaults never diverges, stays under the targets of the defaults (0.005 rad noise-free,
/// 0.01 rad with the noise), has a lower RMS e than PID with its defaults (the same scale,
/// found by its own commissioning), and is within 1.3 × ADRC's RMS e (it loses to ADRC on the
/// Z1, and noise-free on the UR10, RESULTS.md's findings).
#[test]
fn every_published_arm_is_tracked_with_the_defaults() {
    for name in [
        "published-franka_panda",
        "published-ur5",
        "published-ur10",
        "published-kinova_j2s6s200",
        "published-unitree_z1",
        "published-xarm7",
    ] {
        let path = file(name);
        for noise in [None, Some(0.001)] {
            let track = |scheme: Scheme| {
                let mut f = scenario::Scenario::load(&path).unwrap();
                f.controller = f.controller.with_scheme(scheme);
                if let Some(rms) = noise {
                    f.plant.noise.q = plant::config::NoiseConfig {
                        kind: plant::config::NoiseKindConfig::White,
                        rms: Some(vec![rms; f.trajectory.joints.len()]),
                        ..Default::default()
                    };
                }
                let p = scenario::prepare_parsed(&path, f).unwrap();
                let r = lockstep::run(&p);
                let t = metrics::tracking(&r.rows, p.file.judge_after_s, &[], 0.004);
                let rms = t.overall.rms.iter().copied().fold(0.0f64, f64::max);
                (t, rms)
            };
            let (t, rms) = track(Scheme::Mf);
            let e = t.overall.worst_max();
            eprintln!("{name} (q noise {noise:?}): max |e| {e:.5} rad, RMS {rms:.6}");
            assert!(!t.diverged, "{name} diverged");
            // The targets the defaults are chosen for: 0.005 rad noise-free, 0.01 with noise.
            let target = if noise.is_some() { 0.01 } else { 0.005 };
            assert!(
                e < target,
                "{name} (q noise {noise:?}): max |e| {e} ≥ {target}"
            );
            let (_, pid) = track(Scheme::Pid);
            assert!(
                rms < pid,
                "{name} ({noise:?}): mf RMS {rms} not below PID's {pid}"
            );
            let (_, adrc) = track(Scheme::Adrc);
            eprintln!("  PID RMS {pid:.6}, ADRC RMS {adrc:.6}");
            assert!(
                rms < 1.3 * adrc,
                "{name} ({noise:?}): mf RMS {rms} not within 1.3 × ADRC's {adrc}"
            );
        }
    }
}

/// `monitor sim`'s way through a run: the rows streamed to the live monitor's event log and row
/// sink, none kept. The observer sees every row the kept run has, in order and equal, and the
/// sink's summary and the event log are those of the kept rows (the payload scenario: two
/// parameter changes the tracking summary must place at the same k).
#[test]
fn a_streamed_run_keeps_no_rows_and_reports_what_the_kept_rows_report() {
    use monitor::events::EventLog;
    use monitor::sink::RowSink;
    let path = file("paper-payload-hp30");
    let p = scenario::prepare(&path).unwrap();
    let kept = lockstep::run(&p);
    let (mut seen, mut events) = (Vec::new(), EventLog::default());
    let mut sink = RowSink::new(p.file.judge_after_s);
    let streamed = lockstep::run_streamed(
        &p,
        lockstep::NoisePath::Everywhere,
        &mut |c: &monitor::cycle::Cycle, r: &monitor::signals::SignalRow| {
            events.see(c, r.t);
            sink.push(r, &events);
            seen.push(*r);
        },
    );
    events.close();
    assert!(streamed.rows.is_empty());
    assert_eq!(streamed.cycles, p.cycles);
    assert_eq!(streamed.changes, kept.changes);
    // (Debug, not ==: the unused joints' entries are NaN)
    assert_eq!(seen.len(), kept.rows.len());
    for (a, b) in seen.iter().zip(&kept.rows) {
        assert_eq!(format!("{a:?}"), format!("{b:?}"));
    }
    let ks: Vec<u64> = kept.changes.iter().map(|c| c.0).collect();
    assert_eq!(ks.len(), 2);
    let want = metrics::tracking(&kept.rows, p.file.judge_after_s, &ks, 0.004);
    assert_eq!(format!("{:?}", sink.acc.finish()), format!("{want:?}"));
    assert_eq!(
        format!("{events:?}"),
        format!("{:?}", EventLog::of_rows(&kept.rows))
    );
    assert_eq!(sink.judged, p.cycles);
}

/// The README's figures for the shipped hp30 scenarios ("Means over 10 seeds: hp30 a / b / c
/// rad (worst d / e / f)", nominal / payload / initial condition), read from the README and
/// checked at the precision printed: the lockstep over seeds 1..=10 must print them. And the
/// paper's bounds hold for each mean (under 0.004 rad for nominal and initial condition, 0.003
/// for the payload, README's table), with no seed over 0.006.
#[test]
fn the_readme_hp30_means_over_ten_seeds_are_what_ten_seeds_give() {
    let readme = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .parent()
            .unwrap()
            .join("README.md"),
    )
    .unwrap()
    .split_whitespace()
    .collect::<Vec<_>>()
    .join(" ");
    let claim = readme
        .split("Means over 10 seeds: hp30 ")
        .nth(1)
        .expect("the README states the hp30 means");
    let figures =
        |s: &str| -> Vec<String> { s.split(" / ").map(|x| x.trim().to_string()).collect() };
    let (means, rest) = claim.split_once(" rad (worst ").unwrap();
    let worsts = rest.split([')', ';']).next().unwrap();
    let (means, worsts) = (figures(means), figures(worsts));
    assert_eq!((means.len(), worsts.len()), (3, 3), "{claim}");
    let mut wrong = Vec::new();
    for (i, name) in [
        "paper-nominal-hp30",
        "paper-payload-hp30",
        "paper-initial-condition-hp30",
    ]
    .iter()
    .enumerate()
    {
        let path = file(name);
        let runs: Vec<f64> = (1..=10u64)
            .map(|seed| {
                let mut f = scenario::Scenario::load(&path).unwrap();
                f.seed = seed;
                let p = scenario::prepare_parsed(&path, f).unwrap();
                let r = lockstep::run(&p);
                let ks: Vec<u64> = r.changes.iter().map(|c| c.0).collect();
                metrics::tracking(&r.rows, p.file.judge_after_s, &ks, 0.004)
                    .overall
                    .worst_max()
            })
            .collect();
        let mean = runs.iter().sum::<f64>() / runs.len() as f64;
        let worst = runs.iter().copied().fold(0.0, f64::max);
        eprintln!("{name}: mean {mean:.5}, worst {worst:.5} over 10 seeds");
        if format!("{mean:.4}") != means[i] || format!("{worst:.4}") != worsts[i] {
            wrong.push(format!(
                "{name}: {mean:.4} (worst {worst:.4}) where the README says {} (worst {})",
                means[i], worsts[i]
            ));
        }
        assert!(worst < 0.006, "{name}: {runs:?}");
        let bound = if name.contains("payload") {
            0.003
        } else {
            0.004
        };
        assert!(
            mean < bound,
            "{name}: {mean} over the paper's bound {bound}"
        );
    }
    assert!(wrong.is_empty(), "{wrong:#?}");
}
