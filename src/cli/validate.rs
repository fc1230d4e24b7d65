//! `granrheo validate`: the paper's invariances measured at its pressure
//! P̂ = 1e-3 for γ0/P̂ = 0.1, 1 and 10 on several packings. G′ and G″
//! against N, μ and f, each as a ratio to a baseline with its error bar, and
//! PASS or FAIL where the paper makes the claim. Runs and packings are
//! cached (`super::campaign`), so the command resumes where it stopped.
//! Writes `validation.md`, `validation.csv` and `figures/` into `--out`.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::Args;

use super::campaign::{Campaign, Numerics, Outcome, RunKey, RunResult, mean_sd};
use super::plot::{Figure, Series, figure};
use super::prepare::PreparationArg;
use crate::protocol::prepare::Preparation;
use crate::sim::params::SimParams;

/// Flags of `validate`.
#[derive(Debug, Args)]
pub struct ValidateArgs {
    /// Output folder (the report, and the cached runs and packings).
    #[arg(long, default_value = "validation")]
    pub out: PathBuf,
    /// Where runs and packings are cached (default: --out). A `bench
    /// accuracy` folder shares its runs: the first cycles of its longer runs
    /// are these runs.
    #[arg(long)]
    pub cache: Option<PathBuf>,
    /// The small scale CI runs (N = 400, about a minute on two cores)
    /// instead of the paper's (N up to 16000, hours).
    #[arg(long)]
    pub quick: bool,
    /// Friction while the packings are made (frictional only to see the
    /// invariances fail).
    #[arg(long, value_enum, default_value_t = PreparationArg::Frictionless)]
    pub preparation: PreparationArg,
    /// The series to run: any of N, mu, f (default: all three).
    #[arg(long, value_enum, value_delimiter = ',')]
    pub series: Vec<Variable>,
    /// Packings (seeds 1..=S) per point (default: 3).
    #[arg(long)]
    pub seeds: Option<u64>,
    /// Runs at once, each on one thread (0 = one per core).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Only print the runs that would be computed.
    #[arg(long)]
    pub dry_run: bool,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// How one modulus is measured: drive frequency and cycles.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Setting {
    frequency: f64,
    warmup: u32,
    cycles: u32,
}

/// The paper's range of a claim, inclusive.
type Range = (f64, f64);

/// What is run and which claims are checked.
struct Scale {
    name: &'static str,
    /// The series run and reported.
    series: Vec<Variable>,
    pressure: f64,
    /// γ0/P̂ of the state points.
    ratios: Vec<f64>,
    /// Smaller γ0/P̂ run for the μ series only: where contacts stick at
    /// every μ, the paper's μ claim is tested apart from sliding.
    stick_ratios: Vec<f64>,
    seeds: u64,
    /// Baseline N and μ.
    grains: usize,
    friction: f64,
    /// How G′ is measured in the N and μ series (fast: G′ does not depend
    /// on f), and how G″ is (f = 1e-4: G″ does).
    storage: Setting,
    loss: Setting,
    grains_list: Vec<usize>,
    friction_list: Vec<f64>,
    /// The f series runs at these f with `loss`'s cycles; its baseline is
    /// `loss.frequency`.
    frequency_list: Vec<f64>,
    /// Where each claim is checked (None: reported only).
    claim_grains: Option<Range>,
    claim_friction: Option<Range>,
    /// The μ claim only where contacts stick: at a slip parameter
    /// χ = (γ0/P̂)(k_t/k_n)/μ at most this (None: wherever the paper says).
    friction_stick_limit: Option<f64>,
    claim_frequency: Option<Range>,
}

impl Scale {
    /// The paper's checks at the paper's sizes. G′ with the `quick` preset's
    /// settings, G″ at the paper's f with the same cycles.
    fn full() -> Self {
        Self {
            name: "full",
            series: Variable::ALL.to_vec(),
            pressure: 1e-3,
            ratios: vec![0.1, 1.0, 10.0],
            stick_ratios: vec![0.01],
            seeds: 3,
            grains: 4000,
            friction: 1.0,
            storage: Setting {
                frequency: 1e-3,
                warmup: 1,
                cycles: 2,
            },
            loss: Setting {
                frequency: 1e-4,
                warmup: 1,
                cycles: 2,
            },
            grains_list: vec![1000, 2000, 4000, 8000, 16000],
            friction_list: vec![0.0, 0.01, 0.1, 1.0],
            frequency_list: vec![1e-4, 3e-4, 1e-3],
            claim_grains: Some((4000.0, 20000.0)),
            claim_friction: Some((0.01, 1.0)),
            friction_stick_limit: None,
            claim_frequency: Some((4e-5, 1e-3)),
        }
    }

