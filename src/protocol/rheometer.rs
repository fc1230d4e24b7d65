//! The oscillatory-shear measurement: drive γ(t) = γ0 sin(Ωt) from phase 0,
//! discard `warmup_cycles`, measure `cycles`. The state is sampled at the
//! phases Ωt = 2πk/M exactly: when a sample falls between two steps, both
//! are observed and every observable is interpolated linearly, so the result
//! does not depend on how Δt divides the period. Observables are computed
//! only at those steps; the fabric only at its phases of measured cycles; the
//! energy books (which need every step) only over the measured cycles.

use serde::{Deserialize, Serialize};
use std::sync::atomic::{AtomicBool, Ordering};

use super::fabric::{Fabric, FabricHistogram};
use super::moduli::{CycleModuli, cycle_moduli, mean_and_spread};
use super::shear::{start_shear, start_shear_unguarded};
use crate::sim::error::{ParamError, SimError};
use crate::sim::observe::{self, StressContacts};
use crate::sim::params::{in_range, positive};
use crate::sim::world::{EnergyBudget, World};

/// Settings of a measurement; defaults follow docs/model.md.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RheometerParams {
    /// γ0 = 2A/L_0.
    pub strain_amplitude: f64,
    /// f = Ω/2π (Ω̂/2π, default 1e-4).
    pub frequency: f64,
    /// N_ini, cycles discarded (10).
    pub warmup_cycles: u32,
    /// N_T, cycles measured (10).
    pub cycles: u32,
    /// M, samples per cycle, a multiple of 4 (200).
    pub samples_per_cycle: u32,
    /// Fabric phases as fractions of a cycle; each must fall on a sample
    /// (default 0, 1/4, 1/2, 3/4).
    pub fabric_phases: Vec<f64>,
    /// θ bins over [0, 2π) (36).
    pub fabric_bins: usize,
    /// Contacts of the stress and fabric (grain–grain by default).
    pub stress_contacts: StressContacts,
    /// Keep the energy books over the measured cycles (true).
    pub energy_budget: bool,
    /// Skip the contact network's Δt check (false; only the Δt scan of
    /// `bench stability` sets it, to show what the check prevents).
    #[serde(skip)]
    pub unguarded_dt: bool,
}

impl Default for RheometerParams {
    fn default() -> Self {
        Self {
            strain_amplitude: 1e-3,
            frequency: 1e-4,
            warmup_cycles: 10,
            cycles: 10,
            samples_per_cycle: 200,
            fabric_phases: vec![0.0, 0.25, 0.5, 0.75],
            fabric_bins: 36,
            stress_contacts: StressContacts::GrainGrain,
            energy_budget: true,
            unguarded_dt: false,
        }
    }
}

impl RheometerParams {
    /// Checks every field against its allowed range.
    pub fn validate(&self, dt: f64) -> Result<(), ParamError> {
        in_range("amplitude", self.strain_amplitude, 1e-9, 100.0)?;
        in_range("frequency", self.frequency, 1e-9, 1.0)?;
        positive("frequency", self.frequency)?;
        if self.cycles == 0 {
            return Err(ParamError::new("cycles", "must be >= 1"));
        }
        if self.warmup_cycles > 100_000 || self.cycles > 100_000 {
            return Err(ParamError::new(
                "cycles",
                "warm-up and measured cycles must each be <= 100000",
            ));
        }
        let m = self.samples_per_cycle;
        if m < 4 || !m.is_multiple_of(4) || m > 100_000 {
            return Err(ParamError::new(
                "samples_per_cycle",
                format!("must be a multiple of 4 in [4, 100000] (got {m})"),
            ));
        }
        let steps_per_cycle = 1.0 / (self.frequency * dt);
        // 1/(0.1 · 0.05) is 199.99999999999997: a whole number of steps
        // within rounding counts as that number.
        if steps_per_cycle * (1.0 + 1e-12) < f64::from(m) {
            return Err(ParamError::new(
                "samples_per_cycle",
                format!(
                    "must not exceed the steps per cycle, 1/(f Δt) = {steps_per_cycle:.1} (got {m})"
                ),
            ));
        }
        for &p in &self.fabric_phases {
            let k = p * f64::from(m);
            if !(0.0..1.0).contains(&p) || (k - k.round()).abs() > 1e-9 {
                return Err(ParamError::new(
                    "fabric_phases",
                    format!("each phase must be in [0, 1) and a multiple of 1/{m} (got {p})"),
                ));
            }
        }
        if !(4..=3600).contains(&self.fabric_bins) {
            return Err(ParamError::new(
                "fabric_bins",
                format!("must be in [4, 3600] (got {})", self.fabric_bins),
            ));
        }
        Ok(())
    }

