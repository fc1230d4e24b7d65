//! Amplitude and frequency sweeps on one packing, as a laboratory
//! rheometer measures a curve on one sample: a list of γ0 (or f), each step
//! with its own warm-up and measured cycles, each continuing from the state
//! the step before left. This module owns the list of steps; running them
//! is [`super::rheometer::measure`] once per step on the same world.

use serde::{Deserialize, Serialize};

use super::rheometer::RheometerParams;
use crate::sim::error::ParamError;

/// The quantity a sweep steps through.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SweptQuantity {
    /// γ0, at the base frequency.
    StrainAmplitude,
    /// f, at the base amplitude.
    Frequency,
}

impl SweptQuantity {
    /// The swept value in the measurement `p`.
    pub fn of(self, p: &RheometerParams) -> f64 {
        match self {
            Self::StrainAmplitude => p.strain_amplitude,
            Self::Frequency => p.frequency,
        }
    }

    /// Sets the swept value of the measurement `p`.
    pub fn set(self, p: &mut RheometerParams, value: f64) {
        match self {
            Self::StrainAmplitude => p.strain_amplitude = value,
            Self::Frequency => p.frequency = value,
        }
    }
}

/// The order of the steps.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SweepOrder {
    /// Smallest value first (the default: the packing is disturbed least
    /// before the linear steps).
    #[default]
    Ascending,
    /// Largest value first.
    Descending,
}

/// A sweep: what is stepped, through which values, in which order.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StepSweep {
    /// γ0 or f.
    pub quantity: SweptQuantity,
    /// The values, as given.
    pub values: Vec<f64>,
    /// The order they are run in.
    pub order: SweepOrder,
}

impl StepSweep {
    /// The measurement of every step, in run order: `base` with the swept
    /// quantity replaced. Each is checked against `dt`; the values must be
    /// distinct.
    pub fn steps(
        &self,
        base: &RheometerParams,
        dt: f64,
    ) -> Result<Vec<RheometerParams>, ParamError> {
        let field = match self.quantity {
            SweptQuantity::StrainAmplitude => "amplitudes",
            SweptQuantity::Frequency => "frequencies",
        };
        if self.values.is_empty() || self.values.len() > 1000 {
            return Err(ParamError::new(field, "must list 1 to 1000 values"));
        }
        let mut values = self.values.clone();
        if values.iter().any(|v| !v.is_finite()) {
            return Err(ParamError::new(field, "must be finite numbers"));
        }
        values.sort_by(f64::total_cmp);
        if values.windows(2).any(|w| w[0] == w[1]) {
            return Err(ParamError::new(field, "must not repeat a value"));
        }
        if self.order == SweepOrder::Descending {
            values.reverse();
        }
        values
            .into_iter()
            .map(|v| {
                let mut p = base.clone();
                self.quantity.set(&mut p, v);
                p.validate(dt)?;
                Ok(p)
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steps_are_sorted_checked_and_keep_the_base() {
        let base = RheometerParams {
            warmup_cycles: 2,
            cycles: 3,
            ..Default::default()
        };
        let mut s = StepSweep {
            quantity: SweptQuantity::StrainAmplitude,
            values: vec![1e-2, 1e-4, 1e-3],
            order: SweepOrder::Ascending,
        };
        let steps = s.steps(&base, 0.05).unwrap();
        let g: Vec<f64> = steps.iter().map(|p| p.strain_amplitude).collect();
        assert_eq!(g, [1e-4, 1e-3, 1e-2]);
        assert!(steps.iter().all(|p| p.cycles == 3 && p.warmup_cycles == 2));
        assert!(steps.iter().all(|p| p.frequency == base.frequency));
        s.order = SweepOrder::Descending;
        assert_eq!(s.steps(&base, 0.05).unwrap()[0].strain_amplitude, 1e-2);
        s.values = vec![1e-3, 1e-3];
        assert!(
            s.steps(&base, 0.05)
                .unwrap_err()
                .to_string()
                .contains("amplitudes")
        );
        s.values = vec![];
        assert!(s.steps(&base, 0.05).is_err());
        let f = StepSweep {
            quantity: SweptQuantity::Frequency,
            values: vec![1e-4, 2.0],
            order: SweepOrder::Ascending,
        };
        assert!(
            f.steps(&base, 0.05)
                .unwrap_err()
                .to_string()
                .contains("frequency")
        );
    }
}
