//! Material and numerical parameters of the engine, their defaults and their
//! validation (docs/model.md). Everything is in the reduced units of `crate`
//! docs (d0 = m0 = k_n = 1 unless a field says otherwise).

use serde::{Deserialize, Serialize};

use super::error::ParamError;

/// The Cundall–Strack contact law's coefficients (docs/model.md, "Contact
/// law").
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Material {
    /// Normal spring constant k_n (default 1, the force unit).
    pub normal_stiffness: f64,
    /// Tangential spring constant k_t (default k_n / 2).
    pub tangential_stiffness: f64,
    /// Normal dashpot ξ_n (default sqrt(m0 k_n) = 1).
    pub normal_damping: f64,
    /// Tangential dashpot ξ_t (default ξ_n).
    pub tangential_damping: f64,
    /// Coulomb friction coefficient μ (default 1; 0 selects the frictionless kernel).
    pub friction_coeff: f64,
    /// Clamp the normal force at zero so the dashpot never pulls grains
    /// together (default false: the paper does not clamp).
    pub clamp_tensile_normal: bool,
}

impl Default for Material {
    fn default() -> Self {
        Self {
            normal_stiffness: 1.0,
            tangential_stiffness: 0.5,
            normal_damping: 1.0,
            tangential_damping: 1.0,
            friction_coeff: 1.0,
            clamp_tensile_normal: false,
        }
    }
}

impl Material {
    /// True when the frictionless kernel (no history, no torques) applies.
    pub fn is_frictionless(&self) -> bool {
        self.friction_coeff == 0.0
    }

    /// Checks every coefficient against its allowed range.
    pub fn validate(&self) -> Result<(), ParamError> {
        positive("material.normal_stiffness", self.normal_stiffness)?;
        non_negative("material.normal_damping", self.normal_damping)?;
        non_negative("material.tangential_damping", self.tangential_damping)?;
        in_range("material.friction_coeff", self.friction_coeff, 0.0, 100.0)?;
        if self.friction_coeff > 0.0 {
            // The slip rescale divides by k_t.
            positive("material.tangential_stiffness", self.tangential_stiffness)?;
        } else {
            non_negative("material.tangential_stiffness", self.tangential_stiffness)?;
        }
        Ok(())
    }
}

/// Parameters of the two rough walls (docs/model.md, "Box and walls").
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WallParams {
    /// Diameter d_w of the wall disks (default d0 = 1).
    pub disk_diameter: f64,
    /// Mass of one wall per wall disk, in m0; the wall mass is this times
    /// n_w (the choice of docs/model.md: m_w = n_w m0, so default 1).
    pub mass_per_disk: f64,
    /// Damping ξ_d of the wall's y motion (default ξ_n = 1).
    pub damping: f64,
}

impl Default for WallParams {
    fn default() -> Self {
        Self {
            disk_diameter: 1.0,
            mass_per_disk: 1.0,
            damping: 1.0,
        }
    }
}

impl WallParams {
    /// Checks every field against its allowed range.
    pub fn validate(&self) -> Result<(), ParamError> {
        in_range("walls.disk_diameter", self.disk_diameter, 0.1, 10.0)?;
        positive("walls.mass_per_disk", self.mass_per_disk)?;
        non_negative("walls.damping", self.damping)?;
        Ok(())
    }
}

/// Numerical parameters: time step, neighbour skin, blow-up guards.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Numerics {
    /// Time step Δt in sqrt(m0/k_n) (default 0.05).
    pub dt: f64,
    /// Verlet skin in d0: pairs closer than d_ij + skin are listed, and the
    /// list is rebuilt when any disk has moved more than skin/2 (default 0.3).
    pub skin: f64,
    /// A contact whose overlap exceeds this fraction of d_ij is a blow-up
    /// (default 0.3; physical overlaps at P̂ ≤ 1e-2 are below 0.02).
    pub max_overlap_fraction: f64,
    /// Steps between full health checks (overlaps, grains outside the walls);
    /// non-finite state is caught every step regardless (default 100).
    pub health_interval: u64,
}

impl Default for Numerics {
    fn default() -> Self {
        Self {
            dt: 0.05,
            skin: 0.3,
            max_overlap_fraction: 0.3,
            health_interval: 100,
        }
    }
}

impl Numerics {
    /// Checks the fields that do not depend on the grains (see
    /// [`stable_dt_bound`] for the time step's upper bound).
    pub fn validate(&self) -> Result<(), ParamError> {
        positive("numerics.dt", self.dt)?;
        in_range("numerics.skin", self.skin, 1e-3, 2.0)?;
        in_range(
            "numerics.max_overlap_fraction",
            self.max_overlap_fraction,
            1e-3,
            1.0,
        )?;
        if self.health_interval == 0 {
            return Err(ParamError::new("numerics.health_interval", "must be >= 1"));
        }
        Ok(())
    }
}

/// All engine parameters together.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimParams {
    /// Contact law.
    pub material: Material,
    /// Wall disks and wall dynamics.
    pub walls: WallParams,
    /// Time step and neighbour list.
    pub numerics: Numerics,
}

