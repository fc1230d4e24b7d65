//! Named accuracy presets: N, f and the warm-up and measured cycles of a
//! state point, chosen from `granrheo bench accuracy` at P̂ = 1e-3
//! (docs/accuracy/README.md), and the rule that says whether a
//! measurement's settings are comparable with the paper's. All keep
//! Δt = 0.05 and N = 4000: at N = 1000 G′ is 8.4 % and 5.0 % lower at
//! γ0/P̂ = 0.1 and 1 and 4.3 % higher at 10, 3.6 to 11 times the spread
//! between packings.

use serde::{Deserialize, Serialize};

/// A preset's name.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Preset {
    /// f = 1e-3, 1 + 2 cycles: 2.4e8 grain-steps (1/67 of `paper`). G′
    /// within 0.3 % / 1.2 % of the paper's settings at γ0/P̂ = 0.1 / 1
    /// (inside the spread between packings), 14 % low at γ0/P̂ = 10; G″ 1.8
    /// to 4 times too large (the dashpots' share grows with f): for G′ in
    /// the elastic regime and for watching.
    Quick,
    /// f = 1e-4, 5 + 5 cycles: half of `paper`. G′ and G″ within the spread
    /// between packings up to γ0/P̂ = 1 (G′ 0.2 %, G″ 3.8 % at worst); at
    /// γ0/P̂ = 10 both 4.8 % off, where G′ is still relaxing over the first
    /// ten cycles.
    Standard,
    /// The paper's settings (Ishima & Hayakawa 2020): f = 1e-4, 10 + 10
    /// cycles.
    Paper,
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
    pub const ALL: [Preset; 3] = [Preset::Quick, Preset::Standard, Preset::Paper];

    /// The settings.
    pub fn settings(self) -> PresetSettings {
        let (frequency, warmup_cycles, cycles) = match self {
            Preset::Quick => (1e-3, 1, 2),
            Preset::Standard => (1e-4, 5, 5),
            Preset::Paper => (1e-4, 10, 10),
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
            Preset::Paper => "paper",
        }
    }

    /// One line on its measured cost and error, for menus and help (plain
    /// ASCII: the viewer's default font has no primes).
    pub fn summary(self) -> &'static str {
        match self {
            Preset::Quick => "10 s/point, G' within 1.2 % up to g0/P = 1, G'' unreliable",
            Preset::Standard => {
                "4 min/point, G' and G'' inside the spread between packings up to g0/P = 1"
            }
            Preset::Paper => "8 min/point, the paper's settings (needed above g0/P = 1)",
        }
    }
}

/// Whether a measurement's settings give moduli comparable with the
/// paper's: `Ok` or the reason they do not, for G′ and for G″.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Comparability {
    /// G′.
    pub storage: Result<(), String>,
    /// G″.
    pub loss: Result<(), String>,
}

/// The paper's N, and the smallest N whose moduli `bench accuracy` and
/// `validate` compare with it.
pub const PAPER_GRAINS: usize = 4000;

/// Up to this γ0/P̂ (the elastic side of the crossover) the cheaper presets
/// are within the spread between packings; above it only the paper's own
/// f and cycles are (measured at γ0/P̂ = 10).
pub const CHEAP_PRESETS_UP_TO_RATIO: f64 = 1.0;

