//! Golden state hashes: the full dynamical state (positions, velocities,
//! angles, spins, pair histories, walls, step count, bit for bit) after fixed
//! scenes. A change of these numbers is a change of behaviour: intended ones
//! (a new contact law, a new default) update them with the reason in the
//! commit message.

mod common;

use std::sync::atomic::AtomicBool;

use granrheo::protocol::prepare::{Preparation, PrepareParams, prepare};
use granrheo::protocol::rheometer::{RheometerParams, measure};
use granrheo::protocol::shear::start_shear;
use granrheo::sim::{SimParams, World};

fn prepared(mu: f64, preparation: Preparation) -> World {
    let prep = PrepareParams {
        grains: 200,
        seed: 3,
        pressure: 1e-3,
        preparation,
        ..PrepareParams::default()
    };
    let mut sim = SimParams::default();
    sim.material.friction_coeff = mu;
    prepare(&prep, &sim, &mut |_| {}).unwrap().world
}

fn sheared_on(threads: usize, w: &World) -> u64 {
    let mut s = w.clone();
    start_shear(&mut s, 0.05, 1e-3).unwrap();
    s.parallel_min_pairs = 0;
    common::on_threads(threads, || s.run(2000).unwrap());
    s.state_hash()
}

/// The state hash and the first measured cycle's G′ bits of a short measurement.
fn measured(w: &World) -> (u64, u64) {
    let mut m = w.clone();
    let params = RheometerParams {
        strain_amplitude: 2e-3,
        frequency: 1e-2,
        warmup_cycles: 1,
        cycles: 1,
        samples_per_cycle: 40,
        ..RheometerParams::default()
    };
    let r = measure(&mut m, &params, &AtomicBool::new(false), &mut |_| {}).unwrap();
    let c = r.measured().next().unwrap();
    (m.state_hash(), c.moduli.storage.to_bits())
}

/// The frictional preparation keeps its golden bits, and so do its shear
/// (1, 2, 3 threads) and a measurement on it.
#[test]
fn the_frictional_preparation_and_its_shear_keep_their_bits() {
    let w = prepared(1.0, Preparation::Frictional);
    assert_eq!(w.state_hash(), 0x65e9_c11a_06b6_5d74);
    for threads in [1, 2, 3] {
        assert_eq!(
            sheared_on(threads, &w),
            0xc613_b117_f83d_9b43,
            "{threads} threads"
        );
    }
    assert_eq!(measured(&w), (0xa635_97c2_3e67_a0e5, 0x3f90_e915_250d_526c));
}

/// A frictionless packing is the μ = 0 packing whatever the run's μ;
/// sheared and measured at μ = 0 it keeps its golden bits.
#[test]
fn the_frictionless_preparation_is_the_old_mu_0_packing() {
    for mu in [1.0, 0.0] {
        let w = prepared(mu, Preparation::Frictionless);
        assert_eq!(w.state_hash(), 0xdcfa_a670_34d3_c03e, "μ = {mu}");
    }
    let w = prepared(0.0, Preparation::Frictionless);
    for threads in [1, 2, 3] {
        assert_eq!(
            sheared_on(threads, &w),
            0xc90a_10a1_5cc0_438f,
            "{threads} threads"
        );
    }
    assert_eq!(measured(&w), (0xe76c_dda4_15dd_fb62, 0x3f83_ed83_6c68_6fc1));
}

/// The default path: a frictionless packing sheared with friction on
/// (μ = 1, every tangential spring from zero), on 1, 2 and 3 threads, and a
/// measurement on it.
#[test]
fn the_default_path_frictionless_packing_sheared_at_mu_1_keeps_its_bits() {
    let w = prepared(1.0, Preparation::Frictionless);
    assert_eq!(w.params.material.friction_coeff, 1.0);
    for threads in [1, 2, 3] {
        assert_eq!(
            sheared_on(threads, &w),
            0xe27c_d9a5_9d85_c36a,
            "{threads} threads"
        );
    }
    assert_eq!(measured(&w), (0x5e0e_43b8_1ea3_f95d, 0x3fc6_06b9_9fab_9046));
}

/// Frictional grains without walls, 1, 2 and 3 threads.
#[test]
fn a_periodic_frictional_gas_keeps_its_bits() {
    let mut w = common::periodic_world(SimParams::default(), 300, 23.0, 0.5, 0.2, 5);
    w.parallel_min_pairs = 0;
    for threads in [1, 2, 3] {
        let mut c = w.clone();
        common::on_threads(threads, || c.run(2000).unwrap());
        assert_eq!(c.state_hash(), 0xb8ad_182a_cdb4_e5fa, "{threads} threads");
    }
}
