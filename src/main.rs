//! The `granrheo` binary: parse the command line and dispatch.

use std::process::ExitCode;

use clap::error::ErrorKind;

use granrheo::errln;

fn main() -> ExitCode {
    let cli = match granrheo::cli::Cli::try_parse_args() {
        Ok(cli) => cli,
        Err(e) => return usage_error(&e),
    };
    let args: Vec<String> = std::env::args().skip(1).collect();
    for note in granrheo::cli::deprecation_notes(&args) {
        errln!("{note}");
    }
    match granrheo::cli::run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // One line: the outermost message plus its causes.
            let mut msg = e.to_string();
            for cause in e.chain().skip(1) {
                let c = cause.to_string();
                if !msg.contains(&c) {
                    msg.push_str(": ");
                    msg.push_str(&c);
                }
            }
            // Some libraries' messages span lines (install hints): one line.
            let msg = msg.lines().map(str::trim).filter(|l| !l.is_empty());
            errln!("error: {}", msg.collect::<Vec<_>>().join(" "));
            ExitCode::from(2)
        }
    }
}

/// A command-line error as one line (clap's own message, without the usage
/// it appends), exit code 2; help and version requests print in full.
fn usage_error(e: &clap::Error) -> ExitCode {
    if matches!(
        e.kind(),
        ErrorKind::DisplayHelp
            | ErrorKind::DisplayVersion
            | ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand
    ) {
        // Printing fails only if stdout is closed; nothing to report then.
        let _ = e.print();
        // 0 for --help and --version, 2 for a help shown in place of a
        // missing subcommand.
        return ExitCode::from(u8::try_from(e.exit_code()).unwrap_or(2));
    }
    let text = e.render().to_string();
    let lines: Vec<&str> = text
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect();
    let first = lines
        .first()
        .copied()
        .unwrap_or("error: invalid command line");
    let mut line = first.strip_prefix("error: ").unwrap_or(first).to_owned();
    // "the following required arguments were not provided:" names them on
    // the next line.
    if line.ends_with(':')
        && let Some(what) = lines.get(1).filter(|l| !l.starts_with("Usage:"))
    {
        line = format!("{line} {what}");
    }
    // (Negative numbers reach their flags' parsers: `Cli::try_parse_args`.)
    let mut line = line.replace(
        "invalid digit found in string",
        "must be a whole number >= 0",
    );
    // clap's suggestions ("tip: a similar argument exists: '--pressure'")
    // stay on the line.
    let tips: Vec<&str> = lines
        .iter()
        .filter_map(|l| l.strip_prefix("tip: "))
        .collect();
    if !tips.is_empty() {
        line = format!("{line} ({})", tips.join("; "));
    }
    let possible = lines.iter().find(|l| l.starts_with("[possible values:"));
    match possible {
        Some(p) => errln!("error: {line} {p}"),
        None => errln!("error: {line} (see --help)"),
    }
    ExitCode::from(2)
}
