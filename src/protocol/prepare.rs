//! The preparation protocol (docs/model.md): random placement of shrunken
//! grains, growth in stages with relaxation, then compression by the walls at
//! the target pressure until the overlap energy is stationary. By default both
//! are frictionless whatever the run's μ, which is switched on (every
//! tangential spring at zero history) only once the packing is made.

use std::sync::atomic::{AtomicBool, Ordering};

use glam::DVec2;
use serde::{Deserialize, Serialize};

use super::rng::Rng;
use crate::sim::error::{ParamError, SimError};
use crate::sim::grains::{GrainSpec, mass_of_diameter};
use crate::sim::observe;
use crate::sim::params::{SimParams, in_range, positive};
use crate::sim::walls::WallControl;
use crate::sim::world::{BoxSpec, World};

/// Steps over which a relaxation must make progress before it counts as jammed.
const JAM_WINDOW: u64 = 2000;

/// The smallest Δt a preparation accepts. Measured with 40 grains: 1e-5
/// prepares (17 M steps), 1e-6 blows up in the growth (the jam window of
/// [`JAM_WINDOW`] steps is then too short for any relaxation to show, so a
/// stage ends as jammed and the next one grows into the overlaps).
pub const MIN_PREPARE_DT: f64 = 1e-5;

/// The four diameters of the tetradisperse mixture, N/4 grains each.
pub const DIAMETERS: [f64; 4] = [1.0, 0.9, 0.8, 0.7];

/// How friction enters the making of a packing.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Preparation {
    /// The paper's protocol: growth and compression at μ = 0 whatever μ the
    /// run uses (frictionless jamming), then the run's μ switched on with
    /// every tangential spring at zero history. One packing serves every μ.
    #[default]
    Frictionless,
    /// For comparison only: growth with the run's μ until the packing jams
    /// (frictionless from that stage on), compression with μ. The packing
    /// jams frictionally, looser and about half as stiff at μ = 1.
    Frictional,
}

impl Preparation {
    /// The lowercase name used in files and flags.
    pub fn name(self) -> &'static str {
        match self {
            Preparation::Frictionless => "frictionless",
            Preparation::Frictional => "frictional",
        }
    }

    /// Whether a packing of this preparation depends on the run's μ.
    pub fn depends_on_friction(self) -> bool {
        self == Preparation::Frictional
    }
}

impl std::fmt::Display for Preparation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Settings of the protocol; defaults follow docs/model.md.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PrepareParams {
    /// Number of grains N (a positive multiple of 4).
    pub grains: usize,
    /// Seed of the placement.
    pub seed: u64,
    /// Target wall pressure P̂ of the compression.
    pub pressure: f64,
    /// Final area fraction φ of the growth in the L_0 × L_0 box (0.82).
    pub packing_fraction: f64,
    /// Diameter reduction at placement (0.4 d0).
    pub initial_shrink: f64,
    /// Diameter increment per growth stage (0.02 d0).
    pub growth_step: f64,
    /// Relaxation ends when V_n/(N k_n d0²) falls below this (2e-7).
    pub relax_threshold: f64,
    /// Cap on the steps of one relaxation (1e6).
    pub relax_max_steps: u64,
    /// Steps between two V_n checks during relaxation (20).
    pub relax_check_interval: u64,
    /// Friction during growth and compression.
    pub preparation: Preparation,
    /// Compression: V_n is compared over windows of this many steps (2000).
    pub compress_window: u64,
    /// Compression ends when |ΔV_n|/V_n over a window is below this (1e-4)…
    pub compress_tol: f64,
    /// …and both wall pressures are within this relative distance of P (1e-3).
    pub compress_pressure_tol: f64,
    /// …and the grains are at rest: kinetic energy below this fraction of
    /// the overlap energy V_n (1e-5).
    pub compress_kinetic_ratio: f64,
    /// Cap on the compression steps (5e6).
    pub compress_max_steps: u64,
}

