//! The exploration tool behind the error split: runs a scenario in lockstep over seeds with each given
//! `[controller]` section (TOML, replacing the file's) and prints mean / worst max |e|, RMS, the
//! M̄11 90 % time after the first change and the diverged count. The tuning grids quoted in
//! `monitor/src/study/results/mod.rs` (tdc, adrc) and the prefilter sweeps were run with it.
//!
//! cargo run --release -p monitor --example explore -- SCENARIO NOISE SEEDS 'toml' ['toml' …]
//!
//! NOISE is none | hp30 | w30 (on q and τ). Environment: MODE=est (noise to the estimator only),
//! ON=q|tau (noise on one signal only), QD=1 (the same noise on q̇), DEBUG=1 (print M̄, N̄ every
//! 250 ms), NOISETEST=1 (RMS of hp noise through a 40 Hz low-pass, no run).
use monitor::scenario::{prepare_parsed, Scenario};
use monitor::study::results::{variant_scenario, VARIANTS};
use monitor::{metrics::tracking, study::lockstep};
use std::path::Path;

fn main() {
    if std::env::var("NOISETEST").is_ok() {
        use plant::noise::*;
        let spec = NoiseSpec {
            kind: NoiseKind::HighPass,
            sin_hz: 173.0,
            hp_hz: 150.0,
            quantum: 0.0,
        };
        let mut n = SignalNoise::new(spec, 0.033, 1, 0, 1000.0);
        let mut f = controller::filter::LowPass::<1>::new(40.0, 4, 1e-3).unwrap();
        let (mut a, mut b) = (0.0, 0.0);
        for k in 0..100000 {
            let v = n.apply(0.0, k as f64 * 1e-3);
            let y = f.step(&[v])[0];
            if k > 1000 {
                a += v * v;
                b += y * y;
            }
        }
        println!(
            "raw rms {:.3e} filtered rms {:.3e}",
            (a / 99000.0f64).sqrt(),
            (b / 99000.0f64).sqrt()
        );
        return;
    }
    let a: Vec<String> = std::env::args().collect();
    let path = Path::new(&a[1]);
    let noise: &'static str = Box::leak(a[2].clone().into_boxed_str());
    let seeds: u64 = a[3].parse().unwrap();
    let base = Scenario::load(path).unwrap();
    for over in &a[4..] {
        let mut maxs = Vec::new();
        let mut rmss = Vec::new();
        let mut t90 = Vec::new();
        let mut div = 0;
        for seed in 1..=seeds {
            let mut s = variant_scenario(&base, noise, &VARIANTS[0], seed, None);
            s.controller = toml::from_str(over).unwrap();
            if std::env::var("QD").is_ok() {
                s.plant.noise.qd = s.plant.noise.q.clone();
            }
            match std::env::var("ON").as_deref() {
                Ok("q") => s.plant.noise.tau = Default::default(),
                Ok("tau") => s.plant.noise.q = Default::default(),
                _ => {}
            }
            let p = prepare_parsed(path, s).unwrap();
            let mode = if std::env::var("MODE").as_deref() == Ok("est") {
                lockstep::NoisePath::EstimatorOnly
            } else {
                lockstep::NoisePath::Everywhere
            };
            let run = lockstep::run_noise(&p, mode);
            if std::env::var("DEBUG").is_ok() {
                for r in run.rows.iter().step_by(250) {
                    println!("t {:.2} e {:+.4} {:+.4} m {:.3} {:.3} {:.3} / {:.3} {:.3} {:.3} n {:+.2} {:+.2} / {:+.2} {:+.2} cond {:.0}", r.t, r.q[0]-r.q_ref[0], r.q[1]-r.q_ref[1], r.m_bar[0], r.m_bar[1], r.m_bar[2], r.m[0], r.m[1], r.m[2], r.n_bar[0], r.n_bar[1], r.n[0], r.n[1], r.cond);
                }
            }
            let ks: Vec<u64> = run.changes.iter().map(|c| c.0).collect();
            let sm = tracking(&run.rows, p.file.judge_after_s, &ks, 0.004);
            maxs.push(sm.overall.worst_max());
            rmss.push(sm.overall.worst_rms());
            if sm.diverged {
                div += 1;
            }
            t90.push(
                sm.changes
                    .first()
                    .and_then(|c| c.m11_t90_s)
                    .unwrap_or(f64::NAN),
            );
        }
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
        let worst = |v: &[f64]| v.iter().copied().fold(0.0, f64::max);
        println!(
            "{over:60} max {:.4}/{:.4} rms {:.4}/{:.4} t90 {:.2} div {div}",
            mean(&maxs),
            worst(&maxs),
            mean(&rmss),
            worst(&rmss),
            mean(&t90)
        );
    }
}
