//! The preparation protocol: growth to φ = 0.82, compression at P, rest.

mod common;

use granrheo::protocol::prepare::{GrowthFriction, PrepareEvent, PrepareParams, prepare};
use granrheo::sim::observe;
use granrheo::sim::{SimParams, WallControl};

#[test]
fn after_compression_the_walls_feel_p_and_the_grains_are_at_rest() {
    let p = common::small_packing();
    let r = &p.report;
    assert!(r.compression.converged, "{:?}", r.compression);
    let target = r.params.pressure;
    for side in observe::wall_pressures(&p.world) {
        assert!(
            (side - target).abs() < 0.01 * target,
            "wall pressure {side} vs P {target}"
        );
    }
    // At rest: kinetic energy per grain far below the elastic energy per grain.
    let n = p.world.n_grains() as f64;
    let ke = observe::kinetic_energy(&p.world) / n;
    let el = observe::elastic_energy(&p.world) / n;
    assert!(ke < 1e-4 * el, "KE/N = {ke:e}, E_el/N = {el:e}");
    let w = p.world.walls.as_ref().unwrap();
    assert_eq!(w.control, WallControl::Pressure(target));
    assert!(
        w.vy.iter().all(|v| v.abs() < 1e-6),
        "walls still moving: {:?}",
        w.vy
    );
    // Jammed: grains carry contacts, φ near the spec's target.
    assert!(r.coordination > 2.0, "z = {}", r.coordination);
    assert!(
        (0.74..0.86).contains(&r.packing_fraction),
        "φ = {}",
        r.packing_fraction
    );
    assert_eq!(r.stages.len(), 20);
    assert_eq!(p.world.step, 0, "the shear clock starts at zero");
}

#[test]
fn growth_reaches_the_final_diameters_in_twenty_stages() {
    let p = common::small_packing();
    let g = &p.world.grains;
    for d in [1.0, 0.9, 0.8, 0.7] {
        let count = g.diameter[..g.n_grains].iter().filter(|&&x| x == d).count();
        assert_eq!(count, 50, "diameter {d}");
    }
    let phis: Vec<f64> = p.report.stages.iter().map(|s| s.packing_fraction).collect();
    assert!(phis.windows(2).all(|w| w[1] > w[0]));
    assert!(
        (phis[19] - 0.82).abs() < 1e-9,
        "final φ of growth {}",
        phis[19]
    );
    // Masses follow d² (m0 = 1 at d0 = 1).
    for i in 0..g.n_grains {
        assert!((1.0 / g.inv_mass[i] - g.diameter[i] * g.diameter[i]).abs() < 1e-12);
    }
}

#[test]
fn progress_events_report_every_stage_and_the_compression() {
    let prep = PrepareParams {
        grains: 40,
        seed: 9,
        growth_friction: GrowthFriction::Off,
        ..PrepareParams::default()
    };
    let mut stages_seen = std::collections::BTreeSet::new();
    let mut compress_events = 0;
    let p = prepare(&prep, &SimParams::default(), &mut |e| match e {
        PrepareEvent::Relax { stage, .. } => {
            stages_seen.insert(*stage);
        }
        PrepareEvent::Compress { .. } => compress_events += 1,
        PrepareEvent::FrictionOff { .. } => panic!("friction was already off"),
    })
    .unwrap();
    assert_eq!(stages_seen.len(), 20);
    assert!(compress_events >= 1);
    assert!(
        p.report.growth_path.contains("frictionless growth"),
        "{}",
        p.report.growth_path
    );
    assert!(p.report.stages.iter().all(|s| !s.frictional));
    assert_eq!(
        p.world.params.material.friction_coeff, 1.0,
        "friction restored for compression"
    );
}

#[test]
fn the_same_seed_gives_the_same_packing_and_another_seed_does_not() {
    let prep = PrepareParams {
        grains: 40,
        seed: 5,
        ..PrepareParams::default()
    };
    let a = prepare(&prep, &SimParams::default(), &mut |_| {}).unwrap();
    let b = prepare(&prep, &SimParams::default(), &mut |_| {}).unwrap();
    assert_eq!(a.world.state_hash(), b.world.state_hash());
    let c = prepare(
        &PrepareParams { seed: 6, ..prep },
        &SimParams::default(),
        &mut |_| {},
    )
    .unwrap();
    assert_ne!(a.world.state_hash(), c.world.state_hash());
}
