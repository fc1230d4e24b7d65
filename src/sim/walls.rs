//! The two rigid rough walls: rows of touching disks with imposed x motion
//! x_G^± = ±A sin(phase) and, under pressure control, the damped y dynamics
//! m_w dv^±/dt = ±(P_w^± − P) L_x − ξ_d v^± of the spec.

use glam::DVec2;

use super::params::WallParams;

/// Index of the bottom wall in the per-wall arrays.
pub const BOTTOM: usize = 0;
/// Index of the top wall in the per-wall arrays.
pub const TOP: usize = 1;

/// What holds the walls in y.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum WallControl {
    /// Walls do not move in y.
    Fixed,
    /// Both walls push with the target pressure P (force per length).
    Pressure(f64),
}

/// The oscillatory x drive. The phase is computed as a product, not a sum,
/// so it is exact at every step and continuous when Ω changes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ShearDrive {
    /// A, the x amplitude of each wall (γ0 = 2A/L_0).
    pub amplitude: f64,
    /// Ω.
    pub angular_freq: f64,
    /// Phase at `step_origin`.
    pub phase_origin: f64,
    /// Step at which the phase was `phase_origin`.
    pub step_origin: u64,
}

impl ShearDrive {
    /// No shear.
    pub const NONE: Self = Self {
        amplitude: 0.0,
        angular_freq: 0.0,
        phase_origin: 0.0,
        step_origin: 0,
    };

    /// Ωt at `step`.
    #[inline]
    pub fn phase_at(&self, step: u64, dt: f64) -> f64 {
        // Signed difference: a drive restarted in the future still works.
        let k = step as f64 - self.step_origin as f64;
        self.phase_origin + self.angular_freq * dt * k
    }
}

/// State of both walls.
#[derive(Clone, Debug, PartialEq)]
pub struct Walls {
    /// n_w, disks per wall.
    pub n_disks: usize,
    /// Disk spacing L_x / n_w.
    pub spacing: f64,
    /// Wall line y for [bottom, top].
    pub y: [f64; 2],
    /// Wall y velocity.
    pub vy: [f64; 2],
    /// Current x offset x_G of each row.
    pub x_offset: [f64; 2],
    /// Current x velocity of each row.
    pub vx: [f64; 2],
    /// x of each wall disk without the offset; bottom row then top row.
    /// Shifted by multiples of L_x at neighbour rebuilds to stay in the box.
    pub base_x: Vec<f64>,
    /// m_w.
    pub mass: f64,
    /// ξ_d.
    pub damping: f64,
    /// y control.
    pub control: WallControl,
    /// x drive.
    pub drive: ShearDrive,
    /// Total contact force of the grains on each wall, last step.
    pub force: [DVec2; 2],
}

impl Walls {
    /// Walls of period `lx` with lines at `y_bottom` and `y_top`, at rest.
    pub fn new(lx: f64, y_bottom: f64, y_top: f64, params: &WallParams) -> Self {
        let n_disks = ((lx / params.disk_diameter).round() as usize).max(1);
        let spacing = lx / n_disks as f64;
        let base_x = (0..2 * n_disks)
            .map(|k| (k % n_disks) as f64 * spacing)
            .collect();
        Self {
            n_disks,
            spacing,
            y: [y_bottom, y_top],
            vy: [0.0; 2],
            x_offset: [0.0; 2],
            vx: [0.0; 2],
            base_x,
            mass: params.mass_per_disk * n_disks as f64,
            damping: params.damping,
            control: WallControl::Fixed,
            drive: ShearDrive::NONE,
            force: [DVec2::ZERO; 2],
        }
    }

    /// Wall separation L_y.
    #[inline]
    pub fn height(&self) -> f64 {
        self.y[TOP] - self.y[BOTTOM]
    }

    /// Sign of each wall's outward normal: −1 bottom, +1 top.
    #[inline]
    pub fn outward(side: usize) -> f64 {
        if side == TOP { 1.0 } else { -1.0 }
    }

    /// P_w^± for `side`: the grains' push on the wall per length, positive outward.
    #[inline]
    pub fn pressure_on(&self, side: usize, lx: f64) -> f64 {
        Self::outward(side) * self.force[side].y / lx
    }

    /// Sets x_G and its velocity for `phase` (drive phase of the step).
    pub fn drive_to(&mut self, phase: f64) {
        let (s, c) = phase.sin_cos();
        let a = self.drive.amplitude;
        let w = self.drive.angular_freq;
        for side in [BOTTOM, TOP] {
            let sign = Self::outward(side);
            self.x_offset[side] = sign * a * s;
            self.vx[side] = sign * a * w * c;
        }
    }

    /// Writes wall-disk positions and velocities into the arrays' tail.
    pub fn write_disks(&self, pos: &mut [DVec2], vel: &mut [DVec2]) {
        for (k, (p, v)) in pos.iter_mut().zip(vel.iter_mut()).enumerate() {
            let side = k / self.n_disks;
            *p = DVec2::new(self.base_x[k] + self.x_offset[side], self.y[side]);
            *v = DVec2::new(self.vx[side], self.vy[side]);
        }
    }

    /// Sums the wall-disk forces per wall, then advances y under pressure
    /// control with the same symplectic Euler as the grains.
    pub fn integrate(&mut self, disk_force: &[DVec2], lx: f64, dt: f64) {
        for side in [BOTTOM, TOP] {
            let range = side * self.n_disks..(side + 1) * self.n_disks;
            self.force[side] = disk_force[range].iter().fold(DVec2::ZERO, |a, &f| a + f);
        }
        if let WallControl::Pressure(target) = self.control {
            for side in [BOTTOM, TOP] {
                let push = Self::outward(side) * (self.pressure_on(side, lx) - target) * lx;
                let accel = (push - self.damping * self.vy[side]) / self.mass;
                self.vy[side] += dt * accel;
                self.y[side] += dt * self.vy[side];
            }
        }
    }
}
