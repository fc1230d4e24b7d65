//! The live rheometer: the oscillatory shear of `protocol::rheometer`, but
//! open-ended and with controls that change between steps. The phase stays
//! continuous through every change, so samples stay on the grid Ωt = 2πg/M
//! and each completed cycle yields moduli from exactly-phased samples (the
//! two steps around a sample phase are interpolated, as in `measure`).

use super::message::{Controls, LiveCycle};
use crate::protocol::moduli::cycle_moduli;
use crate::protocol::rheometer::Sample;
use crate::protocol::shear::{check_wall_step, start_shear};
use crate::sim::error::{ParamError, SimError};
use crate::sim::observe::StressContacts;
use crate::sim::params::in_range;
use crate::sim::walls::WallControl;
use crate::sim::world::World;

/// Ranges the live controls accept (the GUI's sliders use the same).
pub mod range {
    /// P̂.
    pub const PRESSURE: (f64, f64) = (1e-6, 1e-1);
    /// γ0.
    pub const STRAIN_AMPLITUDE: (f64, f64) = (1e-6, 1.0);
    /// f (also capped so that a cycle has at least M steps).
    pub const FREQUENCY: (f64, f64) = (1e-6, 1e-1);
    /// μ.
    pub const FRICTION: (f64, f64) = (0.0, 10.0);
}

/// What the live rheometer reports as it steps.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LiveEvent {
    /// Sample `index` (global: cycle = index / M) at its exact phase.
    Sample {
        /// g.
        index: u64,
        /// The step at which it was completed.
        step: u64,
        /// The sample.
        sample: Sample,
    },
    /// A cycle completed.
    Cycle(LiveCycle),
}

/// A world under live oscillatory shear at constant pressure.
#[derive(Debug)]
pub struct LiveRheometer {
    /// The simulated system.
    pub world: World,
    /// Samples per cycle M.
    pub samples_per_cycle: u32,
    pressure: f64,
    strain_amplitude: f64,
    frequency: f64,
    shear_origin: u64,
    next_sample: u64,
    pending: Option<(u64, Sample)>,
    cycle_stress: Vec<f64>,
    cycle_disturbed: bool,
}

impl LiveRheometer {
    /// Starts the shear on `world` (which must have walls) at phase 0 with
    /// the given controls (μ is taken from the world).
    pub fn new(
        mut world: World,
        pressure: f64,
        strain_amplitude: f64,
        frequency: f64,
        samples_per_cycle: u32,
    ) -> Result<Self, ParamError> {
        if world.walls.is_none() {
            return Err(ParamError::new(
                "box",
                "the live rheometer needs a packing between walls",
            ));
        }
        if samples_per_cycle < 4 || !samples_per_cycle.is_multiple_of(4) {
            return Err(ParamError::new(
                "samples_per_cycle",
                format!("must be a positive multiple of 4 (got {samples_per_cycle})"),
            ));
        }
        in_range("pressure", pressure, range::PRESSURE.0, range::PRESSURE.1)?;
        in_range(
            "amplitude",
            strain_amplitude,
            range::STRAIN_AMPLITUDE.0,
            range::STRAIN_AMPLITUDE.1,
        )?;
        world.set_wall_control(WallControl::Pressure(pressure))?;
        let mut live = Self {
            world,
            samples_per_cycle,
            pressure,
            strain_amplitude,
            frequency: 0.0,
            shear_origin: 0,
            next_sample: 0,
            pending: None,
            cycle_stress: Vec::with_capacity(samples_per_cycle as usize),
            cycle_disturbed: false,
        };
        live.frequency = live.clamp_frequency(frequency)?;
        start_shear(&mut live.world, strain_amplitude, live.frequency)?;
        live.shear_origin = live.world.step;
        Ok(live)
    }

    /// The controls in effect (speed and pause are the runner's).
    pub fn controls(&self) -> Controls {
        Controls {
            pressure: self.pressure,
            strain_amplitude: self.strain_amplitude,
            frequency: self.frequency,
            friction_coeff: self.world.params.material.friction_coeff,
            steps_per_second: None,
            paused: false,
        }
    }

    /// Steps since the shear started.
    pub fn shear_steps(&self) -> u64 {
        self.world.step - self.shear_origin
    }

    /// t since the shear started.
    pub fn time(&self) -> f64 {
        self.shear_steps() as f64 * self.world.params.numerics.dt
    }

    /// Ωt now.
    pub fn phase(&self) -> f64 {
        let dt = self.world.params.numerics.dt;
        self.world
            .walls
            .as_ref()
            .map_or(0.0, |w| w.drive.phase_at(self.world.step, dt))
    }

    /// (t, Ωt, γ) now.
    pub fn clock(&self) -> (f64, f64, f64) {
        let phase = self.phase();
        (self.time(), phase, self.strain_amplitude * phase.sin())
    }

    fn clamp_frequency(&self, f: f64) -> Result<f64, ParamError> {
        in_range("frequency", f, range::FREQUENCY.0, range::FREQUENCY.1)?;
        let dt = self.world.params.numerics.dt;
        Ok(f.min(1.0 / (dt * f64::from(self.samples_per_cycle))))
    }

