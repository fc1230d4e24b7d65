//! LAMMPS text dumps of a run, for OVITO and the other tools that read
//! them: every disk per frame (`--trajectory`) and the contact network as a
//! "dump local" (`--contacts`), written while the run goes. Nothing is
//! gathered for a file that is not asked for.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::Args;

use crate::sim::observe;
use crate::sim::world::World;

/// Atom type of a mobile grain.
pub const TYPE_GRAIN: u8 = 1;
/// Atom type of a wall disk.
pub const TYPE_WALL: u8 = 2;
/// Atom type of a fixed grain of a scene.
pub const TYPE_FIXED: u8 = 3;

/// The flags of the dumps, shared by `run`, `record` and `serve`.
#[derive(Clone, Debug, Args)]
pub struct TrajectoryArgs {
    /// Write a LAMMPS text dump of every disk (`ITEM: ATOMS id type x y vx
    /// vy omegaz fx fy tqz radius`; grains type 1, wall disks 2, fixed
    /// grains 3; box bounds: the periodic x and the wall lines).
    #[arg(long, value_name = "FILE")]
    pub trajectory: Option<PathBuf>,
    /// Write the contacts as a LAMMPS dump local (`ITEM: ENTRIES id1 id2 fn
    /// ft overlap sliding wall`, ids as in --trajectory; fn > 0 repulsive,
    /// ft along ẑ × n, sliding and wall 0 or 1), at the same frames.
    #[arg(long, value_name = "FILE")]
    pub contacts: Option<PathBuf>,
    /// Frames per cycle of the dumps of a measurement, in [1, samples per
    /// cycle] and a
    /// divisor of it; the first frame is the state before the shear, the
    /// last the state after it.
    #[arg(long, default_value_t = 20)]
    pub trajectory_frames: u32,
    /// Integration mode: a frame of the dumps every K steps (and the last
    /// state).
    #[arg(long, value_name = "K", default_value_t = 1000)]
    pub trajectory_every: u64,
}

impl Default for TrajectoryArgs {
    fn default() -> Self {
        Self {
            trajectory: None,
            contacts: None,
            trajectory_frames: 20,
            trajectory_every: 1000,
        }
    }
}

impl TrajectoryArgs {
    /// The files the dumps write.
    pub fn outputs(&self) -> Vec<(&'static str, Option<&Path>)> {
        vec![
            ("--trajectory", self.trajectory.as_deref()),
            ("--contacts", self.contacts.as_deref()),
        ]
    }

    /// Whether any dump is asked for.
    pub fn any(&self) -> bool {
        self.trajectory.is_some() || self.contacts.is_some()
    }

    /// Samples between frames of a measurement of `samples_per_cycle`.
    pub fn sample_stride(&self, samples_per_cycle: u32) -> anyhow::Result<u64> {
        let f = self.trajectory_frames;
        anyhow::ensure!(
            f >= 1 && f <= samples_per_cycle && samples_per_cycle.is_multiple_of(f),
            "invalid --trajectory-frames {f}: must be in [1, {samples_per_cycle}] and divide the samples per cycle ({samples_per_cycle})"
        );
        Ok(u64::from(samples_per_cycle / f))
    }

    /// Checks the integration mode's stride.
    pub fn check_every(&self) -> anyhow::Result<()> {
        anyhow::ensure!(
            (1..=1_000_000_000).contains(&self.trajectory_every),
            "invalid --trajectory-every {}: must be in [1, 1e9] steps",
            self.trajectory_every
        );
        Ok(())
    }
}

/// The open dump files.
pub struct Trajectory {
    atoms: Option<(PathBuf, BufWriter<File>)>,
    contacts: Option<(PathBuf, BufWriter<File>)>,
    frames: u64,
    last_step: Option<u64>,
}

fn create(path: &Path) -> anyhow::Result<(PathBuf, BufWriter<File>)> {
    let f = File::create(path).with_context(|| format!("creating {}", path.display()))?;
    Ok((path.to_owned(), BufWriter::new(f)))
}