    /// A minute on two cores: N = 400, where the walls' compliance makes G′
    /// depend on N (so N is reported only), f ×10 for both moduli.
    fn quick() -> Self {
        let fast = Setting {
            frequency: 1e-3,
            warmup: 1,
            cycles: 2,
        };
        Self {
            name: "quick",
            series: Variable::ALL.to_vec(),
            pressure: 1e-3,
            ratios: vec![0.01, 0.1, 1.0],
            stick_ratios: Vec::new(),
            seeds: 3,
            grains: 400,
            friction: 1.0,
            storage: fast,
            loss: fast,
            grains_list: vec![400, 800],
            friction_list: vec![0.0, 0.1, 1.0],
            frequency_list: vec![3e-4, 1e-3],
            claim_grains: None,
            claim_friction: Some((0.01, 1.0)),
            friction_stick_limit: Some(0.1),
            claim_frequency: Some((3e-4, 1e-3)),
        }
    }

    /// The γ0/P̂ of a series, ascending (the μ series has them all).
    fn ratios(&self, v: Variable) -> Vec<f64> {
        let mut r = self.ratios.clone();
        if v == Variable::Friction {
            r.extend(&self.stick_ratios);
        }
        r.sort_by(f64::total_cmp);
        r.dedup();
        r
    }

    fn key(
        &self,
        prep: Preparation,
        ratio: f64,
        n: usize,
        mu: f64,
        s: Setting,
        seed: u64,
    ) -> RunKey {
        RunKey {
            pressure: self.pressure,
            friction: mu,
            preparation: prep,
            strain_amplitude: ratio * self.pressure,
            numerics: Numerics {
                grains: n,
                frequency: s.frequency,
                dt: SimParams::default().numerics.dt,
                skin: SimParams::default().numerics.skin,
            },
            seed,
            cycles: s.warmup + s.cycles,
            samples_per_cycle: 200,
            preceding: Vec::new(),
        }
    }
}

/// A series varies one thing.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Variable {
    /// The number of grains.
    #[value(name = "N")]
    Grains,
    /// The friction coefficient.
    #[value(name = "mu")]
    Friction,
    /// The drive frequency.
    #[value(name = "f")]
    Frequency,
}

impl Variable {
    const ALL: [Variable; 3] = [Variable::Grains, Variable::Friction, Variable::Frequency];

    fn name(self) -> &'static str {
        match self {
            Variable::Grains => "N",
            Variable::Friction => "mu",
            Variable::Frequency => "f",
        }
    }

    fn symbol(self) -> &'static str {
        match self {
            Variable::Grains => "N",
            Variable::Friction => "μ",
            Variable::Frequency => "f",
        }
    }
}

/// The paper's definitions of the moduli.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Modulus {
    Storage,
    Loss,
}

impl Modulus {
    fn name(self) -> &'static str {
        match self {
            Modulus::Storage => "G'",
            Modulus::Loss => "G''",
        }
    }

    fn symbol(self) -> &'static str {
        match self {
            Modulus::Storage => "G′",
            Modulus::Loss => "G″",
        }
    }

    /// Index in [`RunResult::moduli`].
    fn index(self) -> usize {
        match self {
            Modulus::Storage => 0,
            Modulus::Loss => 1,
        }
    }
}

/// The packing-to-packing statistics of one modulus at one setting.
#[derive(Clone, Copy, Debug)]
struct Stat {
    mean: f64,
    sd: f64,
    n: usize,
}

impl Stat {
    fn of(values: &[f64]) -> Option<Self> {
        (!values.is_empty()).then(|| {
            let (mean, sd) = mean_sd(values);
            Self {
                mean,
                sd,
                n: values.len(),
            }
        })
    }
}

