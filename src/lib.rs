//! granrheo: a virtual oscillatory rheometer for frictional granular matter.
//!
//! Data flows `sim` (pure engine) → `protocol` (preparation, measurement,
//! checkpoints, scenes) → `stream` (the simulation thread, its commands,
//! events and frames) → front ends (`gui`, `record`, `cli`). Nothing in
//! `sim`, `protocol` or `stream` imports a front end.
//!
//! # Units
//! Reduced units throughout (docs/model.md): lengths in d0 (largest grain
//! diameter), masses in m0 (mass of the largest grain), forces in k_n d0,
//! time in sqrt(m0/k_n); 2D stresses and moduli in k_n.
//!
//! # Determinism contract
//! f64 physics; for a given input the state after any number of steps is
//! bitwise identical for any rayon thread count and across a checkpoint
//! round trip. Pair forces are never summed in a thread-dependent order
//! (ARCHITECTURE.md, "Determinism and parallelism").

/// `println!` that never panics, for lines that report progress: a reader
/// that left early (`granrheo … | head -1`) closes the pipe, and the job
/// goes on writing its files. Other write errors are reported on stderr;
/// the results on disk are what counts.
macro_rules! outln {
    ($($arg:tt)*) => {
        $crate::write_stdout(format_args!("{}\n", format_args!($($arg)*)))
    };
}

/// `print!` that never panics (see `outln!`).
macro_rules! out {
    ($($arg:tt)*) => {
        $crate::write_stdout(format_args!($($arg)*))
    };
}

/// A line that *is* the command's result (a JSON report, a listing):
/// `io::Result`, so that a failed write (a full disk) fails the command.
/// A reader that left early is still no error.
macro_rules! result_line {
    ($($arg:tt)*) => {
        $crate::write_result(format_args!("{}\n", format_args!($($arg)*)))
    };
}

/// `eprintln!` that never panics: a closed stderr loses the line, not the
/// job. Exported for the binary's own error line.
#[doc(hidden)]
#[macro_export]
macro_rules! errln {
    ($($arg:tt)*) => {
        $crate::write_stderr(format_args!("{}\n", format_args!($($arg)*)))
    };
}

pub mod cli;
#[cfg(feature = "gui")]
pub mod gui;
pub mod protocol;
#[cfg(feature = "record")]
pub mod record;
pub mod sim;
pub mod stream;

/// The built-in default scene (`assets/scenes/default.toml`), used when no
/// scene file is given.
pub const DEFAULT_SCENE: &str = include_str!("../assets/scenes/default.toml");

/// The crate version, written into checkpoints and summaries.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");

/// Writes to stdout for `outln!`/`out!`: a closed pipe is not an error.
#[doc(hidden)]
pub fn write_stdout(args: std::fmt::Arguments<'_>) {
    if let Err(e) = write_result(args) {
        write_stderr(format_args!("warning: writing to stdout: {e}\n"));
    }
}

/// Writes to stdout for `result_line!`: any error but a closed pipe.
#[doc(hidden)]
pub fn write_result(args: std::fmt::Arguments<'_>) -> std::io::Result<()> {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    match out.write_fmt(args).and_then(|()| out.flush()) {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        r => r,
    }
}

/// Writes to stderr for `errln!`, ignoring failure (nowhere left to report it).
#[doc(hidden)]
pub fn write_stderr(args: std::fmt::Arguments<'_>) {
    use std::io::Write;
    let _ = std::io::stderr().lock().write_fmt(args);
}