impl SimParams {
    /// Validates every part (the Δt stability bound needs the grains and is
    /// checked by `World::new`).
    pub fn validate(&self) -> Result<(), ParamError> {
        self.material.validate()?;
        self.walls.validate()?;
        self.numerics.validate()
    }
}

/// Largest Δt for which symplectic Euler is stable on the stiffest isolated
/// pair's normal mode, given the smallest reduced mass `min_reduced_mass` of
/// any possible contact.
///
/// For a linear oscillator x'' = -ω² x - 2ζω x' the semi-implicit Euler map
/// has characteristic polynomial λ² − (2 − b − a²)λ + (1 − b) with a = ωΔt,
/// b = 2ζωΔt; it is stable iff a² + 2b < 4. The normal mode has ω² = k_n/m*,
/// 2ζω = ξ_n/m*. Beyond this bound any contact blows up, so it is enforced.
pub fn stable_dt_bound(material: &Material, min_reduced_mass: f64) -> f64 {
    let m = min_reduced_mass;
    oscillator_dt_bound(material.normal_stiffness / m, material.normal_damping / m)
}

/// The same bound for the tangential (stick) mode of two uniform disks,
/// whose inverse effective mass is 3/m* (translation plus rotation):
/// ω² = 3k_t/m*, 2ζω = 3ξ_t/m*. Above it the stick state is not resolved and
/// the tangential force chatters, but the Coulomb cap keeps it bounded, so
/// this bound is available, not enforced (the paper's Δt = 0.05 exceeds it for
/// the 0.3 d0 grains at the start of the preparation: it is 0.030 there and
/// 0.157 for the final 0.7 d0 grains).
pub fn tangential_dt_bound(material: &Material, min_reduced_mass: f64) -> f64 {
    if material.is_frictionless() {
        return f64::INFINITY;
    }
    let m = min_reduced_mass;
    oscillator_dt_bound(
        3.0 * material.tangential_stiffness / m,
        3.0 * material.tangential_damping / m,
    )
}

/// Positive root Δt of (k/m) Δt² + 2 (ξ/m) Δt = 4.
pub(crate) fn oscillator_dt_bound(stiffness_per_mass: f64, damping_per_mass: f64) -> f64 {
    if stiffness_per_mass <= 0.0 {
        return if damping_per_mass > 0.0 {
            2.0 / damping_per_mass
        } else {
            f64::INFINITY
        };
    }
    let (a, b) = (stiffness_per_mass, 2.0 * damping_per_mass);
    (-b + (b * b + 16.0 * a).sqrt()) / (2.0 * a)
}

pub(crate) fn positive(field: &'static str, v: f64) -> Result<(), ParamError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(ParamError::new(
            field,
            format!("must be a finite number > 0 (got {v})"),
        ))
    }
}

pub(crate) fn non_negative(field: &'static str, v: f64) -> Result<(), ParamError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(ParamError::new(
            field,
            format!("must be a finite number >= 0 (got {v})"),
        ))
    }
}

pub(crate) fn in_range(field: &'static str, v: f64, lo: f64, hi: f64) -> Result<(), ParamError> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(())
    } else {
        Err(ParamError::new(
            field,
            format!(
                "must be in [{}, {}] (got {})",
                short(lo),
                short(hi),
                short(v)
            ),
        ))
    }
}

/// A number as a person writes it: 1e-8, not 0.00000001.
fn short(v: f64) -> String {
    if v != 0.0 && v.is_finite() && (v.abs() < 1e-3 || v.abs() >= 1e6) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_follow_the_spec() {
        let m = Material::default();
        assert_eq!(m.tangential_stiffness, m.normal_stiffness / 2.0);
        assert_eq!(m.tangential_damping, m.normal_damping);
        assert_eq!(Numerics::default().dt, 0.05);
        SimParams::default().validate().unwrap();
    }

    #[test]
    fn dt_bound_matches_the_undamped_limit() {
        let m = Material {
            normal_damping: 0.0,
            tangential_damping: 0.0,
            friction_coeff: 0.0,
            ..Material::default()
        };
        // Undamped: ω Δt < 2.
        let bound = stable_dt_bound(&m, 0.25);
        assert!((bound - 2.0 * 0.5).abs() < 1e-12, "{bound}");
        let m = Material {
            friction_coeff: 1.0,
            ..m
        };
        // Tangential mode: ω² = 3 k_t / m* = 6, so Δt < 2/sqrt(6).
        let t = tangential_dt_bound(&m, 0.25);
        assert!((t - 2.0 / 6f64.sqrt()).abs() < 1e-12, "{t}");
    }

    #[test]
    fn bad_values_name_their_field() {
        let m = Material {
            friction_coeff: -1.0,
            ..Material::default()
        };
        let e = m.validate().unwrap_err();
        assert!(e.to_string().contains("material.friction_coeff"), "{e}");
        let n = Numerics {
            dt: f64::NAN,
            ..Numerics::default()
        };
        assert!(
            n.validate()
                .unwrap_err()
                .to_string()
                .contains("numerics.dt")
        );
    }
}