    /// Total cycles driven.
    pub fn total_cycles(&self) -> u32 {
        self.warmup_cycles + self.cycles
    }
}

/// One sample of the time series (linearly interpolated to its phase).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Sample {
    /// t since the start of the shear.
    pub time: f64,
    /// Ωt.
    pub phase: f64,
    /// Cycle index (0-based, warm-up included).
    pub cycle: u32,
    /// γ = γ0 sin(Ωt).
    pub strain: f64,
    /// σ_xy.
    pub stress_xy: f64,
    /// σ_xx.
    pub stress_xx: f64,
    /// σ_yy.
    pub stress_yy: f64,
    /// Coupled stress R.
    pub coupled_stress: f64,
    /// Wall separation L_y.
    pub height: f64,
    /// φ.
    pub packing_fraction: f64,
    /// Mean contacts per grain.
    pub coordination: f64,
    /// Non-rattler grains.
    pub non_rattlers: f64,
    /// Fraction of sliding contacts.
    pub sliding_fraction: f64,
    /// Kinetic energy.
    pub kinetic_energy: f64,
    /// Elastic energy.
    pub elastic_energy: f64,
    /// Pressure on the bottom wall.
    pub wall_pressure_bottom: f64,
    /// Pressure on the top wall.
    pub wall_pressure_top: f64,
    /// x force of the grains on the bottom wall (last step).
    pub wall_shear_bottom: f64,
    /// x force of the grains on the top wall (last step).
    pub wall_shear_top: f64,
}

impl Sample {
    /// Observes `world` now (time, phase, strain and cycle left at 0).
    pub fn observe(world: &World, which: StressContacts) -> Self {
        let s = observe::stress(world, which);
        let net = observe::network(world);
        let [pb, pt] = observe::wall_pressures(world);
        let [fb, ft] = world
            .walls
            .as_ref()
            .map_or([0.0; 2], |w| [w.force[0].x, w.force[1].x]);
        Self {
            wall_shear_bottom: fb,
            wall_shear_top: ft,
            stress_xy: s.xy,
            stress_xx: s.xx,
            stress_yy: s.yy,
            coupled_stress: s.coupled,
            height: world.height(),
            packing_fraction: observe::packing_fraction(world),
            coordination: net.coordination,
            non_rattlers: net.non_rattlers as f64,
            sliding_fraction: if net.contacts > 0 {
                net.sliding as f64 / net.contacts as f64
            } else {
                0.0
            },
            kinetic_energy: observe::kinetic_energy(world),
            elastic_energy: observe::elastic_energy(world),
            wall_pressure_bottom: pb,
            wall_pressure_top: pt,
            ..Self::default()
        }
    }

    /// `a + w (b − a)` for every observable (cycle from `a`).
    pub fn lerp(a: &Self, b: &Self, w: f64) -> Self {
        let l = |x: f64, y: f64| x + w * (y - x);
        Self {
            time: l(a.time, b.time),
            phase: l(a.phase, b.phase),
            cycle: a.cycle,
            strain: l(a.strain, b.strain),
            stress_xy: l(a.stress_xy, b.stress_xy),
            stress_xx: l(a.stress_xx, b.stress_xx),
            stress_yy: l(a.stress_yy, b.stress_yy),
            coupled_stress: l(a.coupled_stress, b.coupled_stress),
            height: l(a.height, b.height),
            packing_fraction: l(a.packing_fraction, b.packing_fraction),
            coordination: l(a.coordination, b.coordination),
            non_rattlers: l(a.non_rattlers, b.non_rattlers),
            sliding_fraction: l(a.sliding_fraction, b.sliding_fraction),
            kinetic_energy: l(a.kinetic_energy, b.kinetic_energy),
            elastic_energy: l(a.elastic_energy, b.elastic_energy),
            wall_pressure_bottom: l(a.wall_pressure_bottom, b.wall_pressure_bottom),
            wall_pressure_top: l(a.wall_pressure_top, b.wall_pressure_top),
            wall_shear_bottom: l(a.wall_shear_bottom, b.wall_shear_bottom),
            wall_shear_top: l(a.wall_shear_top, b.wall_shear_top),
        }
    }
}

