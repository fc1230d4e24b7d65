//! `World`: the whole simulated system and its one stepping entry point.
//!
//! `World::step` runs fixed, named phases: contact forces (histories advance
//! here) → grain integration (symplectic Euler) → wall forces and pressure
//! control → drive the walls' x motion for the next step → rebuild the
//! neighbour list if any disk moved more than half the skin → periodic health
//! check. Doing the drive and the rebuild at the end means that between two
//! steps the world is always ready: the pure observers of `observe` see
//! exactly the configuration, list and histories the next force evaluation
//! will use.

use glam::DVec2;

use super::contact::ContactLaw;
use super::error::{ParamError, SimError};
use super::grains::{GrainSpec, Grains};
use super::health::{escaped, speed_limit};
use super::kernel::{self, StepConstants, StepFlags};
use super::neighbors::{Geometry, NeighborList, RebuildError};
use super::parallel::{self, Scratch, headroom};
use super::params::{SimParams, WallParams, stable_dt_bound, tangential_dt_bound};
use super::walls::{ShearDrive, WallControl, WallMotion, Walls, row_force};

/// Pair-list length from which the parallel kernels are used.
pub const PARALLEL_MIN_PAIRS: usize = 4096;

/// Longest box side in d0 (a million grains fill a strip 10⁵ long and 10
/// high): the wall rows and the cell grid are sized by the box.
pub const MAX_BOX_LENGTH: f64 = 1e5;

/// The first side of a box (x period, y period, wall separation) longer
/// than [`MAX_BOX_LENGTH`], with its field name.
fn overlong_side((lx, ly, height): (f64, Option<f64>, Option<f64>)) -> Option<(&'static str, f64)> {
    [
        ("box.lx", Some(lx)),
        ("box.ly", ly),
        ("box.walls (y_top − y_bottom)", height),
    ]
    .into_iter()
    .find_map(|(field, v)| v.filter(|&v| v > MAX_BOX_LENGTH).map(|v| (field, v)))
}

/// The box: x is always periodic.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum BoxSpec {
    /// Periodic in x and y.
    Periodic {
        /// x period.
        lx: f64,
        /// y period.
        ly: f64,
    },
    /// Periodic in x, bounded by two rough walls at the given lines.
    Walls {
        /// x period.
        lx: f64,
        /// Bottom wall line.
        y_bottom: f64,
        /// Top wall line.
        y_top: f64,
    },
}

/// Running energy books of the grains (kinetic + elastic energy E): what
/// the walls put in and what the contacts dissipated, summed step by step
/// (only while `enabled`, which costs a few per cent per step).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct EnergyBudget {
    /// Accumulate from the next step on.
    pub enabled: bool,
    /// Σ −F_wall·v_wall Δt over the wall disks: work done on the grains.
    pub wall_work: f64,
    /// Σ ξ_n u_n² Δt.
    pub normal_damping: f64,
    /// Tangential loss of sticking contacts, Σ (−f_t u_t Δt − Δ(k_t s²/2)).
    pub tangential_damping: f64,
    /// The same for sliding contacts: energy lost to Coulomb sliding.
    pub sliding: f64,
    /// Tangential spring energy forgotten when contacts open.
    pub opened_contacts: f64,
}

impl EnergyBudget {
    /// Total dissipated energy.
    pub fn dissipated(&self) -> f64 {
        self.normal_damping + self.tangential_damping + self.sliding + self.opened_contacts
    }
}

/// The simulated system.
#[derive(Clone, Debug)]
pub struct World {
    /// Parameters (change them through the setters, which validate).
    pub params: SimParams,
    /// All disks.
    pub grains: Grains,
    /// x period L_x.
    pub lx: f64,
    /// y period of a fully periodic box.
    pub ly_period: Option<f64>,
    /// The walls, if the box has them.
    pub walls: Option<Walls>,
    /// Verlet list with the contact histories. Read it with
    /// [`World::neighbors`]: only the crate changes it (rebuilds, checkpoint
    /// loading), since the step's kernels rely on its tables.
    pub(crate) neighbors: NeighborList,
    /// Steps taken since the world was made.
    pub step: u64,
    /// Pair-list length from which the step runs in parallel chunks (a speed
    /// knob only: the results are the same bits either way). Default
    /// [`PARALLEL_MIN_PAIRS`].
    pub parallel_min_pairs: usize,
    /// Energy books (see [`EnergyBudget`]).
    pub budget: EnergyBudget,
    pub(super) scratch: Scratch,
}

