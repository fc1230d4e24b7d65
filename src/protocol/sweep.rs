//! Sweep plans: grids (products) and explicit lists of state points
//! (P̂, γ0, μ, f, N, seed) with the run settings they share, enumerated in a
//! fixed order so that an index names the same point on every machine.

use serde::{Deserialize, Serialize};

use super::prepare::Preparation;
use super::rheometer::RheometerParams;
use super::step_sweep::SweepOrder;
use crate::sim::error::ParamError;
use crate::sim::world::Fnv;

/// A product of parameter lists.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Grid {
    /// P̂ values.
    pub pressure: Vec<f64>,
    /// γ0 values (or give `amplitude_over_pressure`).
    #[serde(default)]
    pub amplitude: Vec<f64>,
    /// γ0/P̂ values: γ0 follows each pressure, as in the paper's figures.
    #[serde(default)]
    pub amplitude_over_pressure: Vec<f64>,
    /// μ values.
    pub friction: Vec<f64>,
    /// f values.
    pub frequency: Vec<f64>,
    /// N values.
    pub grains: Vec<usize>,
    /// Seeds.
    pub seed: Vec<u64>,
}

/// One state point.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Point {
    /// P̂.
    pub pressure: f64,
    /// γ0.
    pub amplitude: f64,
    /// μ.
    pub friction: f64,
    /// f.
    pub frequency: f64,
    /// N.
    pub grains: usize,
    /// Seed of the packing.
    pub seed: u64,
}

/// `v` to 12 significant digits: 0.1 × 1e-3 is 1e-4, not 1.0000000000000002e-4,
/// in keys and tables.
fn twelve_digits(v: f64) -> f64 {
    format!("{v:.11e}").parse().unwrap_or(v)
}

/// How a plan's points are measured.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PointProtocol {
    /// Every point from its own fresh packing (the paper's protocol).
    #[default]
    Fresh,
    /// The points that share (P̂, μ, N, seed, f) as one amplitude sweep on
    /// one packing, as a rheometer measures a curve on one sample: each γ0
    /// continues from the state the one before left, in `sweep_order`.
    AmplitudeSweep,
    /// The points that share (P̂, μ, N, seed, γ0) as one frequency sweep on
    /// one packing, in the order of f.
    FrequencySweep,
}

/// Settings shared by every point.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RunSettings {
    /// N_ini.
    pub warmup_cycles: u32,
    /// N_T.
    pub cycles: u32,
    /// M.
    pub samples_per_cycle: u32,
    /// Δt.
    pub dt: f64,
    /// Friction while the packings are made (frictionless by default).
    pub preparation: Preparation,
    /// Fresh packings, amplitude sweeps or frequency sweeps.
    pub protocol: PointProtocol,
    /// The order of a sweep's steps.
    pub sweep_order: SweepOrder,
    /// In an amplitude sweep, the points with γ0/P̂ at or above this are
    /// measured from fresh packings instead (a mixed plan: the sweep where
    /// it agrees with fresh packings, the paper's protocol beyond).
    pub fresh_from_ratio: Option<f64>,
    /// N_ini of each swept step of a mixed plan (default `warmup_cycles`).
    pub step_warmup_cycles: Option<u32>,
    /// N_T of each swept step of a mixed plan (default `cycles`).
    pub step_cycles: Option<u32>,
}

impl Default for RunSettings {
    fn default() -> Self {
        let r = RheometerParams::default();
        Self {
            warmup_cycles: r.warmup_cycles,
            cycles: r.cycles,
            samples_per_cycle: r.samples_per_cycle,
            dt: 0.05,
            preparation: Preparation::default(),
            protocol: PointProtocol::default(),
            sweep_order: SweepOrder::default(),
            fresh_from_ratio: None,
            step_warmup_cycles: None,
            step_cycles: None,
        }
    }
}