/// One completed cycle.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct CycleReport {
    /// Cycle index (0-based, warm-up included).
    pub cycle: u32,
    /// A measured (not warm-up) cycle.
    pub measured: bool,
    /// Its moduli.
    pub moduli: CycleModuli,
    /// Mean φ over the cycle.
    pub packing_fraction: f64,
    /// Mean contacts per grain over the cycle.
    pub coordination: f64,
    /// Mean fraction of sliding contacts.
    pub sliding_fraction: f64,
    /// max |R| / P_int over the cycle.
    pub coupled_stress_max_normalised: f64,
    /// Work of the walls' x motion on the grains over the cycle,
    /// −∮ (F_bottom dx_bottom + F_top dx_top) with F the grains' force on
    /// each wall.
    pub wall_shear_work: f64,
    /// The same from the contact stress: L_x L_0 ∮ σ_xy dγ. Differs from
    /// `wall_shear_work` by the grains' inertia and by the wall contacts'
    /// part of the stress when the stress is grain–grain only.
    pub stress_work: f64,
}

/// Energy books over the measured cycles.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct EnergyReport {
    /// E = kinetic + elastic at the start of the measurement.
    pub energy_start: f64,
    /// E at the end.
    pub energy_end: f64,
    /// Work of the walls on the grains.
    pub wall_work: f64,
    /// Normal dashpot dissipation.
    pub normal_damping: f64,
    /// Tangential dashpot dissipation.
    pub tangential_damping: f64,
    /// Coulomb sliding dissipation: the tangential loss of the steps in which
    /// a contact slid. This split between sticking and sliding steps is a
    /// convention; it can be negative when the tangential dashpot exceeds
    /// μ|f_n| (the trial force includes it), so compare totals.
    pub sliding: f64,
    /// tangential_damping + sliding: the whole tangential loss, ≥ 0.
    pub tangential_total: f64,
    /// Tangential spring energy forgotten when contacts opened.
    pub opened_contacts: f64,
    /// (ΔE − (W − D)) / max(|W|, D): how well the books close.
    pub relative_imbalance: f64,
}

/// Everything the measurement produced (complete or interrupted).
#[derive(Clone, Debug, Serialize)]
pub struct RheometerReport {
    /// The settings.
    pub params: RheometerParams,
    /// All samples, warm-up included.
    pub samples: Vec<Sample>,
    /// Every completed cycle.
    pub cycles: Vec<CycleReport>,
    /// Fabric per requested phase (fraction of a cycle), averaged over the
    /// measured cycles reached.
    pub fabric: Vec<(f64, Fabric)>,
    /// Energy books, when kept and the measurement started.
    pub energy: Option<EnergyReport>,
    /// Steps driven.
    pub steps: u64,
    /// All requested cycles were completed.
    pub complete: bool,
}

/// Largest |relative imbalance| of the energy books before a measurement's
/// results count as unreliable. In the Δt scan (`bench stability`) the books
/// close to < 1e-3 up to 0.1 of the stability bound and miss by ~100 % from
/// 0.2 on, where the moduli are wrong without any blow-up; flowing states at
/// γ0 ≥ 1 miss by 4–5 % at the default Δt.
pub const ENERGY_IMBALANCE_LIMIT: f64 = 0.1;

impl RheometerReport {
    /// Refuses the results when the energy books kept over the measured
    /// cycles do not close to [`ENERGY_IMBALANCE_LIMIT`]: Δt does not
    /// resolve the contacts of this packing.
    pub fn check_energy_books(&self, dt: f64) -> Result<(), ParamError> {
        let Some(e) = &self.energy else {
            return Ok(());
        };
        if e.relative_imbalance.abs() > ENERGY_IMBALANCE_LIMIT || !e.relative_imbalance.is_finite()
        {
            return Err(ParamError::new(
                "numerics.dt",
                format!(
                    "the energy books of the measured cycles miss by {:.1} % (at most {:.0} %): dt = {dt} does not resolve this packing's contacts, so the moduli are unreliable; reduce dt",
                    100.0 * e.relative_imbalance.abs(),
                    100.0 * ENERGY_IMBALANCE_LIMIT
                ),
            ));
        }
        Ok(())
    }

    /// Measured cycles' moduli.
    pub fn measured(&self) -> impl Iterator<Item = &CycleReport> {
        self.cycles.iter().filter(|c| c.measured)
    }

    /// Mean and spread over the measured cycles of `f`.
    pub fn stat(&self, f: impl Fn(&CycleReport) -> f64) -> (f64, f64) {
        let v: Vec<f64> = self.measured().map(f).collect();
        mean_and_spread(&v)
    }
}