impl Default for PrepareParams {
    fn default() -> Self {
        Self {
            grains: 1000,
            seed: 1,
            pressure: 1e-3,
            packing_fraction: 0.82,
            initial_shrink: 0.4,
            growth_step: 0.02,
            relax_threshold: 2e-7,
            relax_max_steps: 1_000_000,
            relax_check_interval: 20,
            preparation: Preparation::Frictionless,
            compress_window: 2000,
            compress_tol: 1e-4,
            compress_pressure_tol: 1e-3,
            compress_kinetic_ratio: 1e-5,
            compress_max_steps: 5_000_000,
        }
    }
}

impl PrepareParams {
    /// Checks every field against its allowed range.
    pub fn validate(&self) -> Result<(), ParamError> {
        if self.grains == 0 || !self.grains.is_multiple_of(4) || self.grains > 4_000_000 {
            return Err(ParamError::new(
                "grains",
                format!(
                    "must be a positive multiple of 4, at most 4000000 (got {})",
                    self.grains
                ),
            ));
        }
        in_range("pressure", self.pressure, 1e-8, 1.0)?;
        in_range("packing_fraction", self.packing_fraction, 0.05, 0.9)?;
        in_range("initial_shrink", self.initial_shrink, 0.0, 0.65)?;
        positive("growth_step", self.growth_step)?;
        if self.initial_shrink > 0.0 && self.growth_step > self.initial_shrink {
            return Err(ParamError::new(
                "growth_step",
                "must not exceed initial_shrink",
            ));
        }
        positive("relax_threshold", self.relax_threshold)?;
        for (field, v) in [
            ("relax_max_steps", self.relax_max_steps),
            ("relax_check_interval", self.relax_check_interval),
            ("compress_window", self.compress_window),
            ("compress_max_steps", self.compress_max_steps),
        ] {
            if v == 0 {
                return Err(ParamError::new(field, "must be >= 1"));
            }
        }
        positive("compress_tol", self.compress_tol)?;
        positive("compress_pressure_tol", self.compress_pressure_tol)?;
        positive("compress_kinetic_ratio", self.compress_kinetic_ratio)?;
        Ok(())
    }

    /// Number of growth stages, round(initial_shrink / growth_step).
    pub fn stages(&self) -> usize {
        (self.initial_shrink / self.growth_step).round() as usize
    }

    /// L_0 for φ with the final diameters.
    pub fn box_length(&self) -> f64 {
        let area: f64 = DIAMETERS
            .iter()
            .map(|d| std::f64::consts::FRAC_PI_4 * d * d)
            .sum::<f64>()
            * (self.grains / 4) as f64;
        (area / self.packing_fraction).sqrt()
    }
}

/// Progress of the preparation, for a progress bar.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PrepareEvent {
    /// A relaxation check inside growth stage `stage` (1-based) of `stages`.
    Relax {
        /// Stage.
        stage: usize,
        /// Number of stages.
        stages: usize,
        /// Current φ.
        packing_fraction: f64,
        /// V_n/N.
        overlap_energy_per_grain: f64,
        /// Steps in this stage so far.
        steps: u64,
    },
    /// Friction was switched off because the frictional packing jammed
    /// ([`Preparation::Frictional`] only).
    FrictionOff {
        /// Stage at which it happened.
        stage: usize,
    },
    /// A compression window ended.
    Compress {
        /// Compression steps so far.
        steps: u64,
        /// V_n/N.
        overlap_energy_per_grain: f64,
        /// |ΔV_n|/V_n over the last window.
        relative_change: f64,
        /// Wall pressures [bottom, top].
        wall_pressure: [f64; 2],
        /// φ.
        packing_fraction: f64,
    },
}

/// One growth stage as it ended.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct StageReport {
    /// 1-based stage.
    pub stage: usize,
    /// φ after growth.
    pub packing_fraction: f64,
    /// Relaxation steps.
    pub steps: u64,
    /// V_n/N at the end.
    pub overlap_energy_per_grain: f64,
    /// Below the threshold.
    pub converged: bool,
    /// Stopped early: the packing jammed above the threshold.
    pub jammed: bool,
    /// Friction was on at the end of the stage.
    pub frictional: bool,
}