/// A plan file.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Plan {
    /// The product of lists, if any.
    pub grid: Option<Grid>,
    /// Explicit points, after the grid's.
    #[serde(default, rename = "point")]
    pub points: Vec<Point>,
    /// Shared settings.
    #[serde(default)]
    pub run: RunSettings,
}

impl Point {
    /// The packing this point shears: one per (P̂, N, seed), shared by every
    /// μ when the preparation is frictionless, else one per (P̂, μ, N, seed).
    pub fn packing_key(&self, preparation: Preparation) -> String {
        let base = format!("P{:e}_N{}_seed{}", self.pressure, self.grains, self.seed);
        if preparation.depends_on_friction() {
            format!("{base}_mu{}_{preparation}", self.friction)
        } else {
            base
        }
    }

    /// A folder name unique to the point.
    pub fn key(&self) -> String {
        format!(
            "P{:e}_mu{}_N{}_seed{}_f{:e}_g{:e}",
            self.pressure, self.friction, self.grains, self.seed, self.frequency, self.amplitude
        )
    }

    /// The measurement settings of this point.
    pub fn rheometer(&self, run: &RunSettings) -> RheometerParams {
        RheometerParams {
            strain_amplitude: self.amplitude,
            frequency: self.frequency,
            warmup_cycles: run.warmup_cycles,
            cycles: run.cycles,
            samples_per_cycle: run.samples_per_cycle,
            ..RheometerParams::default()
        }
    }
}

impl Plan {
    /// Parses a plan from TOML text and validates it.
    pub fn parse(text: &str) -> Result<Self, ParamError> {
        let plan: Plan = toml::from_str(text).map_err(|e| {
            ParamError::new(
                "plan",
                e.to_string()
                    .lines()
                    .filter(|l| !l.trim().is_empty())
                    .collect::<Vec<_>>()
                    .join(" "),
            )
        })?;
        plan.validate()?;
        Ok(plan)
    }

    /// Every point, grid first (pressure, friction, grains, seed, frequency,
    /// amplitude, outermost first: points that share a packing are
    /// neighbours), then the explicit ones, duplicates removed.
    pub fn points(&self) -> Vec<Point> {
        let mut out = Vec::new();
        if let Some(g) = &self.grid {
            for &pressure in &g.pressure {
                for &friction in &g.friction {
                    for &grains in &g.grains {
                        for &seed in &g.seed {
                            for &frequency in &g.frequency {
                                let amplitudes = g.amplitude.iter().copied().chain(
                                    g.amplitude_over_pressure
                                        .iter()
                                        .map(|r| twelve_digits(r * pressure)),
                                );
                                for amplitude in amplitudes {
                                    out.push(Point {
                                        pressure,
                                        amplitude,
                                        friction,
                                        frequency,
                                        grains,
                                        seed,
                                    });
                                }
                            }
                        }
                    }
                }
            }
        }
        out.extend(self.points.iter().copied());
        let mut seen = std::collections::BTreeSet::new();
        out.retain(|p| seen.insert(p.key()));
        out
    }