/// What a row concludes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Verdict {
    Pass,
    Fail,
    /// Outside the range of the paper's claim: reported only.
    Info,
    /// The baseline itself.
    Baseline,
    /// Not all runs are there.
    Missing,
}

impl Verdict {
    fn name(self) -> &'static str {
        match self {
            Verdict::Pass => "PASS",
            Verdict::Fail => "FAIL",
            Verdict::Info => "info",
            Verdict::Baseline => "baseline",
            Verdict::Missing => "missing",
        }
    }
}

/// One row of the report: a modulus at one value of the variable, against
/// the baseline.
#[derive(Clone, Debug)]
struct Check {
    variable: Variable,
    value: f64,
    modulus: Modulus,
    ratio_point: f64,
    /// μ of the point.
    mu: f64,
    setting: Setting,
    measured: Option<Stat>,
    /// Mean sliding fraction and contacts per grain there.
    contacts: Option<(f64, f64)>,
    baseline: Option<Stat>,
    /// What the paper expects of measured/baseline.
    expected: f64,
    ratio: f64,
    /// Standard error of the ratio (spread between packings / √n, propagated).
    ratio_error: f64,
    /// The spread between packings of the ratio of single-packing values.
    spread: f64,
    verdict: Verdict,
}

/// Every run of a scale, with the (variable, value, modulus) it serves.
fn keys(scale: &Scale, prep: Preparation) -> Vec<RunKey> {
    let mut out = Vec::new();
    for &v in &scale.series {
        for value in values(scale, v) {
            for m in [Modulus::Storage, Modulus::Loss] {
                for ratio in scale.ratios(v) {
                    for seed in 1..=scale.seeds {
                        let (n, mu, s) = point(scale, v, value, m);
                        let key = scale.key(prep, ratio, n, mu, s, seed);
                        // Series and moduli share runs (the baselines, G′ and
                        // G″ from one setting): each is listed once.
                        if !out.contains(&key) {
                            out.push(key);
                        }
                    }
                }
            }
        }
    }
    out
}

fn values(scale: &Scale, v: Variable) -> Vec<f64> {
    match v {
        Variable::Grains => scale.grains_list.iter().map(|&n| n as f64).collect(),
        Variable::Friction => scale.friction_list.clone(),
        Variable::Frequency => scale.frequency_list.clone(),
    }
}

/// N, μ and setting of a modulus at one value of the variable.
fn point(scale: &Scale, v: Variable, value: f64, m: Modulus) -> (usize, f64, Setting) {
    let setting = match m {
        Modulus::Storage => scale.storage,
        Modulus::Loss => scale.loss,
    };
    match v {
        Variable::Grains => (value as usize, scale.friction, setting),
        Variable::Friction => (scale.grains, value, setting),
        Variable::Frequency => (
            scale.grains,
            scale.friction,
            Setting {
                frequency: value,
                ..scale.loss
            },
        ),
    }
}

/// The baseline value of a variable.
fn baseline(scale: &Scale, v: Variable) -> f64 {
    match v {
        Variable::Grains => scale.grains as f64,
        Variable::Friction => scale.friction,
        Variable::Frequency => scale.loss.frequency,
    }
}

/// What the paper says of the ratio, and whether it says it at this value:
/// independent of N, μ and (G′) f within its ranges; G″ ∝ f at small
/// strain (G″/k_n ∝ Ω̂ ξ̂_n), at the smallest γ0/P̂ of the scale.
fn claim(scale: &Scale, v: Variable, value: f64, m: Modulus, ratio_point: f64) -> (f64, bool) {
    let inside = |r: Option<Range>| r.is_some_and(|(lo, hi)| value >= lo && value <= hi);
    match (v, m) {
        (Variable::Grains, _) => (1.0, inside(scale.claim_grains)),
        (Variable::Friction, _) => {
            let sticks = scale
                .friction_stick_limit
                .is_none_or(|limit| slip_parameter(ratio_point, value) <= limit);
            (1.0, inside(scale.claim_friction) && sticks)
        }
        (Variable::Frequency, Modulus::Storage) => (1.0, inside(scale.claim_frequency)),
        (Variable::Frequency, Modulus::Loss) => {
            let smallest = scale.ratios(v)[0];
            (
                value / scale.loss.frequency,
                inside(scale.claim_frequency) && ratio_point == smallest,
            )
        }
    }
}

