//! The contact law of docs/model.md (Cundall–Strack linear spring–dashpot
//! with Coulomb friction): one inlined, pure function per pair, shared by the
//! step kernels, the observers and the state dump so that they can never
//! disagree.

use glam::DVec2;

use super::params::Material;

/// The law's coefficients with Δt folded in, copied into the kernels.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactLaw {
    /// k_n.
    pub kn: f64,
    /// k_t.
    pub kt: f64,
    /// ξ_n.
    pub xi_n: f64,
    /// ξ_t.
    pub xi_t: f64,
    /// μ.
    pub mu: f64,
    /// 1/k_t (0 when k_t = 0, which only the frictionless kernel allows).
    pub inv_kt: f64,
    /// Clamp the normal force at zero.
    pub clamp: bool,
    /// Δt, for advancing the tangential history.
    pub dt: f64,
}

impl ContactLaw {
    /// The law for `material` at time step `dt`.
    pub fn new(material: &Material, dt: f64) -> Self {
        Self {
            kn: material.normal_stiffness,
            kt: material.tangential_stiffness,
            xi_n: material.normal_damping,
            xi_t: material.tangential_damping,
            mu: material.friction_coeff,
            inv_kt: if material.tangential_stiffness > 0.0 {
                1.0 / material.tangential_stiffness
            } else {
                0.0
            },
            clamp: material.clamp_tensile_normal,
            dt,
        }
    }
}

/// Kinematics of one pair as the kernels read them from the arrays.
#[derive(Clone, Copy, Debug)]
pub struct PairState {
    /// r_i − r_j with the periodic image applied.
    pub rij: DVec2,
    /// d_i.
    pub di: f64,
    /// d_j.
    pub dj: f64,
    /// v_i − v_j.
    pub dv: DVec2,
    /// ω_i.
    pub wi: f64,
    /// ω_j.
    pub wj: f64,
}

/// The outcome of the law for a pair in contact.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ContactForce {
    /// Total force on i (f_n + f_t); j receives the opposite.
    pub force: DVec2,
    /// Signed normal force k_n δ − ξ_n u_n (positive = repulsive).
    pub normal: f64,
    /// Signed tangential force along t = ẑ × n.
    pub tangential: f64,
    /// δ = d_ij − r.
    pub overlap: f64,
    /// The contact slid this step (|F_trial| > μ|f_n|).
    pub sliding: bool,
    /// The updated tangential history s.
    pub history: f64,
    /// Normal relative velocity u_n = c·n.
    pub normal_speed: f64,
    /// Tangential relative velocity u_t = c·t (0 in the frictionless kernel).
    pub tangential_speed: f64,
}

impl ContactForce {
    /// Torque on grain i; on j it is the same with d_j (docs/model.md:
    /// T = −(d/2) t·f).
    #[inline(always)]
    pub fn torque_on(&self, diameter: f64) -> f64 {
        -(0.5 * diameter) * self.tangential
    }
}

/// |r_ij|² exactly as the law's contact test forms it, for the observers
/// that test contacts without the law.
#[inline(always)]
pub fn separation_squared(rij: DVec2) -> f64 {
    rij.x.mul_add(rij.x, rij.y * rij.y)
}