    /// The points measured on one packing one after the other: with
    /// [`PointProtocol::AmplitudeSweep`] those sharing (P̂, μ, N, seed, f)
    /// in the sweep's order of γ0, with [`PointProtocol::FrequencySweep`]
    /// those sharing (P̂, μ, N, seed, γ0) in its order of f (indices into
    /// [`Plan::points`], groups in the order of their first point); fresh,
    /// each point alone.
    pub fn chains(&self) -> Vec<Vec<usize>> {
        let points = self.points();
        let swept = |p: &Point| match self.run.protocol {
            PointProtocol::Fresh => None,
            PointProtocol::AmplitudeSweep => Some((p.amplitude, p.frequency)),
            PointProtocol::FrequencySweep => Some((p.frequency, p.amplitude)),
        };
        if self.run.protocol == PointProtocol::Fresh {
            return (0..points.len()).map(|k| vec![k]).collect();
        }
        // The chain of each (P̂, μ, N, seed, fixed drive), by its first
        // point's order.
        let mut of_packing = std::collections::HashMap::new();
        let mut chains: Vec<Vec<usize>> = Vec::new();
        for (k, p) in points.iter().enumerate() {
            if self.is_fresh_in_a_sweep(p) {
                chains.push(vec![k]);
                continue;
            }
            let fixed = swept(p).map_or(0, |(_, fixed)| fixed.to_bits());
            let key = (
                p.pressure.to_bits(),
                p.friction.to_bits(),
                p.grains,
                p.seed,
                fixed,
            );
            let c = *of_packing.entry(key).or_insert_with(|| {
                chains.push(Vec::new());
                chains.len() - 1
            });
            chains[c].push(k);
        }
        let step = |k: usize| swept(&points[k]).map_or(0.0, |(step, _)| step);
        for c in &mut chains {
            c.sort_by(|&a, &b| step(a).total_cmp(&step(b)));
            if self.run.sweep_order == SweepOrder::Descending {
                c.reverse();
            }
        }
        chains
    }

    /// The measurement of point `p`: the plan's cycles, or in a mixed plan
    /// the swept steps' own.
    pub fn measurement(&self, p: &Point) -> RheometerParams {
        let mut params = p.rheometer(&self.run);
        if self.run.fresh_from_ratio.is_some() && !self.is_fresh_in_a_sweep(p) {
            let r = &self.run;
            params.warmup_cycles = r.step_warmup_cycles.unwrap_or(r.warmup_cycles);
            params.cycles = r.step_cycles.unwrap_or(r.cycles);
        }
        params
    }

    /// Whether an amplitude sweep's point is measured from a fresh packing
    /// (γ0/P̂ at or above `fresh_from_ratio`).
    fn is_fresh_in_a_sweep(&self, p: &Point) -> bool {
        self.run.protocol == PointProtocol::AmplitudeSweep
            && self
                .run
                .fresh_from_ratio
                .is_some_and(|r| p.amplitude >= twelve_digits(r * p.pressure))
    }

    /// Checks ranges; an empty plan is an error.
    pub fn validate(&self) -> Result<(), ParamError> {
        if let Some(g) = &self.grid {
            if g.amplitude.is_empty() == g.amplitude_over_pressure.is_empty() {
                return Err(ParamError::new(
                    "grid.amplitude",
                    "give either amplitude or amplitude_over_pressure (one non-empty list)",
                ));
            }
            for (name, empty) in [
                ("grid.pressure", g.pressure.is_empty()),
                ("grid.friction", g.friction.is_empty()),
                ("grid.frequency", g.frequency.is_empty()),
                ("grid.grains", g.grains.is_empty()),
                ("grid.seed", g.seed.is_empty()),
            ] {
                if empty {
                    return Err(ParamError::new(name, "must list at least one value"));
                }
            }
        }
        if let Some(r) = self.run.fresh_from_ratio {
            if self.run.protocol != PointProtocol::AmplitudeSweep {
                return Err(ParamError::new(
                    "run.fresh_from_ratio",
                    "only with protocol = \"amplitude_sweep\"",
                ));
            }
            crate::sim::params::in_range("run.fresh_from_ratio", r, 0.0, 1e9)?;
        }
        if self.run.fresh_from_ratio.is_none()
            && (self.run.step_warmup_cycles.is_some() || self.run.step_cycles.is_some())
        {
            return Err(ParamError::new(
                "run.step_cycles",
                "step_warmup_cycles and step_cycles are for a mixed plan (with fresh_from_ratio)",
            ));
        }
        let points = self.points();
        if points.is_empty() {
            return Err(ParamError::new(
                "plan",
                "has no points: add a [grid] or [[point]] entries",
            ));
        }
        if points.len() > 1_000_000 {
            return Err(ParamError::new(
                "plan",
                format!("has {} points; at most 1000000", points.len()),
            ));
        }
        for p in &points {
            let prep = super::prepare::PrepareParams {
                grains: p.grains,
                seed: p.seed,
                pressure: p.pressure,
                preparation: self.run.preparation,
                ..Default::default()
            };
            prep.validate()?;
            crate::sim::params::in_range("friction", p.friction, 0.0, 100.0)?;
            self.measurement(p).validate(self.run.dt)?;
        }
        Ok(())
    }

