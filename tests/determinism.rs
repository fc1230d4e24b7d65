//! The determinism contract: the same bits for any thread count and across a
//! checkpoint round trip.

mod common;

use granrheo::protocol::checkpoint::{self, CheckpointError};
use granrheo::protocol::shear::start_shear;
use granrheo::sim::{SimParams, World};

fn sheared_packing() -> World {
    let mut w = common::small_packing().world.clone();
    start_shear(&mut w, 0.05, 1e-3).unwrap();
    // Force the chunked kernel even on this small system.
    w.parallel_min_pairs = 0;
    w
}

fn run_on(threads: usize, mut w: World, steps: u64) -> World {
    common::on_threads(threads, || w.run(steps).unwrap());
    // The process keeps one helper thread per spare core: let the next run
    // (in this test or another running beside it) have it.
    w
}

#[test]
fn sheared_frictional_packing_is_bitwise_identical_for_1_2_3_and_16_threads() {
    let base = sheared_packing();
    let one = run_on(1, base.clone(), 3000);
    let two = run_on(2, base.clone(), 3000);
    let three = run_on(3, base.clone(), 3000);
    // 16 chunks of 200 grains, bounds on multiples of 16: up to 12 chunks
    // of 16 grains and some empty; most grains have pairs in other chunks.
    let sixteen = run_on(16, base.clone(), 3000);
    assert_eq!(one.state_hash(), sixteen.state_hash());
    assert!(
        one.neighbors().rebuilds > base.neighbors().rebuilds,
        "the run should cross neighbour rebuilds"
    );
    assert_eq!(one.state_hash(), two.state_hash());
    assert_eq!(one.state_hash(), three.state_hash());
    assert_eq!(one.grains.force, two.grains.force);
    assert_eq!(one.grains.torque, three.grains.torque);
    assert_eq!(one.walls, two.walls);
}

/// The energy books too: each chunk sums its blocks of grains, and the
/// blocks never straddle chunks, so the books do not depend on the chunking.
#[test]
fn energy_books_are_bitwise_identical_for_1_2_3_and_16_threads() {
    let mut base = sheared_packing();
    base.budget.enabled = true;
    let one = run_on(1, base.clone(), 1500);
    assert!(one.budget.dissipated() > 0.0 && one.budget.wall_work != 0.0);
    for threads in [2, 3, 16] {
        let other = run_on(threads, base.clone(), 1500);
        assert_eq!(other.budget, one.budget, "{threads} threads");
        assert_eq!(other.state_hash(), one.state_hash(), "{threads} threads");
    }
}

#[test]
fn frictionless_gas_is_bitwise_identical_for_1_and_2_threads() {
    let mut params = SimParams::default();
    params.material.friction_coeff = 0.0;
    let mut w = common::periodic_world(params, 300, 24.0, 0.3, 0.0, 4);
    w.parallel_min_pairs = 0;
    let one = run_on(1, w.clone(), 2000);
    let two = run_on(2, w, 2000);
    assert_eq!(one.state_hash(), two.state_hash());
}

#[test]
fn frictional_grains_in_a_periodic_box_are_bitwise_identical_for_1_2_and_3_threads() {
    // Grains in random order, no walls: every chunk has pairs with every
    // other, and its pair loop meets grains that other chunks export from
    // its first pairs on (between walls, only near its end).
    let mut w = common::periodic_world(SimParams::default(), 300, 23.0, 0.5, 0.2, 5);
    w.parallel_min_pairs = 0;
    let one = run_on(1, w.clone(), 2000);
    let two = run_on(2, w.clone(), 2000);
    let three = run_on(3, w, 2000);
    assert!(
        one.neighbors().pairs.iter().any(|p| p.history != 0.0),
        "the grains should be in sticking contacts"
    );
    assert_eq!(one.state_hash(), two.state_hash());
    assert_eq!(one.state_hash(), three.state_hash());
}

#[test]
fn a_resumed_run_is_bitwise_identical_to_an_uninterrupted_one() {
    let base = sheared_packing();
    let straight = run_on(2, base.clone(), 4000);
    let half = run_on(2, base, 2000);
    let bytes = checkpoint::encode(&half, None, "{}");
    let restored = checkpoint::decode(&bytes).unwrap().world;
    assert_eq!(restored, half, "the round trip must restore every field");
    let resumed = run_on(1, restored, 2000);
    assert_eq!(resumed.state_hash(), straight.state_hash());
    assert_eq!(resumed, straight);
}

#[test]
fn checkpoint_files_round_trip_with_rng_and_metadata() {
    let p = common::small_packing();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("packing.ckpt");
    checkpoint::save(&path, &p.world, Some(&p.rng), "{\"note\":1}").unwrap();
    let c = checkpoint::load(&path).unwrap();
    assert_eq!(c.world, p.world);
    assert_eq!(c.rng, Some(p.rng));
    assert_eq!(c.metadata, "{\"note\":1}");
    assert_eq!(c.written_by, granrheo::VERSION);
}

#[test]
fn damaged_or_foreign_checkpoints_are_refused_with_a_clear_error() {
    let bytes = checkpoint::encode(&common::small_packing().world, None, "{}");
    // Every single-byte corruption is caught (checksum or structure).
    for at in (0..bytes.len()).step_by(97) {
        let mut bad = bytes.clone();
        bad[at] ^= 0x5a;
        assert!(
            checkpoint::decode(&bad).is_err(),
            "corruption at byte {at} went unnoticed"
        );
    }
    for cut in [0, 5, 12, 30, bytes.len() / 2, bytes.len() - 1] {
        let e = checkpoint::decode(&bytes[..cut]).unwrap_err();
        assert!(
            matches!(e, CheckpointError::Foreign | CheckpointError::Corrupt(_)),
            "{e}"
        );
    }
    let e = checkpoint::decode(b"PK\x03\x04 this is a zip file, not a checkpoint").unwrap_err();
    assert!(matches!(e, CheckpointError::Foreign));
    assert!(e.to_string().contains("not a granrheo checkpoint"));
    let mut future = bytes.clone();
    future[12] = 99;
    let e = checkpoint::decode(&future).unwrap_err();
    assert!(e.to_string().contains("version 99"), "{e}");
}