/// Compares settings with the paper's (N = 4000, f = 1e-4, Δt = 0.05,
/// 10 + 10 cycles, frictionless packings) by what `bench accuracy` measures
/// within the spread between packings. Up to
/// [`CHEAP_PRESETS_UP_TO_RATIO`]: G′ does not depend on f up to 1e-3 and
/// needs 1 + 2 cycles (the `quick` preset); G″ grows with f above 1e-4 (the
/// dashpots' share) and needs the `standard` preset's 5 + 5. Above it G′
/// relaxes over ten cycles and is 28 % lower at f = 1e-3: both need the
/// paper's settings.
pub fn comparability(
    grains: usize,
    frequency: f64,
    dt: f64,
    warmup_cycles: u32,
    cycles: u32,
    strain_over_pressure: f64,
    preparation: Option<super::prepare::Preparation>,
) -> Comparability {
    let elastic = strain_over_pressure <= CHEAP_PRESETS_UP_TO_RATIO * (1.0 + 1e-9);
    let (for_storage, for_loss) = if elastic {
        (Preset::Quick.settings(), Preset::Standard.settings())
    } else {
        (Preset::Paper.settings(), Preset::Paper.settings())
    };
    let mut common = Vec::new();
    match preparation {
        Some(super::prepare::Preparation::Frictionless) => {}
        Some(p) => common.push(format!("{p} preparation")),
        None => common.push("explicit grains, not a prepared packing".to_owned()),
    }
    if grains < PAPER_GRAINS {
        common.push(format!("N = {grains} < {PAPER_GRAINS}"));
    }
    if dt > 0.05 {
        common.push(format!("Δt = {dt} > 0.05"));
    }
    let verdict = |extra: Vec<String>| {
        let all: Vec<String> = common.iter().cloned().chain(extra).collect();
        if all.is_empty() {
            Ok(())
        } else {
            Err(all.join(", "))
        }
    };
    // What falls short of a preset's f and cycles.
    let short_of = |p: PresetSettings| {
        let mut why = Vec::new();
        if frequency > p.frequency {
            why.push(format!("f = {frequency:e} > {:e}", p.frequency));
        }
        if warmup_cycles < p.warmup_cycles || cycles < p.cycles {
            why.push(format!(
                "{warmup_cycles} + {cycles} cycles < {} + {}",
                p.warmup_cycles, p.cycles
            ));
        }
        if !why.is_empty() && !elastic {
            why.push(format!(
                "γ0/P̂ = {} > {CHEAP_PRESETS_UP_TO_RATIO} needs the paper's settings",
                round_ratio(strain_over_pressure)
            ));
        }
        why
    };
    let (storage, loss) = (short_of(for_storage), short_of(for_loss));
    Comparability {
        storage: verdict(storage),
        loss: verdict(loss),
    }
}

/// `v` to four significant digits, for printing ratios such as γ0/P̂ = 2.
pub fn round_ratio(v: f64) -> f64 {
    format!("{v:.3e}").parse().unwrap_or(v)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::protocol::prepare::Preparation;

    #[test]
    fn the_presets_are_what_they_say() {
        let free = Some(Preparation::Frictionless);
        let s = |p: Preset| p.settings();
        let paper = s(Preset::Paper);
        for ratio in [0.01, 1.0, 10.0, 100.0] {
            let c = comparability(4000, paper.frequency, 0.05, 10, 10, ratio, free);
            assert_eq!(
                c,
                Comparability {
                    storage: Ok(()),
                    loss: Ok(())
                }
            );
        }
        let at = |p: Preset, ratio| {
            let p = s(p);
            comparability(
                4000,
                p.frequency,
                0.05,
                p.warmup_cycles,
                p.cycles,
                ratio,
                free,
            )
        };
        let c = at(Preset::Standard, 1.0);
        assert!(c.storage.is_ok() && c.loss.is_ok());
        let c = at(Preset::Standard, 10.0);
        assert!(c.storage.unwrap_err().contains("5 + 5 cycles < 10 + 10"));
        assert!(c.loss.unwrap_err().contains("γ0/P̂ = 10 > 1"));
        let c = at(Preset::Quick, 0.1);
        assert!(c.storage.is_ok());
        assert!(c.loss.unwrap_err().contains("f = 1e-3"));
        let c = at(Preset::Quick, 3.0);
        assert!(c.storage.unwrap_err().contains("f = 1e-3 > 1e-4"));
        // The default scene: a demonstration.
        let c = comparability(1000, 1e-3, 0.05, 2, 4, 2.0, free);
        assert!(c.storage.unwrap_err().contains("N = 1000 < 4000"));
        let c = comparability(4000, 1e-4, 0.05, 10, 10, 0.1, Some(Preparation::Frictional));
        assert!(c.storage.unwrap_err().contains("frictional preparation"));
    }
}