/// What the compression reached.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CompressionReport {
    /// Steps.
    pub steps: u64,
    /// The stationarity criterion was met (else the cap was hit).
    pub converged: bool,
    /// |ΔV_n|/V_n over the last window.
    pub relative_change: f64,
    /// V_n/N at the end.
    pub overlap_energy_per_grain: f64,
    /// Wall pressures [bottom, top] at the end.
    pub wall_pressure: [f64; 2],
    /// Kinetic energy per grain at the end.
    pub kinetic_energy_per_grain: f64,
}

/// Everything the preparation did, for output and for checkpoints.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PrepareReport {
    /// The settings used.
    pub params: PrepareParams,
    /// The run's friction coefficient μ, which the packing has when it is
    /// handed over (switched on at the end under [`Preparation::Frictionless`]).
    pub friction_coeff: f64,
    /// What friction did during growth and compression, in words.
    pub growth_path: String,
    /// Growth stages.
    pub stages: Vec<StageReport>,
    /// Compression.
    pub compression: CompressionReport,
    /// L_0.
    pub box_length: f64,
    /// φ, z, L_y after compression.
    pub packing_fraction: f64,
    /// Mean contacts per grain after compression.
    pub coordination: f64,
    /// Wall separation after compression.
    pub height: f64,
    /// Total steps of the whole preparation.
    pub total_steps: u64,
}

/// A prepared packing.
#[derive(Clone, Debug)]
pub struct Prepared {
    /// The world at rest under pressure, step counter reset to 0, walls
    /// under pressure control and not yet sheared.
    pub world: World,
    /// The generator after placement.
    pub rng: Rng,
    /// What happened.
    pub report: PrepareReport,
}

impl Prepared {
    /// Writes the packing as a checkpoint whose metadata holds the report and
    /// the engine parameters (`{"prepare": …, "sim": …}`).
    pub fn save(
        &self,
        path: &std::path::Path,
        sim: &SimParams,
    ) -> Result<(), super::checkpoint::CheckpointError> {
        let metadata = serde_json::json!({ "prepare": self.report, "sim": sim }).to_string();
        super::checkpoint::save(path, &self.world, Some(&self.rng), &metadata)
    }
}

impl Packing {
    /// Writes `world` (e.g. as a measurement left it) as a checkpoint that
    /// [`Packing::load`] reads back, with the report of the preparation it
    /// came from: a run can continue from it as from a prepared packing.
    pub fn save(
        path: &std::path::Path,
        world: &World,
        report: &PrepareReport,
    ) -> Result<(), super::checkpoint::CheckpointError> {
        let metadata = serde_json::json!({ "prepare": report, "sim": world.params }).to_string();
        super::checkpoint::save(path, world, None, &metadata)
    }
}

/// A packing read back from a checkpoint of [`Prepared::save`].
#[derive(Clone, Debug)]
pub struct Packing {
    /// The world as saved.
    pub world: World,
    /// How it was prepared.
    pub report: PrepareReport,
}

/// Why a file could not be used as a packing.
#[derive(Debug, thiserror::Error)]
pub enum PackingError {
    /// Unreadable, foreign or corrupted.
    #[error("reading the packing {path}: {}", .source.cause())]
    Checkpoint {
        /// The file.
        path: String,
        /// Why.
        source: super::checkpoint::CheckpointError,
    },
    /// A checkpoint without a preparation report.
    #[error("reading the packing {path}: {reason}; prepare one with `granrheo prepare`")]
    NoReport {
        /// The file.
        path: String,
        /// What is missing.
        reason: String,
    },
    /// A packing of granrheo 0.1, whose report has no `preparation` field.
    #[error(
        "the packing {path} does not say how it was prepared (written by granrheo 0.1, whose default had friction on while the packing jammed); prepare it again with `granrheo prepare` (`--preparation frictional` for that old path)"
    )]
    UnknownPreparation {
        /// The file.
        path: String,
    },
}