/// The modulus over the packings at one point, and their mean sliding
/// fraction and coordination.
/// χ = (γ0/P̂)(k_t/k_n)/μ: a contact loaded by the strain γ0 over a
/// diameter carries k_t γ0 d tangentially against μ f_n ≈ μ P̂ d, so it
/// slides where χ ≳ 1. The sliding fraction and the μ-dependence of the
/// moduli are functions of it (validation report).
fn slip_parameter(ratio: f64, mu: f64) -> f64 {
    let m = SimParams::default().material;
    ratio * (m.tangential_stiffness / m.normal_stiffness) / mu
}

fn stat(
    results: &[RunResult],
    scale: &Scale,
    prep: Preparation,
    ratio: f64,
    (n, mu, s): (usize, f64, Setting),
    m: Modulus,
) -> Option<(Stat, Option<(f64, f64)>)> {
    let mut values = Vec::new();
    let mut contacts = Vec::new();
    for seed in 1..=scale.seeds {
        let key = scale.key(prep, ratio, n, mu, s, seed);
        let r = results.iter().find(|r| r.key == key)?;
        values.push(r.moduli(s.warmup, s.cycles)?[m.index()]);
        contacts.extend(r.contacts(s.warmup, s.cycles));
    }
    let contacts = (contacts.len() == values.len()).then(|| {
        let k = contacts.len() as f64;
        let (sl, z) = contacts
            .iter()
            .fold((0.0, 0.0), |(a, b), &(x, y)| (a + x, b + y));
        (sl / k, z / k)
    });
    Some((Stat::of(&values)?, contacts))
}

fn checks(scale: &Scale, prep: Preparation, results: &[RunResult]) -> Vec<Check> {
    let mut out = Vec::new();
    for &v in &scale.series {
        let base_value = baseline(scale, v);
        for m in [Modulus::Storage, Modulus::Loss] {
            for ratio_point in scale.ratios(v) {
                let base_point = point(scale, v, base_value, m);
                let base = stat(results, scale, prep, ratio_point, base_point, m).map(|s| s.0);
                for value in values(scale, v) {
                    let here = point(scale, v, value, m);
                    let at = stat(results, scale, prep, ratio_point, here, m);
                    let measured = at.map(|s| s.0);
                    let (expected, claimed) = claim(scale, v, value, m, ratio_point);
                    let mut c = Check {
                        variable: v,
                        value,
                        modulus: m,
                        ratio_point,
                        mu: here.1,
                        setting: here.2,
                        measured,
                        contacts: at.and_then(|s| s.1),
                        baseline: base,
                        expected,
                        ratio: f64::NAN,
                        ratio_error: f64::NAN,
                        spread: f64::NAN,
                        verdict: Verdict::Missing,
                    };
                    if let (Some(x), Some(b)) = (measured, base) {
                        let r = x.mean / b.mean;
                        let rel = |s: Stat| s.sd / s.mean.abs();
                        let spread = r.abs() * rel(x).hypot(rel(b));
                        c.ratio = r;
                        c.spread = spread;
                        c.ratio_error = r.abs()
                            * (rel(x) / (x.n as f64).sqrt()).hypot(rel(b) / (b.n as f64).sqrt());
                        c.verdict = if value == base_value {
                            Verdict::Baseline
                        } else if !claimed {
                            Verdict::Info
                        } else if (r - expected).abs() <= spread {
                            Verdict::Pass
                        } else {
                            Verdict::Fail
                        };
                    }
                    out.push(c);
                }
            }
        }
    }
    out
}