impl PartialEq for World {
    fn eq(&self, o: &Self) -> bool {
        self.params == o.params
            && self.grains == o.grains
            && self.lx == o.lx
            && self.ly_period == o.ly_period
            && self.walls == o.walls
            && self.neighbors == o.neighbors
            && self.step == o.step
            && self.budget == o.budget
    }
}

/// μ from which Δt must also resolve the tangential stick mode: up to μ ≈ 4
/// the Coulomb cap keeps the stick chatter bounded (`granrheo prepare
/// --grains 200` at Δt = 0.05, above the stick bound of the growth's 0.3 d0
/// grains, succeeds for μ ≤ 4 and blows up for μ ≥ 5).
pub const TANGENTIAL_DT_FRICTION: f64 = 4.5;

/// Refuses Δt at or above the tangential stick bound of the lightest pair
/// (reduced mass `min_reduced_mass`); `when` says which rule asked.
fn tangential_dt_check(
    params: &SimParams,
    min_reduced_mass: f64,
    when: &str,
) -> Result<(), ParamError> {
    let bound = tangential_dt_bound(&params.material, min_reduced_mass);
    if params.numerics.dt >= bound {
        return Err(ParamError::new(
            "numerics.dt",
            format!(
                "must be below {bound:.4}, the tangential stick bound of the lightest pair, {when} (got dt = {}, tangential_stiffness = {}, friction_coeff = {})",
                params.numerics.dt,
                params.material.tangential_stiffness,
                params.material.friction_coeff
            ),
        ));
    }
    Ok(())
}

/// Refuses Δt above the tangential stick bound when μ is large enough for
/// the chatter to blow up.
fn check_tangential_dt(params: &SimParams, min_reduced_mass: f64) -> Result<(), ParamError> {
    if params.material.friction_coeff < TANGENTIAL_DT_FRICTION {
        return Ok(());
    }
    tangential_dt_check(
        params,
        min_reduced_mass,
        &format!("when friction_coeff >= {TANGENTIAL_DT_FRICTION}"),
    )
}

/// Refuses a Δt at or above the symplectic Euler stability bound of the
/// stiffest pair (reduced mass `min_reduced_mass`).
pub fn check_dt(params: &SimParams, min_reduced_mass: f64) -> Result<(), ParamError> {
    let bound = stable_dt_bound(&params.material, min_reduced_mass);
    if params.numerics.dt >= bound {
        return Err(ParamError::new(
            "numerics.dt",
            format!(
                "must be in (0, {}): the symplectic Euler stability bound of the stiffest pair (got {})",
                super::error::fmt_value(bound),
                super::error::fmt_value(params.numerics.dt)
            ),
        ));
    }
    Ok(())
}

/// Refuses, for any friction, a Δt above the tangential stick bound of the
/// lightest pair of full-size grains (the preparation checks its final
/// sizes; its growth's small grains are exempt). It binds only for stiff
/// tangential springs: k_t = 100 k_n gives 0.048, k_t = 10 k_n 0.107.
pub fn check_stick_dt(params: &SimParams, min_reduced_mass: f64) -> Result<(), ParamError> {
    if params.material.is_frictionless() {
        return Ok(());
    }
    tangential_dt_check(params, min_reduced_mass, "of full-size grains")
}

/// Refuses grain `k`'s spec unless its state is finite, its diameter in
/// (0, 10], its speed at most half its diameter per step and its spin at
/// most a radian per step (Δt = `dt`).
fn check_grain_spec(k: usize, s: &GrainSpec, dt: f64) -> Result<(), ParamError> {
    let ok = s.pos.is_finite() && s.vel.is_finite() && s.omega.is_finite();
    if !ok {
        return Err(ParamError::new(
            format!("grain[{k}]"),
            "position, velocity and omega must be finite",
        ));
    }
    if !(s.diameter.is_finite() && s.diameter > 0.0 && s.diameter <= 10.0) {
        return Err(ParamError::new(
            format!("grain[{k}].diameter"),
            format!("must be in (0, 10] (got {})", s.diameter),
        ));
    }
    // Spun faster than a radian a step, its surface could pass
    // through another.
    let limit = speed_limit(s.diameter, dt);
    if s.vel.length() > limit {
        return Err(ParamError::new(
            format!("grain[{k}].vx, vy"),
            format!(
                "the speed must be at most half the diameter per step, d/(2 Δt) = {} (got {})",
                super::error::fmt_value(limit),
                super::error::fmt_value(s.vel.length())
            ),
        ));
    }
    if s.omega.abs() > 1.0 / dt {
        return Err(ParamError::new(
            format!("grain[{k}].omega"),
            format!(
                "must be at most one radian per step, 1/Δt = {} (got {})",
                super::error::fmt_value(1.0 / dt),
                super::error::fmt_value(s.omega)
            ),
        ));
    }
    Ok(())
}

