//! Versioned binary checkpoints of the full state: grains, walls, pair list
//! with histories, step counter, parameters, the protocol's RNG state and a
//! JSON metadata string. Little-endian, length-prefixed, with a checksum, so
//! that a restored world steps bitwise identically to the one saved.
//!
//! Layout (version 1): `GRANRHEO` · `CKPT` · u32 version · u64 payload
//! length · payload · u64 FNV-1a of the payload.

use std::path::Path;

use glam::DVec2;

use super::rng::Rng;
use crate::sim::grains::Grains;
use crate::sim::neighbors::{NeighborList, Pair};
use crate::sim::params::{Material, Numerics, SimParams, WallParams};
use crate::sim::walls::{ShearDrive, WallControl, Walls};
use crate::sim::world::{EnergyBudget, Fnv, World};

const MAGIC: &[u8; 8] = b"GRANRHEO";
const KIND: &[u8; 4] = b"CKPT";
/// Format version written by this build.
pub const FORMAT_VERSION: u32 = 1;

/// What a checkpoint holds besides the world.
#[derive(Clone, Debug, PartialEq)]
pub struct Checkpoint {
    /// The full simulation state.
    pub world: World,
    /// The protocol's generator, if it has one.
    pub rng: Option<Rng>,
    /// Free-form JSON (e.g. the preparation report).
    pub metadata: String,
    /// granrheo version that wrote the file.
    pub written_by: String,
}

/// Why a checkpoint could not be read.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    /// File system error.
    #[error("checkpoint {path}: {source}")]
    Io {
        /// Path.
        path: String,
        /// Cause.
        source: std::io::Error,
    },
    /// Not a granrheo checkpoint at all.
    #[error("not a granrheo checkpoint (bad magic bytes)")]
    Foreign,
    /// Written by an incompatible format version.
    #[error(
        "checkpoint format version {0} is not supported (this build reads version {FORMAT_VERSION})"
    )]
    Version(u32),
    /// Truncated, corrupted or inconsistent contents.
    #[error("corrupted checkpoint: {0}")]
    Corrupt(String),
}

impl CheckpointError {
    /// What went wrong, without the path (for a caller that names the file).
    pub fn cause(&self) -> String {
        match self {
            CheckpointError::Io { source, .. } => source.to_string(),
            other => other.to_string(),
        }
    }
}

fn corrupt(msg: impl Into<String>) -> CheckpointError {
    CheckpointError::Corrupt(msg.into())
}

#[derive(Default)]
struct Writer(Vec<u8>);

impl Writer {
    fn u8(&mut self, v: u8) {
        self.0.push(v);
    }
    fn u32(&mut self, v: u32) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn u64(&mut self, v: u64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn f64(&mut self, v: f64) {
        self.u64(v.to_bits());
    }
    fn vec2(&mut self, v: DVec2) {
        self.f64(v.x);
        self.f64(v.y);
    }
    fn bool(&mut self, v: bool) {
        self.u8(u8::from(v));
    }
    fn str(&mut self, s: &str) {
        self.u64(s.len() as u64);
        self.0.extend_from_slice(s.as_bytes());
    }
    fn f64s(&mut self, v: &[f64]) {
        self.u64(v.len() as u64);
        v.iter().for_each(|&x| self.f64(x));
    }
    fn vec2s(&mut self, v: &[DVec2]) {
        self.u64(v.len() as u64);
        v.iter().for_each(|&x| self.vec2(x));
    }
}

struct Reader<'a> {
    buf: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8], CheckpointError> {
        let end = self
            .at
            .checked_add(n)
            .filter(|&e| e <= self.buf.len())
            .ok_or_else(|| corrupt("truncated"))?;
        let s = &self.buf[self.at..end];
        self.at = end;
        Ok(s)
    }
    fn u8(&mut self) -> Result<u8, CheckpointError> {
        Ok(self.take(1)?[0])
    }
    fn u32(&mut self) -> Result<u32, CheckpointError> {
        Ok(u32::from_le_bytes(
            self.take(4)?.try_into().map_err(|_| corrupt("truncated"))?,
        ))
    }
    fn u64(&mut self) -> Result<u64, CheckpointError> {
        Ok(u64::from_le_bytes(
            self.take(8)?.try_into().map_err(|_| corrupt("truncated"))?,
        ))
    }
    fn f64(&mut self) -> Result<f64, CheckpointError> {
        Ok(f64::from_bits(self.u64()?))
    }
    fn vec2(&mut self) -> Result<DVec2, CheckpointError> {
        Ok(DVec2::new(self.f64()?, self.f64()?))
    }
    fn bool(&mut self) -> Result<bool, CheckpointError> {
        match self.u8()? {
            0 => Ok(false),
            1 => Ok(true),
            b => Err(corrupt(format!("bad flag byte {b}"))),
        }
    }
    /// A length prefix, checked against what is left so that a corrupted
    /// size field can never make us allocate more than the file holds.
    fn len(&mut self, elem_bytes: usize) -> Result<usize, CheckpointError> {
        let n = self.u64()?;
        let left = (self.buf.len() - self.at) as u64;
        if n.checked_mul(elem_bytes as u64).is_none_or(|b| b > left) {
            return Err(corrupt(format!(
                "length field {n} exceeds the remaining {left} bytes"
            )));
        }
        Ok(n as usize)
    }
    fn str(&mut self) -> Result<String, CheckpointError> {
        let n = self.len(1)?;
        String::from_utf8(self.take(n)?.to_vec()).map_err(|_| corrupt("string is not UTF-8"))
    }
    fn f64s(&mut self) -> Result<Vec<f64>, CheckpointError> {
        let n = self.len(8)?;
        (0..n).map(|_| self.f64()).collect()
    }
    fn vec2s(&mut self) -> Result<Vec<DVec2>, CheckpointError> {
        let n = self.len(16)?;
        (0..n).map(|_| self.vec2()).collect()
    }
}