impl Packing {
    /// Reads a packing; refuses a checkpoint that does not record its
    /// preparation (its moduli would not be comparable with the paper's).
    pub fn load(path: &std::path::Path) -> Result<Self, PackingError> {
        let shown = path.display().to_string();
        let c = super::checkpoint::load(path).map_err(|source| PackingError::Checkpoint {
            path: shown.clone(),
            source,
        })?;
        let report = Self::report_of(&c.metadata).map_err(|e| match e {
            None => PackingError::UnknownPreparation {
                path: shown.clone(),
            },
            Some(reason) => PackingError::NoReport {
                path: shown.clone(),
                reason,
            },
        })?;
        Ok(Self {
            world: c.world,
            report,
        })
    }

    /// The report in a checkpoint's metadata; `Err(None)` when it has no
    /// `preparation` field (granrheo 0.1).
    fn report_of(metadata: &str) -> Result<PrepareReport, Option<String>> {
        let v: serde_json::Value = serde_json::from_str(metadata)
            .map_err(|e| Some(format!("its metadata is not JSON ({e})")))?;
        let prepare = v
            .get("prepare")
            .ok_or_else(|| Some("its metadata holds no preparation report".to_owned()))?;
        if prepare.pointer("/params/preparation").is_none() {
            return Err(None);
        }
        serde_json::from_value(prepare.clone())
            .map_err(|e| Some(format!("its preparation report does not parse ({e})")))
    }
}

/// Why a preparation failed.
#[derive(Debug, thiserror::Error)]
pub enum PrepareError {
    /// Bad settings.
    #[error(transparent)]
    Param(#[from] ParamError),
    /// The integration blew up.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// Random placement found no free spot.
    #[error(
        "random placement failed: no free spot for grain {0} after {1} attempts (initial packing too dense)"
    )]
    Placement(usize, u64),
    /// The caller asked to stop (Ctrl-C).
    #[error("preparation interrupted")]
    Interrupted,
}

/// Places `prep.grains` grains with diameters reduced by `initial_shrink` at
/// random, without overlap, between walls at ±L_0/2, and sorts them along the
/// box rows so that neighbours are close in memory.
pub fn random_placement(
    prep: &PrepareParams,
    sim: &SimParams,
    rng: &mut Rng,
) -> Result<(World, Vec<f64>), PrepareError> {
    prep.validate()?;
    let l0 = prep.box_length();
    let dw = sim.walls.disk_diameter;
    let reach = 2.0 * (DIAMETERS[0].max(dw) + sim.numerics.skin);
    if l0 < reach {
        let per_grain = prep.box_length().powi(2) / prep.grains as f64;
        let min = ((reach * reach / per_grain / 4.0).ceil() as usize) * 4;
        return Err(ParamError::new(
            "grains",
            format!("at least {min} grains are needed for a box wider than 2 × (largest diameter + skin) (got {})", prep.grains),
        )
        .into());
    }
    let mut finals: Vec<f64> = (0..prep.grains).map(|k| DIAMETERS[k % 4]).collect();
    rng.shuffle(&mut finals);
    let shrink = prep.initial_shrink;
    let dmax = DIAMETERS[0] - shrink;
    // Occupancy grid for the overlap test (cells ≥ the largest diameter).
    let ncx = ((l0 / dmax).floor() as usize).max(1);
    let ncy = ncx;
    let cell = l0 / ncx as f64;
    let mut grid: Vec<Vec<usize>> = vec![Vec::new(); ncx * ncy];
    let mut placed: Vec<(DVec2, f64)> = Vec::with_capacity(prep.grains);
    const ATTEMPTS: u64 = 100_000;
    for (k, &d_final) in finals.iter().enumerate() {
        let d = d_final - shrink;
        let lo = -0.5 * l0 + 0.5 * dw + 0.5 * d;
        let hi = 0.5 * l0 - 0.5 * dw - 0.5 * d;
        let mut found = None;
        for _ in 0..ATTEMPTS {
            let p = DVec2::new(rng.uniform() * l0, lo + rng.uniform() * (hi - lo));
            let cx = ((p.x / cell) as usize).min(ncx - 1);
            let cy = (((p.y + 0.5 * l0) / cell) as usize).min(ncy - 1);
            let mut free = true;
            'scan: for dy in -1i64..=1 {
                let y = cy as i64 + dy;
                if y < 0 || y >= ncy as i64 {
                    continue;
                }
                for dx in -1i64..=1 {
                    let x = (cx as i64 + dx).rem_euclid(ncx as i64) as usize;
                    for &o in &grid[y as usize * ncx + x] {
                        let (q, dq) = placed[o];
                        let mut sep = p - q;
                        sep.x -= l0 * (sep.x / l0).round();
                        let reach = 0.5 * (d + dq);
                        if sep.length_squared() < reach * reach {
                            free = false;
                            break 'scan;
                        }
                    }
                }
            }
            if free {
                found = Some((p, cy * ncx + cx));
                break;
            }
        }
        let Some((p, c)) = found else {
            return Err(PrepareError::Placement(k, ATTEMPTS));
        };
        grid[c].push(placed.len());
        placed.push((p, d));
    }
    // Row-major order of unit-sized bands: neighbours end up near in memory.
    let mut order: Vec<usize> = (0..placed.len()).collect();
    let key = |i: usize| {
        let (p, _) = placed[i];
        (
            ((p.y + 0.5 * l0) / 1.0).floor() as i64,
            (p.x / 1.0).floor() as i64,
            i,
        )
    };
    order.sort_by_key(|&i| key(i));
    let specs: Vec<GrainSpec> = order
        .iter()
        .map(|&i| GrainSpec::at_rest(placed[i].0, placed[i].1))
        .collect();
    let finals_sorted: Vec<f64> = order.iter().map(|&i| finals[i]).collect();
    let box_spec = BoxSpec::Walls {
        lx: l0,
        y_bottom: -0.5 * l0,
        y_top: 0.5 * l0,
    };
    let world = World::new(*sim, box_spec, &specs)?;
    Ok((world, finals_sorted))
}

