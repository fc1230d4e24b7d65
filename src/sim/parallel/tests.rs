//! The parallel pass against the serial kernel, chunk by chunk.

use std::ops::Range;

use super::*;
use crate::sim::grains::GrainSpec;
use crate::sim::neighbors::Geometry;

/// A dense periodic packing of 120 grains (jittered lattice), so that
/// pairs cross every chunk boundary and the periodic seam.
fn packed_list() -> (Grains, NeighborList) {
    let mut seed = 12345u64;
    let mut jitter = || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 0.1
    };
    let specs: Vec<GrainSpec> = (0..120)
        .map(|k| {
            let (x, y) = ((k % 10) as f64, (k / 10) as f64);
            GrainSpec::at_rest(DVec2::new(x + jitter(), y + jitter()), 1.0)
        })
        .collect();
    let mut g = Grains::new(&specs, 0, 1.0);
    let mut nl = NeighborList::default();
    let geo = Geometry {
        lx: 10.0,
        ly_period: Some(12.0),
    };
    nl.rebuild(&mut g, None, geo, 0.3).expect("rebuild");
    (g, nl)
}

/// One stalled step must not move the shares; a chunk that is slower
/// step after step must lose work.
#[test]
fn shares_follow_the_typical_step_and_ignore_one_stalled_step() {
    let (g, nl) = packed_list();
    let per_chunk = BALANCE_INTERVAL as usize;
    let mut scratch = Scratch {
        partition: Partition {
            weights: vec![0.5, 0.5],
            ..Partition::default()
        },
        ..Scratch::default()
    };
    let mut shares_after = |chunk0: &dyn Fn(usize) -> u32, chunk1: &dyn Fn(usize) -> u32| {
        scratch.partition.weights = vec![0.5, 0.5];
        scratch.end_samples = (0..per_chunk)
            .map(chunk0)
            .chain((0..per_chunk).map(chunk1))
            .collect();
        scratch.rebalance(&nl, g.n_grains, g.len());
        assert!(
            scratch.end_samples.iter().all(|&t| t == 0),
            "samples restart"
        );
        scratch.partition.weights.clone()
    };
    let stalled = shares_after(&|s| if s == 7 { 10_000_000 } else { 40_000 }, &|_| 40_000);
    assert!((stalled[0] - 0.5).abs() < 1e-12, "{stalled:?}");
    let slower = shares_after(&|_| 40_000, &|_| 60_000);
    // Half the correction: 0.5 · sqrt(mean / time), renormalised.
    let (a, b) = (0.5 * (50.0f64 / 40.0).sqrt(), 0.5 * (50.0f64 / 60.0).sqrt());
    assert!((slower[0] - a / (a + b)).abs() < 1e-12, "{slower:?}");
}

#[test]
fn a_rebalance_keeps_the_lists_where_no_bound_moves_and_makes_them_anew_where_one_does() {
    let (g, nl) = packed_list();
    let (ng, n) = (g.n_grains, g.len());
    let fresh = |weights: Vec<f64>| {
        let mut p = Partition {
            weights,
            ..Partition::default()
        };
        p.build(&nl, ng, n, 2);
        p
    };
    let per_chunk = BALANCE_INTERVAL as usize;
    let mut scratch = Scratch {
        partition: fresh(vec![0.5, 0.5]),
        ..Scratch::default()
    };
    let before = scratch.partition.clone();
    // Chunks that finish together keep their shares, bounds and lists.
    scratch.end_samples = vec![40_000; 2 * per_chunk];
    scratch.rebalance(&nl, ng, n);
    assert!(scratch.partition.shares_give_its_bounds(&nl, ng));
    assert_eq!(scratch.partition, before);
    // A late chunk 0 gives pairs away: its bound moves down, and every
    // list is what a fresh build with the new shares makes.
    scratch.end_samples = (0..2 * per_chunk)
        .map(|s| if s < per_chunk { 90_000 } else { 30_000 })
        .collect();
    scratch.rebalance(&nl, ng, n);
    assert!(scratch.partition.bounds[1] < before.bounds[1]);
    assert_eq!(scratch.partition, fresh(scratch.partition.weights.clone()));
}

