//! The preparation protocol: growth to φ = 0.82, compression at P, rest.

mod common;

use granrheo::protocol::checkpoint;
use granrheo::protocol::prepare::{
    Packing, PackingError, Preparation, PrepareEvent, PrepareParams, prepare,
};
use granrheo::protocol::shear::start_shear;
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
    // Jammed: grains carry contacts, φ near the target of docs/model.md.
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
        p.report
            .growth_path
            .contains("frictionless growth and compression"),
        "{}",
        p.report.growth_path
    );
    assert!(p.report.stages.iter().all(|s| !s.frictional));
    assert_eq!(
        p.world.params.material.friction_coeff, 1.0,
        "the run's friction is on when the packing is handed over"
    );
}

/// The paper's protocol: whatever μ the run uses, the packing is made
/// without friction. No torque ever acts (every angle and spin stays exactly
/// zero) and no tangential spring is loaded; the run's μ is on when the
/// packing is handed over, and the first shear steps load the springs.
#[test]
fn the_default_preparation_is_frictionless_whatever_mu() {
    let p = common::small_packing();
    assert_eq!(p.report.params.preparation, Preparation::Frictionless);
    assert_eq!(p.report.friction_coeff, 1.0);
    let g = &p.world.grains;
    assert!(
        g.angle[..g.n_grains].iter().all(|&a| a == 0.0),
        "a torque acted"
    );
    assert!(
        g.omega[..g.n_grains].iter().all(|&w| w == 0.0),
        "a grain spins"
    );
    let pairs = &p.world.neighbors().pairs;
    assert!(pairs.iter().all(|q| q.history == 0.0), "a spring is loaded");
    assert_eq!(p.world.params.material.friction_coeff, 1.0);
    assert!(p.report.stages.iter().all(|s| !s.frictional));
    // The first shear step already works with friction.
    let mut w = p.world.clone();
    start_shear(&mut w, 0.05, 1e-3).unwrap();
    w.step().unwrap();
    assert!(w.neighbors().pairs.iter().any(|q| q.history != 0.0));
    assert!(w.grains.omega[..w.n_grains()].iter().any(|&o| o != 0.0));
    // The frictional path is what it says: torques act while it is made.
    let frictional = prepare(
        &PrepareParams {
            grains: 40,
            seed: 9,
            preparation: Preparation::Frictional,
            ..PrepareParams::default()
        },
        &SimParams::default(),
        &mut |_| {},
    )
    .unwrap();
    let g = &frictional.world.grains;
    assert!(g.angle[..g.n_grains].iter().any(|&a| a != 0.0));
    assert!(frictional.report.stages[0].frictional);
}

/// A packing of μ = 1 and one of μ = 0 are the same bits: the preparation
/// never sees the run's μ.
#[test]
fn a_frictionless_preparation_does_not_depend_on_mu() {
    let prep = PrepareParams {
        grains: 40,
        seed: 9,
        ..PrepareParams::default()
    };
    let mut hashes = Vec::new();
    for mu in [0.0, 0.01, 1.0] {
        let mut sim = SimParams::default();
        sim.material.friction_coeff = mu;
        let p = prepare(&prep, &sim, &mut |_| {}).unwrap();
        assert_eq!(p.world.params.material.friction_coeff, mu);
        hashes.push(p.world.state_hash());
    }
    assert!(hashes.iter().all(|&h| h == hashes[0]), "{hashes:x?}");
}

/// Checkpoints say how they were prepared; one without that field
/// (granrheo 0.1) is refused with a message that says what to do.
#[test]
fn a_checkpoint_records_its_preparation_and_an_old_one_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let p = common::small_packing();
    let path = dir.path().join("new.ckpt");
    p.save(&path, &SimParams::default()).unwrap();
    let back = Packing::load(&path).unwrap();
    assert_eq!(back.report, p.report);
    assert_eq!(back.world.state_hash(), p.world.state_hash());

    // The metadata of granrheo 0.1: `growth_friction`, no `preparation`.
    let mut meta = serde_json::json!({ "prepare": p.report, "sim": SimParams::default() });
    let params = meta["prepare"]["params"].as_object_mut().unwrap();
    params.remove("preparation");
    params.insert("growth_friction".into(), "auto".into());
    let old = dir.path().join("old.ckpt");
    checkpoint::save(&old, &p.world, None, &meta.to_string()).unwrap();
    let e = Packing::load(&old).unwrap_err();
    assert!(matches!(e, PackingError::UnknownPreparation { .. }), "{e}");
    let msg = e.to_string();
    assert!(
        msg.contains("old.ckpt") && msg.contains("granrheo prepare"),
        "{msg}"
    );
    // A checkpoint without any report is not a packing either.
    let bare = dir.path().join("bare.ckpt");
    checkpoint::save(&bare, &p.world, None, "{}").unwrap();
    let e = Packing::load(&bare).unwrap_err();
    assert!(matches!(e, PackingError::NoReport { .. }), "{e}");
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
