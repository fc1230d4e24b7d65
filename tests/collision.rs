//! Two-disk head-on collision against the analytic damped oscillator.
//!
//! Equal disks (d = 1, m = 1, m* = 1/2) approach with relative speed v0.
//! While they touch, δ'' = −(k/m*) δ − (ξ/m*) δ', so with γ = ξ/(2m*) and
//! ω = sqrt(k/m* − γ²) the contact lasts t_c = π/ω (no clamping: it ends when
//! δ returns to 0) and the restitution coefficient is e = exp(−γ π/ω).

mod common;

use glam::DVec2;
use granrheo::sim::{BoxSpec, GrainSpec, Material, SimParams, World};

/// Two unit disks `gap` apart (centre to centre) closing at `v0`, no friction.
fn head_on(dt: f64, damping: f64, gap: f64, v0: f64) -> World {
    let mut params = SimParams::default();
    params.material = Material {
        friction_coeff: 0.0,
        normal_damping: damping,
        ..Material::default()
    };
    params.numerics.dt = dt;
    let disk = |x: f64, vx: f64| GrainSpec {
        pos: DVec2::new(x, 5.0),
        vel: DVec2::new(vx, 0.0),
        omega: 0.0,
        diameter: 1.0,
        fixed: false,
    };
    let specs = [
        disk(5.0 - 0.5 * gap, 0.5 * v0),
        disk(5.0 + 0.5 * gap, -0.5 * v0),
    ];
    World::new(params, BoxSpec::Periodic { lx: 10.0, ly: 10.0 }, &specs).unwrap()
}

struct Outcome {
    restitution: f64,
    contact_time: f64,
}

fn collide(dt: f64, damping: f64) -> Outcome {
    let v0 = 0.1;
    let mut w = head_on(dt, damping, 1.2, v0);
    let mut contact_steps = 0u64;
    let mut touched = false;
    for _ in 0..((20.0 / dt) as usize) {
        let touching = granrheo::sim::observe::contacts(&w).count() > 0;
        if touching {
            contact_steps += 1;
            touched = true;
        } else if touched {
            break;
        }
        w.step().unwrap();
    }
    assert!(touched, "the disks never met");
    let rel = w.grains.vel[1].x - w.grains.vel[0].x;
    Outcome {
        restitution: rel / v0,
        contact_time: contact_steps as f64 * dt,
    }
}

fn analytic(damping: f64) -> (f64, f64) {
    let m_eff = 0.5;
    let gamma = damping / (2.0 * m_eff);
    let omega = (1.0 / m_eff - gamma * gamma).sqrt();
    (
        (-gamma * std::f64::consts::PI / omega).exp(),
        std::f64::consts::PI / omega,
    )
}

#[test]
fn restitution_and_contact_time_match_the_damped_oscillator() {
    let damping = 0.2;
    let (e, tc) = analytic(damping);
    let o = collide(0.005, damping);
    assert!(
        (o.restitution - e).abs() < 0.01 * e,
        "e = {} vs analytic {e}",
        o.restitution
    );
    assert!(
        (o.contact_time - tc).abs() < 0.01 * tc,
        "t_c = {} vs analytic {tc}",
        o.contact_time
    );
}

/// Largest |δ_n − δ(t_n)| over the contact for disks that touch at t = 0
/// with closing speed v0, so that the contact starts on a step for every Δt.
fn overlap_error(dt: f64, damping: f64) -> f64 {
    let v0 = 0.1;
    let mut w = head_on(dt, damping, 1.0, v0);
    let gamma = damping;
    let omega = (2.0 - gamma * gamma).sqrt();
    let mut worst: f64 = 0.0;
    let steps = (0.9 * std::f64::consts::PI / omega / dt) as usize;
    for _ in 0..steps {
        w.step().unwrap();
        let t = w.time();
        let exact = v0 / omega * (-gamma * t).exp() * (omega * t).sin();
        let overlap = 1.0 - (w.grains.pos[1].x - w.grains.pos[0].x);
        worst = worst.max((overlap - exact).abs());
    }
    worst
}

#[test]
fn the_overlap_trajectory_converges_at_first_order_in_dt() {
    let errors: Vec<f64> = [0.04, 0.02, 0.01, 0.005]
        .iter()
        .map(|&dt| overlap_error(dt, 0.2))
        .collect();
    for w in errors.windows(2) {
        let ratio = w[0] / w[1];
        assert!(
            (1.7..2.4).contains(&ratio),
            "halving Δt divided the error by {ratio} (errors {errors:?})"
        );
    }
}

#[test]
fn restitution_and_contact_time_errors_shrink_with_dt() {
    // Where separation falls inside a step makes these errors oscillate in
    // sign, so assert their first-order envelope.
    let (e, tc) = analytic(0.2);
    for dt in [0.04, 0.02, 0.01, 0.005] {
        let o = collide(dt, 0.2);
        assert!(
            (o.restitution - e).abs() < 0.25 * dt,
            "Δt {dt}: e = {} vs {e}",
            o.restitution
        );
        assert!(
            (o.contact_time - tc).abs() <= 1.2 * dt,
            "Δt {dt}: t_c = {} vs {tc}",
            o.contact_time
        );
    }
}

#[test]
fn the_spec_damping_gives_a_strongly_inelastic_contact() {
    // ξ_n = 1: γ = 1, ω = 1, e = exp(−π) ≈ 0.043.
    let (e, _) = analytic(1.0);
    let o = collide(0.002, 1.0);
    assert!(
        (o.restitution - e).abs() < 0.05 * e + 1e-4,
        "e = {} vs {e}",
        o.restitution
    );
}
