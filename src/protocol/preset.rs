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
    /// than `seed`). G′ within 1.3 % / 3.2 % / 11 % of the paper's at
    /// γ0/P̂ = 0.1 / 1 / 10; G″ is 1.5–3.7× too large (the damping's share
    /// grows with f): for G′ and for watching, not for G″.
    Quick,
    /// f = 1e-4, 5 + 5 cycles: 259 s (half of `seed`). G′ within 3.9 %, G″
    /// within 8.9 %: inside the spread between packings (0.54 of it at worst).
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
            Preset::Quick => "8 s/point, G' within 1-11 %, G'' unreliable",
            Preset::Standard => {
                "4 min/point, G' within 4 %, G'' within 9 % (inside the spread between packings)"
            }
            Preset::Paper => "9 min/point, the paper's settings",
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

/// Compares settings with the paper's (N = 4000, f = 1e-4, Δt = 0.05,
/// 10 + 10 cycles, frictionless packings) by what `bench accuracy` measures
/// within the spread between packings: G′ does not depend on f up to 1e-3
/// and needs 1 + 2 cycles (the `quick` preset); G″ grows with f above 1e-4
/// (the dashpots' share) and needs the `standard` preset's 5 + 5.
pub fn comparability(
    grains: usize,
    frequency: f64,
    dt: f64,
    warmup_cycles: u32,
    cycles: u32,
    preparation: Option<super::prepare::Preparation>,
) -> Comparability {
    let quick = Preset::Quick.settings();
    let standard = Preset::Standard.settings();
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
        why
    };
    let (storage, loss) = (short_of(quick), short_of(standard));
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
        let c = comparability(4000, paper.frequency, 0.05, 10, 10, free);
        assert_eq!(
            c,
            Comparability {
                storage: Ok(()),
                loss: Ok(())
            }
        );
        let st = s(Preset::Standard);
        let c = comparability(4000, st.frequency, 0.05, st.warmup_cycles, st.cycles, free);
        assert!(c.storage.is_ok() && c.loss.is_ok());
        let q = s(Preset::Quick);
        let c = comparability(4000, q.frequency, 0.05, q.warmup_cycles, q.cycles, free);
        assert!(c.storage.is_ok());
        assert!(c.loss.unwrap_err().contains("f = 1e-3"));
        // The default scene: a demonstration.
        let c = comparability(1000, 1e-3, 0.05, 2, 4, free);
        assert!(c.storage.unwrap_err().contains("N = 1000 < 4000"));
        let c = comparability(4000, 1e-4, 0.05, 10, 10, Some(Preparation::Frictional));
        assert!(c.storage.unwrap_err().contains("frictional preparation"));
    }
}