/// Refuses a box with a side longer than [`MAX_BOX_LENGTH`]; checked before
/// anything is sized by the box (the wall rows, the cell grid).
fn check_box_length(box_spec: BoxSpec) -> Result<(), ParamError> {
    let sides = match box_spec {
        BoxSpec::Periodic { lx, ly } => (lx, Some(ly), None),
        BoxSpec::Walls {
            lx,
            y_bottom,
            y_top,
        } => (lx, None, Some(y_top - y_bottom)),
    };
    match overlong_side(sides) {
        Some((field, v)) => Err(ParamError::new(
            field,
            format!("must be at most {MAX_BOX_LENGTH} (got {v})"),
        )),
        None => Ok(()),
    }
}

/// The box's x period, its y period (periodic box) and its walls (walled
/// box, made from `wall_params`), refusing walls that are not finite lines
/// with the top above the bottom.
fn box_geometry(
    box_spec: BoxSpec,
    wall_params: &WallParams,
) -> Result<(f64, Option<f64>, Option<Walls>), ParamError> {
    match box_spec {
        BoxSpec::Periodic { lx, ly } => Ok((lx, Some(ly), None)),
        BoxSpec::Walls {
            lx,
            y_bottom,
            y_top,
        } => {
            if !(y_bottom.is_finite() && y_top.is_finite() && y_top > y_bottom) {
                return Err(ParamError::new(
                    "box.walls",
                    format!("need finite y_bottom < y_top (got {y_bottom}, {y_top})"),
                ));
            }
            Ok((lx, None, Some(Walls::new(lx, y_bottom, y_top, wall_params))))
        }
    }
}

/// Refuses periods shorter than 2 × (largest diameter + skin) (`reach`):
/// the minimum image must be unique, so no disk may see two images of
/// another.
fn check_periods(lx: f64, ly_period: Option<f64>, reach: f64) -> Result<(), ParamError> {
    if !(lx.is_finite() && lx >= reach) {
        return Err(ParamError::new(
            "box.lx",
            format!(
                "must be in [{reach:.3}, {MAX_BOX_LENGTH}] (at least 2 × (largest diameter + skin)); got {lx}"
            ),
        ));
    }
    if let Some(ly) = ly_period
        && !(ly.is_finite() && ly >= reach)
    {
        return Err(ParamError::new(
            "box.ly",
            format!("must be >= {reach:.3} (2 × (largest diameter + skin)); got {ly}"),
        ));
    }
    Ok(())
}

/// Refuses a mobile grain that does not lie strictly between the walls.
fn check_between_walls(walls: &Walls, specs: &[GrainSpec]) -> Result<(), ParamError> {
    for (k, s) in specs.iter().enumerate() {
        if !(s.fixed || s.pos.y > walls.y[0] && s.pos.y < walls.y[1]) {
            return Err(ParamError::new(
                format!("grain[{k}].y"),
                format!(
                    "must lie between the walls ({}, {}); got {}",
                    walls.y[0], walls.y[1], s.pos.y
                ),
            ));
        }
    }
    Ok(())
}

/// The kernel's step on this thread, and the rows' forces from their disks'
/// (the wall disks are where the last drive put them).
fn serial_forces<const FRICTION: bool, const BUDGET: bool>(
    law: &ContactLaw,
    g: &mut Grains,
    nl: &mut NeighborList,
    s: &mut Scratch,
    constants: &StepConstants,
) -> StepFlags {
    let (ng, n) = (g.n_grains, g.len());
    let key = (nl.rebuilds, ng, n);
    if s.serial_tables_checked != Some(key) {
        parallel::check_pair_tables(nl, ng, n);
        s.serial_tables_checked = Some(key);
    }
    if BUDGET {
        s.fit_dissipation(ng);
    }
    let flags =
        kernel::forces_and_integrate::<FRICTION, BUDGET>(law, g, nl, &mut s.dissipation, constants);
    let n_disks = (n - ng) / 2;
    for side in [0, 1] {
        let disks = ng + side * n_disks..ng + (side + 1) * n_disks;
        s.row_force[side] = row_force(&g.force[disks]);
    }
    flags
}