/// Runs the validation.
pub fn run(a: ValidateArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        a.threads <= 1024,
        "invalid --threads: must be in [0, 1024] (got {})",
        a.threads
    );
    let mut scale = if a.quick {
        Scale::quick()
    } else {
        Scale::full()
    };
    if !a.series.is_empty() {
        scale.series = Variable::ALL
            .into_iter()
            .filter(|v| a.series.contains(v))
            .collect();
    }
    if let Some(seeds) = a.seeds {
        anyhow::ensure!(
            (2..=100).contains(&seeds),
            "invalid --seeds: must be in [2, 100] (two at least, for a spread between packings; got {seeds})"
        );
        scale.seeds = seeds;
    }
    let prep = Preparation::from(a.preparation);
    let keys = keys(&scale, prep);
    let campaign = Campaign {
        dir: a.cache.as_deref().unwrap_or(&a.out),
        jobs: a.threads,
        quiet: a.quiet,
    };
    if a.dry_run {
        let todo = campaign.todo(&keys);
        // An empty f64 sum is −0.0, which would print as "-0.00e0".
        let work = 0.0 + todo.iter().map(RunKey::grain_steps).sum::<f64>();
        errln!("{} runs to compute ({:.2e} grain-steps)", todo.len(), work);
        for k in &todo {
            errln!("  {} ({:.2e} grain-steps)", k.file_name(), k.grain_steps());
        }
        return Ok(());
    }
    let stop = super::stop_on_ctrl_c();
    let started = std::time::Instant::now();
    let Outcome {
        results,
        missing,
        error,
    } = campaign.run(&keys, &stop)?;
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let checks = checks(&scale, prep, &results);
    let seconds: f64 = results.iter().flat_map(|r| &r.seconds).sum();
    write_csv(&a.out, &checks)?;
    write_markdown(
        &a.out,
        &scale,
        prep,
        &checks,
        seconds,
        started.elapsed().as_secs_f64(),
    )?;
    write_figures(&a.out, &scale, &checks)?;
    if let Some(e) = error {
        return Err(e);
    }
    anyhow::ensure!(
        missing == 0,
        "interrupted: {missing} runs not computed (the report holds what was); rerun to continue"
    );
    let failed: Vec<&Check> = checks
        .iter()
        .filter(|c| c.verdict == Verdict::Fail)
        .collect();
    let passed = checks.iter().filter(|c| c.verdict == Verdict::Pass).count();
    if !a.quiet {
        outln!(
            "{passed} checks PASS, {} FAIL; report in {}",
            failed.len(),
            a.out.join("validation.md").display()
        );
    }
    if let Some(c) = failed.first() {
        anyhow::bail!(
            "{} of {} checks FAIL, first: {} at {} = {} (γ0/P̂ = {}): ratio {:.3} ± {:.3}, expected {} within {:.3}",
            failed.len(),
            failed.len() + passed,
            c.modulus.name(),
            c.variable.name(),
            c.value,
            c.ratio_point,
            c.ratio,
            c.ratio_error,
            c.expected,
            c.spread
        );
    }
    Ok(())
}

fn write_csv(out: &Path, checks: &[Check]) -> anyhow::Result<()> {
    let mut s = String::from(
        "variable,value,modulus,gamma0_over_P,frequency,warmup_cycles,cycles,mean,sd,seeds,baseline_mean,baseline_sd,ratio,ratio_error,spread,expected,verdict,sliding_fraction,coordination,slip_parameter\n",
    );
    for c in checks {
        let (m, sd, n) = c
            .measured
            .map_or((f64::NAN, f64::NAN, 0), |x| (x.mean, x.sd, x.n));
        let (bm, bsd) = c.baseline.map_or((f64::NAN, f64::NAN), |x| (x.mean, x.sd));
        let (sl, z) = c.contacts.unwrap_or((f64::NAN, f64::NAN));
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{m},{sd},{n},{bm},{bsd},{},{},{},{},{},{sl},{z},{}",
            c.variable.name(),
            c.value,
            c.modulus.name(),
            c.ratio_point,
            c.setting.frequency,
            c.setting.warmup,
            c.setting.cycles,
            c.ratio,
            c.ratio_error,
            c.spread,
            c.expected,
            c.verdict.name(),
            slip_parameter(c.ratio_point, c.mu)
        );
    }
    super::output::write_atomic(out, "validation.csv", &s)
}