/// The stick-mode Δt check for the packing the growth will end with (the
/// growth's small grains are exempt: their chatter is bounded and gone once
/// they are full size).
fn check_final_stick_dt(sim: &SimParams, finals: &[f64]) -> Result<(), ParamError> {
    let mut masses: Vec<f64> = finals.iter().map(|&d| mass_of_diameter(d)).collect();
    masses.sort_by(f64::total_cmp);
    if let [a, b, ..] = masses[..] {
        crate::sim::world::check_stick_dt(sim, a * b / (a + b))?;
    }
    Ok(())
}

/// Runs the whole protocol. `sim.material.friction_coeff` is the friction of
/// the final packing. `progress` sees every relaxation check and window.
pub fn prepare(
    prep: &PrepareParams,
    sim: &SimParams,
    progress: &mut dyn FnMut(&PrepareEvent),
) -> Result<Prepared, PrepareError> {
    prepare_until(prep, sim, &AtomicBool::new(false), progress)
}

/// [`prepare`] that gives up with [`PrepareError::Interrupted`] as soon as
/// `stop` is set (checked at every relaxation check and compression window).
pub fn prepare_until(
    prep: &PrepareParams,
    sim: &SimParams,
    stop: &AtomicBool,
    progress: &mut dyn FnMut(&PrepareEvent),
) -> Result<Prepared, PrepareError> {
    check_prepare_dt(sim.numerics.dt)?;
    let mut rng = Rng::seed_from_u64(prep.seed);
    let (mut world, finals) = random_placement(prep, sim, &mut rng)?;
    check_final_stick_dt(sim, &finals)?;
    let mu = sim.material.friction_coeff;
    let frictional_path = mu > 0.0 && prep.preparation == Preparation::Frictional;
    let mut friction = GrowthFriction {
        on: frictional_path,
        switched_at: None,
    };
    world.set_friction_coeff(if friction.on { mu } else { 0.0 })?;
    let stages = grow(&mut world, &finals, prep, &mut friction, stop, progress)?;

    // Compression at the target pressure: frictionless, or with the run's μ
    // on the frictional path.
    if frictional_path {
        world.set_friction_coeff(mu)?;
    }
    let compression = compress(&mut world, prep, stop, progress)?;
    let total_steps = stages.iter().map(|s| s.steps).sum::<u64>() + compression.steps;
    world.step = 0;
    if !frictional_path {
        // The run's μ, every spring from zero history (a frictionless world
        // never advances them; cleared anyway so that this holds by rule).
        world.set_friction_coeff(mu)?;
        world.clear_tangential_history();
    }

    let report = PrepareReport {
        params: *prep,
        friction_coeff: mu,
        growth_path: describe_growth_path(frictional_path, friction.switched_at, mu),
        stages,
        compression,
        box_length: prep.box_length(),
        packing_fraction: observe::packing_fraction(&world),
        coordination: observe::mean_coordination(&world),
        height: world.height(),
        total_steps,
    };
    Ok(Prepared { world, rng, report })
}