impl World {
    /// A world with the given grains, validated: parameters, box size, Δt
    /// against the stiffest pair's stability bound, grains inside the box.
    pub fn new(
        params: SimParams,
        box_spec: BoxSpec,
        specs: &[GrainSpec],
    ) -> Result<Self, ParamError> {
        params.validate()?;
        for (k, s) in specs.iter().enumerate() {
            check_grain_spec(k, s, params.numerics.dt)?;
        }
        check_box_length(box_spec)?;
        let (lx, ly_period, walls) = box_geometry(box_spec, &params.walls)?;
        let n_wall = walls.as_ref().map_or(0, |w| 2 * w.n_disks);
        let grains = Grains::new(specs, n_wall, params.walls.disk_diameter);
        let reach =
            2.0 * (grains.max_diameter().max(params.walls.disk_diameter) + params.numerics.skin);
        check_periods(lx, ly_period, reach)?;
        if let Some(w) = &walls {
            check_between_walls(w, specs)?;
        }
        check_dt(&params, grains.min_reduced_mass())?;
        check_tangential_dt(&params, grains.min_reduced_mass())?;
        let mut world = Self {
            params,
            grains,
            lx,
            ly_period,
            walls,
            neighbors: NeighborList::default(),
            step: 0,
            parallel_min_pairs: PARALLEL_MIN_PAIRS,
            budget: EnergyBudget::default(),
            scratch: Scratch::default(),
        };
        world.apply_drive();
        world
            .rebuild_neighbors()
            .map_err(|e| ParamError::new("grains", e.to_string()))?;
        world
            .check_health()
            .map_err(|e| ParamError::new("grains", e.to_string()))?;
        Ok(world)
    }

    /// Reassembles a world from saved parts (checkpoints), checking that the
    /// parts are consistent so that a damaged file can never panic later.
    #[allow(clippy::too_many_arguments)]
    pub fn restore(
        params: SimParams,
        mut grains: Grains,
        lx: f64,
        ly_period: Option<f64>,
        walls: Option<Walls>,
        mut neighbors: NeighborList,
        step: u64,
    ) -> Result<Self, ParamError> {
        params.validate()?;
        let n = grains.len();
        let bad = |what: &str| Err(ParamError::new("checkpoint", what.to_owned()));
        if !(lx.is_finite() && lx > 0.0)
            || ly_period.is_some_and(|ly| !(ly.is_finite() && ly > 0.0))
        {
            return bad("box size is not a positive number");
        }
        if walls.is_some() == ly_period.is_some() {
            return bad("a box has either walls or a y period");
        }
        let n_wall = walls.as_ref().map_or(0, |w| 2 * w.n_disks);
        if grains.n_grains.checked_add(n_wall) != Some(n) {
            return bad("wall disk count does not match the arrays");
        }
        if let Some(w) = &walls {
            let finite =
                w.y.iter()
                    .chain(&w.vy)
                    .chain(&w.x_offset)
                    .chain(&w.vx)
                    .all(|v| v.is_finite())
                    && w.base_x.iter().all(|v| v.is_finite())
                    && w.mass.is_finite()
                    && w.mass > 0.0;
            if w.base_x.len() != n_wall || !finite || !(w.y[1] > w.y[0]) {
                return bad("wall state is inconsistent");
            }
        }
        let finite = (0..n).all(|i| {
            grains.pos[i].is_finite()
                && grains.vel[i].is_finite()
                && grains.angle[i].is_finite()
                && grains.omega[i].is_finite()
                && grains.diameter[i].is_finite()
                && grains.diameter[i] > 0.0
                && grains.diameter[i] <= 10.0
                && grains.inv_mass[i].is_finite()
                && grains.inv_mass[i] >= 0.0
                && grains.inv_inertia[i].is_finite()
                && grains.inv_inertia[i] >= 0.0
        });
        if !finite {
            return bad("grain state holds non-finite or out-of-range values");
        }
        // A wall disk that could move would be given pairs of its own (with
        // the next disk of its row), which no kernel expects.
        let ng = grains.n_grains;
        if (ng..n).any(|k| grains.inv_mass[k] != 0.0 || grains.inv_inertia[k] != 0.0) {
            return bad("a wall disk has a non-zero inverse mass or inertia");
        }
        if neighbors.ref_pos.len() != n {
            return bad("neighbour reference positions do not match the arrays");
        }
        let mut last = None;
        for p in &neighbors.pairs {
            let key = (p.i, p.j);
            // Wall disks own no pairs (they come last, and i < j).
            if p.i >= p.j
                || p.i as usize >= ng
                || p.j as usize >= n
                || last.is_some_and(|l| l >= key)
                || !p.image.is_finite()
                || !p.history.is_finite()
            {
                return bad("pair list is not sorted, out of range or non-finite");
            }
            last = Some(key);
        }
        let reach = 2.0 * (grains.max_diameter() + params.numerics.skin);
        if lx < reach || ly_period.is_some_and(|ly| ly < reach) {
            return bad("box is smaller than 2 × (largest diameter + skin)");
        }
        if overlong_side((lx, ly_period, walls.as_ref().map(Walls::height))).is_some() {
            return bad("box is longer than 1e5 d0 on a side");
        }
        neighbors.build_gather(n);
        // The wall disks are where their rows say (the pass computes them so).
        if let Some(w) = &walls {
            w.write_disks(&mut grains.pos[ng..], &mut grains.vel[ng..]);
            grains.omega[ng..].fill(0.0);
        }
        let np = neighbors.pairs.len();
        Ok(Self {
            params,
            grains,
            lx,
            ly_period,
            walls,
            neighbors,
            step,
            parallel_min_pairs: PARALLEL_MIN_PAIRS,
            budget: EnergyBudget::default(),
            scratch: Scratch {
                pair_force: Vec::with_capacity(np + np / 4 + 16),
                ..Scratch::default()
            },
        })
    }

