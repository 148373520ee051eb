//! The hot path, beside the machine's own floor measured in the same run: a clock read and a
//! 100-tap dot product (what one FIR tap row costs at best).
//!
//! `cargo bench -p controller` — figures are recorded in BENCHMARKS.md.

use controller::estimator::{solve, Estimator, EstimatorSettings, Regressor};
use controller::mf::{default_bank, expand, BankEntry};
use controller::{Controller, ControllerConfig, Observation};
use criterion::{black_box, criterion_group, criterion_main, Criterion};
use plant::config::PlantConfig;
use plant::{PlantSetup, PlantSim, TS};
use scenario::trajectory::{Trajectory, TrajectoryConfig};
use std::time::Duration;

fn settings(window: usize, bank: Vec<BankEntry>) -> EstimatorSettings {
    EstimatorSettings {
        window,
        ts: TS,
        bank: expand(&bank).unwrap(),
        step_m: 0.02,
        step_n0: 0.5,
        step_n1: 10.0,
        eig_floor: 0.05,
        max_cond: 1e8,
        m_reg: 0.0,
        joint_scale: Vec::new(),
        prefilter: None,
        regressor: Default::default(),
    }
}

/// Fills an estimator with a smooth signal: exciting (each joint at a frequency of its own, so
/// the window determines every direction of M̄ and the solve runs whole) or not (every joint
/// at one frequency: M̄ is determined in a few directions only, the solve stops at the QR and
/// the rank's SVD runs instead).
fn filled<const N: usize>(e: &mut Estimator<N>, w: usize, exciting: bool) {
    for i in 0..=w + 1 {
        let t = i as f64 * TS;
        let q: [f64; N] = std::array::from_fn(|j| {
            let f = if exciting {
                11.0 + 9.0 * j as f64
            } else {
                11.0
            };
            (3.0 + j as f64) * t + (7.0 + 3.0 * j as f64) * t * t + (f * t + j as f64).sin()
        });
        let tau: [f64; N] = std::array::from_fn(|j| (13.0 * t + j as f64).cos() * (1.0 + j as f64));
        e.push(&q, &tau);
    }
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("floor");
    g.bench_function("clock_gettime", |b| b.iter(rt::now_ns));
    let (x, y): (Vec<f64>, Vec<f64>) = (0..100).map(|i| (i as f64 * 0.1, (i as f64).sin())).unzip();
    g.bench_function("dot_100", |b| {
        b.iter(|| {
            black_box(&x)
                .iter()
                .zip(black_box(&y))
                .map(|(a, b)| a * b)
                .sum::<f64>()
        })
    });
    g.finish();

    estimator::<2>(c, "estimator_2_joints");
    estimator::<7>(c, "estimator_7_joints");

    let mut g = c.benchmark_group("cycle_2_joints");
    let traj = Trajectory::new(&TrajectoryConfig::default()).unwrap();
    let mut pc = PlantConfig::default();
    pc.noise.q.kind = plant::config::NoiseKindConfig::Hp30;
    pc.noise.tau.kind = plant::config::NoiseKindConfig::Hp30;
    let setup = PlantSetup::planar2(&pc, &traj, 8.0, 1).unwrap();
    let cfg: ControllerConfig = toml::from_str("window_s = 0.2").unwrap();
    // Record the sample stream of a closed-loop lockstep run, then replay it to a fresh
    // controller (k keeps increasing; the window wraps through the stream).
    let mut ctrl = Controller::new(&cfg, &traj, TS, Some(setup.params.model)).unwrap();
    let mut plant = PlantSim::new(&setup);
    let mut stream = Vec::new();
    for k in 0..7000u64 {
        let (m, _) = plant.measure();
        let o = Observation {
            k,
            q: m.q,
            qd: m.qd,
            tau: m.tau,
        };
        stream.push(o);
        ctrl.observe(&o);
        let out = ctrl.control();
        plant.advance(Some(&out.tau));
    }
    let mut ctrl = Controller::new(&cfg, &traj, TS, Some(setup.params.model)).unwrap();
    for o in &stream[..1000] {
        ctrl.observe(o);
    }
    let mut k = 1000u64;
    g.bench_function("estimator_plus_law_T0.2", |b| {
        b.iter(|| {
            let mut o = stream[(k % 6000 + 500) as usize];
            o.k = k;
            ctrl.observe(&o);
            let out = ctrl.control();
            k += 1;
            black_box(out.tau)
        })
    });
    let mut p2 = PlantSim::new(&setup);
    g.bench_function("plant_step_rk4x4_with_noise", |b| {
        b.iter(|| {
            let (m, _) = p2.measure();
            p2.advance(Some(&[1.0, -0.5]));
            black_box(m)
        })
    });
    g.finish();
}

/// FIR bank, factorized QR solve and whole update for N joints, default bank (15 functions).
fn estimator<const N: usize>(c: &mut Criterion, group: &str) {
    let mut g = c.benchmark_group(group);
    for w in [100usize, 200] {
        let mut e = Estimator::<N>::new(settings(w, default_bank())).unwrap();
        filled(&mut e, w, true);
        g.bench_function(format!("fir_bank_W{w}"), |b| {
            b.iter(|| black_box(e.assemble()))
        });
        let sys = e.assemble();
        // (at 7 joints this window's condition is about 1e11: accepted at 1e12, so the whole
        // solve runs)
        let (est, rep) = solve(&sys, 1e12, &[1.0; N]);
        assert!(
            est.is_some() && rep.m_rank == N as u32,
            "not exciting: {rep:?}"
        );
        g.bench_function(format!("qr_solve_W{w}"), |b| {
            b.iter(|| black_box(solve(black_box(&sys), 1e12, &[1.0; N])))
        });
        let mut dull = Estimator::<N>::new(settings(w, default_bank())).unwrap();
        filled(&mut dull, w, false);
        let sys_dull = dull.assemble();
        if solve(&sys_dull, 1e8, &[1.0; N]).1.m_rank < N as u32 {
            g.bench_function(format!("qr_rank_only_W{w}"), |b| {
                b.iter(|| black_box(solve(black_box(&sys_dull), 1e8, &[1.0; N])))
            });
        }
        g.bench_function(format!("update_W{w}"), |b| b.iter(|| black_box(e.update())));
    }
    // The shipped noisy-scenario estimator: velocity regressor, W = 50, and the
    // position-only one with the 15 Hz pre-filter, W = 100: one sample in and one update, as
    // a cycle does.
    for (name, w, regressor, prefilter) in [
        (
            "velocity_W50_push_update",
            50usize,
            Regressor::Velocity,
            None,
        ),
        (
            "prefilter_W100_push_update",
            100,
            Regressor::Position,
            Some((15.0, 4)),
        ),
    ] {
        let mut s = settings(w, default_bank());
        s.regressor = regressor;
        s.prefilter = prefilter;
        let mut e = Estimator::<N>::new(s).unwrap();
        filled(&mut e, w, true);
        let (q, qd, tau) = ([0.1; N], [0.2; N], [0.3; N]);
        g.bench_function(name, |b| {
            b.iter(|| {
                e.push_full(black_box(&q), black_box(&qd), black_box(&tau));
                black_box(e.update())
            })
        });
    }
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30).warm_up_time(Duration::from_millis(300)).measurement_time(Duration::from_secs(2));
    targets = bench
}
criterion_main!(benches);
