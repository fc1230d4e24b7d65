//! Scene files (TOML): the box, material and numerical parameters, the
//! walls' pressure and drive, how long to run, and either a generated packing
//! (the preparation protocol) or explicit `[[grain]]`s. The schema is in
//! docs/scenes.md; unknown keys are rejected so that a typo never goes unnoticed.

use std::path::Path;

use glam::DVec2;
use serde::{Deserialize, Serialize};

use super::prepare::{Preparation, PrepareParams, Prepared, prepare_until};
use super::shear::start_shear;
use crate::sim::error::ParamError;
use crate::sim::grains::GrainSpec;
use crate::sim::params::{Material, Numerics, SimParams, WallParams};
use crate::sim::walls::WallControl;
use crate::sim::world::{BoxSpec, World};

/// Box kinds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BoxKind {
    /// Periodic in x and y.
    Periodic,
    /// Periodic in x, rough walls at y = ±ly/2.
    Walls,
}

/// `[box]`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoxSection {
    /// `periodic` or `walls`.
    pub kind: BoxKind,
    /// x period.
    pub lx: f64,
    /// y period, or the initial wall separation (walls at ±ly/2).
    pub ly: f64,
}

/// `[walls]`: wall disks plus how the walls are held and driven.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WallsSection {
    /// Wall disk diameter, mass per disk, damping.
    #[serde(flatten)]
    pub params: WallParams,
    /// Target pressure P̂; absent = walls fixed in y.
    pub pressure: Option<f64>,
    /// Strain amplitude γ0 = 2A/L_x of the oscillatory drive (0 = none).
    pub strain_amplitude: f64,
    /// Drive frequency f = Ω/2π.
    pub frequency: f64,
}

/// `[run]`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RunSection {
    /// Steps to integrate.
    pub steps: u64,
    /// Worker threads (0 = all cores).
    pub threads: usize,
    /// Accept explicit grains that overlap at the start.
    pub allow_overlap: bool,
}

impl Default for RunSection {
    fn default() -> Self {
        Self {
            steps: 1000,
            threads: 0,
            allow_overlap: false,
        }
    }
}

/// `[packing]`: a generated packing (the preparation protocol).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PackingSection {
    /// N.
    pub grains: usize,
    /// Seed.
    pub seed: u64,
    /// Compression pressure P̂ (also the pressure held while running unless
    /// `[walls] pressure` says otherwise).
    pub pressure: f64,
    /// `frictionless` (the paper's protocol, default) or `frictional`.
    pub preparation: Preparation,
}

impl PackingSection {
    /// The preparation it asks for (the protocol's defaults otherwise).
    pub fn prepare_params(&self) -> PrepareParams {
        PrepareParams {
            grains: self.grains,
            seed: self.seed,
            pressure: self.pressure,
            preparation: self.preparation,
            ..PrepareParams::default()
        }
    }
}

impl Default for PackingSection {
    fn default() -> Self {
        let d = PrepareParams::default();
        Self {
            grains: d.grains,
            seed: d.seed,
            pressure: d.pressure,
            preparation: d.preparation,
        }
    }
}

/// One `[[grain]]`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GrainEntry {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// vx.
    #[serde(default)]
    pub vx: f64,
    /// vy.
    #[serde(default)]
    pub vy: f64,
    /// ω.
    #[serde(default)]
    pub omega: f64,
    /// Diameter (default d0 = 1).
    #[serde(default = "one")]
    pub diameter: f64,
    /// Fixed grains keep their velocity.
    #[serde(default)]
    pub fixed: bool,
}

fn one() -> f64 {
    1.0
}

/// A whole scene file.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// Box (required with explicit grains; the protocol sets it otherwise).
    #[serde(rename = "box")]
    pub box_: Option<BoxSection>,
    /// Contact law.
    #[serde(default)]
    pub material: Material,
    /// Walls.
    #[serde(default)]
    pub walls: WallsSection,
    /// Time step and neighbour list.
    #[serde(default)]
    pub numerics: Numerics,
    /// Run length.
    #[serde(default)]
    pub run: RunSection,
    /// Generated packing.
    pub packing: Option<PackingSection>,
    /// Explicit grains.
    #[serde(default, rename = "grain")]
    pub grains: Vec<GrainEntry>,
    /// The oscillatory-shear measurement (`granrheo run` measures when this
    /// section is present, else it integrates `[run] steps`).
    pub rheometer: Option<super::rheometer::RheometerParams>,
}