fn write_params(w: &mut Writer, p: &SimParams) {
    let m = &p.material;
    for v in [
        m.normal_stiffness,
        m.tangential_stiffness,
        m.normal_damping,
        m.tangential_damping,
        m.friction_coeff,
    ] {
        w.f64(v);
    }
    w.bool(m.clamp_tensile_normal);
    for v in [
        p.walls.disk_diameter,
        p.walls.mass_per_disk,
        p.walls.damping,
    ] {
        w.f64(v);
    }
    let n = &p.numerics;
    for v in [n.dt, n.skin, n.max_overlap_fraction] {
        w.f64(v);
    }
    w.u64(n.health_interval);
}

fn read_params(r: &mut Reader) -> Result<SimParams, CheckpointError> {
    let material = Material {
        normal_stiffness: r.f64()?,
        tangential_stiffness: r.f64()?,
        normal_damping: r.f64()?,
        tangential_damping: r.f64()?,
        friction_coeff: r.f64()?,
        clamp_tensile_normal: r.bool()?,
    };
    let walls = WallParams {
        disk_diameter: r.f64()?,
        mass_per_disk: r.f64()?,
        damping: r.f64()?,
    };
    let numerics = Numerics {
        dt: r.f64()?,
        skin: r.f64()?,
        max_overlap_fraction: r.f64()?,
        health_interval: r.u64()?,
    };
    Ok(SimParams {
        material,
        walls,
        numerics,
    })
}

/// Serialises a checkpoint to bytes.
pub fn encode(world: &World, rng: Option<&Rng>, metadata: &str) -> Vec<u8> {
    let mut w = Writer::default();
    w.str(crate::VERSION);
    w.str(metadata);
    w.bool(rng.is_some());
    for s in rng.map_or([0; 4], |r| r.state()) {
        w.u64(s);
    }
    write_params(&mut w, &world.params);
    w.f64(world.lx);
    w.bool(world.ly_period.is_some());
    w.f64(world.ly_period.unwrap_or(0.0));
    w.u64(world.step);

    let g = &world.grains;
    w.u64(g.n_grains as u64);
    w.vec2s(&g.pos);
    w.vec2s(&g.vel);
    w.f64s(&g.angle);
    w.f64s(&g.omega);
    w.f64s(&g.diameter);
    w.f64s(&g.inv_mass);
    w.f64s(&g.inv_inertia);
    w.vec2s(&g.force);
    w.f64s(&g.torque);

    w.bool(world.walls.is_some());
    if let Some(wl) = &world.walls {
        w.u64(wl.n_disks as u64);
        w.f64(wl.spacing);
        for s in 0..2 {
            w.f64(wl.y[s]);
            w.f64(wl.vy[s]);
            w.f64(wl.x_offset[s]);
            w.f64(wl.vx[s]);
            w.vec2(wl.force[s]);
        }
        w.f64s(&wl.base_x);
        w.f64(wl.mass);
        w.f64(wl.damping);
        match wl.control {
            WallControl::Fixed => {
                w.u8(0);
                w.f64(0.0);
            }
            WallControl::Pressure(p) => {
                w.u8(1);
                w.f64(p);
            }
        }
        let d = &wl.drive;
        w.f64(d.amplitude);
        w.f64(d.angular_freq);
        w.f64(d.phase_origin);
        w.u64(d.step_origin);
    }

    let nl = &world.neighbors;
    w.u64(nl.pairs.len() as u64);
    for p in &nl.pairs {
        w.u32(p.i);
        w.u32(p.j);
        w.vec2(p.image);
        w.f64(p.history);
    }
    w.vec2s(&nl.ref_pos);
    w.vec2(nl.ref_walls[0]);
    w.vec2(nl.ref_walls[1]);
    w.bool(nl.needs_rebuild);
    w.u64(nl.rebuilds);
    let b = &world.budget;
    w.bool(b.enabled);
    for v in [
        b.wall_work,
        b.normal_damping,
        b.tangential_damping,
        b.sliding,
        b.opened_contacts,
    ] {
        w.f64(v);
    }

    let payload = w.0;
    let mut out = Vec::with_capacity(payload.len() + 32);
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(KIND);
    out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    let mut h = Fnv::default();
    h.bytes(&payload);
    out.extend_from_slice(&payload);
    out.extend_from_slice(&h.0.to_le_bytes());
    out
}