/// Evaluates the law; `None` when the disks do not touch (the caller then
/// forgets the history). `FRICTION = false` is the μ = 0 kernel: no history,
/// no tangential force.
#[inline(always)]
pub fn evaluate<const FRICTION: bool>(
    law: &ContactLaw,
    s: &PairState,
    history: f64,
) -> Option<ContactForce> {
    let dij = 0.5 * (s.di + s.dj);
    let rij = s.rij;
    let r2 = separation_squared(rij);
    if r2 >= dij * dij {
        return None;
    }
    // The kernels are bound by this chain's latency: the square root and the
    // division run side by side (1/r = r/r²), the projections on rij while
    // they do, and products and sums are fused.
    let r = r2.sqrt();
    let inv_r = r * (1.0 / r2);
    let n = rij * inv_r;
    let overlap = dij - r;
    let un = s.dv.x.mul_add(rij.x, s.dv.y * rij.y) * inv_r;
    let raw_normal = law.kn.mul_add(overlap, -(law.xi_n * un));
    let normal = if law.clamp {
        raw_normal.max(0.0)
    } else {
        raw_normal
    };
    let mut out = ContactForce {
        force: n * normal,
        normal,
        overlap,
        normal_speed: un,
        ..ContactForce::default()
    };
    if FRICTION {
        // t = ẑ × n.
        let dv_t = s.dv.y.mul_add(rij.x, -(s.dv.x * rij.y)) * inv_r;
        let ut = dv_t - 0.5 * s.di.mul_add(s.wi, s.dj * s.wj);
        let spring = ut.mul_add(law.dt, history);
        let trial = -law.kt.mul_add(spring, law.xi_t * ut);
        let limit = law.mu * normal.abs();
        // Slip: the force is μ|f_n| sign(F) and the history is rescaled so
        // that force and history agree, −(k_t s + ξ_t u_t) = μ|f_n| sign(F).
        let sliding = trial.abs() > limit;
        let slip = limit.copysign(trial);
        let rescaled = -law.xi_t.mul_add(ut, slip) * law.inv_kt;
        out.tangential = if sliding { slip } else { trial };
        out.history = if sliding { rescaled } else { spring };
        out.sliding = sliding;
        out.tangential_speed = ut;
        out.force = DVec2::new(
            n.x.mul_add(normal, -(n.y * out.tangential)),
            n.y.mul_add(normal, n.x * out.tangential),
        );
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn law(mu: f64) -> ContactLaw {
        ContactLaw::new(
            &Material {
                friction_coeff: mu,
                ..Material::default()
            },
            0.05,
        )
    }

    fn pair(rij: DVec2, dv: DVec2, wi: f64, wj: f64) -> PairState {
        PairState {
            rij,
            di: 1.0,
            dj: 1.0,
            dv,
            wi,
            wj,
        }
    }

    #[test]
    fn separated_disks_do_not_interact() {
        assert!(
            evaluate::<true>(
                &law(1.0),
                &pair(DVec2::new(1.0, 0.0), DVec2::ZERO, 0.0, 0.0),
                0.0
            )
            .is_none()
        );
    }

    #[test]
    fn static_overlap_gives_a_pure_repulsion() {
        let c = evaluate::<true>(
            &law(1.0),
            &pair(DVec2::new(0.0, 0.9), DVec2::ZERO, 0.0, 0.0),
            0.0,
        )
        .unwrap();
        assert!((c.overlap - 0.1).abs() < 1e-15);
        assert!((c.force - DVec2::new(0.0, 0.1)).length() < 1e-15);
        assert_eq!(c.tangential, 0.0);
    }

    #[test]
    fn rolling_without_slip_has_zero_tangential_velocity() {
        // j fixed below i; i rolls to the right: v_i = ω r with ω < 0 (clockwise),
        // while j counter-rotates in place so the surfaces move together.
        let r = 0.5;
        let omega = -0.2;
        // t = ẑ × n with n = +y is −x; contact surface of i moves at v_i + ω ẑ×(−r n).
        // Pure rolling of i over a fixed, non-rotating j: v_i = −ω r x̂.
        let s = pair(
            DVec2::new(0.0, 0.999),
            DVec2::new(-omega * r, 0.0),
            omega,
            0.0,
        );
        let c = evaluate::<true>(&law(1.0), &s, 0.0).unwrap();
        assert!(c.history.abs() < 1e-15, "u_t dt = {}", c.history);
        assert!(c.tangential.abs() < 1e-15);
    }

    #[test]
    fn coulomb_limit_and_history_consistency() {
        let l = law(0.5);
        let s = pair(DVec2::new(0.0, 0.99), DVec2::new(0.3, 0.0), 0.0, 0.0);
        let c = evaluate::<true>(&l, &s, 0.0).unwrap();
        assert!(c.sliding);
        assert!((c.tangential.abs() - 0.5 * c.normal.abs()).abs() < 1e-15);
        // The rescaled history reproduces the force exactly.
        let ut = s.dv.dot(DVec2::new(-1.0, 0.0));
        assert!((-(l.kt * c.history + l.xi_t * ut) - c.tangential).abs() < 1e-16);
    }

    #[test]
    fn frictionless_kernel_has_no_tangential_part() {
        let s = pair(DVec2::new(0.0, 0.99), DVec2::new(0.3, 0.0), 1.0, 0.0);
        let c = evaluate::<false>(&law(0.0), &s, 0.0).unwrap();
        assert_eq!(c.tangential, 0.0);
        assert_eq!(c.force.x, 0.0);
    }

    /// The law as docs/model.md writes it, without fused operations, for
    /// comparison.
    fn textbook(law: &ContactLaw, s: &PairState, history: f64) -> Option<ContactForce> {
        let dij = 0.5 * (s.di + s.dj);
        let r = s.rij.length();
        if r >= dij {
            return None;
        }
        let n = s.rij / r;
        let t = DVec2::new(-n.y, n.x);
        let un = s.dv.dot(n);
        let raw = law.kn * (dij - r) - law.xi_n * un;
        let normal = if law.clamp { raw.max(0.0) } else { raw };
        let ut = s.dv.dot(t) - 0.5 * (s.di * s.wi + s.dj * s.wj);
        let spring = history + ut * law.dt;
        let trial = -(law.kt * spring + law.xi_t * ut);
        let (tangential, history) = if trial.abs() > law.mu * normal.abs() {
            let slip = law.mu * normal.abs() * trial.signum();
            (slip, -(slip + law.xi_t * ut) / law.kt)
        } else {
            (trial, spring)
        };
        Some(ContactForce {
            force: n * normal + t * tangential,
            normal,
            tangential,
            history,
            ..ContactForce::default()
        })
    }

    #[test]
    fn fused_law_agrees_with_the_textbook_formulas() {
        let l = law(0.5);
        let mut x = 0x9e37_79b9_7f4a_7c15_u64;
        let mut uniform = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let mut touching = 0;
        for _ in 0..100_000 {
            let s = PairState {
                rij: DVec2::new(uniform(), uniform()) * 2.0,
                di: 0.85 + 0.3 * uniform(),
                dj: 0.85 + 0.3 * uniform(),
                dv: DVec2::new(uniform(), uniform()) * 0.01,
                wi: 0.01 * uniform(),
                wj: 0.01 * uniform(),
            };
            let h = 0.01 * uniform();
            match (textbook(&l, &s, h), evaluate::<true>(&l, &s, h)) {
                (Some(a), Some(b)) => {
                    touching += 1;
                    // Relative to the terms' size: δ = d_ij − r, k_n δ − ξ_n u_n
                    // and k_t s + ξ_t u_t cancel, and rounding differs there.
                    let un = (l.xi_n * b.normal_speed).abs();
                    let ut = (l.xi_t * b.tangential_speed).abs();
                    let spring = l.kt * (h.abs() + (b.tangential_speed * l.dt).abs());
                    let scale = l.kn * 0.5 * (s.di + s.dj) + un + ut + spring;
                    assert!((a.force - b.force).length() < 1e-14 * scale, "{a:?} {b:?}");
                    assert!((a.tangential - b.tangential).abs() < 1e-14 * scale);
                    assert!((a.history - b.history).abs() * l.kt < 1e-14 * scale);
                }
                (None, None) => {}
                (a, b) => panic!("contact test differs: {a:?} vs {b:?}"),
            }
        }
        assert!(touching > 10_000, "{touching} touching cases");
    }
}