    /// A fingerprint of what makes results comparable (the run settings and
    /// the granrheo version): a sweep folder refuses a plan with another one.
    pub fn fingerprint(&self) -> String {
        let mut h = Fnv::default();
        h.bytes(crate::VERSION.as_bytes());
        let r = &self.run;
        h.bytes(&r.warmup_cycles.to_le_bytes());
        h.bytes(&r.cycles.to_le_bytes());
        h.bytes(&r.samples_per_cycle.to_le_bytes());
        h.bytes(&r.dt.to_bits().to_le_bytes());
        h.bytes(r.preparation.name().as_bytes());
        // Fresh points hash as before these settings existed, so that their
        // folders stay valid.
        if r.protocol != PointProtocol::Fresh {
            h.bytes(format!("{:?} {:?}", r.protocol, r.sweep_order).as_bytes());
        }
        if let Some(ratio) = r.fresh_from_ratio {
            h.bytes(&ratio.to_bits().to_le_bytes());
            for c in [r.step_warmup_cycles, r.step_cycles] {
                h.bytes(&c.map_or(u32::MAX, |c| c).to_le_bytes());
            }
        }
        format!("{:016x}", h.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const PLAN: &str = r#"
[grid]
pressure = [1e-3, 2e-4]
amplitude = [1e-4, 1e-3, 1e-2]
friction = [1.0]
frequency = [1e-3]
grains = [40]
seed = [1, 2]

[[point]]
pressure = 1e-3
amplitude = 0.1
friction = 0.1
frequency = 1e-3
grains = 40
seed = 1

[run]
warmup_cycles = 1
cycles = 2
samples_per_cycle = 40
"#;

    /// An amplitude sweep groups the points of one (P̂, μ, N, seed, f) in
    /// the order of γ0, ascending or descending; fresh points stand alone.
    #[test]
    fn amplitude_sweeps_chain_the_points_of_one_packing_in_the_order_of_gamma0() {
        let text = r#"
[grid]
pressure = [1e-3, 1e-4]
amplitude = [1e-2, 1e-4, 1e-3]
friction = [1.0]
frequency = [1e-3]
grains = [400]
seed = [1]

[run]
protocol = "amplitude_sweep"
"#;
        let plan = Plan::parse(text).unwrap();
        let points = plan.points();
        let gamma = |c: &[usize]| -> Vec<f64> { c.iter().map(|&k| points[k].amplitude).collect() };
        let chains = plan.chains();
        assert_eq!(chains.len(), 2);
        assert_eq!(gamma(&chains[0]), [1e-4, 1e-3, 1e-2]);
        assert!(chains[1].iter().all(|&k| points[k].pressure == 1e-4));
        let descending = Plan::parse(&text.replace(
            "protocol = \"amplitude_sweep\"",
            "protocol = \"amplitude_sweep\"\nsweep_order = \"descending\"",
        ))
        .unwrap();
        assert_eq!(gamma(&descending.chains()[0]), [1e-2, 1e-3, 1e-4]);
        assert_ne!(descending.fingerprint(), plan.fingerprint());
        let fresh = Plan::parse(&text.replace("protocol = \"amplitude_sweep\"", "")).unwrap();
        assert_eq!(fresh.chains().len(), 6);
        assert!(fresh.chains().iter().all(|c| c.len() == 1));
    }

    /// A mixed plan: the amplitude sweep below `fresh_from_ratio`, each
    /// point at or above it alone on a fresh packing.
    #[test]
    fn a_mixed_plan_sweeps_below_the_ratio_and_measures_fresh_above() {
        let text = r#"
[grid]
pressure = [1e-3, 1e-4]
amplitude_over_pressure = [0.1, 0.3, 1, 3]
friction = [1.0]
frequency = [1e-3]
grains = [400]
seed = [1]

[run]
protocol = "amplitude_sweep"
fresh_from_ratio = 1
"#;
        let plan = Plan::parse(text).unwrap();
        let points = plan.points();
        let ratios = |c: &[usize]| -> Vec<f64> {
            c.iter()
                .map(|&k| twelve_digits(points[k].amplitude / points[k].pressure))
                .collect()
        };
        let chains = plan.chains();
        assert_eq!(chains.len(), 2 + 4);
        assert_eq!(ratios(&chains[0]), [0.1, 0.3]);
        assert_eq!(ratios(&chains[1]), [1.0]);
        assert_eq!(ratios(&chains[2]), [3.0]);
        // The swept steps take their own cycles, the fresh points the plan's.
        let cycles =
            Plan::parse(&(text.to_owned() + "step_warmup_cycles = 2\nstep_cycles = 5\n")).unwrap();
        let of = |k: usize| {
            let m = cycles.measurement(&points[k]);
            (m.warmup_cycles, m.cycles)
        };
        let defaults = RunSettings::default();
        assert_eq!(of(chains[0][0]), (2, 5));
        assert_eq!(of(chains[1][0]), (defaults.warmup_cycles, defaults.cycles));
        assert_ne!(cycles.fingerprint(), plan.fingerprint());
        let plain = Plan::parse(&text.replace("fresh_from_ratio = 1\n", "")).unwrap();
        assert_ne!(plain.fingerprint(), plan.fingerprint());
        let wrong = text.replace("protocol = \"amplitude_sweep\"\n", "");
        assert!(
            Plan::parse(&wrong)
                .unwrap_err()
                .to_string()
                .contains("fresh_from_ratio")
        );
    }

    /// A frequency sweep groups the points of one (P̂, μ, N, seed, γ0) in
    /// the order of f; with γ0/P̂ the fixed γ0 differs between pressures.
    #[test]
    fn frequency_sweeps_chain_the_points_of_one_amplitude_in_the_order_of_f() {
        let text = r#"
[grid]
pressure = [1e-3, 1e-4]
amplitude_over_pressure = [0.1, 1]
friction = [1.0]
frequency = [1e-3, 1e-4, 3e-4]
grains = [400]
seed = [1]

[run]
protocol = "frequency_sweep"
"#;
        let plan = Plan::parse(text).unwrap();
        let points = plan.points();
        let chains = plan.chains();
        assert_eq!(chains.len(), 4);
        for c in &chains {
            let f: Vec<f64> = c.iter().map(|&k| points[k].frequency).collect();
            assert_eq!(f, [1e-4, 3e-4, 1e-3]);
            let p0 = points[c[0]];
            assert!(
                c.iter()
                    .all(|&k| points[k].amplitude == p0.amplitude
                        && points[k].pressure == p0.pressure)
            );
        }
        let descending = Plan::parse(&text.replace(
            "protocol = \"frequency_sweep\"",
            "protocol = \"frequency_sweep\"\nsweep_order = \"descending\"",
        ))
        .unwrap();
        let first = &descending.chains()[0];
        assert_eq!(points[first[0]].frequency, 1e-3);
        let amplitude = Plan::parse(&text.replace("frequency_sweep", "amplitude_sweep")).unwrap();
        assert_eq!(amplitude.chains().len(), 6);
        assert_ne!(amplitude.fingerprint(), plan.fingerprint());
    }

    #[test]
    fn grid_and_list_enumerate_in_a_fixed_order() {
        let plan = Plan::parse(PLAN).unwrap();
        let pts = plan.points();
        assert_eq!(pts.len(), 2 * 3 * 2 + 1);
        // Amplitude is the innermost loop: a packing's points are neighbours.
        assert_eq!(pts[0].amplitude, 1e-4);
        assert_eq!(pts[1].amplitude, 1e-3);
        let free = Preparation::Frictionless;
        assert_eq!(pts[0].packing_key(free), pts[2].packing_key(free));
        assert_ne!(pts[2].packing_key(free), pts[3].packing_key(free));
        // One frictionless packing serves every μ; a frictional one does not.
        let mut other_mu = pts[0];
        other_mu.friction = 0.1;
        assert_eq!(pts[0].packing_key(free), other_mu.packing_key(free));
        let fric = Preparation::Frictional;
        assert_ne!(pts[0].packing_key(fric), other_mu.packing_key(fric));
        assert_ne!(pts[0].key(), other_mu.key());
        assert_eq!(pts[12].friction, 0.1);
        let keys: std::collections::BTreeSet<_> = pts.iter().map(Point::key).collect();
        assert_eq!(keys.len(), pts.len());
        assert_eq!(
            Plan::parse(PLAN).unwrap().points(),
            pts,
            "enumeration is deterministic"
        );
    }

    #[test]
    fn amplitudes_can_follow_the_pressure() {
        let plan = Plan::parse(&PLAN.replace(
            "amplitude = [1e-4, 1e-3, 1e-2]",
            "amplitude_over_pressure = [0.1, 10]",
        ))
        .unwrap();
        let pts = plan.points();
        assert_eq!(pts.len(), 2 * 2 * 2 + 1);
        assert_eq!(pts[0].amplitude, 1e-4);
        assert_eq!(pts[1].amplitude, 1e-2);
        assert_eq!(pts[4].amplitude, 2e-5);
        let both = PLAN.replace(
            "amplitude = [1e-4, 1e-3, 1e-2]",
            "amplitude = [1e-4]\namplitude_over_pressure = [0.1]",
        );
        let e = Plan::parse(&both).unwrap_err();
        assert!(e.to_string().contains("grid.amplitude"), "{e}");
    }

    #[test]
    fn bad_plans_are_refused_by_field() {
        let e = Plan::parse("[grid]\npressure = []\namplitude=[1e-3]\nfriction=[1.0]\nfrequency=[1e-3]\ngrains=[40]\nseed=[1]").unwrap_err();
        assert!(e.to_string().contains("grid.pressure"), "{e}");
        let e = Plan::parse(&PLAN.replace("grains = [40]", "grains = [42]")).unwrap_err();
        assert!(e.to_string().contains("grains"), "{e}");
        let e = Plan::parse(&PLAN.replace("samples_per_cycle = 40", "samples_per_cycle = 41"))
            .unwrap_err();
        assert!(e.to_string().contains("samples_per_cycle"), "{e}");
        let e = Plan::parse("[run]\ncycles = 2").unwrap_err();
        assert!(e.to_string().contains("no points"), "{e}");
        let e = Plan::parse("[grid]\npresure = [1]").unwrap_err();
        assert!(e.to_string().contains("presure"), "{e}");
    }

    #[test]
    fn the_fingerprint_follows_the_run_settings_only() {
        let a = Plan::parse(PLAN).unwrap();
        let more = Plan::parse(&PLAN.replace("seed = [1, 2]", "seed = [1, 2, 3]")).unwrap();
        assert_eq!(a.fingerprint(), more.fingerprint());
        let other = Plan::parse(&PLAN.replace("cycles = 2", "cycles = 3")).unwrap();
        assert_ne!(a.fingerprint(), other.fingerprint());
        let frictional = Plan::parse(&PLAN.replace(
            "samples_per_cycle = 40",
            "samples_per_cycle = 40\npreparation = \"frictional\"",
        ))
        .unwrap();
        assert_eq!(frictional.run.preparation, Preparation::Frictional);
        assert_ne!(a.fingerprint(), frictional.fingerprint());
    }
}