/// Parses and validates a checkpoint.
pub fn decode(bytes: &[u8]) -> Result<Checkpoint, CheckpointError> {
    let payload = read_frame(bytes)?;
    let mut r = Reader {
        buf: payload,
        at: 0,
    };
    let written_by = r.str()?;
    let metadata = r.str()?;
    let rng = read_rng(&mut r)?;
    let params = read_params(&mut r)?;
    let lx = r.f64()?;
    let has_ly = r.bool()?;
    let ly = r.f64()?;
    let step = r.u64()?;
    let grains = read_grains(&mut r)?;
    let walls = read_walls(&mut r)?;
    let neighbors = read_neighbors(&mut r)?;
    let budget = read_budget(&mut r)?;
    if r.at != payload.len() {
        return Err(corrupt("trailing bytes after the last section"));
    }
    let ly_period = has_ly.then_some(ly);
    let mut world = World::restore(params, grains, lx, ly_period, walls, neighbors, step)
        .map_err(|e| corrupt(e.to_string()))?;
    world.budget = budget;
    Ok(Checkpoint {
        world,
        rng,
        metadata,
        written_by,
    })
}

/// Checks the frame around the payload (magic bytes, kind, format version,
/// payload length against the file size, checksum) and returns the payload.
fn read_frame(bytes: &[u8]) -> Result<&[u8], CheckpointError> {
    if bytes.len() < 12 || &bytes[..8] != MAGIC || &bytes[8..12] != KIND {
        return Err(CheckpointError::Foreign);
    }
    let mut head = Reader { buf: bytes, at: 12 };
    let version = head.u32()?;
    if version != FORMAT_VERSION {
        return Err(CheckpointError::Version(version));
    }
    let len = head.u64()?;
    let start = head.at;
    let end = (start as u64)
        .checked_add(len)
        .filter(|&e| e + 8 == bytes.len() as u64);
    let Some(end) = end else {
        return Err(corrupt(format!(
            "payload length {len} does not match the file size {} (truncated or extended)",
            bytes.len()
        )));
    };
    let end = end as usize;
    let payload = &bytes[start..end];
    let stored = u64::from_le_bytes(bytes[end..].try_into().map_err(|_| corrupt("truncated"))?);
    let mut h = Fnv::default();
    h.bytes(payload);
    if h.0 != stored {
        return Err(corrupt("checksum mismatch"));
    }
    Ok(payload)
}

/// The protocol's generator: a presence flag, then four state words that
/// are written (as zeros) even when there is none.
fn read_rng(r: &mut Reader) -> Result<Option<Rng>, CheckpointError> {
    let has_rng = r.bool()?;
    let state = [r.u64()?, r.u64()?, r.u64()?, r.u64()?];
    let rng = if has_rng {
        Some(Rng::from_state(state).ok_or_else(|| corrupt("all-zero RNG state"))?)
    } else {
        None
    };
    Ok(rng)
}