/// Why a scene could not be used.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// File system error.
    #[error("scene {path}: {source}")]
    Io {
        /// Path.
        path: String,
        /// Cause.
        source: std::io::Error,
    },
    /// Not valid TOML or not the schema.
    #[error("scene {path}: {message}")]
    Parse {
        /// Path.
        path: String,
        /// The parser's message, with the line.
        message: String,
    },
    /// A value out of range.
    #[error(transparent)]
    Param(#[from] ParamError),
    /// The preparation protocol failed.
    #[error(transparent)]
    Prepare(#[from] super::prepare::PrepareError),
}

impl Scene {
    /// Whether its grains lie between walls (a generated packing, or
    /// explicit grains in a walled box): what the live rheometer shears.
    pub fn has_walls(&self) -> bool {
        self.packing.is_some() || self.box_.is_some_and(|b| b.kind == BoxKind::Walls)
    }

    /// Parses a scene from TOML text; `origin` names it in errors.
    pub fn parse(text: &str, origin: &str) -> Result<Self, SceneError> {
        toml::from_str(text).map_err(|e| SceneError::Parse {
            path: origin.to_owned(),
            message: e
                .to_string()
                .lines()
                .filter(|l| !l.trim().is_empty())
                .collect::<Vec<_>>()
                .join(" "),
        })
    }

    /// Reads and parses a scene file.
    pub fn load(path: &Path) -> Result<Self, SceneError> {
        let text = std::fs::read_to_string(path).map_err(|source| SceneError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::parse(&text, &path.display().to_string())
    }

    /// The engine parameters of the scene.
    pub fn sim_params(&self) -> SimParams {
        SimParams {
            material: self.material,
            walls: self.walls.params,
            numerics: self.numerics,
        }
    }

    /// Builds the world: runs the preparation for `[packing]`, else places
    /// the explicit grains; then applies the walls' pressure and drive.
    pub fn build(
        &self,
        progress: &mut dyn FnMut(&super::prepare::PrepareEvent),
    ) -> Result<(World, Option<Prepared>), SceneError> {
        self.build_until(&std::sync::atomic::AtomicBool::new(false), progress)
    }

    /// [`Scene::build`], giving up when `stop` is set during a preparation.
    pub fn build_until(
        &self,
        stop: &std::sync::atomic::AtomicBool,
        progress: &mut dyn FnMut(&super::prepare::PrepareEvent),
    ) -> Result<(World, Option<Prepared>), SceneError> {
        let sim = self.sim_params();
        sim.validate()?;
        let (mut world, prepared) = match (&self.packing, self.grains.is_empty()) {
            (Some(_), false) => {
                return Err(ParamError::new(
                    "packing",
                    "give either [packing] or [[grain]] entries, not both",
                )
                .into());
            }
            (None, true) => {
                return Err(ParamError::new(
                    "grain",
                    "the scene has no grains: add [packing] or [[grain]] entries",
                )
                .into());
            }
            (Some(p), true) => {
                if self.box_.is_some() {
                    return Err(ParamError::new(
                        "box",
                        "a generated [packing] sets its own box; remove [box]",
                    )
                    .into());
                }
                let prepared = prepare_until(&p.prepare_params(), &sim, stop, progress)?;
                (prepared.world.clone(), Some(prepared))
            }
            (None, false) => {
                let b = self.box_.ok_or_else(|| {
                    ParamError::new("box", "explicit grains need a [box] section")
                })?;
                let box_spec = match b.kind {
                    BoxKind::Periodic => BoxSpec::Periodic { lx: b.lx, ly: b.ly },
                    BoxKind::Walls => BoxSpec::Walls {
                        lx: b.lx,
                        y_bottom: -0.5 * b.ly,
                        y_top: 0.5 * b.ly,
                    },
                };
                let specs: Vec<GrainSpec> = self
                    .grains
                    .iter()
                    .map(|g| GrainSpec {
                        pos: DVec2::new(g.x, g.y),
                        vel: DVec2::new(g.vx, g.vy),
                        omega: g.omega,
                        diameter: g.diameter,
                        fixed: g.fixed,
                    })
                    .collect();
                if !self.run.allow_overlap {
                    check_no_overlap(&specs, b)?;
                }
                (World::new(sim, box_spec, &specs)?, None)
            }
        };
        if world.walls.is_some() {
            let pressure = self.walls.pressure.or(self.packing.map(|p| p.pressure));
            match pressure {
                Some(p) => world.set_wall_control(WallControl::Pressure(p))?,
                None => world.set_wall_control(WallControl::Fixed)?,
            }
            start_shear(
                &mut world,
                self.walls.strain_amplitude,
                self.walls.frequency,
            )?;
        } else if self.walls.pressure.is_some() || self.walls.strain_amplitude != 0.0 {
            return Err(ParamError::new(
                "walls",
                "pressure and strain_amplitude need a box with walls",
            )
            .into());
        }
        Ok((world, prepared))
    }
}

/// Explicit grains must not overlap (O(N²): scenes with explicit grains are
/// small by nature).
fn check_no_overlap(specs: &[GrainSpec], b: BoxSection) -> Result<(), ParamError> {
    for i in 0..specs.len() {
        for j in i + 1..specs.len() {
            let mut d = specs[i].pos - specs[j].pos;
            d.x -= b.lx * (d.x / b.lx).round();
            if b.kind == BoxKind::Periodic {
                d.y -= b.ly * (d.y / b.ly).round();
            }
            let reach = 0.5 * (specs[i].diameter + specs[j].diameter);
            if d.length() < reach * (1.0 - 1e-12) {
                return Err(ParamError::new(
                    format!("grain[{j}]"),
                    format!(
                        "overlaps grain[{i}] (distance {:.6} < {:.6}); set [run] allow_overlap = true if intended",
                        d.length(),
                        reach
                    ),
                ));
            }
        }
    }
    Ok(())
}
