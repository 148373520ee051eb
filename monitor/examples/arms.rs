//! The exploration tool behind the published-arm defaults: runs the given scenarios in lockstep
//! with each `[controller]` overlay (TOML written over the file's section), noise-free and with
//! white noise on q, and prints the worst joint's max |e| and RMS e after `judge_after_s`.
//!
//! cargo run --release -p monitor --example arms -- 'overlay' ['overlay' …] -- SCENARIO…
//!
//! Environment: NOISE=0.001 (RMS rad on q of the noisy run; 0 for noise-free only),
//! ARMATURE=x (override the plant's armature), SEED=n.
use monitor::scenario::{prepare_parsed, Scenario};
use monitor::{metrics::tracking, study::lockstep};
use std::path::Path;

fn main() {
    let a: Vec<String> = std::env::args().skip(1).collect();
    let split = a
        .iter()
        .position(|s| s == "--")
        .expect("overlays -- scenarios");
    let overlays = &a[..split];
    let files = &a[split + 1..];
    let noise: f64 = std::env::var("NOISE")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(0.001);
    let noises: Vec<Option<f64>> = if noise > 0.0 {
        vec![None, Some(noise)]
    } else {
        vec![None]
    };
    for f in files {
        let path = Path::new(f);
        let base = Scenario::load(path).unwrap();
        for n in &noises {
            for over in overlays {
                let mut s = base.clone();
                if let Ok(seed) = std::env::var("SEED") {
                    s.seed = seed.parse().unwrap();
                }
                if let Ok(arm) = std::env::var("ARMATURE") {
                    s.plant.armature = Some(scenario::ArmatureConfig::All(arm.parse().unwrap()));
                }
                if let Ok(m) = std::env::var("SCALE") {
                    let m: f64 = m.parse().unwrap();
                    // the armature is scaled with the rest (mass_scale)
                    s.plant.mass_scale = Some(m);
                }
                if let Ok(sw) = std::env::var("SWITCH") {
                    // SWITCH="a,b": scheme a at 1 s, b at 1.5 s
                    let (a, b) = sw.split_once(',').unwrap();
                    for (t, name) in [(1.0, a), (1.5, b)] {
                        s.timeline.push(scenario::TimelineEntry {
                            t,
                            set: Default::default(),
                            controller: Some(
                                toml::from_str(&format!("scheme = \"{name}\"")).unwrap(),
                            ),
                        });
                    }
                }
                let table: toml::Table = toml::from_str(over).unwrap();
                s.controller = s.controller.overlaid(&table).unwrap();
                if let Some(rms) = n {
                    s.plant.noise.q = plant::config::NoiseConfig {
                        kind: plant::config::NoiseKindConfig::White,
                        rms: Some(vec![*rms; s.trajectory.joints.len()]),
                        ..Default::default()
                    };
                }
                let p = prepare_parsed(path, s).unwrap();
                let run = lockstep::run(&p);
                let ks: Vec<u64> = run.changes.iter().map(|c| c.0).collect();
                let t = tracking(&run.rows, p.file.judge_after_s, &ks, 0.004);
                let sat = run
                    .rows
                    .iter()
                    .filter(|r| r.flags & protocol::flags::SATURATED != 0)
                    .count();
                let first = run
                    .rows
                    .iter()
                    .filter(|r| r.k <= 1000)
                    .map(|r| (0..r.joints).fold(0.0f64, |m, j| m.max((r.q[j] - r.q_ref[j]).abs())))
                    .fold(0.0f64, f64::max);
                let sat1 = run
                    .rows
                    .iter()
                    .filter(|r| r.k <= 1000 && r.flags & protocol::flags::SATURATED != 0)
                    .count();
                let comm = run
                    .rows
                    .iter()
                    .filter(|r| r.flags & protocol::flags::COMMISSIONING != 0)
                    .count();
                if std::env::var("TRACE").is_ok() {
                    for c in run
                        .rows
                        .chunks(std::env::var("TRACE").unwrap().parse().unwrap_or(25))
                        .skip(
                            std::env::var("SKIP")
                                .ok()
                                .and_then(|v| v.parse().ok())
                                .unwrap_or(0),
                        )
                        .take(48)
                    {
                        let m = c
                            .iter()
                            .map(|r| {
                                (0..r.joints)
                                    .fold(0.0f64, |m, j| m.max((r.q[j] - r.q_ref[j]).abs()))
                            })
                            .fold(0.0f64, f64::max);
                        let t = c
                            .iter()
                            .map(|r| (0..r.joints).fold(0.0f64, |m, j| m.max(r.tau[j].abs())))
                            .fold(0.0f64, f64::max);
                        let r = &c[0];
                        if std::env::var("TAU").is_ok() {
                            println!(
                                "  tau {:?}",
                                &r.tau[..r.joints]
                                    .iter()
                                    .map(|v| format!("{v:.3}"))
                                    .collect::<Vec<_>>()
                            );
                        }
                        println!(
                            "  k {:5} max|e| {m:.5} max|tau| {t:.3} flags {:#x} mbar_diag {:?}",
                            r.k,
                            r.flags,
                            (0..r.joints)
                                .map(|j| format!(
                                    "{:.3}/{:.3}",
                                    r.m_bar[monitor::signals::tri(r.joints, j, j)],
                                    r.m[monitor::signals::tri(r.joints, j, j)]
                                ))
                                .collect::<Vec<_>>()
                        );
                    }
                }
                println!(
                    "{:28} {:6} {:30} max {:.5} rms {:.6} first {first:.4} sat1 {sat1} comm {comm} merr {:.3} sat {sat}{}",
                    base.name.clone().unwrap_or_default(),
                    n.map(|v| format!("{v}")).unwrap_or("none".into()),
                    over.replace('\n', "; "),
                    t.overall.worst_max(),
                    t.overall.worst_rms(),
                    t.m_rel_err_rms,
                    if t.diverged { " DIVERGED" } else { "" }
                );
            }
        }
    }
}