    /// Δt bound of the tangential stick mode (not enforced; see
    /// [`tangential_dt_bound`]).
    pub fn tangential_dt_bound(&self) -> f64 {
        tangential_dt_bound(&self.params.material, self.grains.min_reduced_mass())
    }

    /// The contact law at the current parameters.
    #[inline]
    pub fn law(&self) -> ContactLaw {
        ContactLaw::new(&self.params.material, self.params.numerics.dt)
    }

    /// Geometry of the box for the neighbour search.
    #[inline]
    pub fn geometry(&self) -> Geometry {
        Geometry {
            lx: self.lx,
            ly_period: self.ly_period,
        }
    }

    /// Simulated time t = step · Δt.
    #[inline]
    pub fn time(&self) -> f64 {
        self.step as f64 * self.params.numerics.dt
    }

    /// Number of grains (wall disks excluded).
    #[inline]
    pub fn n_grains(&self) -> usize {
        self.grains.n_grains
    }

    /// Box height L_y: the wall separation, or the y period.
    pub fn height(&self) -> f64 {
        match (&self.walls, self.ly_period) {
            (Some(w), _) => w.height(),
            (None, Some(ly)) => ly,
            (None, None) => f64::NAN,
        }
    }

    /// Changes μ between steps (0 switches to the frictionless kernel; the
    /// histories are forgotten so that friction, when restored, starts fresh).
    pub fn set_friction_coeff(&mut self, mu: f64) -> Result<(), ParamError> {
        let mut m = self.params.material;
        m.friction_coeff = mu;
        m.validate()?;
        let mut p = self.params;
        p.material = m;
        check_tangential_dt(&p, self.grains.min_reduced_mass())?;
        if m.is_frictionless() {
            self.clear_tangential_history();
        }
        self.params.material = m;
        Ok(())
    }

    /// Forgets every contact's tangential elastic displacement (the springs
    /// restart from zero, as when friction is switched on).
    pub fn clear_tangential_history(&mut self) {
        for p in &mut self.neighbors.pairs {
            p.history = 0.0;
        }
    }

    /// Sets how the walls are held in y.
    pub fn set_wall_control(&mut self, control: WallControl) -> Result<(), ParamError> {
        let Some(w) = &mut self.walls else {
            return Err(ParamError::new(
                "box",
                "wall control needs a box with walls",
            ));
        };
        if let WallControl::Pressure(p) = control {
            super::params::positive("pressure", p)?;
        } else {
            w.vy = [0.0; 2];
        }
        w.control = control;
        let ng = self.grains.n_grains;
        w.write_disks(&mut self.grains.pos[ng..], &mut self.grains.vel[ng..]);
        Ok(())
    }