/// A wall row goes to the chunk that holds every pair of its disks;
/// where none does, each disk goes to the chunk that holds every pair
/// it has (or to chunk 0 with none), or is shared: as a brute-force
/// scan of the pairs' i ends finds.
#[test]
fn wall_rows_and_disks_are_homed_in_the_chunk_of_all_their_pairs_or_shared() {
    use crate::sim::params::WallParams;
    use crate::sim::walls::Walls;
    let specs: Vec<GrainSpec> = (0..120)
        .map(|k| {
            let (x, y) = ((k % 10) as f64 + 0.05 * (k % 3) as f64, (k / 10) as f64);
            GrainSpec::at_rest(DVec2::new(x, y), 0.98)
        })
        .collect();
    let mut walls = Walls::new(10.0, -0.95, 11.95, &WallParams::default());
    let mut g = Grains::new(&specs, 2 * walls.n_disks, 1.0);
    let ng = g.n_grains;
    let n = g.len();
    walls.write_disks(&mut g.pos[ng..], &mut g.vel[ng..]);
    let mut nl = NeighborList::default();
    let geo = Geometry {
        lx: 10.0,
        ly_period: None,
    };
    nl.rebuild(&mut g, Some(&mut walls), geo, 0.3)
        .expect("rebuild");
    assert!(nl.pairs.iter().any(|p| p.j as usize >= ng), "wall pairs");
    let (mut seen_rows, mut seen_by_disk) = (0, 0);
    for (chunks, weights) in [
        (2, vec![0.5, 0.5]),
        (3, vec![0.3, 0.3, 0.4]),
        (3, vec![0.1, 0.8, 0.1]),
        (4, vec![0.04, 0.32, 0.32, 0.32]),
        (5, vec![0.02, 0.02, 0.3, 0.3, 0.36]),
        (7, vec![0.02, 0.02, 0.02, 0.3, 0.3, 0.3, 0.04]),
    ] {
        let mut part = Partition {
            weights,
            ..Partition::default()
        };
        part.build(&nl, ng, n, chunks);
        let chunk_of = |i: usize| part.bounds.partition_point(|&b| b <= i) - 1;
        let chunks_of = |disks: Range<usize>| {
            let mut of: Vec<usize> = nl
                .pairs
                .iter()
                .filter(|p| disks.contains(&(p.j as usize)))
                .map(|p| chunk_of(p.i as usize))
                .collect();
            of.sort_unstable();
            of.dedup();
            of
        };
        let nd = walls.n_disks;
        let mut want_rows = [None; 2];
        let (mut homed, mut shared) = (vec![Vec::new(); chunks], Vec::new());
        for (side, want) in want_rows.iter_mut().enumerate() {
            let disks = ng + side * nd..ng + (side + 1) * nd;
            match chunks_of(disks.clone()).as_slice() {
                [] => *want = Some(if side == 0 { 0 } else { chunks - 1 }),
                [c] => *want = Some(*c),
                _ => {
                    for k in disks {
                        match chunks_of(k..k + 1).as_slice() {
                            [] => homed[0].push(k as u32),
                            [c] => homed[*c].push(k as u32),
                            _ => shared.push(k as u32),
                        }
                    }
                }
            }
        }
        assert_eq!(
            part.row_home, want_rows,
            "{chunks} chunks, {:?}",
            part.bounds
        );
        for (c, want) in homed.iter().enumerate() {
            let got = &part.homed_walls[part.homed_bounds[c]..part.homed_bounds[c + 1]];
            assert_eq!(got, want.as_slice(), "{chunks} chunks, chunk {c}");
        }
        assert_eq!(part.shared_walls, shared, "{chunks} chunks");
        seen_rows += part.row_home.iter().flatten().count();
        seen_by_disk += part.homed_walls.len() + part.shared_walls.len();
    }
    // Both ways were met.
    assert!(
        seen_rows > 0 && seen_by_disk > 0,
        "{seen_rows} {seen_by_disk}"
    );
}

/// Every chunking (rows with and without a home, uneven shares)
/// gives the serial kernel's bits for every disk, wall disks included, and
/// for the rows' totals, with the wall disks' entries of the arrays set
/// to NaN before every step: the pass neither reads them nor leaves one
/// unwritten.
/// One step of the walled box's pass (friction, no energy budget,
/// overlaps up to half a diameter).
fn box_step(
    law: &ContactLaw,
    walls: &crate::sim::walls::Walls,
    (g, nl, scratch): (&mut Grains, &mut NeighborList, &mut Scratch),
    chunks: usize,
    dt: f64,
    half_skin2: f64,
) -> StepFlags {
    forces_and_integrate::<true, false>(
        law,
        walls.motion(),
        g,
        nl,
        scratch,
        chunks,
        &StepConstants {
            dt,
            half_skin2,
            max_overlap_fraction: 0.5,
        },
    )
}

