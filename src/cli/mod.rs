//! The command line: `prepare`, `run`, `record`, `serve`, `view`, `sweep`, `plot`,
//! `validate`, `bench`.
//! Parsing and output only; the work is done by `protocol`, `stream` and the front ends.

mod accuracy;
mod bench;
mod campaign;
mod feed;
mod output;
mod plot;
mod plot_run;
pub(crate) mod prepare;
#[cfg(feature = "record")]
mod record;
mod run;
mod steps;
mod sweep;
mod trajectory;
mod validate;
#[cfg(feature = "gui")]
mod view;

use clap::{Parser, Subcommand};

/// A virtual oscillatory rheometer for frictional granular matter.
#[derive(Debug, Parser)]
#[command(name = "granrheo", version, about)]
pub struct Cli {
    /// What to do (default: `run` on the built-in default scene).
    #[command(subcommand)]
    pub command: Option<Command>,
}

impl Cli {
    /// Parses the process's arguments, with a value that reads as a
    /// negative number taken as a value (so that `--seconds -0.5` reaches
    /// the flag's range check instead of being read as an unknown flag).
    pub fn try_parse_args() -> Result<Self, clap::Error> {
        use clap::{CommandFactory, FromArgMatches};
        let cmd = allow_negative_numbers(Self::command());
        Self::from_arg_matches(&cmd.try_get_matches()?)
    }
}

/// `cmd` and all its subcommands with negative numbers allowed as values.
fn allow_negative_numbers(cmd: clap::Command) -> clap::Command {
    let names: Vec<String> = cmd
        .get_subcommands()
        .map(|s| s.get_name().to_owned())
        .collect();
    names
        .into_iter()
        .fold(cmd.allow_negative_numbers(true), |c, n| {
            c.mut_subcommand(n, allow_negative_numbers)
        })
}

/// Subcommands.
// Parsed once per process: the size of its largest variant costs nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Prepare a packing at constant pressure and save it as a checkpoint.
    Prepare(prepare::PrepareArgs),
    /// Measure a state point (shear at constant pressure: moduli, loops,
    /// fabric), or integrate a scene of explicit grains and dump its state.
    Run(run::RunArgs),
    /// Measure a state point and record it for the Rerun viewer (`.rrd`,
    /// a spawned viewer, or a running one).
    #[cfg(feature = "record")]
    Record(record::RecordArgs),
    /// Measure a state point and serve it live to the Rerun web viewer on
    /// 127.0.0.1.
    #[cfg(feature = "record")]
    Serve(record::ServeArgs),
    /// The live desktop panel: watch and steer the rheometer.
    #[cfg(feature = "gui")]
    View(view::ViewArgs),
    /// Performance benchmarks.
    Bench(bench::BenchArgs),
    /// Run every point of a sweep plan (resumable), or merge sweep folders.
    Sweep(sweep::SweepArgs),
    /// Figures and fits (scaling collapse, G'_res, loops, fabric) of a sweep.
    Plot(plot::PlotArgs),
    /// Measure the paper's invariances (G′, G″ against N, μ, f) and write a
    /// report with PASS/FAIL against the spread between packings.
    Validate(validate::ValidateArgs),
}

/// Deprecated flag names, accepted with a note until 0.4, whose current
/// names give one name one meaning in every subcommand: (subcommand path,
/// deprecated name, current name).
pub const RENAMED_FLAGS: [(&[&str], &str, &str); 4] = [
    (&["prepare"], "--out", "--packing"),
    (&["run"], "--record", "--save"),
    (&["bench", "accuracy"], "--jobs", "--threads"),
    (
        &["bench", "accuracy"],
        "--reference-warmup",
        "--reference-warmup-cycles",
    ),
];

/// The notes for deprecated flag names among `args` (the process's arguments
/// after the program name), one line each.
pub fn deprecation_notes(args: &[String]) -> Vec<String> {
    let mut notes = Vec::new();
    for (path, old, new) in RENAMED_FLAGS {
        let in_subcommand = args.len() > path.len() && args.iter().zip(path).all(|(a, p)| a == p);
        let used = args
            .iter()
            .skip(path.len())
            .any(|a| a == old || a.starts_with(&format!("{old}=")));
        if in_subcommand && used {
            notes.push(format!(
                "note: {old} of `granrheo {}` is now {new} (the old name is accepted until 0.4)",
                path.join(" ")
            ));
        }
    }
    notes
}

/// Runs a parsed command line inside a rayon pool of the requested size.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Some(Command::Prepare(a)) => prepare::run(a),
        Some(Command::Run(a)) => run::run(a),
        #[cfg(feature = "record")]
        Some(Command::Record(a)) => record::record(a),
        #[cfg(feature = "record")]
        Some(Command::Serve(a)) => record::serve(a),
        #[cfg(feature = "gui")]
        Some(Command::View(a)) => view::run(a),
        Some(Command::Bench(a)) => bench::run(a),
        Some(Command::Sweep(a)) => sweep::run(a),
        Some(Command::Plot(a)) => plot::run(a),
        Some(Command::Validate(a)) => validate::run(a),
        None => run::run(default_run_args()?),
    }
}