    /// Starts (or changes) the oscillatory drive x_G^± = ±A sin(Ω (t − t_k) + phase)
    /// at the current step; the phase is continuous if `phase` is the current one.
    pub fn set_drive(
        &mut self,
        amplitude: f64,
        angular_freq: f64,
        phase: f64,
    ) -> Result<(), ParamError> {
        super::params::non_negative("drive.amplitude", amplitude)?;
        super::params::non_negative("drive.angular_freq", angular_freq)?;
        if !phase.is_finite() {
            return Err(ParamError::new("drive.phase", "must be finite"));
        }
        let step = self.step;
        let Some(w) = &mut self.walls else {
            return Err(ParamError::new(
                "box",
                "a shear drive needs a box with walls",
            ));
        };
        w.drive = ShearDrive {
            amplitude,
            angular_freq,
            phase_origin: phase,
            step_origin: step,
        };
        self.apply_drive();
        Ok(())
    }

    /// Changes a mobile grain's diameter (mass and inertia follow). Call
    /// [`World::rebuild_neighbors`] after a batch of changes.
    pub fn set_diameter(&mut self, i: usize, d: f64) {
        self.grains.set_diameter(i, d);
    }

    /// Puts the walls' x offsets and the wall disks where the drive says.
    fn apply_drive(&mut self) {
        let dt = self.params.numerics.dt;
        let ng = self.grains.n_grains;
        if let Some(w) = &mut self.walls {
            w.drive_to(w.drive.phase_at(self.step, dt));
            w.write_disks(&mut self.grains.pos[ng..], &mut self.grains.vel[ng..]);
        }
    }

    /// The Verlet list with the contact histories.
    pub fn neighbors(&self) -> &NeighborList {
        &self.neighbors
    }

    /// Rebuilds the Verlet list now.
    pub fn rebuild_neighbors(&mut self) -> Result<(), SimError> {
        let geo = self.geometry();
        let skin = self.params.numerics.skin;
        let step = self.step;
        self.neighbors
            .rebuild(&mut self.grains, self.walls.as_mut(), geo, skin)
            .map_err(|e| match e {
                RebuildError::NonFinite(grain) => SimError::NonFinite {
                    step,
                    grain,
                    quantity: "position",
                },
                RebuildError::Escaped(grain, y) => escaped(step, grain, y, self.walls.as_ref()),
            })?;
        // Headroom so that the pair arrays rarely grow inside the step loop.
        headroom(&mut self.scratch.pair_force, self.neighbors.pairs.len());
        Ok(())
    }

    /// Advances one time step.
    pub fn step(&mut self) -> Result<(), SimError> {
        let chunks = self.chunks();
        match (self.params.material.is_frictionless(), self.budget.enabled) {
            (true, false) => self.advance::<false, false>(chunks),
            (false, false) => self.advance::<true, false>(chunks),
            (true, true) => self.advance::<false, true>(chunks),
            (false, true) => self.advance::<true, true>(chunks),
        }
    }

    /// Chunks of the pass: below a few thousand pairs the fork-join costs
    /// more than it saves; the bits do not depend on the chunk count, so
    /// this is a speed choice.
    fn chunks(&self) -> usize {
        if self.neighbors.pairs.len() >= self.parallel_min_pairs {
            parallel::threads()
        } else {
            1
        }
    }

    /// After a step (or the last of a run): the neighbour list rebuilt if a
    /// grain (`flags.moved`) or a wall moved beyond half the skin, the
    /// health checked at a too-deep contact or every `health_interval`.
    fn after_step(&mut self, flags: StepFlags, walls_moved: bool) -> Result<(), SimError> {
        if flags.moved || walls_moved || self.neighbors.needs_rebuild {
            self.rebuild_neighbors()?;
        }
        // A too-deep contact is caught in the step it happens; the full check
        // names the pair.
        if flags.too_deep
            || self
                .step
                .is_multiple_of(self.params.numerics.health_interval)
        {
            self.check_health()?;
        }
        Ok(())
    }

    /// Advances `n` steps, stopping at the first error.
    pub fn run(&mut self, n: u64) -> Result<(), SimError> {
        for _ in 0..n {
            self.step()?;
        }
        Ok(())
    }

