//! The files of a measurement: `summary.json`, `timeseries.csv`,
//! `fabric.csv`, `lissajous.csv` (columns documented in docs/outputs.md). Each is
//! written to a temporary name and renamed, so a reader never sees half a
//! file.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Context;
use serde_json::json;

use crate::protocol::prepare::PrepareReport;
use crate::protocol::rheometer::RheometerReport;
use crate::sim::world::World;

/// Facts about the run that the report does not hold.
pub struct RunInfo {
    /// The scene file or "built-in default scene".
    pub scene: String,
    /// Where the packing came from.
    pub source: String,
    /// Worker threads (results do not depend on it).
    pub threads: usize,
    /// Wall-clock seconds of the measurement.
    pub wall_seconds: f64,
    /// Number of grains.
    pub grains: usize,
    /// The error that stopped the run, if any.
    pub failure: Option<String>,
}

/// Writes `dir/name` through a temporary name unique to this process and a
/// rename, so that a reader, or another process writing the same file (the
/// points of a job array in one folder), never sees half of it.
/// Columns of `timeseries.csv` and `lissajous.csv` under the names the
/// recordings, `summary.json` and `results.csv` use, and under granrheo
/// 0.2's names (current, 0.2): readers of run folders accept either until
/// 0.4.
pub(crate) const RENAMED_COLUMNS: [(&str, &str); 12] = [
    ("sim_time", "t"),
    ("strain", "gamma"),
    ("coupled_stress", "R"),
    ("height", "L_y"),
    ("packing_fraction", "phi"),
    ("coordination", "z"),
    ("energy_kinetic", "E_kin"),
    ("energy_elastic", "E_el"),
    ("wall_pressure_bottom", "P_wall_bottom"),
    ("wall_pressure_top", "P_wall_top"),
    ("wall_force_x_bottom", "F_x_bottom"),
    ("wall_force_x_top", "F_x_top"),
];

pub(crate) fn write_atomic(dir: &Path, name: &str, text: &str) -> anyhow::Result<()> {
    let path = dir.join(name);
    let tmp = dir.join(format!(".{name}.{}.partial", std::process::id()));
    std::fs::write(&tmp, text).with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, &path).with_context(|| format!("writing {}", path.display()))
}

/// Writes every output file of a measurement into `dir`.
pub fn write_all(
    dir: &Path,
    world: &World,
    r: &RheometerReport,
    prep: Option<&PrepareReport>,
    info: &RunInfo,
) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    write_atomic(
        dir,
        "summary.json",
        &serde_json::to_string_pretty(&summary(world, r, prep, info))?,
    )?;
    write_atomic(dir, "timeseries.csv", &timeseries(r))?;
    write_atomic(dir, "fabric.csv", &fabric(r))?;
    write_atomic(dir, "lissajous.csv", &lissajous(r))?;
    Ok(())
}

fn summary(
    world: &World,
    r: &RheometerReport,
    prep: Option<&PrepareReport>,
    info: &RunInfo,
) -> serde_json::Value {
    let p = &r.params;
    let m = &world.params.material;
    let (g1, g1s) = r.stat(|c| c.moduli.storage);
    let (g2, g2s) = r.stat(|c| c.moduli.loss);
    let (f1, f1s) = r.stat(|c| c.moduli.storage_fourier);
    let (f2, f2s) = r.stat(|c| c.moduli.loss_fourier);
    let (i3, _) = r.stat(|c| c.moduli.i3_over_i1);
    let (phi, _) = r.stat(|c| c.packing_fraction);
    let (z, _) = r.stat(|c| c.coordination);
    let (sl, _) = r.stat(|c| c.sliding_fraction);
    let coupled = r
        .measured()
        .map(|c| c.coupled_stress_max_normalised)
        .fold(0.0, f64::max);
    let pressure = world.walls.as_ref().and_then(|w| match w.control {
        crate::sim::walls::WallControl::Pressure(p) => Some(p),
        crate::sim::walls::WallControl::Fixed => None,
    });
    let fabric: Vec<_> = r
        .fabric
        .iter()
        .map(|(phase, f)| {
            json!({
                "phase": phase, "a": f.a, "b": f.b, "c": f.c,
                "stress_xy": f.stress_xy,
                "stress_xy_phenomenological": f.stress_xy_phenomenological,
                "stress_xy_from_bins": f.stress_xy_from_bins,
                "pressure": f.pressure,
            })
        })
        .collect();
    let grain_steps = info.grains as f64 * r.steps as f64;
    json!({
        "params": {
            "granrheo_version": crate::VERSION,
            "scene": info.scene,
            "packing": info.source,
            "grains": info.grains,
            "seed": prep.map(|p| p.params.seed),
            "preparation": prep.map(|p| p.params.preparation),
            "pressure": pressure,
            "friction_coeff": m.friction_coeff,
            "strain_amplitude": p.strain_amplitude,
            "frequency": p.frequency,
            "warmup_cycles": p.warmup_cycles,
            "cycles": p.cycles,
            "samples_per_cycle": p.samples_per_cycle,
            "fabric_phases": p.fabric_phases,
            "fabric_bins": p.fabric_bins,
            "stress_contacts": p.stress_contacts,
            "material": world.params.material,
            "walls": world.params.walls,
            "numerics": world.params.numerics,
            "threads": info.threads,
        },
        "complete": r.complete,
        "failure": info.failure,
        "storage_modulus": g1,
        "storage_modulus_spread": g1s,
        "loss_modulus": g2,
        "loss_modulus_spread": g2s,
        "storage_modulus_cycles": r.measured().map(|c| c.moduli.storage).collect::<Vec<_>>(),
        "loss_modulus_cycles": r.measured().map(|c| c.moduli.loss).collect::<Vec<_>>(),
        "storage_modulus_fourier": f1,
        "storage_modulus_fourier_spread": f1s,
        "loss_modulus_fourier": f2,
        "loss_modulus_fourier_spread": f2s,
        "i3_over_i1": i3,
        "packing_fraction_mean": phi,
        "coordination_mean": z,
        "sliding_fraction_mean": sl,
        "coupled_stress_max_normalised": coupled,
        "energy_imbalance": r.energy.map(|e| e.relative_imbalance),
        "wall_work_check": wall_work_check(r),
        "overlap": overlap_stats(world, r, pressure),
        "energy": r.energy,
        "fabric_fit": fabric,
        "cycles_completed": r.cycles.len(),
        "steps": r.steps,
        "wall_seconds": info.wall_seconds,
        "grain_steps_per_second": if info.wall_seconds > 0.0 { grain_steps / info.wall_seconds } else { 0.0 },
        "preparation": prep,
    })
}