/// `run`'s flags as the bare `granrheo` gets them: clap's defaults (a
/// derived `Default` misses those declared on the flags, such as `--out`,
/// and would write the results into the working directory).
fn default_run_args() -> anyhow::Result<run::RunArgs> {
    use clap::{Args, FromArgMatches};
    let cmd = run::RunArgs::augment_args(clap::Command::new("granrheo"));
    let matches = cmd.try_get_matches_from(["granrheo"])?;
    Ok(run::RunArgs::from_arg_matches(&matches)?)
}

/// A line of progress (a cycle, a point, a stage) above the bar; without a
/// terminal the bar draws nothing, and its `println` with it, so the line
/// goes to stdout as it is: a log of a piped run keeps it.
pub(crate) fn say(bar: &indicatif::ProgressBar, quiet: bool, line: String) {
    if quiet {
        return;
    }
    if bar.is_hidden() {
        outln!("{line}");
    } else {
        bar.println(line);
    }
}

/// Runs `f` on a rayon pool of `threads` workers (0 = all cores).
pub(crate) fn with_threads<T: Send>(
    threads: usize,
    f: impl FnOnce() -> T + Send,
) -> anyhow::Result<T> {
    Ok(thread_pool("threads", threads)?.install(f))
}

/// A rayon pool of `threads` workers (0 = all cores); `flag` names the
/// command-line flag in the refusal of a count out of range.
pub(crate) fn thread_pool(flag: &str, threads: usize) -> anyhow::Result<rayon::ThreadPool> {
    if threads > 1024 {
        anyhow::bail!("invalid --{flag}: must be in [0, 1024] (got {threads})");
    }
    Ok(rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .thread_name(|k| format!("granrheo-worker-{k}"))
        .build()?)
}

/// A thread-count flag's value: 0 means all cores.
pub(crate) fn resolve_threads(threads: usize) -> usize {
    if threads == 0 {
        crate::sim::cores()
    } else {
        threads
    }
}

/// Refuses an output that is one of the inputs (the same file by any path:
/// writing it would destroy the input, often before it is read). Paths
/// that do not exist yet cannot be an input.
pub(crate) fn refuse_overwriting_inputs(
    inputs: &[(&str, Option<&std::path::Path>)],
    outputs: &[(&str, Option<&std::path::Path>)],
) -> anyhow::Result<()> {
    for &(out_flag, out) in outputs {
        let Some(out) = out else { continue };
        for &(in_flag, input) in inputs {
            if let Some(input) = input
                && same_file(out, input)
            {
                anyhow::bail!(
                    "invalid {out_flag}: {} is the {in_flag} input and would be overwritten; give another file",
                    out.display()
                );
            }
        }
    }
    Ok(())
}

/// Whether two existing paths name the same file.
fn same_file(a: &std::path::Path, b: &std::path::Path) -> bool {
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        match (std::fs::metadata(a), std::fs::metadata(b)) {
            (Ok(x), Ok(y)) => (x.dev(), x.ino()) == (y.dev(), y.ino()),
            _ => false,
        }
    }
    #[cfg(not(unix))]
    {
        match (std::fs::canonicalize(a), std::fs::canonicalize(b)) {
            (Ok(x), Ok(y)) => x == y,
            _ => false,
        }
    }
}

/// A flag that Ctrl-C, SIGTERM or SIGHUP sets (the handler only sets it, so
/// the work polls it and stops cleanly, writing what it has: `timeout`,
/// `kill` and batch schedulers send SIGTERM).
pub(crate) fn stop_on_ctrl_c() -> std::sync::Arc<std::sync::atomic::AtomicBool> {
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let flag = stop.clone();
    ctrlc::set_handler(move || flag.store(true, std::sync::atomic::Ordering::Relaxed)).ok();
    stop
}

/// The recorder of `run --save FILE` (an error without the `record` feature).
#[cfg(feature = "record")]
pub(crate) fn record_sink(
    path: &std::path::Path,
    scene: &crate::protocol::scene::Scene,
    params: &crate::protocol::rheometer::RheometerParams,
    run: &run::RunArgs,
) -> anyhow::Result<Box<dyn crate::stream::Sink>> {
    record::file_sink(path, scene, params, run)
}

/// The recorder of `run --save FILE` (an error without the `record` feature).
#[cfg(not(feature = "record"))]
pub(crate) fn record_sink(
    _path: &std::path::Path,
    _scene: &crate::protocol::scene::Scene,
    _params: &crate::protocol::rheometer::RheometerParams,
    _run: &run::RunArgs,
) -> anyhow::Result<Box<dyn crate::stream::Sink>> {
    anyhow::bail!(
        "invalid --save: recordings need a build with the `record` feature (on by default)"
    )
}