    /// One step, in its phases:
    /// 1. contact forces and the grains' update: the kernel on this thread,
    ///    or the parallel pass on `chunks` chunks (the same bits);
    /// 2. the energy books (budget runs);
    /// 3. the walls ([`Walls::step`]) and their disks;
    /// 4. the neighbour list and health checks ([`World::after_step`]).
    fn advance<const FRICTION: bool, const BUDGET: bool>(
        &mut self,
        chunks: usize,
    ) -> Result<(), SimError> {
        let law = self.law();
        let dt = self.params.numerics.dt;
        let half_skin = 0.5 * self.params.numerics.skin;
        let half_skin2 = half_skin * half_skin;

        // The pass reads the wall disks' copies unchecked: walls and arrays
        // must agree (both are public).
        let disks = self.grains.len() - self.grains.n_grains;
        let agree = match &self.walls {
            None => disks == 0,
            Some(w) => 2 * w.n_disks == disks && w.base_x.len() == disks,
        };
        if !agree {
            return Err(SimError::WallsMismatch {
                step: self.step,
                walls: self.walls.as_ref().map_or(0, |w| 2 * w.n_disks),
                disks,
            });
        }
        let walls = self.walls.as_ref().map_or(WallMotion::NONE, Walls::motion);
        let constants = StepConstants {
            dt,
            half_skin2,
            max_overlap_fraction: self.params.numerics.max_overlap_fraction,
        };
        // 1. Contact forces, then the grains' update.
        let flags = if chunks > 1 {
            parallel::forces_and_integrate::<FRICTION, BUDGET>(
                &law,
                walls,
                &mut self.grains,
                &mut self.neighbors,
                &mut self.scratch,
                chunks,
                &constants,
            )
        } else {
            serial_forces::<FRICTION, BUDGET>(
                &law,
                &mut self.grains,
                &mut self.neighbors,
                &mut self.scratch,
                &constants,
            )
        };

        // 2. The books.
        if BUDGET {
            let b = &mut self.budget;
            // Block order, each block summed in grain order by the chunk
            // holding it: the same bits for any thread count.
            for d in &self.scratch.dissipation {
                b.normal_damping += d[0];
                b.tangential_damping += d[1];
                b.sliding += d[2];
                b.opened_contacts += d[3];
            }
            // Each row's disks move together: the row's force does the work.
            for (f, row) in self.scratch.row_force.iter().zip(&walls.rows) {
                b.wall_work -= f.dot(row.velocity()) * dt;
            }
        }

        // 3. The walls: contact forces and pressure control, then the drive
        // to the next step, where the wall disks follow.
        self.step += 1;
        let ng = self.grains.n_grains;
        let walls_moved = self.walls.as_mut().is_some_and(|w| {
            let refs = (&self.neighbors.ref_walls, half_skin2);
            let moved = w.step(self.scratch.row_force, (self.lx, dt), self.step, refs);
            w.write_disks(&mut self.grains.pos[ng..], &mut self.grains.vel[ng..]);
            moved
        });
        // 4. The neighbour list and the health checks.
        self.after_step(flags, walls_moved)
    }

    /// FNV-1a hash of the full dynamical state (bit patterns), for
    /// determinism tests.
    pub fn state_hash(&self) -> u64 {
        let mut h = Fnv::default();
        let g = &self.grains;
        for i in 0..g.len() {
            h.vec(g.pos[i]);
            h.vec(g.vel[i]);
            h.f(g.angle[i]);
            h.f(g.omega[i]);
            h.f(g.diameter[i]);
        }
        for p in &self.neighbors.pairs {
            h.u(u64::from(p.i) << 32 | u64::from(p.j));
            h.f(p.history);
        }
        if let Some(w) = &self.walls {
            for s in 0..2 {
                h.f(w.y[s]);
                h.f(w.vy[s]);
                h.f(w.x_offset[s]);
            }
        }
        h.u(self.step);
        h.0
    }
}

/// 64-bit FNV-1a.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Fnv(pub u64);

impl Default for Fnv {
    fn default() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }
}

impl Fnv {
    pub(crate) fn bytes(&mut self, b: &[u8]) {
        for &x in b {
            self.0 ^= u64::from(x);
            self.0 = self.0.wrapping_mul(0x0100_0000_01b3);
        }
    }
    fn u(&mut self, v: u64) {
        self.bytes(&v.to_le_bytes());
    }
    fn f(&mut self, v: f64) {
        self.u(v.to_bits());
    }
    fn vec(&mut self, v: DVec2) {
        self.f(v.x);
        self.f(v.y);
    }
}