/// What the measurement tells its caller as it goes.
#[derive(Clone, Copy, Debug)]
pub enum RheometerEvent<'a> {
    /// Progress: steps done of the total.
    Progress {
        /// Steps done.
        steps: u64,
        /// Steps in total.
        total: u64,
        /// Current cycle.
        cycle: u32,
    },
    /// A sample was taken.
    Sample(&'a Sample),
    /// A cycle completed.
    Cycle(&'a CycleReport),
    /// The world right after sample `index` (g = cycle·M + k) was taken:
    /// the state at the sample's step (or the step after, when interpolated),
    /// for front ends that draw or record frames at sample phases.
    Observed {
        /// g.
        index: u64,
        /// The world.
        world: &'a World,
    },
}

/// Why a measurement ended early.
#[derive(Debug, thiserror::Error)]
pub enum MeasureError {
    /// Bad settings, or a world without walls; nothing was run.
    #[error(transparent)]
    Param(#[from] ParamError),
    /// The integration blew up; `report` holds what was measured before.
    #[error("{error}")]
    Sim {
        /// What was measured before the failure.
        report: Box<RheometerReport>,
        /// The failure.
        error: SimError,
    },
}

/// Cycle `c`'s report from its `samples_per_cycle` samples `slice` (`lx`:
/// the box's width).
fn cycle_report(slice: &[Sample], c: u32, params: &RheometerParams, lx: f64) -> CycleReport {
    let m = slice.len();
    let gamma0 = params.strain_amplitude;
    let stress: Vec<f64> = slice.iter().map(|s| s.stress_xy).collect();
    let mean = |f: &dyn Fn(&Sample) -> f64| slice.iter().map(f).sum::<f64>() / m as f64;
    CycleReport {
        cycle: c,
        measured: c >= params.warmup_cycles,
        moduli: cycle_moduli(&stress, gamma0),
        packing_fraction: mean(&|s| s.packing_fraction),
        coordination: mean(&|s| s.coordination),
        sliding_fraction: mean(&|s| s.sliding_fraction),
        coupled_stress_max_normalised: slice
            .iter()
            .map(|s| {
                let p = -0.5 * (s.stress_xx + s.stress_yy);
                if p > 0.0 {
                    s.coupled_stress.abs() / p
                } else {
                    0.0
                }
            })
            .fold(0.0, f64::max),
        wall_shear_work: {
            // x_top = +A sin φ, x_bottom = −A sin φ, so
            // dx = ±A cos φ dφ; the rectangle rule is exact on the grid.
            let amplitude = 0.5 * gamma0 * lx;
            let dphi = std::f64::consts::TAU / m as f64;
            -amplitude
                * dphi
                * slice
                    .iter()
                    .map(|s| (s.wall_shear_top - s.wall_shear_bottom) * s.phase.cos())
                    .sum::<f64>()
        },
        stress_work: {
            let dphi = std::f64::consts::TAU / m as f64;
            lx * gamma0
                * lx
                * dphi
                * slice
                    .iter()
                    .map(|s| s.stress_xy * s.phase.cos())
                    .sum::<f64>()
        },
    }
}
/// Closes the energy books of a measurement that kept them: the final
/// energy, each channel, and the relative imbalance.
fn close_energy_books(report: &mut RheometerReport, world: &mut World) {
    if let Some(e) = &mut report.energy {
        let b = world.budget;
        e.energy_end = observe::kinetic_energy(world) + observe::elastic_energy(world);
        e.wall_work = b.wall_work;
        e.normal_damping = b.normal_damping;
        e.tangential_damping = b.tangential_damping;
        e.sliding = b.sliding;
        e.tangential_total = b.tangential_damping + b.sliding;
        e.opened_contacts = b.opened_contacts;
        let scale = b.wall_work.abs().max(b.dissipated());
        e.relative_imbalance = if scale > 0.0 {
            ((e.energy_end - e.energy_start) - (b.wall_work - b.dissipated())) / scale
        } else {
            0.0
        };
        world.budget.enabled = false;
    }
}

/// Drives and measures `world` (a prepared packing between walls). Returns
/// the report, complete, or interrupted by `stop` (then `complete` is
/// false).
pub fn measure(
    world: &mut World,
    params: &RheometerParams,
    stop: &AtomicBool,
    events: &mut dyn FnMut(RheometerEvent),
) -> Result<RheometerReport, MeasureError> {
    let dt = world.params.numerics.dt;
    let mut report = RheometerReport {
        params: params.clone(),
        samples: Vec::new(),
        cycles: Vec::new(),
        fabric: Vec::new(),
        energy: None,
        steps: 0,
        complete: false,
    };
    params.validate(dt)?;
    if params.unguarded_dt {
        start_shear_unguarded(world, params.strain_amplitude, params.frequency)?;
    } else {
        start_shear(world, params.strain_amplitude, params.frequency)?;
    }
    let mut sampling = Sampling::new(world, params);
    for g in 0..=sampling.total_samples {
        if stop.load(Ordering::Relaxed) {
            break;
        }
        if let Err(error) = sampling.take(world, g, &mut report, events) {
            return Err(MeasureError::Sim {
                report: Box::new(report),
                error,
            });
        }
    }
    report.complete = report.cycles.len() == params.total_cycles() as usize;
    report.fabric = sampling.fabric();
    close_energy_books(&mut report, world);
    Ok(report)
}

/// Observes the world at steps counted from the start of the shear,
/// remembering the last observation: the step after one sample is often the
/// step of the next, which is then observed once.
struct StepObserver {
    /// Contacts of the stress.
    which: StressContacts,
    /// The world's step counter when the shear started.
    origin: u64,
    /// Δt.
    dt: f64,
    /// Ω.
    angular_freq: f64,
    /// γ0.
    strain_amplitude: f64,
    /// The last relative step observed and what was seen there.
    cached: Option<(u64, Sample)>,
}

impl StepObserver {
    /// The state at relative step `n`, stepping `world` forward to it;
    /// `steps` is kept at the steps driven so far.
    fn at(&mut self, world: &mut World, n: u64, steps: &mut u64) -> Result<Sample, SimError> {
        if let Some((k, s)) = &self.cached
            && *k == n
        {
            return Ok(*s);
        }
        world.run(n.saturating_sub(world.step - self.origin))?;
        *steps = world.step - self.origin;
        let mut s = Sample::observe(world, self.which);
        s.time = n as f64 * self.dt;
        s.phase = self.angular_freq * s.time;
        s.strain = self.strain_amplitude * s.phase.sin();
        self.cached = Some((n, s));
        Ok(s)
    }
}

/// The cycle loop of a measurement: where its samples fall, and what it
/// accumulates between them (the fabric histograms, the last observation).
struct Sampling<'a> {
    /// The settings.
    params: &'a RheometerParams,
    /// M.
    samples_per_cycle: u64,
    /// Samples of the whole run, warm-up included.
    total_samples: u64,
    /// Samples of the warm-up cycles.
    warmup_samples: u64,
    /// Steps between two samples, 1/(f Δt M), not a whole number in general.
    steps_per_sample: f64,
    /// Steps of the whole run, for the progress events.
    total_steps: u64,
    /// Each requested fabric phase (fraction of a cycle) and its sample
    /// index within a cycle.
    fabric_samples: Vec<(f64, u64)>,
    /// One histogram per fabric phase, over the measured cycles.
    histograms: Vec<FabricHistogram>,
    /// Observation of the world at given steps.
    observer: StepObserver,
}

impl<'a> Sampling<'a> {
    /// The plan of a measurement of `world` (shear started, nothing yet
    /// driven) with `params`.
    fn new(world: &World, params: &'a RheometerParams) -> Self {
        let dt = world.params.numerics.dt;
        let m = params.samples_per_cycle as u64;
        let total_samples = u64::from(params.total_cycles()) * m;
        let steps_per_sample = 1.0 / (params.frequency * dt * m as f64);
        let fabric_samples: Vec<(f64, u64)> = params
            .fabric_phases
            .iter()
            .map(|&p| (p, (p * m as f64).round() as u64))
            .collect();
        let histograms = fabric_samples
            .iter()
            .map(|_| FabricHistogram::new(params.fabric_bins))
            .collect();
        Self {
            params,
            samples_per_cycle: m,
            total_samples,
            warmup_samples: u64::from(params.warmup_cycles) * m,
            steps_per_sample,
            total_steps: (total_samples as f64 * steps_per_sample).ceil() as u64,
            fabric_samples,
            histograms,
            observer: StepObserver {
                which: params.stress_contacts,
                origin: world.step,
                dt,
                angular_freq: std::f64::consts::TAU * params.frequency,
                strain_amplitude: params.strain_amplitude,
                cached: None,
            },
        }
    }

    /// Takes sample `g` (g = cycle·M + k) into `report`: opens the energy
    /// books at the first measured one, records the sample and the fabric
    /// at its phase, closes the cycle that it completes, and reports each
    /// to `events`. Sample `total_samples` only closes the last cycle.
    fn take(
        &mut self,
        world: &mut World,
        g: u64,
        report: &mut RheometerReport,
        events: &mut dyn FnMut(RheometerEvent),
    ) -> Result<(), SimError> {
        let m = self.samples_per_cycle;
        if g == self.warmup_samples && self.params.energy_budget {
            self.open_energy_books(world, g, report)?;
        }
        let sample = self.sample_at(world, g, &mut report.steps)?;
        if g < self.total_samples {
            if g >= self.warmup_samples {
                self.add_fabric(world, g % m);
            }
            report.samples.push(sample);
            events(RheometerEvent::Sample(&sample));
            events(RheometerEvent::Observed { index: g, world });
        }
        // A cycle completes with its last sample.
        if g > 0 && g.is_multiple_of(m) {
            self.complete_cycle(g, world.lx, report, events);
        }
        events(RheometerEvent::Progress {
            steps: world.step - self.observer.origin,
            total: self.total_steps,
            cycle: (g / m) as u32,
        });
        Ok(())
    }

    /// Starts the energy books at sample `g`, the first of the measured
    /// cycles (phase 0), so that they cover the measured cycles only.
    fn open_energy_books(
        &mut self,
        world: &mut World,
        g: u64,
        report: &mut RheometerReport,
    ) -> Result<(), SimError> {
        let start = (g as f64 * self.steps_per_sample).floor() as u64;
        self.observer.at(world, start, &mut report.steps)?;
        world.budget = EnergyBudget {
            enabled: true,
            ..EnergyBudget::default()
        };
        report.energy = Some(EnergyReport {
            energy_start: observe::kinetic_energy(world) + observe::elastic_energy(world),
            ..EnergyReport::default()
        });
        // The books start at this step; samples of this step stay valid.
        Ok(())
    }

    /// Sample `g` at its phase 2πg/M: the states of the steps on either side
    /// interpolated linearly when the phase falls between them.
    fn sample_at(
        &mut self,
        world: &mut World,
        g: u64,
        steps: &mut u64,
    ) -> Result<Sample, SimError> {
        let m = self.samples_per_cycle;
        let target = g as f64 * self.steps_per_sample;
        let n = target.floor() as u64;
        let w = target - n as f64;
        let a = self.observer.at(world, n, steps)?;
        let mut sample = if w > 0.0 {
            let b = self.observer.at(world, n + 1, steps)?;
            Sample::lerp(&a, &b, w)
        } else {
            a
        };
        // Exact phase and strain of the sample, not the interpolated ones.
        let phase = std::f64::consts::TAU * g as f64 / m as f64;
        sample.phase = phase;
        sample.time = phase / self.observer.angular_freq;
        sample.strain = self.observer.strain_amplitude * phase.sin();
        sample.cycle = (g / m) as u32;
        Ok(sample)
    }

    /// Adds `world` to the histogram of every fabric phase that falls on
    /// sample `k` of a cycle (the state within one step of the phase).
    fn add_fabric(&mut self, world: &World, k: u64) {
        for (h, &(_, ks)) in self.histograms.iter_mut().zip(&self.fabric_samples) {
            if ks == k {
                h.add_world(world, self.observer.which);
            }
        }
    }

    /// Reports the cycle that sample `g` completes, from its M samples.
    fn complete_cycle(
        &self,
        g: u64,
        lx: f64,
        report: &mut RheometerReport,
        events: &mut dyn FnMut(RheometerEvent),
    ) {
        let m = self.samples_per_cycle;
        let c = (g / m - 1) as u32;
        let start = (c as usize) * m as usize;
        let slice = &report.samples[start..start + m as usize];
        let cycle = cycle_report(slice, c, self.params, lx);
        report.cycles.push(cycle);
        events(RheometerEvent::Cycle(&cycle));
    }

    /// The fabric of every requested phase that was reached, averaged over
    /// the measured cycles.
    fn fabric(&self) -> Vec<(f64, Fabric)> {
        self.fabric_samples
            .iter()
            .zip(&self.histograms)
            .filter(|(_, h)| h.snapshots > 0)
            .map(|(&(p, _), h)| (p, h.fabric()))
            .collect()
    }
}
