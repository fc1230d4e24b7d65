//! The rheometer's contracts: the stress of a hand-built configuration, the
//! fabric normalisations, the linear elastic regime, saturation at large
//! amplitude, phase-exact sampling, and the energy books.

mod common;

use glam::DVec2;
use granrheo::protocol::fabric::FabricHistogram;
use granrheo::protocol::rheometer::{RheometerParams, RheometerReport, measure};
use granrheo::sim::observe::{self, StressContacts};
use granrheo::sim::{BoxSpec, GrainSpec, Material, SimParams, World};
use std::sync::atomic::AtomicBool;

fn run(gamma0: f64, frequency: f64, dt: f64, warmup: u32, cycles: u32) -> RheometerReport {
    let mut w = common::small_packing().world.clone();
    w.params.numerics.dt = dt;
    let params = RheometerParams {
        strain_amplitude: gamma0,
        frequency,
        warmup_cycles: warmup,
        cycles,
        samples_per_cycle: 200,
        ..RheometerParams::default()
    };
    measure(&mut w, &params, &AtomicBool::new(false), &mut |_| {}).expect("measurement")
}

#[test]
fn stress_of_a_hand_built_pair_matches_the_hand_calculation() {
    // Two unit disks along a 30° line, overlap 0.02, at rest, frictionless.
    let mut params = SimParams::default();
    params.material = Material {
        friction_coeff: 0.0,
        ..Material::default()
    };
    let (c, s) = (30f64.to_radians().cos(), 30f64.to_radians().sin());
    let r = 0.98;
    let specs = [
        GrainSpec::at_rest(DVec2::new(5.0, 5.0), 1.0),
        GrainSpec::at_rest(DVec2::new(5.0 + r * c, 5.0 + r * s), 1.0),
    ];
    let w = World::new(params, BoxSpec::Periodic { lx: 10.0, ly: 8.0 }, &specs).unwrap();
    let st = observe::stress(&w, StressContacts::GrainGrain);
    // x = r_i − r_j = −r n̂ (i = 0), f on i = −k δ n̂: x_α f_β = r k δ n̂_α n̂_β.
    let k_delta = 0.02;
    let area = 80.0;
    let expect = |a: f64, b: f64| -(r * k_delta * a * b) / area;
    assert!(
        (st.xx - expect(c, c)).abs() < 1e-15,
        "σ_xx {} vs {}",
        st.xx,
        expect(c, c)
    );
    assert!((st.yy - expect(s, s)).abs() < 1e-15);
    assert!((st.xy - expect(c, s)).abs() < 1e-15);
    assert!(st.coupled.abs() < 1e-18, "central force: no coupled stress");
    assert!((st.pressure() - r * k_delta / (2.0 * area)).abs() < 1e-15);
}

#[test]
fn fabric_distributions_are_normalised() {
    // At rest with static tangential forces: a frictional packing (a
    // frictionless one carries none until it is sheared).
    let w = &common::small_frictional_packing().world;
    let mut h = FabricHistogram::new(36);
    h.add_world(w, StressContacts::GrainGrain);
    let f = h.fabric();
    assert!(
        (f.integral_density - 1.0).abs() < 1e-12,
        "∫ρ = {}",
        f.integral_density
    );
    assert!(
        (f.integral_zeta_n - 1.0).abs() < 1e-12,
        "∫ζ_N = {}",
        f.integral_zeta_n
    );
    // Torque balance of the packing at rest: the torques on the grains,
    // Σ_c f_t (d_i + d_j)/2 (grain ends only), cancel up to the residual
    // motion (≤ 2.6e-6 of Σ |…| for this packing prepared with seeds 1–8).
    // ∫ζ_T = ⟨F_T⟩/⟨F_N⟩ is the unweighted mean, which polydispersity and
    // the walls leave small but not zero (|∫ζ_T| ≤ 4.4e-3 there), against
    // the scale ⟨|F_T|⟩/⟨F_N⟩ ≈ 0.17–0.30 of the tangential forces.
    let (mut moment, mut moment_abs, mut ft_abs, mut fn_sum) = (0.0, 0.0, 0.0, 0.0);
    let ng = w.grains.n_grains;
    for c in observe::contacts(w) {
        // The torque on the grains only: a wall disk's does not count.
        let d = &w.grains.diameter;
        let arm = 0.5 * (d[c.i] + if c.j < ng { d[c.j] } else { 0.0 });
        moment += arm * c.force.tangential;
        moment_abs += arm * c.force.tangential.abs();
        if c.j < ng {
            ft_abs += c.force.tangential.abs();
            fn_sum += c.force.normal;
        }
    }
    assert!(
        moment.abs() < 1e-4 * moment_abs,
        "Σ f_t (d_i + d_j)/2 = {moment} of {moment_abs}"
    );
    assert!(
        f.integral_zeta_t.abs() < 0.1 * ft_abs / fn_sum,
        "∫ζ_T = {} against ⟨|F_T|⟩/⟨F_N⟩ = {}",
        f.integral_zeta_t,
        ft_abs / fn_sum
    );
    assert!((f.a - 1.0 / std::f64::consts::TAU).abs() < 1e-12);
    // π-periodic: bins θ and θ + π agree.
    for k in 0..18 {
        assert_eq!(h.count[k], h.count[k + 18]);
    }
}

