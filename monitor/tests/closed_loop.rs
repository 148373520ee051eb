//! Closed-loop lockstep runs of every shipped scenario (the plant and controller libraries, SPEC
//! §2 cycle, deterministic for the file's seed): the paper's scheme tracks within a stated bound,
//! its M̄ follows M(q) after each payload change, and it beats PID without a model on the same
//! task. A sign error in the law or a disconnected estimator fails here.
//!
//! Bounds are the seed-1 figures of this code (`monitor sim scenarios/NAME.toml`) with a margin
//! of about 1.5–2×, written beside each assertion; RESULTS.md has the 10-seed study.

use controller::Scheme;
use monitor::metrics::{self, TrackingSummary};
use monitor::{lockstep, scenario};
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
            f.controller.scheme = s;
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
    // seed-1 max |e|: nominal 0.0022, initial condition 0.0039 (after 1 s), payload 0.0058;
    // PID without a model: 0.034 / 0.056 / 0.142.
    let nominal = check("paper-nominal-noisefree", 0.004, 0.2);
    check("paper-initial-condition-noisefree", 0.006, 0.2);
    let payload = check("paper-payload-noisefree", 0.009, 0.1);
    // Without noise the estimate is close to the truth: RMS of ‖M̄ − M‖/‖M‖.
    assert!(nominal.m_rel_err_rms < 0.2, "{}", nominal.m_rel_err_rms);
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

#[test]
fn hp30_scenarios_track_and_beat_pid() {
    // seed-1 max |e|: nominal 0.0169, initial condition 0.0161, payload 0.0149 (the paper
    // claims < 0.004: not reproduced, see RESULTS.md); PID 0.034 / 0.056 / 0.142.
    check("paper-nominal-hp30", 0.03, 0.75);
    check("paper-initial-condition-hp30", 0.03, 0.6);
    let payload = check("paper-payload-hp30", 0.03, 0.25);
    // The first step is re-estimated (seed 1: 50 % in 0.21 s, 90 % in 0.30 s).
    let c = &payload.changes[0];
    let (t50, t90) = (c.m11_t50_s.unwrap(), c.m11_t90_s.unwrap());
    assert!(t50 < 0.4 && t90 < 0.6, "{t50} / {t90}");
}
