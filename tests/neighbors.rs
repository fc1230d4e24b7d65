//! The Verlet list against brute force on random configurations, with
//! periodic images and walls, right after a rebuild and after the grains
//! have moved without one.

mod common;

use glam::DVec2;
use granrheo::sim::{BoxSpec, GrainSpec, SimParams, World};
use proptest::prelude::*;
use std::collections::BTreeSet;

/// Every (i, j) that touches, by brute force over all pairs and images.
fn touching_brute_force(w: &World) -> BTreeSet<(usize, usize)> {
    let g = &w.grains;
    let mut out = BTreeSet::new();
    for i in 0..g.len() {
        for j in i + 1..g.len() {
            if !(g.is_mobile(i) || g.is_mobile(j)) {
                continue;
            }
            let mut d = g.pos[i] - g.pos[j];
            d.x -= w.lx * (d.x / w.lx).round();
            if let Some(ly) = w.ly_period {
                d.y -= ly * (d.y / ly).round();
            }
            if d.length() < 0.5 * (g.diameter[i] + g.diameter[j]) {
                out.insert((i, j));
            }
        }
    }
    out
}

fn listed_within(w: &World, reach: f64) -> BTreeSet<(usize, usize)> {
    let g = &w.grains;
    w.neighbors()
        .pairs
        .iter()
        .filter(|p| {
            let (i, j) = (p.i as usize, p.j as usize);
            (g.pos[i] - g.pos[j] + p.image).length() < 0.5 * (g.diameter[i] + g.diameter[j]) + reach
        })
        .map(|p| (p.i as usize, p.j as usize))
        .collect()
}

fn check(w: &World) -> Result<(), TestCaseError> {
    let brute = touching_brute_force(w);
    let listed = listed_within(w, 0.0);
    prop_assert_eq!(&brute, &listed, "touching pairs differ from brute force");
    // The list is sorted, unique, i < j.
    for win in w.neighbors().pairs.windows(2) {
        prop_assert!((win[0].i, win[0].j) < (win[1].i, win[1].j));
    }
    Ok(())
}

fn specs_from(raw: &[(f64, f64, usize)], lx: f64, ly: f64, walls: bool) -> Vec<GrainSpec> {
    let d = [1.0, 0.9, 0.8, 0.7];
    raw.iter()
        .map(|&(x, y, k)| {
            let y = if walls {
                (y - 0.5) * (ly - 1.2)
            } else {
                y * ly
            };
            GrainSpec::at_rest(DVec2::new(x * lx, y), d[k % 4])
        })
        .collect()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    #[test]
    fn periodic_box_list_matches_brute_force(
        raw in prop::collection::vec((0.0..1.0f64, 0.0..1.0f64, 0usize..4), 1..80),
        lx in 2.7..12.0f64,
        ly in 2.7..12.0f64,
        kicks in prop::collection::vec((-1.0..1.0f64, -1.0..1.0f64), 80),
    ) {
        let mut params = SimParams::default();
        params.material.friction_coeff = 0.3;
        params.numerics.max_overlap_fraction = 1.0;
        // Overlaps are allowed here: the test is about geometry only.
        let specs = specs_from(&raw, lx, ly, false);
        let mut w = match World::new(params, BoxSpec::Periodic { lx, ly }, &specs) {
            Ok(w) => w,
            Err(e) => return Err(TestCaseError::reject(e.to_string())),
        };
        check(&w)?;
        // Move every grain by less than half the skin without a rebuild:
        // every touching pair must still be listed.
        for (k, p) in w.grains.pos.iter_mut().enumerate() {
            let (dx, dy) = kicks[k % kicks.len()];
            *p += DVec2::new(dx, dy).normalize_or_zero() * 0.149;
        }
        let brute = touching_brute_force(&w);
        let listed = listed_within(&w, 0.0);
        prop_assert!(brute.is_subset(&listed), "a touching pair fell out of the list before a rebuild");
        w.rebuild_neighbors().unwrap();
        check(&w)?;
    }

    #[test]
    fn walls_box_list_matches_brute_force(
        raw in prop::collection::vec((0.0..1.0f64, 0.0..1.0f64, 0usize..4), 1..80),
        lx in 2.7..12.0f64,
        ly in 2.5..12.0f64,
        shift in -30.0..30.0f64,
    ) {
        let mut params = SimParams::default();
        params.numerics.max_overlap_fraction = 1.0;
        let specs = specs_from(&raw, lx, ly, true);
        let box_spec = BoxSpec::Walls { lx, y_bottom: -0.5 * ly, y_top: 0.5 * ly };
        let mut w = match World::new(params, box_spec, &specs) {
            Ok(w) => w,
            Err(e) => return Err(TestCaseError::reject(e.to_string())),
        };
        check(&w)?;
        // Shear the walls far across the periodic boundary.
        w.set_drive(shift.abs(), 1.0, shift.signum() * std::f64::consts::FRAC_PI_2).unwrap();
        w.rebuild_neighbors().unwrap();
        check(&w)?;
    }
}