/// Refuses a Δt below [`MIN_PREPARE_DT`], at which the jam test's step
/// window is too short for any relaxation to show.
fn check_prepare_dt(dt: f64) -> Result<(), ParamError> {
    if dt < MIN_PREPARE_DT {
        return Err(ParamError::new(
            "numerics.dt",
            format!(
                "must be >= {MIN_PREPARE_DT:e} for a preparation (got {dt:e}): its jam test counts steps, \
                 and below this the grains grow faster than they relax; prepare at a larger Δt and \
                 measure with the small one"
            ),
        ));
    }
    Ok(())
}

/// Friction during the growth: on along the frictional path until a stage
/// jams, off from there on.
struct GrowthFriction {
    /// The grains have the run's μ.
    on: bool,
    /// The stage at which the jammed packing lost its friction.
    switched_at: Option<usize>,
}

impl GrowthFriction {
    /// Switches friction off in `world` because the packing jammed in
    /// `stage`, and says so to `progress`.
    fn switch_off(
        &mut self,
        world: &mut World,
        stage: usize,
        progress: &mut dyn FnMut(&PrepareEvent),
    ) -> Result<(), ParamError> {
        self.on = false;
        world.set_friction_coeff(0.0)?;
        self.switched_at = Some(stage);
        progress(&PrepareEvent::FrictionOff { stage });
        Ok(())
    }
}

/// Grows the grains from their shrunken placement to their final diameters
/// in `prep.stages()` stages, relaxing the packing after each one.
fn grow(
    world: &mut World,
    finals: &[f64],
    prep: &PrepareParams,
    friction: &mut GrowthFriction,
    stop: &AtomicBool,
    progress: &mut dyn FnMut(&PrepareEvent),
) -> Result<Vec<StageReport>, PrepareError> {
    let stages = prep.stages();
    let mut reports = Vec::with_capacity(stages);
    for stage in 1..=stages {
        set_stage_diameters(world, finals, prep, stage, stages)?;
        reports.push(relax_stage(
            world, prep, stage, stages, friction, stop, progress,
        )?);
    }
    Ok(reports)
}

/// Gives every grain its diameter at growth stage `stage` of `stages` (the
/// final diameter exactly at the last stage) and rebuilds the neighbour
/// list for the grown grains.
fn set_stage_diameters(
    world: &mut World,
    finals: &[f64],
    prep: &PrepareParams,
    stage: usize,
    stages: usize,
) -> Result<(), SimError> {
    let remaining_shrink = prep.initial_shrink - prep.growth_step * stage as f64;
    for (i, &d_final) in finals.iter().enumerate() {
        let d = if stage == stages {
            d_final
        } else {
            d_final - remaining_shrink
        };
        world.set_diameter(i, d);
    }
    world.rebuild_neighbors()
}

