//! Structure-of-arrays state of every disk the contact law sees: mobile
//! grains, fixed grains (infinite mass, imposed constant velocity) and, at the
//! end, the wall disks (positions written by the walls each step).

use glam::DVec2;

/// Mass of a grain of diameter `d` (same material density, m0 = 1 at d0 = 1).
#[inline]
pub fn mass_of_diameter(d: f64) -> f64 {
    d * d
}

/// Moment of inertia of a uniform disk, I = m d² / 8.
#[inline]
pub fn inertia_of(mass: f64, d: f64) -> f64 {
    mass * d * d / 8.0
}

/// One disk as given by a scene or a test, before it goes into the arrays.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GrainSpec {
    /// Centre.
    pub pos: DVec2,
    /// Velocity.
    pub vel: DVec2,
    /// Angular velocity (z).
    pub omega: f64,
    /// Diameter in d0.
    pub diameter: f64,
    /// Fixed grains keep their velocity (infinite mass and inertia).
    pub fixed: bool,
}

impl GrainSpec {
    /// A mobile grain at rest.
    pub fn at_rest(pos: DVec2, diameter: f64) -> Self {
        Self {
            pos,
            vel: DVec2::ZERO,
            omega: 0.0,
            diameter,
            fixed: false,
        }
    }
}

/// The arrays. Index ranges: `0..n_grains` are grains (mobile or fixed),
/// `n_grains..len()` are wall disks.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Grains {
    /// Centres (not wrapped between neighbour-list rebuilds).
    pub pos: Vec<DVec2>,
    /// Velocities.
    pub vel: Vec<DVec2>,
    /// Rotation angles θ.
    pub angle: Vec<f64>,
    /// Angular velocities ω.
    pub omega: Vec<f64>,
    /// Diameters.
    pub diameter: Vec<f64>,
    /// 1/m, zero for fixed grains and wall disks.
    pub inv_mass: Vec<f64>,
    /// 1/I, zero for fixed grains and wall disks.
    pub inv_inertia: Vec<f64>,
    /// Total contact force of the last step.
    pub force: Vec<DVec2>,
    /// Total contact torque of the last step.
    pub torque: Vec<f64>,
    /// Number of grains (the rest are wall disks).
    pub n_grains: usize,
}

impl Grains {
    /// Arrays for `specs` followed by `n_wall_disks` wall disks of diameter
    /// `wall_diameter` (positions set later by the walls).
    pub fn new(specs: &[GrainSpec], n_wall_disks: usize, wall_diameter: f64) -> Self {
        let n = specs.len() + n_wall_disks;
        let mut g = Self {
            pos: Vec::with_capacity(n),
            vel: Vec::with_capacity(n),
            angle: vec![0.0; n],
            omega: Vec::with_capacity(n),
            diameter: Vec::with_capacity(n),
            inv_mass: Vec::with_capacity(n),
            inv_inertia: Vec::with_capacity(n),
            force: vec![DVec2::ZERO; n],
            torque: vec![0.0; n],
            n_grains: specs.len(),
        };
        for s in specs {
            g.pos.push(s.pos);
            g.vel.push(s.vel);
            g.omega.push(s.omega);
            g.diameter.push(s.diameter);
            g.inv_mass.push(0.0);
            g.inv_inertia.push(0.0);
        }
        for _ in 0..n_wall_disks {
            g.pos.push(DVec2::ZERO);
            g.vel.push(DVec2::ZERO);
            g.omega.push(0.0);
            g.diameter.push(wall_diameter);
            g.inv_mass.push(0.0);
            g.inv_inertia.push(0.0);
        }
        for (i, s) in specs.iter().enumerate() {
            if !s.fixed {
                g.set_diameter(i, s.diameter);
            }
        }
        g
    }

    /// Total number of disks, wall disks included.
    #[inline]
    pub fn len(&self) -> usize {
        self.pos.len()
    }

    /// True when there are no disks at all.
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.pos.is_empty()
    }

    /// True for a grain that the integrator moves.
    #[inline]
    pub fn is_mobile(&self, i: usize) -> bool {
        self.inv_mass[i] > 0.0
    }

    /// Changes a mobile grain's diameter; its mass and inertia follow d².
    pub fn set_diameter(&mut self, i: usize, d: f64) {
        self.diameter[i] = d;
        let m = mass_of_diameter(d);
        self.inv_mass[i] = 1.0 / m;
        self.inv_inertia[i] = 1.0 / inertia_of(m, d);
    }

    /// Mass of grain `i` (infinite for fixed grains and wall disks).
    #[inline]
    pub fn mass(&self, i: usize) -> f64 {
        1.0 / self.inv_mass[i]
    }

    /// The largest diameter of any disk, wall disks included.
    pub fn max_diameter(&self) -> f64 {
        self.diameter.iter().copied().fold(0.0, f64::max)
    }

    /// Smallest reduced mass m_i m_j/(m_i+m_j) of any pair that can touch
    /// (a mobile grain against an immobile disk counts with its own mass).
    pub fn min_reduced_mass(&self) -> f64 {
        let mut masses: Vec<f64> = (0..self.n_grains)
            .filter(|&i| self.is_mobile(i))
            .map(|i| self.mass(i))
            .collect();
        masses.sort_by(f64::total_cmp);
        let has_immobile = self.len() > masses.len();
        match masses.as_slice() {
            [] => f64::INFINITY,
            [m] => {
                if has_immobile {
                    *m
                } else {
                    f64::INFINITY
                }
            }
            [a, b, ..] => {
                let pair = a * b / (a + b);
                if has_immobile { pair.min(*a) } else { pair }
            }
        }
    }
}
