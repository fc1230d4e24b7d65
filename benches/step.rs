#![allow(missing_docs)]
//! Criterion benchmarks of `World::step` on jammed packings under
//! oscillatory shear (walls, P̂ = 1e-3, μ = 1, γ0 = 0.01, f = 1e-4), at
//! N = 1000, 4000 and 16000, on 1 and 2 threads. Prepared packings are cached
//! in cargo's target tmp dir, so only the first run pays for preparation.

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use granrheo::protocol::checkpoint;
use granrheo::protocol::prepare::{PrepareParams, prepare};
use granrheo::protocol::shear::start_shear;
use granrheo::sim::{SimParams, World};
use std::path::PathBuf;

fn packing(grains: usize) -> World {
    let path =
        PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("bench-packing-{grains}.ckpt"));
    if let Ok(c) = checkpoint::load(&path) {
        return c.world;
    }
    let prep = PrepareParams {
        grains,
        seed: 1,
        pressure: 1e-3,
        ..PrepareParams::default()
    };
    let p = prepare(&prep, &SimParams::default(), &mut |_| {}).expect("preparation");
    p.save(&path, &SimParams::default())
        .expect("cache the packing");
    p.world
}

fn step(c: &mut Criterion) {
    let mut group = c.benchmark_group("step");
    group.sample_size(20);
    for grains in [1000, 4000, 16000] {
        let mut base = packing(grains);
        start_shear(&mut base, 0.01, 1e-4).expect("drive");
        group.throughput(Throughput::Elements(grains as u64));
        for threads in [1, 2] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .expect("pool");
            let mut world = base.clone();
            pool.install(|| world.run(200).expect("warm-up"));
            group.bench_with_input(
                BenchmarkId::new(format!("{threads}-thread"), grains),
                &grains,
                |b, _| {
                    pool.install(|| b.iter(|| world.step().expect("step")));
                },
            );
        }
    }
    group.finish();
}

fn rebuild(c: &mut Criterion) {
    let mut world = packing(4000);
    c.bench_function("neighbor_rebuild/4000", |b| {
        b.iter(|| world.rebuild_neighbors().expect("rebuild"))
    });
}

criterion_group!(benches, step, rebuild);
criterion_main!(benches);