fn claim_text(scale: &Scale, v: Variable) -> String {
    let range = |r: Option<Range>, unit: &str| match r {
        Some((lo, hi)) => format!("checked for {lo}{unit} ≤ {} ≤ {hi}{unit}", v.symbol()),
        None => "reported only at this scale".to_owned(),
    };
    match v {
        Variable::Grains => format!(
            "The paper: G′ and G″ are independent of N for 4000 ≤ N ≤ 20000 ({}).",
            range(scale.claim_grains, "")
        ),
        Variable::Friction => format!(
            "The paper: G′ and G″ are basically independent of μ for 0.01 ≤ μ ≤ 1; μ = 0 (frictionless) is shown for comparison ({}{}). χ = (γ0/P̂)(k_t/k_n)/μ is the slip parameter: contacts slide where χ ≳ 1.",
            range(scale.claim_friction, ""),
            scale
                .friction_stick_limit
                .map_or(String::new(), |x| format!(
                    ", where contacts stick: χ ≤ {x}"
                ))
        ),
        Variable::Frequency => format!(
            "The paper: G′ does not depend on f, and at small strain G″/k_n ∝ Ω̂ ξ̂_n, so G″ grows as f (checked at the smallest γ0/P̂; {}).",
            range(scale.claim_frequency, "")
        ),
    }
}

fn num(v: f64) -> String {
    if !v.is_finite() {
        "–".into()
    } else {
        format!("{v:.3}")
    }
}

fn write_markdown(
    out: &Path,
    scale: &Scale,
    prep: Preparation,
    checks: &[Check],
    cpu_seconds: f64,
    wall_seconds: f64,
) -> anyhow::Result<()> {
    let mut s = String::new();
    let count = |v: Verdict| checks.iter().filter(|c| c.verdict == v).count();
    let _ = writeln!(s, "# Validation against the paper's invariances\n");
    let _ = writeln!(
        s,
        "Made by `granrheo validate{}` (granrheo {}). Scale `{}`: P̂ = {:e}, γ0/P̂ = {}, seeds 1–{} (one packing each), {} preparation. Baseline N = {}, μ = {}. G′ is measured at f = {:e} with {} + {} cycles, G″ at f = {:e} with {} + {} cycles; the f series uses the G″ cycles at every f. Δt = 0.05, 200 samples per cycle.\n",
        if scale.name == "quick" {
            " --quick"
        } else {
            ""
        },
        crate::VERSION,
        scale.name,
        scale.pressure,
        {
            let list = |r: &[f64]| {
                r.iter()
                    .map(|r| r.to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            };
            if scale.stick_ratios.is_empty() {
                list(&scale.ratios)
            } else {
                format!(
                    "{} ({} in the μ series only, where contacts stick)",
                    list(&scale.ratios(Variable::Friction)),
                    list(&scale.stick_ratios)
                )
            }
        },
        scale.seeds,
        prep,
        scale.grains,
        scale.friction,
        scale.storage.frequency,
        scale.storage.warmup,
        scale.storage.cycles,
        scale.loss.frequency,
        scale.loss.warmup,
        scale.loss.cycles,
    );
    let _ = writeln!(
        s,
        "Each row is the mean over the packings of a modulus divided by the baseline's. The error bar is the standard error of that ratio (the packing-to-packing standard deviation over √n, both propagated). **PASS** when the ratio differs from what the paper states by less than the spread between packings (the standard deviation of the ratio of two single-packing values); **FAIL** otherwise; *info* outside the range of the paper's claim.\n"
    );
    let _ = writeln!(
        s,
        "**{} PASS, {} FAIL**, {} info, {} missing. Runs: {:.0} s on one core in all, {:.0} s of wall time in this invocation.\n",
        count(Verdict::Pass),
        count(Verdict::Fail),
        count(Verdict::Info),
        count(Verdict::Missing),
        cpu_seconds,
        wall_seconds
    );
    for &v in &scale.series {
        let _ = writeln!(s, "## Against {}\n\n{}\n", v.symbol(), claim_text(scale, v));
        let _ = writeln!(
            s,
            "| {} | modulus | γ0/P̂ | χ | mean | baseline | ratio ± error | spread | expected | verdict | sliding | z |\n|---|---|---|---|---|---|---|---|---|---|---|---|",
            v.symbol()
        );
        for c in checks.iter().filter(|c| c.variable == v) {
            let mean = c.measured.map_or("–".into(), |x| format!("{:.4e}", x.mean));
            let base = c.baseline.map_or("–".into(), |x| format!("{:.4e}", x.mean));
            let (sl, z) = c.contacts.unwrap_or((f64::NAN, f64::NAN));
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} | {mean} | {base} | {} ± {} | {} | {} | {} | {} | {} |",
                c.value,
                c.modulus.symbol(),
                c.ratio_point,
                num(slip_parameter(c.ratio_point, c.mu)),
                num(c.ratio),
                num(c.ratio_error),
                num(c.spread),
                num(c.expected),
                match c.verdict {
                    Verdict::Pass | Verdict::Fail => format!("**{}**", c.verdict.name()),
                    other => other.name().to_owned(),
                },
                num(sl),
                num(z)
            );
        }
        let _ = writeln!(
            s,
            "\n![{} series](figures/validation_{}.png)\n",
            v.symbol(),
            v.name()
        );
        if v == Variable::Friction {
            let _ = writeln!(
                s,
                "![the μ series against χ](figures/validation_slip.png)\n"
            );
        }
    }
    super::output::write_atomic(out, "validation.md", &s)
}

