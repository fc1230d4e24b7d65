//! Contact-force fabric: angular histograms of the contact normals and the
//! normal and tangential forces, ζ_N, ζ_T, their fits and the
//! phenomenological stress they imply (docs/model.md, "Measurement").
//!
//! θ is the direction of n = (r_i − r_j)/|r_i − r_j|; each contact counts at
//! θ and θ + π, so the distributions are π-periodic. With f = F_N n + F_T t
//! (t = ẑ × n, F_T the signed tangential force on i along t; for the other
//! grain both n and t flip and so does f, so F_T is the same at θ + π):
//! ρ(θ) is the contact density (∫ρ dθ = 1), F_N(θ), F_T(θ) the mean forces per
//! bin, ⟨F_N⟩ = ∫ρ F_N dθ, ζ_N = ρ F_N/⟨F_N⟩ (∫ζ_N = 1), ζ_T = ρ F_T/⟨F_N⟩
//! (∫ζ_T = ⟨F_T⟩/⟨F_N⟩, zero when every grain is in torque balance).

use serde::Serialize;

use crate::sim::observe::{Contact, StressContacts, contacts};
use crate::sim::world::World;

/// Accumulated counts and force sums per θ bin over [0, 2π).
#[derive(Clone, Debug, PartialEq)]
pub struct FabricHistogram {
    /// Contact ends per bin.
    pub count: Vec<f64>,
    /// Σ F_N per bin.
    pub normal: Vec<f64>,
    /// Σ F_T per bin.
    pub tangential: Vec<f64>,
    /// Σ over accumulated snapshots of the measured σ_xy (for the comparison).
    pub stress_xy: f64,
    /// Σ of P_int = −(σ_xx + σ_yy)/2.
    pub pressure: f64,
    /// Snapshots accumulated.
    pub snapshots: usize,
}

/// The normalised distributions and their fits.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Fabric {
    /// Bin centres θ.
    pub theta: Vec<f64>,
    /// ρ(θ).
    pub density: Vec<f64>,
    /// F_N(θ).
    pub normal_force: Vec<f64>,
    /// F_T(θ).
    pub tangential_force: Vec<f64>,
    /// ζ_N(θ).
    pub zeta_n: Vec<f64>,
    /// ζ_T(θ).
    pub zeta_t: Vec<f64>,
    /// ⟨F_N⟩.
    pub mean_normal_force: f64,
    /// Fit ζ_N ≈ a + b sin 2θ.
    pub a: f64,
    /// Fit ζ_N ≈ a + b sin 2θ.
    pub b: f64,
    /// Fit ζ_T ≈ c cos 2θ.
    pub c: f64,
    /// ∫ρ dθ (1 by construction).
    pub integral_density: f64,
    /// ∫ζ_N dθ (1 by construction).
    pub integral_zeta_n: f64,
    /// ∫ζ_T dθ (≈ 0 in torque balance).
    pub integral_zeta_t: f64,
    /// Mean measured σ_xy over the snapshots.
    pub stress_xy: f64,
    /// σ_xy ≈ −2P ∫ [ζ_N n_x n_y + ζ_T (n_x t_y + t_x n_y)/2] dθ from the
    /// fits, = −πP(b + c) (the form of docs/model.md with t → −t, our
    /// tangent).
    pub stress_xy_phenomenological: f64,
    /// The same integral over the measured ζ's (no fit).
    pub stress_xy_from_bins: f64,
    /// Mean P_int used in the two estimates.
    pub pressure: f64,
}

impl FabricHistogram {
    /// An empty histogram of `bins` bins.
    pub fn new(bins: usize) -> Self {
        Self {
            count: vec![0.0; bins],
            normal: vec![0.0; bins],
            tangential: vec![0.0; bins],
            stress_xy: 0.0,
            pressure: 0.0,
            snapshots: 0,
        }
    }

