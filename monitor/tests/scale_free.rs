//! The controller's defaults carry no unit: the same arm in other units (every mass, inertia,
//! armature, damping, friction and effort rating × s, `[plant] mass_scale`) is tracked alike
//! from s = 0.001 to 100, and the first second, before anything is known, is safe at every s.
//! Lockstep, seed 1, the scaled arms made in code (`monitor::study::results::scaled_scenario`).

use monitor::study::results::{
    run_arm_case, scaled_scenario, within_scale_bound, ArmOutcome, SCALE_Q_NOISE_RAD,
};
use std::path::{Path, PathBuf};

fn scenarios() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .join("scenarios")
}

fn run(arm: &str, s: f64, scheme: &str, noise: Option<f64>) -> ArmOutcome {
    let (path, file) = scaled_scenario(&scenarios(), arm, s, scheme, noise).unwrap();
    run_arm_case(&path, file).unwrap()
}

#[test]
fn mf_tracks_a_light_and_a_heavy_copy_of_each_arm_as_the_original() {
    // a 7-joint arm with light wrists, a 7-joint arm with light joints everywhere (the Z1 at
    // armature 0.1), and the paper's 2-joint arm with the controller's defaults
    let mut failures = Vec::new();
    for arm in [
        "published-franka_panda",
        "published-unitree_z1",
        "paper-nominal-noisefree",
    ] {
        for noise in [None, Some(SCALE_Q_NOISE_RAD)] {
            let one = run(arm, 1.0, "mf", noise);
            assert!(!one.diverged, "{arm} {noise:?} at s = 1 diverged");
            for s in [0.001, 100.0] {
                let o = run(arm, s, "mf", noise);
                eprintln!(
                    "{arm} {noise:?} s = {s}: max |e| {:.5} (s = 1: {:.5}), first second {:.4}, \
                     {} saturated there, commissioning {} cycles",
                    o.max, one.max, o.first_max, o.first_saturated, o.commissioning
                );
                if o.diverged || !within_scale_bound(o.max, one.max) {
                    failures.push(format!(
                        "{arm} {noise:?} s = {s}: {:.5} against {:.5} at s = 1",
                        o.max, one.max
                    ));
                }
                // the first second: safe before anything is known
                if !(o.first_max < 0.02) || o.first_saturated > 50 {
                    failures.push(format!(
                        "{arm} {noise:?} s = {s}: first second {:.4} rad, {} saturated",
                        o.first_max, o.first_saturated
                    ));
                }
                // commissioning ran (nothing was given) and ended inside the first 0.2 s
                if o.commissioning == 0 || o.commissioning > 200 {
                    failures.push(format!(
                        "{arm} {noise:?} s = {s}: {} commissioning cycles",
                        o.commissioning
                    ));
                }
            }
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

#[test]
fn every_baseline_finds_the_same_scale_and_none_diverges_at_the_extremes() {
    for scheme in ["pid", "adrc", "tdc"] {
        for s in [0.001, 100.0] {
            let o = run("published-ur10", s, scheme, None);
            let one = run("published-ur10", 1.0, scheme, None);
            eprintln!("{scheme} s = {s}: {:.5} (s = 1: {:.5})", o.max, one.max);
            assert!(!o.diverged && o.commissioning > 0, "{scheme} s = {s}");
            // the baselines are scale-free too: the same figure to 2 %, + 1e-5 rad
            assert!(
                (o.max - one.max).abs() <= 0.02 * one.max + 1e-5,
                "{scheme} s = {s}: {} against {}",
                o.max,
                one.max
            );
        }
    }
}

/// A timeline that switches the scheme to `to` at 1 s and back to `from` at 1.5 s.
fn with_switches(file: &mut monitor::scenario::Scenario, to: &str, from: &str) {
    for (t, name) in [(1.0, to), (1.5, from)] {
        file.timeline.push(scenario::TimelineEntry {
            t,
            set: Default::default(),
            controller: Some(toml::from_str(&format!("scheme = \"{name}\"")).unwrap()),
        });
    }
}

#[test]
fn a_switch_to_tdc_or_adrc_and_back_starts_from_the_inertia_in_force() {
    // The README: a switch starts from the M̄ in force. Before that held for tdc, M̄ jumped from
    // mf's (5.06, 0.25) to tdc's default I on the paper's arm and the run reached 49 rad.
    let mut failures = Vec::new();
    for arm in [
        "paper-payload-noisefree",
        "published-unitree_z1",
        "published-ur10",
    ] {
        for via in ["tdc", "adrc"] {
            let path = scenarios().join(format!("{arm}.toml"));
            let mut file = monitor::scenario::Scenario::load(&path).unwrap();
            with_switches(&mut file, via, "mf");
            let o = run_arm_case(&path, file).unwrap();
            eprintln!(
                "{arm} mf -> {via} -> mf: max |e| {:.5}, {} saturated",
                o.max, o.saturated
            );
            if o.diverged || o.max >= 0.05 || o.saturated > 20 {
                failures.push(format!(
                    "{arm} mf -> {via} -> mf: {:.5} rad, {} saturated",
                    o.max, o.saturated
                ));
            }
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

/// The first row of the closed loop: commissioning over.
fn first_closed(rows: &[monitor::signals::SignalRow]) -> Option<&monitor::signals::SignalRow> {
    rows.iter()
        .find(|r| r.flags & protocol::flags::COMMISSIONING == 0)
}

#[test]
fn commissioning_closes_the_loop_with_the_arms_own_inertia() {
    // The independent expectation: the plant's true M(q) at the cycle the loop closes.
    let mut worst: (f64, String) = (0.0, String::new());
    for arm in [
        "published-franka_panda",
        "published-kinova_j2s6s200",
        "published-unitree_z1",
        "published-ur10",
        "published-ur5",
        "published-xarm7",
        "paper-nominal-noisefree",
    ] {
        for s in [0.001, 1.0, 100.0] {
            let (path, mut file) = scaled_scenario(&scenarios(), arm, s, "mf", None).unwrap();
            file.duration_s = 0.3;
            let p = monitor::scenario::prepare_parsed(&path, file).unwrap();
            let r = monitor::study::lockstep::run(&p);
            let closed = first_closed(&r.rows)
                .unwrap_or_else(|| panic!("{arm} s = {s}: never closed the loop"));
            let n = closed.joints;
            for j in 0..n {
                let t = monitor::signals::tri(n, j, j);
                let err = (closed.m_bar[t] / closed.m[t] - 1.0).abs();
                if err > worst.0 {
                    worst = (err, format!("{arm} s = {s} joint {}", j + 1));
                }
            }
        }
    }
    eprintln!(
        "worst diag M̄ error at closing: {:.4} ({})",
        worst.0, worst.1
    );
    // Noise-free the coded probes measure M⁻¹ whole; what is left is dry friction the probe
    // does not dwarf (the xArm7's wrist: 12 % heavier than it is, seven arms × three scales).
    assert!(worst.0 < 0.15, "{worst:?}");
}

#[test]
fn a_scale_the_probes_cannot_measure_is_flagged_and_logged_not_taken_for_an_inertia() {
    // The paper's payload scenario with the hp30 preset on q̇ as well: differenced, that noise
    // is about 100 rad/s² a sample, so no probe within the finder's response bound is measured
    // in its blocks. The same scenario with q̇ noise-free measures both joints.
    let path = scenarios().join("paper-payload-hp30.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    for (qd_noise, want) in [(false, false), (true, true)] {
        // the whole 8 s: the noise's RMS is set from the reference over the run's duration
        let mut file = monitor::scenario::Scenario::parse(&text, &path).unwrap();
        if qd_noise {
            file.plant.noise.qd = file.plant.noise.q.clone();
        }
        let p = monitor::scenario::prepare_parsed(&path, file).unwrap();
        let r = monitor::study::lockstep::run(&p);
        let closed = first_closed(&r.rows).expect("the loop closes");
        let flagged = closed.flags & protocol::flags::SCALE_UNMEASURED != 0;
        assert_eq!(
            flagged, want,
            "q̇ noise {qd_noise}: flags {:#x}",
            closed.flags
        );
        // only that cycle says so
        let all = r
            .rows
            .iter()
            .filter(|r| r.flags & protocol::flags::SCALE_UNMEASURED != 0)
            .count();
        assert_eq!(all, want as usize, "q̇ noise {qd_noise}");
        let log = monitor::events::EventLog::of_rows(&r.rows);
        assert_eq!(log.commissioning.len(), 1);
        assert_eq!(log.commissioning[0].unmeasured, want, "q̇ noise {qd_noise}");
        if !qd_noise {
            continue;
        }
        // What the report tells the user to do works: with the scale given, the same run tracks
        // (tdc's `initial_m`); without it the arm does not follow.
        let max_e = |rows: &[monitor::signals::SignalRow]| {
            rows.iter()
                .filter(|r| r.t >= 0.5)
                .flat_map(|r| (0..r.joints).map(move |j| (r.q[j] - r.q_ref[j]).abs()))
                .fold(0.0_f64, f64::max)
        };
        let mut file = monitor::scenario::Scenario::parse(&text, &path).unwrap();
        file.plant.noise.qd = file.plant.noise.q.clone();
        file.controller.law.initial_m = Some(vec![3.0, 0.2]);
        let given =
            monitor::study::lockstep::run(&monitor::scenario::prepare_parsed(&path, file).unwrap());
        let (unmeasured, with_scale) = (max_e(&r.rows), max_e(&given.rows));
        eprintln!(
            "hp30 on q̇: max |e| {unmeasured:.4} rad unmeasured, {with_scale:.4} with initial_m"
        );
        assert!(unmeasured > 0.5, "{unmeasured}");
        assert!(with_scale < 0.01, "{with_scale}");
    }
}
