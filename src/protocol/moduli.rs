//! Storage and loss moduli of one strain cycle from the shear stress sampled
//! at the phases Ωt = 2πk/M, k = 0..M−1 (M a multiple of 4): the paper's
//! definitions and the first-harmonic (Fourier) ones, with the third
//! harmonic's intensity ratio as the measure of nonlinearity.

use serde::{Deserialize, Serialize};

/// The moduli of one cycle.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct CycleModuli {
    /// The paper's G′: σ̃ at Ωt = π/2 (γ = +γ0), over γ0.
    pub storage: f64,
    /// The paper's G″: σ̃ at Ωt = 0 (γ = 0, rising strain), over γ0.
    pub loss: f64,
    /// G′₁ = (1/(π γ0)) ∫ σ sin(Ωt) d(Ωt).
    pub storage_fourier: f64,
    /// G″₁ = (1/(π γ0)) ∫ σ cos(Ωt) d(Ωt).
    pub loss_fourier: f64,
    /// I₃/I₁, the third over the first harmonic's amplitude.
    pub i3_over_i1: f64,
    /// Cycle mean of σ (subtracted to form σ̃).
    pub mean_stress: f64,
}

/// Amplitudes (sine, cosine) of harmonic `n` of samples on a uniform
/// periodic grid: the rectangle rule, exact for trigonometric polynomials of
/// degree below M/2.
pub fn harmonic(samples: &[f64], n: usize) -> (f64, f64) {
    let m = samples.len() as f64;
    let (mut a, mut b) = (0.0, 0.0);
    for (k, &s) in samples.iter().enumerate() {
        let phase = std::f64::consts::TAU * (n * k) as f64 / m;
        a += s * phase.sin();
        b += s * phase.cos();
    }
    (2.0 * a / m, 2.0 * b / m)
}

/// The moduli of one cycle of `stress` samples (σ_xy at Ωt = 2πk/M).
/// Panics if M is not a positive multiple of 4 (callers validate M).
pub fn cycle_moduli(stress: &[f64], strain_amplitude: f64) -> CycleModuli {
    let m = stress.len();
    assert!(
        m >= 4 && m.is_multiple_of(4),
        "samples per cycle must be a positive multiple of 4"
    );
    let mean = stress.iter().sum::<f64>() / m as f64;
    let (a1, b1) = harmonic(stress, 1);
    let (a3, b3) = harmonic(stress, 3);
    let i1 = a1.hypot(b1);
    CycleModuli {
        storage: (stress[m / 4] - mean) / strain_amplitude,
        loss: (stress[0] - mean) / strain_amplitude,
        storage_fourier: a1 / strain_amplitude,
        loss_fourier: b1 / strain_amplitude,
        i3_over_i1: if i1 > 0.0 { a3.hypot(b3) / i1 } else { 0.0 },
        mean_stress: mean,
    }
}

/// Mean and sample standard deviation (0 for fewer than two values).
pub fn mean_and_spread(values: &[f64]) -> (f64, f64) {
    if values.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    if values.len() < 2 {
        return (mean, 0.0);
    }
    let var = values.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / (n - 1.0);
    (mean, var.sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::TAU;

    fn signal(m: usize, f: impl Fn(f64) -> f64) -> Vec<f64> {
        (0..m).map(|k| f(TAU * k as f64 / m as f64)).collect()
    }

    #[test]
    fn linear_viscoelastic_signal_gives_its_moduli() {
        // σ = σ0 + γ0 (G′ sin φ + G″ cos φ).
        let (g1, g2, gamma0, offset) = (0.37, 0.052, 1e-3, -4e-4);
        let s = signal(200, |p| offset + gamma0 * (g1 * p.sin() + g2 * p.cos()));
        let m = cycle_moduli(&s, gamma0);
        for (got, want) in [
            (m.storage, g1),
            (m.loss, g2),
            (m.storage_fourier, g1),
            (m.loss_fourier, g2),
            (m.mean_stress, offset),
        ] {
            assert!(
                (got - want).abs() < 1e-12 * want.abs().max(1e-3),
                "{got} vs {want}"
            );
        }
        assert!(m.i3_over_i1 < 1e-12);
    }

    #[test]
    fn third_harmonic_is_measured_and_separates_the_definitions() {
        // A third harmonic shifts the paper's G′ (σ̃ at π/2: sin 3φ = −1 there)
        // but not the Fourier one.
        let (g1, h3, gamma0) = (1.0, 0.2, 0.01);
        let s = signal(400, |p| gamma0 * (g1 * p.sin() + h3 * (3.0 * p).sin()));
        let m = cycle_moduli(&s, gamma0);
        assert!((m.storage_fourier - g1).abs() < 1e-12);
        assert!((m.storage - (g1 - h3)).abs() < 1e-12, "{}", m.storage);
        assert!((m.i3_over_i1 - h3 / g1).abs() < 1e-12);
    }

    #[test]
    fn spread_is_the_sample_standard_deviation() {
        let (mean, sd) = mean_and_spread(&[1.0, 2.0, 3.0, 4.0]);
        assert_eq!(mean, 2.5);
        assert!((sd - (5.0f64 / 3.0).sqrt()).abs() < 1e-15);
    }
}