    /// Adds one contact at both θ and θ + π.
    pub fn add_contact(&mut self, c: &Contact) {
        let bins = self.count.len();
        let theta = c.rij.y.atan2(c.rij.x);
        for t in [theta, theta + std::f64::consts::PI] {
            let u = t.rem_euclid(std::f64::consts::TAU) / std::f64::consts::TAU;
            let b = ((u * bins as f64) as usize).min(bins - 1);
            self.count[b] += 1.0;
            self.normal[b] += c.force.normal;
            self.tangential[b] += c.force.tangential;
        }
    }

    /// Adds the current contacts of `world` (grain–grain only unless
    /// `which` includes walls) and its stress.
    pub fn add_world(&mut self, world: &World, which: StressContacts) {
        let ng = world.n_grains();
        for c in contacts(world) {
            if c.j < ng || which == StressContacts::WithWalls {
                self.add_contact(&c);
            }
        }
        let s = crate::sim::observe::stress(world, which);
        self.stress_xy += s.xy;
        self.pressure += s.pressure();
        self.snapshots += 1;
    }

    /// Normalises and fits.
    pub fn fabric(&self) -> Fabric {
        let bins = self.count.len();
        let dtheta = std::f64::consts::TAU / bins as f64;
        let total: f64 = self.count.iter().sum();
        let theta: Vec<f64> = (0..bins).map(|b| (b as f64 + 0.5) * dtheta).collect();
        let density: Vec<f64> = self
            .count
            .iter()
            .map(|&c| {
                if total > 0.0 {
                    c / (total * dtheta)
                } else {
                    0.0
                }
            })
            .collect();
        let mean_of = |sum: &[f64]| -> Vec<f64> {
            sum.iter()
                .zip(&self.count)
                .map(|(&s, &c)| if c > 0.0 { s / c } else { 0.0 })
                .collect()
        };
        let normal_force = mean_of(&self.normal);
        let tangential_force = mean_of(&self.tangential);
        let mean_normal: f64 = density
            .iter()
            .zip(&normal_force)
            .map(|(r, f)| r * f * dtheta)
            .sum();
        let zeta = |f: &[f64]| -> Vec<f64> {
            density
                .iter()
                .zip(f)
                .map(|(r, f)| {
                    if mean_normal != 0.0 {
                        r * f / mean_normal
                    } else {
                        0.0
                    }
                })
                .collect()
        };
        let zeta_n = zeta(&normal_force);
        let zeta_t = zeta(&tangential_force);
        // Least squares on the uniform grid: the basis is orthogonal there.
        let a = zeta_n.iter().sum::<f64>() / bins as f64;
        let b = 2.0
            * zeta_n
                .iter()
                .zip(&theta)
                .map(|(z, t)| z * (2.0 * t).sin())
                .sum::<f64>()
            / bins as f64;
        let c = 2.0
            * zeta_t
                .iter()
                .zip(&theta)
                .map(|(z, t)| z * (2.0 * t).cos())
                .sum::<f64>()
            / bins as f64;
        let snapshots = self.snapshots.max(1) as f64;
        let pressure = self.pressure / snapshots;
        let from_bins: f64 = theta
            .iter()
            .enumerate()
            .map(|(k, t)| {
                let (s, co) = t.sin_cos();
                // n = (cos, sin), t = (−sin, cos): n_x n_y = sc, (n_x t_y + t_x n_y)/2 = (c² − s²)/2.
                (zeta_n[k] * co * s + zeta_t[k] * 0.5 * (co * co - s * s)) * dtheta
            })
            .sum::<f64>()
            * -2.0
            * pressure;
        let integral = |v: &[f64]| v.iter().sum::<f64>() * dtheta;
        Fabric {
            integral_density: integral(&density),
            integral_zeta_n: integral(&zeta_n),
            integral_zeta_t: integral(&zeta_t),
            theta,
            density,
            normal_force,
            tangential_force,
            mean_normal_force: mean_normal,
            a,
            b,
            c,
            stress_xy: self.stress_xy / snapshots,
            stress_xy_phenomenological: -std::f64::consts::PI * pressure * (b + c),
            stress_xy_from_bins: from_bins,
            pressure,
            zeta_n,
            zeta_t,
        }
    }
}