/// 120 grains in rows between sheared walls (fixed in y, period 10),
/// with their list: the walled box of the chunking tests.
fn walled_box() -> (crate::sim::walls::Walls, Grains, NeighborList) {
    use crate::sim::params::WallParams;
    use crate::sim::walls::{ShearDrive, Walls};
    let specs: Vec<GrainSpec> = (0..120)
        .map(|k| {
            let (x, y) = ((k % 10) as f64 + 0.05 * (k % 3) as f64, (k / 10) as f64);
            let mut s = GrainSpec::at_rest(DVec2::new(x, y), 1.03);
            s.vel = DVec2::new(0.01 * (k % 7) as f64 - 0.03, 0.02 * (k % 5) as f64 - 0.04);
            s.omega = 0.01 * (k % 4) as f64;
            s
        })
        .collect();
    let mut walls = Walls::new(10.0, -0.9, 11.9, &WallParams::default());
    walls.drive = ShearDrive {
        amplitude: 0.2,
        angular_freq: 0.05,
        ..ShearDrive::NONE
    };
    walls.vy = [0.01, -0.02];
    let mut g = Grains::new(&specs, 2 * walls.n_disks, 1.0);
    let ng = g.n_grains;
    let mut nl = NeighborList::default();
    let geo = Geometry {
        lx: 10.0,
        ly_period: None,
    };
    walls.write_disks(&mut g.pos[ng..], &mut g.vel[ng..]);
    nl.rebuild(&mut g, Some(&mut walls), geo, 0.6)
        .expect("rebuild");
    (walls, g, nl)
}

#[test]
fn every_chunking_gives_the_serial_kernels_bits_without_reading_the_wall_disk_arrays() {
    use crate::sim::params::Material;
    let dt = 0.05;
    let law = ContactLaw::new(&Material::default(), dt);
    let run = |chunks: usize, weights: Vec<f64>| {
        let (mut walls, mut g, mut nl) = walled_box();
        let (ng, n) = (g.n_grains, g.len());
        let mut scratch = Scratch::default();
        scratch.partition.weights = weights;
        let mut seen = Vec::new();
        for step in 0..20 {
            walls.drive_to(walls.drive.phase_at(step, dt));
            if chunks == 0 {
                // The kernel on the whole world, which reads the wall disks
                // from the arrays.
                walls.write_disks(&mut g.pos[ng..], &mut g.vel[ng..]);
                let constants = StepConstants {
                    dt,
                    half_skin2: 1.0,
                    max_overlap_fraction: 0.5,
                };
                crate::sim::kernel::forces_and_integrate::<true, false>(
                    &law,
                    &mut g,
                    &mut nl,
                    &mut [],
                    &constants,
                );
                let n_disks = (n - ng) / 2;
                for side in [0, 1] {
                    let disks = ng + side * n_disks..ng + (side + 1) * n_disks;
                    scratch.row_force[side] = row_force(&g.force[disks]);
                }
            } else {
                for k in ng..n {
                    g.pos[k] = DVec2::NAN;
                    g.vel[k] = DVec2::NAN;
                    g.omega[k] = f64::NAN;
                    g.force[k] = DVec2::NAN;
                    g.torque[k] = f64::NAN;
                }
                let state = (&mut g, &mut nl, &mut scratch);
                box_step(&law, &walls, state, chunks, dt, 1.0);
            }
            let bits = |v: DVec2| (v.x.to_bits(), v.y.to_bits());
            seen.extend(g.pos[..ng].iter().map(|&v| bits(v)));
            seen.extend(g.force.iter().map(|&v| bits(v)));
            seen.extend(g.torque.iter().map(|&t| (t.to_bits(), 0)));
            seen.extend(scratch.row_force.iter().map(|&v| bits(v)));
        }
        assert!(
            scratch.row_force.iter().all(|f| f.y != 0.0),
            "both rows in contact: {:?}",
            scratch.row_force
        );
        (seen, scratch.partition.row_home)
    };
    let (serial, _) = run(0, Vec::new());
    let (one_chunk, _) = run(1, Vec::new());
    assert!(one_chunk == serial, "one chunk");
    let mut homeless = 0;
    for (chunks, weights) in [
        (2, vec![0.5, 0.5]),
        (2, vec![0.2, 0.8]),
        (3, vec![0.3, 0.3, 0.4]),
        (4, vec![0.04, 0.32, 0.32, 0.32]),
        (7, vec![0.02, 0.02, 0.02, 0.3, 0.3, 0.3, 0.04]),
    ] {
        let (got, homes) = run(chunks, weights);
        homeless += homes.iter().filter(|h| h.is_none()).count();
        assert!(got == serial, "{chunks} chunks, rows at home in {homes:?}");
    }
    assert!(homeless > 0, "a row summed disk by disk was met");
}

