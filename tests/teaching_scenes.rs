//! The teaching scenes show what they are named for (each measured over
//! one warm-up and one measured cycle, against the default scene).

use std::sync::atomic::AtomicBool;

use granrheo::protocol::rheometer::{RheometerReport, measure};
use granrheo::protocol::scene::Scene;

struct Outcome {
    storage: f64,
    loss: f64,
    i3: f64,
    coordination: f64,
    packing_fraction_drop: f64,
}

fn measure_scene(name: &str) -> Outcome {
    let path = format!("{}/assets/scenes/{name}.toml", env!("CARGO_MANIFEST_DIR"));
    let scene = Scene::load(std::path::Path::new(&path)).unwrap();
    let (mut world, prepared) = scene.build(&mut |_| {}).unwrap();
    let phi0 = prepared.unwrap().report.packing_fraction;
    let mut params = scene.rheometer.clone().unwrap();
    params.warmup_cycles = 1;
    params.cycles = 1;
    let r: RheometerReport = measure(&mut world, &params, &AtomicBool::new(false), &mut |_| {})
        .unwrap_or_else(|e| panic!("{name}: {e}"));
    let c = r.measured().next().unwrap();
    Outcome {
        storage: c.moduli.storage,
        loss: c.moduli.loss,
        i3: c.moduli.i3_over_i1,
        coordination: c.coordination,
        packing_fraction_drop: phi0 - c.packing_fraction,
    }
}

#[test]
fn each_teaching_scene_shows_its_regime() {
    let default = measure_scene("default");
    let elastic = measure_scene("teach_elastic");
    let plastic = measure_scene("teach_plastic");
    let frictionless = measure_scene("teach_frictionless");
    let fragile = measure_scene("teach_fragile");

    // Elastic: a thin ellipse, the network holds.
    assert!(elastic.loss < 0.05 * elastic.storage, "{}", elastic.loss);
    assert!(elastic.i3 < 0.01, "I3/I1 = {}", elastic.i3);
    // Plastic: a parallelogram, G″ comparable with G′, far below the
    // elastic modulus; the packing dilates and loses contacts.
    assert!(
        plastic.loss > 0.5 * plastic.storage,
        "{} {}",
        plastic.loss,
        plastic.storage
    );
    assert!(plastic.storage < 0.1 * elastic.storage);
    assert!(plastic.i3 > 3.0 * elastic.i3);
    assert!(
        plastic.packing_fraction_drop > 0.005,
        "{}",
        plastic.packing_fraction_drop
    );
    assert!(plastic.coordination < elastic.coordination - 0.5);
    // Frictionless: the same packing as the default scene, far softer
    // without tangential forces.
    assert!(frictionless.storage < 0.25 * default.storage);
    assert!(frictionless.i3 > default.i3);
    // Fragile: a sparser network, softer and more dissipative.
    assert!(fragile.coordination < default.coordination - 0.3);
    assert!(fragile.storage < 0.6 * default.storage);
    assert!(fragile.loss > default.loss);
}
