//! Named accuracy presets: N, f and the warm-up and measured cycles of a
//! state point, chosen from the Pareto front of `granrheo bench accuracy`
//! (docs/benchmarks.md). All keep Δt = 0.05 and N = 4000: fewer grains
//! change G′ by 40–70 % (the walls' compliance is in series with the
//! bulk), far beyond any saving they bring.

use serde::{Deserialize, Serialize};

/// A preset's name.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Preset {
    /// f = 1e-3, 1 + 2 cycles: 8 s per state point on one core (65× less
    /// than `seed`). G′ within 1.3 % / 3.2 % / 11 % of the seed's at
    /// γ0/P̂ = 0.1 / 1 / 10; G″ is 1.5–3.7× too large (the damping's share
    /// grows with f): for G′ and for watching, not for G″.
    Quick,
    /// f = 1e-4, 5 + 5 cycles: 259 s (half of `seed`). G′ within 3.9 %, G″
    /// within 8.9 %: inside the seed-to-seed spread (0.54 of it at worst).
    Standard,
    /// The seed paper's settings: f = 1e-4, 10 + 10 cycles, 527 s.
    Seed,
}

/// What a preset sets.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PresetSettings {
    /// Number of grains of a generated packing.
    pub grains: usize,
    /// Drive frequency f.
    pub frequency: f64,
    /// Warm-up cycles.
    pub warmup_cycles: u32,
    /// Measured cycles.
    pub cycles: u32,
}

impl Preset {
    /// Every preset, cheapest first.
    pub const ALL: [Preset; 3] = [Preset::Quick, Preset::Standard, Preset::Seed];

    /// The settings.
    pub fn settings(self) -> PresetSettings {
        let (frequency, warmup_cycles, cycles) = match self {
            Preset::Quick => (1e-3, 1, 2),
            Preset::Standard => (1e-4, 5, 5),
            Preset::Seed => (1e-4, 10, 10),
        };
        PresetSettings {
            grains: 4000,
            frequency,
            warmup_cycles,
            cycles,
        }
    }

    /// The lowercase name.
    pub fn name(self) -> &'static str {
        match self {
            Preset::Quick => "quick",
            Preset::Standard => "standard",
            Preset::Seed => "seed",
        }
    }

    /// One line on its measured cost and error, for menus and help (plain
    /// ASCII: the viewer's default font has no primes).
    pub fn summary(self) -> &'static str {
        match self {
            Preset::Quick => "8 s/point, G' within 1-11 %, G'' unreliable",
            Preset::Standard => {
                "4 min/point, G' within 4 %, G'' within 9 % (inside the seed-to-seed spread)"
            }
            Preset::Seed => "9 min/point, the seed paper's settings",
        }
    }
}
