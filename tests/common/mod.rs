//! Helpers shared by the integration tests.
#![allow(dead_code)]

use glam::DVec2;
use granrheo::protocol::prepare::{PrepareParams, Prepared, prepare};
use granrheo::protocol::rng::Rng;
use granrheo::sim::{BoxSpec, GrainSpec, SimParams, World};
use std::sync::OnceLock;

/// `n` grains of the tetradisperse sizes at random, non-overlapping
/// positions in a periodic `l × l` box, with random velocities of scale
/// `speed` and spins of scale `spin`.
pub fn random_grains(n: usize, l: f64, speed: f64, spin: f64, seed: u64) -> Vec<GrainSpec> {
    let mut rng = Rng::seed_from_u64(seed);
    let mut out: Vec<GrainSpec> = Vec::with_capacity(n);
    let diameters = [1.0, 0.9, 0.8, 0.7];
    'grain: for k in 0..n {
        let d = diameters[k % 4];
        for _ in 0..100_000 {
            let p = DVec2::new(rng.uniform() * l, rng.uniform() * l);
            let free = out.iter().all(|o| {
                let mut s = p - o.pos;
                s.x -= l * (s.x / l).round();
                s.y -= l * (s.y / l).round();
                s.length() > 0.5 * (d + o.diameter) * 1.0001
            });
            if free {
                let vel = DVec2::new(rng.uniform() - 0.5, rng.uniform() - 0.5) * speed;
                let omega = (rng.uniform() - 0.5) * spin;
                out.push(GrainSpec {
                    pos: p,
                    vel,
                    omega,
                    diameter: d,
                    fixed: false,
                });
                continue 'grain;
            }
        }
        panic!("could not place grain {k}");
    }
    out
}

/// A periodic world of random grains.
pub fn periodic_world(
    params: SimParams,
    n: usize,
    l: f64,
    speed: f64,
    spin: f64,
    seed: u64,
) -> World {
    let specs = random_grains(n, l, speed, spin, seed);
    World::new(params, BoxSpec::Periodic { lx: l, ly: l }, &specs).expect("valid world")
}

/// One prepared packing (N = 200, P̂ = 1e-3, μ = 1) shared by the tests of
/// a binary. `GRANRHEO_TEST_SEED` prepares it from another seed (default 3),
/// to check that a statistical test holds for other realizations too.
pub fn small_packing() -> &'static Prepared {
    static CELL: OnceLock<Prepared> = OnceLock::new();
    CELL.get_or_init(|| {
        let prep = PrepareParams {
            grains: 200,
            seed: std::env::var("GRANRHEO_TEST_SEED")
                .ok()
                .and_then(|s| s.parse().ok())
                .unwrap_or(3),
            pressure: 1e-3,
            ..PrepareParams::default()
        };
        prepare(&prep, &SimParams::default(), &mut |_| {}).expect("preparation")
    })
}

/// The same packing made by the frictional preparation (friction on while
/// it jams): a frictional packing at rest, whose static tangential forces
/// balance.
pub fn small_frictional_packing() -> &'static Prepared {
    static CELL: OnceLock<Prepared> = OnceLock::new();
    CELL.get_or_init(|| {
        let prep = PrepareParams {
            preparation: granrheo::protocol::prepare::Preparation::Frictional,
            ..small_packing().report.params
        };
        prepare(&prep, &SimParams::default(), &mut |_| {}).expect("preparation")
    })
}

/// Runs `f` on a rayon pool of `threads` workers.
pub fn on_threads<T: Send>(threads: usize, f: impl FnOnce() -> T + Send) -> T {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("pool")
        .install(f)
}
