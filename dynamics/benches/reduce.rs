//! How long reducing a URDF tree takes: a 30-joint tree (a 7-joint arm, a five-fingered hand of
//! 4 joints a finger, a 3-joint camera mast on the base) parsed and reduced to its 7-joint
//! chain. `plant describe` adds the process start and the printing (BENCHMARKS.md).

use criterion::{criterion_group, criterion_main, Criterion};

fn bench(c: &mut Criterion) {
    let text = dynamics::urdf::testing::tree30();
    // The same tree as a file, for timing `plant describe` as a whole (BENCHMARKS.md).
    if let Some(p) = std::env::var_os("RAMP_WRITE_TREE30") {
        std::fs::write(p, &text).unwrap();
    }
    let spec = dynamics::ChainSpec::parse(&text).unwrap();
    assert_eq!((spec.joints(), spec.locked.len()), (7, 23));
    c.bench_function("reduce a 30-joint tree", |b| {
        b.iter(|| dynamics::ChainSpec::parse(std::hint::black_box(&text)).unwrap())
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
