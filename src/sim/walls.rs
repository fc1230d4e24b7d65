//! The two rigid rough walls: rows of touching disks with imposed x motion
//! x_G^± = ±A sin(phase) and, under pressure control, the damped y dynamics
//! m_w dv^±/dt = ±(P_w^± − P) L_x − ξ_d v^± of docs/model.md.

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

    /// The walls without their disks' base positions (`base_x` empty, no
    /// allocation): the state a thread of a multi-step run steps on its
    /// own, with `base_x` read from these walls.
    pub fn state_copy(&self) -> Self {
        Self {
            base_x: Vec::new(),
            ..*self
        }
    }

    /// The larger of the rows' squared displacements (x offset, line y)
    /// from `refs` (where they were at the last neighbour rebuild).
    pub fn displacement2_from(&self, refs: &[DVec2; 2]) -> f64 {
        (0..2)
            .map(|s| (DVec2::new(self.x_offset[s], self.y[s]) - refs[s]).length_squared())
            .fold(0.0, f64::max)
    }

    /// Takes the state of `copy` (a [`Walls::state_copy`] of these walls,
    /// stepped), keeping `base_x`.
    pub fn take_state(&mut self, copy: Self) {
        let base_x = std::mem::take(&mut self.base_x);
        *self = Self { base_x, ..copy };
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

    /// Each row's rigid motion, from which every wall disk's state follows.
    #[inline]
    pub fn rows(&self) -> [RowMotion; 2] {
        [BOTTOM, TOP].map(|side| RowMotion {
            x_offset: self.x_offset[side],
            y: self.y[side],
            vx: self.vx[side],
            vy: self.vy[side],
        })
    }

    /// Where the rows put the wall disks.
    #[inline]
    pub fn motion(&self) -> WallMotion<'_> {
        WallMotion {
            n_disks: self.n_disks,
            base_x: &self.base_x,
            rows: self.rows(),
        }
    }

    /// Writes wall-disk positions and velocities into the arrays' tail.
    pub fn write_disks(&self, pos: &mut [DVec2], vel: &mut [DVec2]) {
        let m = self.motion();
        for (k, (p, v)) in pos.iter_mut().zip(vel.iter_mut()).enumerate() {
            (*p, *v) = m.disk(k);
        }
    }

    /// The walls' phase of a step, after the grains': the rows take their
    /// contact forces and move under pressure control, then the drive puts
    /// them where step `next_step` starts. Returns whether a row moved more
    /// than half the skin from `refs` (where the last neighbour rebuild saw
    /// them; `half_skin2` is (skin / 2)²).
    pub fn step(
        &mut self,
        row_force: [DVec2; 2],
        (lx, dt): (f64, f64),
        next_step: u64,
        (refs, half_skin2): (&[DVec2; 2], f64),
    ) -> bool {
        self.integrate(row_force, lx, dt);
        self.drive_to(self.drive.phase_at(next_step, dt));
        !(self.displacement2_from(refs) <= half_skin2)
    }

    /// Takes the rows' contact forces `row_force` (each as [`row_force`]
    /// sums its disks'), then advances y under pressure control with the
    /// same symplectic Euler as the grains.
    pub fn integrate(&mut self, row_force: [DVec2; 2], lx: f64, dt: f64) {
        self.force = row_force;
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

/// Σ of one row's disk forces, in disk order from zero.
#[inline]
pub fn row_force(disk_force: &[DVec2]) -> DVec2 {
    disk_force.iter().fold(DVec2::ZERO, |a, &f| a + f)
}

/// One row's rigid motion.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RowMotion {
    /// See [`Walls::x_offset`].
    pub x_offset: f64,
    /// See [`Walls::y`].
    pub y: f64,
    /// See [`Walls::vx`].
    pub vx: f64,
    /// See [`Walls::vy`].
    pub vy: f64,
}

impl RowMotion {
    /// The velocity of every disk of the row.
    #[inline(always)]
    pub fn velocity(&self) -> DVec2 {
        DVec2::new(self.vx, self.vy)
    }
}

/// Where the wall disks are, from each row's rigid motion and the disks'
/// unshifted x: what the contact pass copies for each of its chunks (the disk
/// arrays are rewritten by the stepping thread every step, and with two
/// threads reading them would move ~30 lines between the cores). The same
/// bits as the arrays: [`Walls::write_disks`] uses [`WallMotion::disk`].
#[derive(Clone, Copy, Debug)]
pub struct WallMotion<'a> {
    /// Disks per row (the bottom row's are `0..n_disks`).
    pub n_disks: usize,
    /// See [`Walls::base_x`].
    pub base_x: &'a [f64],
    /// Bottom row, top row.
    pub rows: [RowMotion; 2],
}

impl WallMotion<'static> {
    /// No walls.
    pub const NONE: Self = Self {
        n_disks: 0,
        base_x: &[],
        rows: [RowMotion {
            x_offset: 0.0,
            y: 0.0,
            vx: 0.0,
            vy: 0.0,
        }; 2],
    };
}

impl WallMotion<'_> {
    /// Position and velocity of wall disk `w` (0-based among the wall
    /// disks). Wall disks do not turn.
    #[inline(always)]
    pub fn disk(&self, w: usize) -> (DVec2, DVec2) {
        let row = &self.rows[usize::from(w >= self.n_disks)];
        (
            DVec2::new(self.base_x[w] + row.x_offset, row.y),
            row.velocity(),
        )
    }
}