#[test]
fn small_amplitudes_are_linear_elastic() {
    // P̂ = 1e-3; γ0/P̂ = 0.05 and 0.1. How far the linear regime reaches is
    // a property of the packing at N = 200: this one is linear to 3 %; of
    // the packings from seeds 1–16, 14 are, and two soften already (G′ −11 %
    // and −14 % from γ0 = 5e-5 to 1e-4, `GRANRHEO_TEST_SEED=2` and 7).
    let a = run(5e-5, 1e-3, 0.05, 1, 2);
    let b = run(1e-4, 1e-3, 0.05, 1, 2);
    let (ga, sa) = a.stat(|c| c.moduli.storage);
    let (gb, sb) = b.stat(|c| c.moduli.storage);
    let (la, _) = a.stat(|c| c.moduli.loss);
    let (fa, _) = a.stat(|c| c.moduli.storage_fourier);
    assert!(ga > 0.0);
    assert!(
        (ga - gb).abs() < 0.03 * ga + 3.0 * (sa + sb),
        "G′ {ga} vs {gb} (spreads {sa}, {sb})"
    );
    assert!(la.abs() < 0.1 * ga, "G″ = {la} should be ≪ G′ = {ga}");
    assert!(
        (fa - ga).abs() < 0.05 * ga,
        "an ellipse: both definitions agree ({fa} vs {ga})"
    );
    let (i3, _) = a.stat(|c| c.moduli.i3_over_i1);
    assert!(i3 < 0.05, "I3/I1 = {i3}");
    assert!(a.complete && a.cycles.len() == 3 && a.measured().count() == 2);
}

#[test]
fn large_amplitudes_saturate_the_stress_ratio() {
    // The peak of |σ_xy|/P per cycle, averaged over the measured cycles: the
    // peak of one cycle of 200 grains scatters by ±15 % between preparations,
    // as much as the test's margin.
    let ratio = |r: &RheometerReport| {
        let measured = r.params.warmup_cycles..r.params.warmup_cycles + r.params.cycles;
        let peak = |cycle: u32| {
            r.samples
                .iter()
                .filter(|s| s.cycle == cycle)
                .map(|s| s.stress_xy.abs() / (-0.5 * (s.stress_xx + s.stress_yy)))
                .fold(0.0, f64::max)
        };
        measured.clone().map(peak).sum::<f64>() / measured.len() as f64
    };
    let a = ratio(&run(0.05, 1e-3, 0.05, 1, 4));
    let large = run(0.1, 1e-3, 0.05, 1, 4);
    let b = ratio(&large);
    assert!((0.1..1.0).contains(&a), "σ/P = {a}");
    // Doubling γ0 would double σ/P in the elastic regime; here the ratio
    // creeps up with the strain rate (b/a = 0.96–1.21 over nine preparations).
    assert!(
        (0.8..1.35).contains(&(b / a)),
        "σ/P saturates: {a} at γ0 = 0.05, {b} at 0.1"
    );
    // And the loop is far from an ellipse: a third harmonic well above the
    // linear regime's (over ten preparations I3/I1 = 0.048–0.12 here against
    // 0.0002–0.015 at γ0 = 5e-5, at least 3.6 times as large).
    let (i3, _) = large.stat(|c| c.moduli.i3_over_i1);
    let (i3_linear, _) = run(5e-5, 1e-3, 0.05, 1, 2).stat(|c| c.moduli.i3_over_i1);
    assert!(
        i3 > 0.03 && i3 > 2.5 * i3_linear,
        "I3/I1 = {i3} at γ0 = 0.1 against {i3_linear} at 5e-5"
    );
}

#[test]
fn results_do_not_depend_on_how_dt_divides_the_period() {
    // 20 000 steps per cycle against 20 040.08: samples land between steps.
    let a = run(1e-4, 1e-3, 0.05, 1, 2);
    let b = run(1e-4, 1e-3, 0.0499, 1, 2);
    let (ga, sa) = a.stat(|c| c.moduli.storage);
    let (gb, sb) = b.stat(|c| c.moduli.storage);
    assert!(
        (ga - gb).abs() < 0.02 * ga + 2.0 * (sa + sb),
        "G′ {ga} vs {gb}"
    );
    // Every sample sits on its phase.
    for (k, s) in b.samples.iter().enumerate() {
        let phase = std::f64::consts::TAU * k as f64 / 200.0;
        assert!((s.phase - phase).abs() < 1e-12 * phase.max(1.0));
        assert!((s.strain - 1e-4 * phase.sin()).abs() < 1e-18);
    }
}