#[test]
fn cross_pairs_are_every_pair_between_chunks_once_in_the_order_of_k_sums() {
    let (g, nl) = packed_list();
    let ng = g.n_grains;
    for (chunks, weights) in [
        (2, vec![0.5, 0.5]),
        (2, vec![0.3, 0.7]),
        (3, vec![0.2, 0.5, 0.3]),
        (5, vec![0.2; 5]),
    ] {
        let mut part = Partition {
            weights,
            ..Partition::default()
        };
        part.build(&nl, ng, g.len(), chunks);
        // Inner bounds start blocks of the energy books.
        assert!(
            part.bounds[1..chunks]
                .iter()
                .all(|&b| b.is_multiple_of(BUDGET_BLOCK) || b == ng),
            "{:?}",
            part.bounds
        );
        let chunk_of = |k: usize| part.bounds.partition_point(|&b| b <= k) - 1;
        // By brute force: (k, e) for every grain pair across chunks.
        let mut want: Vec<(usize, u32)> = nl
            .pairs
            .iter()
            .enumerate()
            .filter(|(_, p)| chunk_of(p.i as usize) != chunk_of(p.j as usize))
            .map(|(e, p)| (p.j as usize, e as u32))
            .collect();
        want.sort_unstable();
        assert!(
            want.len() > 10,
            "{chunks} chunks: {} cross pairs",
            want.len()
        );
        let got: Vec<(usize, u32)> = part
            .cross_pairs
            .iter()
            .map(|&e| (nl.pairs[e as usize].j as usize, e))
            .collect();
        assert_eq!(got, want, "{chunks} chunks");
        for c in 0..chunks {
            for &e in &part.cross_pairs[part.cross_bounds[c]..part.cross_bounds[c + 1]] {
                let p = &nl.pairs[e as usize];
                assert_eq!(
                    chunk_of(p.j as usize),
                    c,
                    "k in the chunk that evaluates it"
                );
                assert!(chunk_of(p.i as usize) < c, "i in an earlier chunk");
            }
        }
        let mut halo: Vec<u32> = want.iter().map(|&(k, _)| k as u32).collect();
        halo.dedup();
        assert_eq!(part.halo_grains, halo);
        assert_eq!(part.cross.len(), part.cross_pairs.len());
        for (&e, x) in part.cross_pairs.iter().zip(&part.cross) {
            let p = &nl.pairs[e as usize];
            assert_eq!((x.i, x.k, x.image), (p.i, p.j, p.image));
            assert_eq!(part.cross_ends[x.end as usize], p.i);
            assert_eq!(part.cross_by_pair[x.history as usize], e);
        }
        assert!(part.cross_ends.windows(2).all(|w| w[0] < w[1]));
        assert!(part.cross_by_pair.windows(2).all(|w| w[0] < w[1]));
        // What each chunk exports is its own: grains it holds, pairs it owns.
        for c in 0..chunks {
            let own = part.bounds[c]..part.bounds[c + 1];
            let runs = [
                (&part.halo_grains, &part.halo_bounds),
                (&part.cross_ends, &part.end_bounds),
            ];
            for (list, b) in runs {
                assert!(
                    list[b[c]..b[c + 1]]
                        .iter()
                        .all(|&k| own.contains(&(k as usize)))
                );
            }
            let by_pair = &part.cross_by_pair;
            let histories = &by_pair[part.history_bounds[c]..part.history_bounds[c + 1]];
            assert!(
                histories
                    .iter()
                    .all(|&e| own.contains(&(nl.pairs[e as usize].i as usize)))
            );
        }
        for b in [&part.halo_bounds, &part.end_bounds, &part.history_bounds] {
            assert_eq!((b.len(), b[0]), (chunks + 1, 0));
        }
        assert_eq!(part.halo_bounds[chunks], part.halo_grains.len());
        assert_eq!(part.end_bounds[chunks], part.cross_ends.len());
        assert_eq!(part.history_bounds[chunks], part.cross_by_pair.len());
    }
}