    fn restart_drive(&mut self) -> Result<(), ParamError> {
        let phase = self.phase();
        let amplitude = 0.5 * self.strain_amplitude * self.world.lx;
        let omega = std::f64::consts::TAU * self.frequency;
        self.world.set_drive(amplitude, omega, phase)?;
        self.mark_change();
        self.pending = None;
        Ok(())
    }

    /// A control changed: the cycle under way mixes two states if it has
    /// samples already, or half of one (whose interpolation the change
    /// spoils); a change between a cycle's last sample and the next one's
    /// first (where a sweep steps) leaves the next cycle whole.
    fn mark_change(&mut self) {
        self.cycle_disturbed |= !self.cycle_stress.is_empty() || self.pending.is_some();
    }

    /// P̂, from the next step on.
    pub fn set_pressure(&mut self, p: f64) -> Result<(), ParamError> {
        in_range("pressure", p, range::PRESSURE.0, range::PRESSURE.1)?;
        self.world.set_wall_control(WallControl::Pressure(p))?;
        self.pressure = p;
        self.mark_change();
        Ok(())
    }

    /// γ0, phase continuous.
    pub fn set_strain_amplitude(&mut self, g: f64) -> Result<(), ParamError> {
        in_range(
            "amplitude",
            g,
            range::STRAIN_AMPLITUDE.0,
            range::STRAIN_AMPLITUDE.1,
        )?;
        // The same wall-speed bound as a measurement's start: the drive
        // the integrator cannot follow is refused, the old one kept.
        check_wall_step(&self.world, g, self.frequency)?;
        self.strain_amplitude = g;
        self.restart_drive()
    }

    /// f, phase continuous; capped at 1/(M Δt). Returns the value used.
    /// Refused, the old f kept, where the walls would move too far per step.
    pub fn set_frequency(&mut self, f: f64) -> Result<f64, ParamError> {
        let f = self.clamp_frequency(f)?;
        check_wall_step(&self.world, self.strain_amplitude, f)?;
        self.frequency = f;
        self.restart_drive()?;
        Ok(self.frequency)
    }

    /// μ, from the next step on.
    pub fn set_friction(&mut self, mu: f64) -> Result<(), ParamError> {
        in_range("friction", mu, range::FRICTION.0, range::FRICTION.1)?;
        self.world.set_friction_coeff(mu)?;
        self.mark_change();
        Ok(())
    }

    /// The (fractional) step of sample g.
    fn target_step(&self, g: u64) -> f64 {
        let Some(w) = &self.world.walls else {
            return f64::INFINITY;
        };
        let d = w.drive;
        let dt = self.world.params.numerics.dt;
        let phase = std::f64::consts::TAU * g as f64 / f64::from(self.samples_per_cycle);
        d.step_origin as f64 + (phase - d.phase_origin) / (d.angular_freq * dt)
    }

    /// Takes the samples due at the current step. Call once after loading
    /// (for sample 0) and after every step.
    pub fn collect(&mut self, emit: &mut dyn FnMut(LiveEvent)) {
        let m = u64::from(self.samples_per_cycle);
        loop {
            let g = self.next_sample;
            let target = self.target_step(g);
            if !target.is_finite() {
                return;
            }
            let n = target.floor().max(0.0) as u64;
            let w = target - n as f64;
            let now = self.world.step;
            let sample = if now < n {
                return;
            } else if now == n {
                let a = Sample::observe(&self.world, StressContacts::GrainGrain);
                if w > 1e-12 {
                    self.pending = Some((n, a));
                    return;
                }
                a
            } else if now == n + 1 {
                let b = Sample::observe(&self.world, StressContacts::GrainGrain);
                match self.pending.take() {
                    Some((k, a)) if k == n => Sample::lerp(&a, &b, w),
                    // The earlier step was not observed (a control changed
                    // in between): the nearest state it is.
                    _ => b,
                }
            } else {
                // Passed without a sample (the frequency rose): the cycle
                // misses it.
                self.next_sample += 1;
                self.cycle_disturbed = true;
                if g % m == m - 1 {
                    self.cycle_stress.clear();
                    self.cycle_disturbed = false;
                }
                continue;
            };
            let mut sample = sample;
            let phase = std::f64::consts::TAU * g as f64 / m as f64;
            sample.phase = phase;
            sample.time = (target - self.shear_origin as f64) * self.world.params.numerics.dt;
            sample.strain = self.strain_amplitude * phase.sin();
            sample.cycle = u32::try_from(g / m).unwrap_or(u32::MAX);
            self.pending = None;
            self.next_sample += 1;
            if g.is_multiple_of(m) {
                self.cycle_stress.clear();
            }
            self.cycle_stress.push(sample.stress_xy);
            emit(LiveEvent::Sample {
                index: g,
                step: now,
                sample,
            });
            if g % m == m - 1 {
                if self.cycle_stress.len() == m as usize {
                    emit(LiveEvent::Cycle(LiveCycle {
                        cycle: g / m,
                        moduli: cycle_moduli(&self.cycle_stress, self.strain_amplitude),
                        strain_amplitude: self.strain_amplitude,
                        disturbed: self.cycle_disturbed,
                    }));
                }
                self.cycle_stress.clear();
                self.cycle_disturbed = false;
            }
        }
    }

    /// One step, then the samples it completes.
    pub fn step(&mut self, emit: &mut dyn FnMut(LiveEvent)) -> Result<(), SimError> {
        self.world.step()?;
        self.collect(emit);
        Ok(())
    }
}