#[test]
fn the_energy_books_close_and_the_error_shrinks_with_dt() {
    let imbalance = |dt: f64| {
        run(0.02, 1e-3, dt, 1, 1)
            .energy
            .expect("books")
            .relative_imbalance
            .abs()
    };
    let coarse = imbalance(0.05);
    let fine = imbalance(0.025);
    assert!(coarse < 0.02, "imbalance {coarse} at Δt = 0.05");
    assert!(
        fine < 0.75 * coarse,
        "imbalance {coarse} at Δt = 0.05, {fine} at 0.025"
    );
}

#[test]
fn measurements_are_bitwise_identical_for_1_and_2_threads() {
    let go = |threads: usize| {
        let mut w = common::small_packing().world.clone();
        w.parallel_min_pairs = 0;
        let params = RheometerParams {
            strain_amplitude: 0.02,
            frequency: 2e-3,
            warmup_cycles: 0,
            cycles: 1,
            samples_per_cycle: 40,
            ..RheometerParams::default()
        };
        common::on_threads(threads, || {
            measure(&mut w, &params, &AtomicBool::new(false), &mut |_| {}).unwrap()
        })
    };
    let (a, b) = (go(1), go(2));
    let ea = a.energy.unwrap();
    let eb = b.energy.unwrap();
    assert!(
        ea.wall_work > 0.0 && ea.tangential_total > 0.0 && ea.sliding != 0.0,
        "{ea:?}"
    );
    assert_eq!(
        format!("{ea:?}"),
        format!("{eb:?}"),
        "energy books differ between thread counts"
    );
    for (x, y) in a.samples.iter().zip(&b.samples) {
        assert_eq!(x.stress_xy.to_bits(), y.stress_xy.to_bits());
        assert_eq!(x.elastic_energy.to_bits(), y.elastic_energy.to_bits());
    }
}

/// The walls' shear work per cycle equals the loop area of the contact
/// stress times the box, L_x L_0 ∮σ_xy dγ, up to the grains' inertia: two
/// independent measurements of the same dissipated work.
#[test]
fn wall_work_matches_the_stress_loop_area() {
    let mut world = common::small_packing().world.clone();
    let params = RheometerParams {
        strain_amplitude: 2e-2,
        frequency: 1e-3,
        warmup_cycles: 1,
        cycles: 2,
        samples_per_cycle: 200,
        stress_contacts: granrheo::sim::observe::StressContacts::WithWalls,
        energy_budget: false,
        ..RheometerParams::default()
    };
    let report = measure(
        &mut world,
        &params,
        &std::sync::atomic::AtomicBool::new(false),
        &mut |_| {},
    )
    .unwrap();
    for c in report.measured() {
        assert!(
            c.wall_shear_work > 0.0,
            "the walls do work on a dissipative packing"
        );
        let rel = (c.stress_work - c.wall_shear_work) / c.wall_shear_work;
        assert!(
            rel.abs() < 0.05,
            "cycle {}: wall work {} vs L_x L_0 ∮σ dγ {} ({rel:+.3})",
            c.cycle,
            c.wall_shear_work,
            c.stress_work
        );
    }
}

#[test]
fn observing_never_changes_the_trajectory_so_fewer_cycles_are_a_prefix() {
    // `bench accuracy` reads settings with fewer cycles off one long run:
    // that is only sound if warm-up vs measured, the energy books and the
    // fabric leave the dynamics alone. Both runs start from the same packing.
    let long = {
        let mut w = common::small_packing().world.clone();
        let params = RheometerParams {
            strain_amplitude: 2e-3,
            frequency: 1e-2,
            warmup_cycles: 0,
            cycles: 4,
            samples_per_cycle: 40,
            fabric_phases: Vec::new(),
            energy_budget: false,
            ..RheometerParams::default()
        };
        measure(&mut w, &params, &AtomicBool::new(false), &mut |_| {}).expect("measurement")
    };
    let short = {
        let mut w = common::small_packing().world.clone();
        let params = RheometerParams {
            strain_amplitude: 2e-3,
            frequency: 1e-2,
            warmup_cycles: 1,
            cycles: 2,
            samples_per_cycle: 40,
            ..RheometerParams::default()
        };
        measure(&mut w, &params, &AtomicBool::new(false), &mut |_| {}).expect("measurement")
    };
    assert_eq!(short.cycles.len(), 3);
    for (a, b) in short.cycles.iter().zip(&long.cycles) {
        assert_eq!(a.moduli, b.moduli, "cycle {}", a.cycle);
    }
    for (a, b) in short.samples.iter().zip(&long.samples) {
        assert_eq!(a.stress_xy.to_bits(), b.stress_xy.to_bits());
    }
}