/// The grain section: the count of real grains, then one length-prefixed
/// array per field, all of one length, which may exceed the count.
fn read_grains(r: &mut Reader) -> Result<Grains, CheckpointError> {
    let n_grains = r.u64()? as usize;
    let mut grains = Grains {
        pos: r.vec2s()?,
        vel: r.vec2s()?,
        angle: r.f64s()?,
        omega: r.f64s()?,
        diameter: r.f64s()?,
        inv_mass: r.f64s()?,
        inv_inertia: r.f64s()?,
        force: r.vec2s()?,
        torque: r.f64s()?,
        n_grains: 0,
    };
    let n = grains.pos.len();
    let lens = [
        grains.vel.len(),
        grains.angle.len(),
        grains.omega.len(),
        grains.diameter.len(),
        grains.inv_mass.len(),
        grains.inv_inertia.len(),
        grains.force.len(),
        grains.torque.len(),
    ];
    if lens.iter().any(|&l| l != n) || n_grains > n {
        return Err(corrupt("grain arrays have inconsistent lengths"));
    }
    grains.n_grains = n_grains;
    Ok(grains)
}

/// The wall section: a presence flag, then the disk rows, the state of each
/// wall (bottom, top), the control and the shear drive.
fn read_walls(r: &mut Reader) -> Result<Option<Walls>, CheckpointError> {
    if !r.bool()? {
        return Ok(None);
    }
    let n_disks = r.u64()? as usize;
    let spacing = r.f64()?;
    let mut y = [0.0; 2];
    let mut vy = [0.0; 2];
    let mut x_offset = [0.0; 2];
    let mut vx = [0.0; 2];
    let mut force = [DVec2::ZERO; 2];
    for s in 0..2 {
        y[s] = r.f64()?;
        vy[s] = r.f64()?;
        x_offset[s] = r.f64()?;
        vx[s] = r.f64()?;
        force[s] = r.vec2()?;
    }
    let base_x = r.f64s()?;
    let mass = r.f64()?;
    let damping = r.f64()?;
    let control = match (r.u8()?, r.f64()?) {
        (0, _) => WallControl::Fixed,
        (1, p) => WallControl::Pressure(p),
        (b, _) => return Err(corrupt(format!("bad wall control tag {b}"))),
    };
    let drive = ShearDrive {
        amplitude: r.f64()?,
        angular_freq: r.f64()?,
        phase_origin: r.f64()?,
        step_origin: r.u64()?,
    };
    Ok(Some(Walls {
        n_disks,
        spacing,
        y,
        vy,
        x_offset,
        vx,
        base_x,
        mass,
        damping,
        control,
        drive,
        force,
    }))
}

/// The contact section: the pair list with each pair's tangential history,
/// then the Verlet list's rebuild state (reference positions, pending
/// flag, rebuild count).
fn read_neighbors(r: &mut Reader) -> Result<NeighborList, CheckpointError> {
    let np = r.len(32)?;
    let mut pairs = Vec::with_capacity(np);
    for _ in 0..np {
        pairs.push(Pair {
            i: r.u32()?,
            j: r.u32()?,
            image: r.vec2()?,
            history: r.f64()?,
        });
    }
    let mut neighbors = NeighborList::default();
    neighbors.pairs = pairs;
    neighbors.ref_pos = r.vec2s()?;
    neighbors.ref_walls = [r.vec2()?, r.vec2()?];
    neighbors.needs_rebuild = r.bool()?;
    neighbors.rebuilds = r.u64()?;
    Ok(neighbors)
}

/// The energy books: whether they are kept, then each channel.
fn read_budget(r: &mut Reader) -> Result<EnergyBudget, CheckpointError> {
    Ok(EnergyBudget {
        enabled: r.bool()?,
        wall_work: r.f64()?,
        normal_damping: r.f64()?,
        tangential_damping: r.f64()?,
        sliding: r.f64()?,
        opened_contacts: r.f64()?,
    })
}

/// Writes a checkpoint atomically (temporary file, then rename).
pub fn save(
    path: &Path,
    world: &World,
    rng: Option<&Rng>,
    metadata: &str,
) -> Result<(), CheckpointError> {
    let io = |source| CheckpointError::Io {
        path: path.display().to_string(),
        source,
    };
    let bytes = encode(world, rng, metadata);
    if std::fs::metadata(path).is_ok_and(|m| !m.is_file()) {
        // A device or a pipe (/dev/stdout, a FIFO): written to, not
        // replaced by a renamed file.
        return std::fs::write(path, bytes).map_err(io);
    }
    // Unique per process: jobs of an array may write the same packing.
    let tmp = path.with_extension(format!("ckpt.{}.partial", std::process::id()));
    std::fs::write(&tmp, bytes).map_err(io)?;
    std::fs::rename(&tmp, path).map_err(io)
}

/// Reads a checkpoint file.
pub fn load(path: &Path) -> Result<Checkpoint, CheckpointError> {
    let bytes = std::fs::read(path).map_err(|source| CheckpointError::Io {
        path: path.display().to_string(),
        source,
    })?;
    decode(&bytes)
}