impl Trajectory {
    /// Opens the files asked for; `None` if none is.
    pub fn open(args: &TrajectoryArgs) -> anyhow::Result<Option<Self>> {
        if !args.any() {
            return Ok(None);
        }
        Ok(Some(Self {
            atoms: args.trajectory.as_deref().map(create).transpose()?,
            contacts: args.contacts.as_deref().map(create).transpose()?,
            frames: 0,
            last_step: None,
        }))
    }

    /// The step of the last frame.
    pub fn last_step(&self) -> Option<u64> {
        self.last_step
    }

    /// Appends the world's state as one frame of each file.
    pub fn frame(&mut self, world: &World) -> anyhow::Result<()> {
        let bounds = box_bounds(world);
        if let Some((path, w)) = &mut self.atoms {
            write_atoms(w, world, &bounds)
                .with_context(|| format!("writing {}", path.display()))?;
        }
        if let Some((path, w)) = &mut self.contacts {
            write_contacts(w, world, &bounds)
                .with_context(|| format!("writing {}", path.display()))?;
        }
        self.frames += 1;
        self.last_step = Some(world.step);
        Ok(())
    }

    /// Flushes both files; returns what was written, for the user.
    pub fn finish(self) -> anyhow::Result<String> {
        let mut written = Vec::new();
        for (path, mut w) in [self.atoms, self.contacts].into_iter().flatten() {
            w.flush()
                .with_context(|| format!("writing {}", path.display()))?;
            written.push(path.display().to_string());
        }
        Ok(format!(
            "{} frames written to {}",
            self.frames,
            written.join(" and ")
        ))
    }
}

/// The `ITEM: BOX BOUNDS` block: x periodic over [0, L_x]; y between the
/// wall lines (fixed) or periodic over [0, L_y]; a unit z slab.
fn box_bounds(world: &World) -> String {
    let (flags, ylo, yhi) = match &world.walls {
        Some(w) => ("pp ff pp", w.y[0], w.y[1]),
        None => ("pp pp pp", 0.0, world.height()),
    };
    format!(
        "ITEM: BOX BOUNDS {flags}\n{:e} {:e}\n{ylo:e} {yhi:e}\n-5e-1 5e-1\n",
        0.0, world.lx
    )
}

fn write_atoms(w: &mut impl Write, world: &World, bounds: &str) -> std::io::Result<()> {
    let g = &world.grains;
    let (force, torque) = observe::contact_totals(world);
    let n = g.len();
    write!(
        w,
        "ITEM: TIMESTEP\n{}\nITEM: NUMBER OF ATOMS\n{n}\n{bounds}ITEM: ATOMS id type x y vx vy omegaz fx fy tqz radius\n",
        world.step
    )?;
    for i in 0..n {
        let kind = if i >= g.n_grains {
            TYPE_WALL
        } else if g.is_mobile(i) {
            TYPE_GRAIN
        } else {
            TYPE_FIXED
        };
        writeln!(
            w,
            "{} {kind} {:e} {:e} {:e} {:e} {:e} {:e} {:e} {:e} {:e}",
            i + 1,
            g.pos[i].x.rem_euclid(world.lx),
            g.pos[i].y,
            g.vel[i].x,
            g.vel[i].y,
            g.omega[i],
            force[i].x,
            force[i].y,
            torque[i],
            0.5 * g.diameter[i]
        )?;
    }
    Ok(())
}

fn write_contacts(w: &mut impl Write, world: &World, bounds: &str) -> std::io::Result<()> {
    let ng = world.grains.n_grains;
    let contacts: Vec<_> = observe::contacts(world).collect();
    write!(
        w,
        "ITEM: TIMESTEP\n{}\nITEM: NUMBER OF ENTRIES\n{}\n{bounds}ITEM: ENTRIES id1 id2 fn ft overlap sliding wall\n",
        world.step,
        contacts.len()
    )?;
    for c in &contacts {
        writeln!(
            w,
            "{} {} {:e} {:e} {:e} {} {}",
            c.i + 1,
            c.j + 1,
            c.force.normal,
            c.force.tangential,
            c.force.overlap,
            u8::from(c.force.sliding),
            u8::from(c.j >= ng || c.i >= ng)
        )?;
    }
    Ok(())
}