/// Relaxes the packing of growth stage `stage` of `stages` until V_n/N falls
/// below the threshold, the step cap is hit or the packing jams; a jam with
/// friction on switches friction off and the relaxation goes on.
fn relax_stage(
    world: &mut World,
    prep: &PrepareParams,
    stage: usize,
    stages: usize,
    friction: &mut GrowthFriction,
    stop: &AtomicBool,
    progress: &mut dyn FnMut(&PrepareEvent),
) -> Result<StageReport, PrepareError> {
    let n = prep.grains as f64;
    let phi = observe::packing_fraction(world);
    let mut steps = 0u64;
    let mut window_start = (0u64, f64::INFINITY);
    let mut jammed = false;
    let (vn, converged) = loop {
        let vn = observe::overlap_energy(world) / n;
        progress(&PrepareEvent::Relax {
            stage,
            stages,
            packing_fraction: phi,
            overlap_energy_per_grain: vn,
            steps,
        });
        if vn < prep.relax_threshold {
            break (vn, true);
        }
        if steps >= prep.relax_max_steps {
            break (vn, false);
        }
        // Jammed: over a whole window V_n fell by less than 1 % while the
        // grains hardly move (KE/N < 1e-3 V_n/N): relaxing cannot reach
        // the threshold, so stop (or, frictional, drop μ).
        if steps - window_start.0 >= JAM_WINDOW {
            let ke = observe::kinetic_energy(world) / n;
            if vn > 0.99 * window_start.1 && ke < 1e-3 * vn {
                if friction.on {
                    friction.switch_off(world, stage, progress)?;
                } else {
                    jammed = true;
                    break (vn, false);
                }
            }
            window_start = (steps, vn);
        }
        let chunk = prep.relax_check_interval.min(prep.relax_max_steps - steps);
        if stop.load(Ordering::Relaxed) {
            return Err(PrepareError::Interrupted);
        }
        world.run(chunk)?;
        steps += chunk;
    };
    Ok(StageReport {
        stage,
        packing_fraction: phi,
        steps,
        overlap_energy_per_grain: vn,
        converged,
        jammed,
        frictional: friction.on,
    })
}

/// Compresses the packing with the walls under pressure control at
/// `prep.pressure`, window by window, until V_n is stationary, both wall
/// pressures are at the target and the grains are at rest, or the step cap
/// is hit.
fn compress(
    world: &mut World,
    prep: &PrepareParams,
    stop: &AtomicBool,
    progress: &mut dyn FnMut(&PrepareEvent),
) -> Result<CompressionReport, PrepareError> {
    let n = prep.grains as f64;
    world.set_wall_control(WallControl::Pressure(prep.pressure))?;
    let mut steps = 0u64;
    let mut prev = observe::overlap_energy(world);
    loop {
        if stop.load(Ordering::Relaxed) {
            return Err(PrepareError::Interrupted);
        }
        world.run(prep.compress_window)?;
        steps += prep.compress_window;
        let vn = observe::overlap_energy(world);
        let relative_change = if vn > 0.0 {
            (vn - prev).abs() / vn
        } else {
            f64::INFINITY
        };
        prev = vn;
        let wall_pressure = observe::wall_pressures(world);
        progress(&PrepareEvent::Compress {
            steps,
            overlap_energy_per_grain: vn / n,
            relative_change,
            wall_pressure,
            packing_fraction: observe::packing_fraction(world),
        });
        let pressure_ok = wall_pressure
            .iter()
            .all(|p| (p - prep.pressure).abs() <= prep.compress_pressure_tol * prep.pressure);
        let at_rest = observe::kinetic_energy(world) < prep.compress_kinetic_ratio * vn;
        let converged = relative_change < prep.compress_tol && pressure_ok && at_rest;
        if converged || steps >= prep.compress_max_steps {
            return Ok(CompressionReport {
                steps,
                converged,
                relative_change,
                overlap_energy_per_grain: vn / n,
                wall_pressure,
                kinetic_energy_per_grain: observe::kinetic_energy(world) / n,
            });
        }
    }
}

/// What friction did during growth and compression, in words, for the
/// report.
fn describe_growth_path(frictional_path: bool, switched_at: Option<usize>, mu: f64) -> String {
    match (frictional_path, switched_at) {
        (false, _) if mu == 0.0 => "frictionless (μ = 0)".to_owned(),
        (false, _) => {
            "frictionless growth and compression, the run's μ switched on for the shear".to_owned()
        }
        (true, Some(k)) => format!(
            "frictional growth, jammed at stage {k}: frictionless from there, compression with μ = {mu}"
        ),
        (true, None) => format!("frictional growth and compression (μ = {mu})"),
    }
}