/// The rows of one curve of a figure: one modulus at one γ0/P̂ along a
/// series, those with a ratio and a value a log axis can show (μ > 0).
fn series_rows(checks: &[Check], v: Variable, m: Modulus, ratio_point: f64) -> Vec<&Check> {
    checks
        .iter()
        .filter(|c| {
            c.variable == v
                && c.modulus == m
                && c.ratio_point == ratio_point
                && c.ratio.is_finite()
                && c.value > 0.0
        })
        .collect()
}

/// The μ series against the slip parameter χ: where the moduli's
/// dependence on μ is a function of χ alone, the curves of every γ0/P̂ fall
/// on one.
fn slip_figure(dir: &Path, scale: &Scale, checks: &[Check]) -> anyhow::Result<()> {
    let mut series = Vec::new();
    for m in [Modulus::Storage, Modulus::Loss] {
        for ratio_point in scale.ratios(Variable::Friction) {
            let rows = series_rows(checks, Variable::Friction, m, ratio_point);
            if rows.is_empty() {
                continue;
            }
            series.push(Series {
                name: format!("{}, γ0/P = {ratio_point}", m.symbol()),
                points: rows
                    .iter()
                    .map(|c| (slip_parameter(c.ratio_point, c.mu), c.ratio))
                    .collect(),
                line: false,
                marks: true,
                y_err: rows.iter().map(|c| c.ratio_error).collect(),
            });
        }
    }
    if series.is_empty() {
        return Ok(());
    }
    figure(
        dir,
        "validation_slip",
        &Figure {
            title: &format!(
                "G′, G″ over their value at μ = {} against χ = (γ0/P)(k_t/k_n)/μ",
                scale.friction
            ),
            x_label: "χ",
            y_label: "ratio to μ = 1",
            log_x: true,
            log_y: true,
            square: false,
        },
        &series,
    )
}

fn write_figures(out: &Path, scale: &Scale, checks: &[Check]) -> anyhow::Result<()> {
    let dir = out.join("figures");
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    for &v in &scale.series {
        let mut series = Vec::new();
        for m in [Modulus::Storage, Modulus::Loss] {
            for ratio_point in scale.ratios(v) {
                let rows = series_rows(checks, v, m, ratio_point);
                if rows.is_empty() {
                    continue;
                }
                series.push(Series {
                    name: format!("{}, γ0/P = {ratio_point}", m.symbol()),
                    points: rows.iter().map(|c| (c.value, c.ratio)).collect(),
                    line: true,
                    marks: true,
                    y_err: rows.iter().map(|c| c.ratio_error).collect(),
                });
            }
        }
        if series.is_empty() {
            continue;
        }
        if v == Variable::Friction {
            slip_figure(&dir, scale, checks)?;
        }
        let title = format!(
            "G′ and G″ against {} (ratio to {} = {}){}",
            v.symbol(),
            v.symbol(),
            baseline(scale, v),
            if v == Variable::Friction {
                "; μ = 0 in the table"
            } else {
                ""
            }
        );
        figure(
            &dir,
            &format!("validation_{}", v.name()),
            &Figure {
                title: &title,
                x_label: v.symbol(),
                y_label: "ratio to the baseline",
                log_x: true,
                log_y: false,
                square: false,
            },
            &series,
        )?;
    }
    Ok(())
}