/// Grain–grain overlaps at the end of the run against the mean the wall
/// pressure implies: for contacts at rest the virial gives
/// Σ k_n δ |r| = 2 A P, so ⟨δ⟩ ≈ 2 A P̂ / (N_c ⟨|r|⟩) (tangential forces and
/// the wall layer neglected).
fn overlap_stats(world: &World, r: &RheometerReport, pressure: Option<f64>) -> serde_json::Value {
    let n = world.n_grains();
    let (mut count, mut sum, mut max, mut dist) = (0usize, 0.0, 0.0f64, 0.0);
    for c in crate::sim::observe::contacts(world).filter(|c| c.j < n) {
        count += 1;
        sum += c.force.overlap;
        max = max.max(c.force.overlap);
        dist += c.rij.length();
    }
    if count == 0 {
        return json!(null);
    }
    let mean = sum / count as f64;
    let expected = match (pressure, r.samples.last()) {
        (Some(p), Some(s)) => {
            let area = world.lx * s.height;
            // N_c ⟨|r|⟩ is the summed contact distance.
            Some(2.0 * area * p / world.params.material.normal_stiffness / dist)
        }
        _ => None,
    };
    json!({
        "contacts": count,
        "mean": mean,
        "max": max,
        "expected_mean": expected,
        "mean_over_expected": expected.map(|e| mean / e),
    })
}

/// The walls' shear work per measured cycle against L_x L_0 ∮σ dγ.
fn wall_work_check(r: &RheometerReport) -> serde_json::Value {
    let n = r.measured().count();
    if n == 0 {
        return serde_json::Value::Null;
    }
    let (w, s) = r.measured().fold((0.0, 0.0), |(w, s), c| {
        (w + c.wall_shear_work, s + c.stress_work)
    });
    let (w, s) = (w / n as f64, s / n as f64);
    json!({
        "wall_shear_work_per_cycle": w,
        "stress_work_per_cycle": s,
        "relative_difference": if w != 0.0 { (s - w) / w.abs() } else { f64::NAN },
        "wall_shear_work_cycles": r.measured().map(|c| c.wall_shear_work).collect::<Vec<_>>(),
        "stress_work_cycles": r.measured().map(|c| c.stress_work).collect::<Vec<_>>(),
    })
}

fn timeseries(r: &RheometerReport) -> String {
    let mut out = String::from(
        "sim_time,phase,cycle,strain,sigma_xy,sigma_xx,sigma_yy,coupled_stress,height,packing_fraction,coordination,non_rattlers,sliding_fraction,energy_kinetic,energy_elastic,wall_pressure_bottom,wall_pressure_top,wall_force_x_bottom,wall_force_x_top\n",
    );
    for s in &r.samples {
        let _ = writeln!(
            out,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            s.time,
            s.phase,
            s.cycle,
            s.strain,
            s.stress_xy,
            s.stress_xx,
            s.stress_yy,
            s.coupled_stress,
            s.height,
            s.packing_fraction,
            s.coordination,
            s.non_rattlers,
            s.sliding_fraction,
            s.kinetic_energy,
            s.elastic_energy,
            s.wall_pressure_bottom,
            s.wall_pressure_top,
            s.wall_shear_bottom,
            s.wall_shear_top
        );
    }
    out
}

fn fabric(r: &RheometerReport) -> String {
    let mut out = String::from("phase,theta,rho,F_N,F_T,zeta_N,zeta_T,zeta_N_fit,zeta_T_fit\n");
    for (phase, f) in &r.fabric {
        for k in 0..f.theta.len() {
            let t = f.theta[k];
            let _ = writeln!(
                out,
                "{phase},{t},{},{},{},{},{},{},{}",
                f.density[k],
                f.normal_force[k],
                f.tangential_force[k],
                f.zeta_n[k],
                f.zeta_t[k],
                f.a + f.b * (2.0 * t).sin(),
                f.c * (2.0 * t).cos()
            );
        }
    }
    out
}

fn lissajous(r: &RheometerReport) -> String {
    let mut out = String::from("cycle,k,strain_over_amplitude,sigma_tilde\n");
    let m = r.params.samples_per_cycle as usize;
    for c in r.measured() {
        let start = c.cycle as usize * m;
        for (k, s) in r.samples[start..start + m].iter().enumerate() {
            let _ = writeln!(
                out,
                "{},{k},{},{}",
                c.cycle,
                s.phase.sin(),
                s.stress_xy - c.moduli.mean_stress
            );
        }
    }
    out
}
