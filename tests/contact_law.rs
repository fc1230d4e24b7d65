//! Contracts of the contact law as the engine applies it: rolling without
//! slip, stick then slip at μ|f_n|, Newton's third law and momentum,
//! energy conservation without dissipation, the frictionless kernel.

mod common;

use glam::DVec2;
use granrheo::sim::contact::{ContactLaw, PairState, evaluate};
use granrheo::sim::observe;
use granrheo::sim::{BoxSpec, GrainSpec, Material, SimParams, World};

#[test]
fn a_disk_rolling_on_another_has_zero_tangential_relative_velocity() {
    // i sits on a fixed j (n = +y, t = −x) and rolls: v_i = −ω r x̂. After a
    // step, the history (∫ u_t dt) must still be zero to rounding, while
    // the same disk sliding without spin builds one up.
    let r = 0.5;
    let run = |omega: f64, vx: f64| {
        let specs = [
            GrainSpec {
                pos: DVec2::new(5.0, 5.0),
                vel: DVec2::ZERO,
                omega: 0.0,
                diameter: 1.0,
                fixed: true,
            },
            GrainSpec {
                pos: DVec2::new(5.0, 5.999),
                vel: DVec2::new(vx, 0.0),
                omega,
                diameter: 1.0,
                fixed: false,
            },
        ];
        let mut w = World::new(
            SimParams::default(),
            BoxSpec::Periodic { lx: 10.0, ly: 10.0 },
            &specs,
        )
        .unwrap();
        let before = observe::contacts(&w).next().unwrap();
        w.step().unwrap();
        before.force
    };
    let rolling = run(-0.2, 0.2 * r);
    assert!(
        rolling.history.abs() < 1e-17,
        "rolling history {}",
        rolling.history
    );
    assert!(rolling.tangential.abs() < 1e-17);
    let sliding = run(0.0, 0.2 * r);
    assert!(
        sliding.history.abs() > 1e-4,
        "sliding history {}",
        sliding.history
    );
}

#[test]
fn tangential_load_sticks_below_mu_fn_and_slides_at_it() {
    let mu = 0.4;
    let law = ContactLaw::new(
        &Material {
            friction_coeff: mu,
            ..Material::default()
        },
        0.05,
    );
    // Fixed overlap 0.01 (f_n = 0.01), constant tangential sliding speed.
    let ut = 1e-3;
    let state = PairState {
        rij: DVec2::new(0.0, 0.99),
        di: 1.0,
        dj: 1.0,
        dv: DVec2::new(-ut, 0.0),
        wi: 0.0,
        wj: 0.0,
    };
    let mut history = 0.0;
    let mut stuck_steps = 0;
    for step in 1..=400 {
        let c = evaluate::<true>(&law, &state, history).unwrap();
        let limit = mu * c.normal.abs();
        assert!(
            c.tangential.abs() <= limit * (1.0 + 1e-15),
            "step {step}: Coulomb cone violated"
        );
        if c.sliding {
            assert!(
                (c.tangential.abs() - limit).abs() <= 1e-15 * limit,
                "slip force is not μ|f_n|"
            );
            // The rescaled history reproduces the slip force exactly.
            assert!((-(law.kt * c.history + law.xi_t * ut) - c.tangential).abs() < 1e-18);
        } else {
            stuck_steps += 1;
            // Stick: the elastic history is ∫ u_t dt, force −(k_t s + ξ_t u_t).
            assert!((c.history - ut * law.dt * step as f64).abs() < 1e-15);
            assert!((c.tangential + law.kt * c.history + law.xi_t * ut).abs() < 1e-18);
        }
        history = c.history;
    }
    // Stick lasts until k_t s + ξ_t u_t reaches μ f_n = 0.004: s ≈ 0.006, 120 steps.
    assert!(
        (110..=125).contains(&stuck_steps),
        "stuck for {stuck_steps} steps"
    );
}

#[test]
fn forces_obey_newtons_third_law_and_momentum_is_conserved() {
    let mut w = common::periodic_world(SimParams::default(), 300, 24.0, 0.5, 0.5, 11);
    let p0 = observe::momentum(&w);
    let mut max_net: f64 = 0.0;
    let mut contacts_seen = 0;
    for _ in 0..2000 {
        contacts_seen += observe::contacts(&w).count();
        let (force, _) = observe::contact_totals(&w);
        let net = force.iter().fold(DVec2::ZERO, |a, &f| a + f);
        max_net = max_net.max(net.length());
        w.step().unwrap();
    }
    assert!(
        contacts_seen > 1000,
        "the test needs collisions ({contacts_seen})"
    );
    assert!(max_net < 1e-13, "net contact force {max_net}");
    let drift = (observe::momentum(&w) - p0).length();
    assert!(drift < 1e-12, "momentum drift {drift}");
}

#[test]
fn energy_is_conserved_without_damping_or_friction() {
    let mut params = SimParams::default();
    params.material = Material {
        friction_coeff: 0.0,
        normal_damping: 0.0,
        tangential_damping: 0.0,
        ..Material::default()
    };
    params.numerics.dt = 0.02;
    let mut w = common::periodic_world(params, 300, 24.0, 0.1, 0.0, 5);
    let energy = |w: &World| observe::kinetic_energy(w) + observe::elastic_energy(w);
    let e0 = energy(&w);
    let mut worst: f64 = 0.0;
    let mut contacts_seen = 0;
    for _ in 0..20_000 {
        w.step().unwrap();
        contacts_seen += observe::contacts(&w).count();
        worst = worst.max((energy(&w) - e0).abs() / e0);
    }
    assert!(
        contacts_seen > 10_000,
        "the test needs collisions ({contacts_seen})"
    );
    // Symplectic Euler: the error oscillates, bounded, O(Δt), no drift.
    assert!(worst < 5e-3, "relative energy error reached {worst}");
}

#[test]
fn the_frictionless_kernel_leaves_rotation_and_history_alone() {
    let mut params = SimParams::default();
    params.material.friction_coeff = 0.0;
    let mut w = common::periodic_world(params, 200, 20.0, 0.5, 0.3, 2);
    let omega0 = w.grains.omega.clone();
    w.run(2000).unwrap();
    assert_eq!(w.grains.omega, omega0);
    assert!(w.neighbors().pairs.iter().all(|p| p.history == 0.0));
    assert!(w.grains.torque.iter().all(|&t| t == 0.0));
}

#[test]
fn damped_frictional_grains_lose_energy_monotonically_on_average() {
    let mut w = common::periodic_world(SimParams::default(), 300, 24.0, 0.5, 0.5, 9);
    let e = |w: &World| observe::kinetic_energy(w) + observe::elastic_energy(w);
    let e0 = e(&w);
    w.run(5000).unwrap();
    assert!(e(&w) < 0.9 * e0, "dissipation: {} -> {}", e0, e(&w));
}
