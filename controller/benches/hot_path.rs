//! The hot path, beside the machine's own floor measured in the same run: a clock read and a
//! 100-tap dot product (what one FIR tap row costs at best).
//!
//! `cargo bench -p controller` — figures are recorded in BENCHMARKS.md.

use controller::estimator::{solve_scaled, Estimator, EstimatorSettings};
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
    }
}

/// Fills an estimator with a smooth, exciting signal.
fn filled<const N: usize, const P: usize, const R: usize>(e: &mut Estimator<N, P, R>, w: usize)
where
    nalgebra::Const<R>: nalgebra::DimMin<nalgebra::Const<P>, Output = nalgebra::Const<P>>,
{
    for i in 0..=w + 1 {
        let t = i as f64 * TS;
        let q: [f64; N] = std::array::from_fn(|j| {
            (3.0 + j as f64) * t + (7.0 + 3.0 * j as f64) * t * t + (11.0 * t + j as f64).sin()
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

    let mut g = c.benchmark_group("estimator_2_joints");
    for w in [100usize, 200] {
        let mut e = Estimator::<2, 7, 32>::new(settings(w, default_bank())).unwrap();
        filled(&mut e, w);
        g.bench_function(format!("fir_bank_W{w}"), |b| {
            b.iter(|| black_box(e.assemble()))
        });
        let (a, rhs) = e.assemble();
        g.bench_function(format!("qr_solve_30x7_W{w}"), |b| {
            b.iter(|| black_box(solve_scaled(black_box(a), black_box(rhs), 1e8)))
        });
        g.bench_function(format!("update_W{w}"), |b| b.iter(|| black_box(e.update())));
    }
    g.finish();

    let mut g = c.benchmark_group("estimator_7_joints");
    // 7 joints: (49 + 35)/2 = 42 unknowns; 16 functions × 7 joints = 112 equations.
    let bank7 = vec![
        BankEntry::Sin {
            l: (4..=13).map(f64::from).collect(),
        },
        BankEntry::Poly {
            ab: vec![
                [4.0, 4.0],
                [4.0, 6.0],
                [6.0, 4.0],
                [4.0, 8.0],
                [8.0, 4.0],
                [6.0, 6.0],
            ],
        },
    ];
    let mut e7 = Estimator::<7, 42, 112>::new(settings(100, bank7)).unwrap();
    filled(&mut e7, 100);
    g.bench_function("fir_bank_W100", |b| b.iter(|| black_box(e7.assemble())));
    let (a7, b7) = e7.assemble();
    g.bench_function("qr_solve_112x42", |b| {
        b.iter(|| black_box(solve_scaled(black_box(a7), black_box(b7), 1e12)))
    });
    g.finish();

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

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30).warm_up_time(Duration::from_millis(300)).measurement_time(Duration::from_secs(2));
    targets = bench
}
criterion_main!(benches);
