//! The documents cannot drift from the program: every fenced block marked
//! `sh runnable` or `python runnable` in README.md and docs/ runs, in page
//! order in one folder per page (a `<!-- docs-test: "A" => "B" -->` line
//! just above a block shrinks it to a test's size by plain text
//! replacement); every other `granrheo` command shown parses; every long
//! flag of the command line appears in docs/cli.md; and no link in them
//! points outside the repository.

// The documents show every subcommand, the front ends' included.
#![cfg(all(feature = "gui", feature = "record"))]

use std::path::{Path, PathBuf};
use std::process::Command;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The documents a user reads.
fn documents() -> Vec<PathBuf> {
    let mut out = vec![repo().join("README.md"), repo().join("ARCHITECTURE.md")];
    let mut stack = vec![repo().join("docs")];
    while let Some(dir) = stack.pop() {
        for e in std::fs::read_dir(&dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == "md") {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}

/// A runnable block: where it is, its language and its script.
struct Block {
    origin: String,
    python: bool,
    script: String,
}

fn parse_replacements(line: &str) -> Vec<(String, String)> {
    let inner = line
        .trim()
        .trim_start_matches("<!-- docs-test:")
        .trim_end_matches("-->");
    inner
        .split(';')
        .filter(|s| !s.trim().is_empty())
        .map(|pair| {
            let (a, b) = pair
                .split_once("=>")
                .unwrap_or_else(|| panic!("bad docs-test replacement {pair:?}"));
            let unquote = |s: &str| s.trim().trim_matches('"').to_owned();
            (unquote(a), unquote(b))
        })
        .collect()
}

fn runnable_blocks(path: &Path) -> Vec<Block> {
    let text = std::fs::read_to_string(path).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    let mut out = Vec::new();
    let mut k = 0;
    while k < lines.len() {
        let l = lines[k].trim();
        if l.starts_with("```sh runnable") || l.starts_with("```python runnable") {
            let replacements = if k > 0 && lines[k - 1].trim().starts_with("<!-- docs-test:") {
                parse_replacements(lines[k - 1])
            } else {
                Vec::new()
            };
            let start = k + 1;
            let mut end = start;
            while end < lines.len() && !lines[end].trim().starts_with("```") {
                end += 1;
            }
            let mut script = lines[start..end].join("\n");
            for (a, b) in &replacements {
                assert!(
                    script.contains(a.as_str()),
                    "{}:{}: docs-test replacement {a:?} not found in the block",
                    path.display(),
                    k + 1
                );
                script = script.replace(a.as_str(), b);
            }
            out.push(Block {
                origin: format!("{}:{}", path.display(), k + 1),
                python: l.starts_with("```python"),
                script,
            });
            k = end;
        }
        k += 1;
    }
    out
}

/// Commands in a script: lines that are not comments, continuations joined.
fn count_commands(script: &str) -> usize {
    let mut n = 0;
    let mut continued = false;
    for l in script.lines() {
        let t = l.trim();
        if !continued && !t.is_empty() && !t.starts_with('#') {
            n += 1;
        }
        continued = t.ends_with('\\');
    }
    n
}

#[test]
fn every_runnable_command_in_the_documents_runs() {
    let bin = PathBuf::from(env!("CARGO_BIN_EXE_granrheo"));
    let bin_dir = bin.parent().unwrap().to_owned();
    let path = format!(
        "{}:{}",
        bin_dir.display(),
        std::env::var("PATH").unwrap_or_default()
    );
    let python = std::env::var("GRANRHEO_PYTHON").unwrap_or_else(|_| "python3".into());
    let mut commands = 0;
    let mut blocks = 0;
    for doc in documents() {
        // One folder per page: a block may read what an earlier one wrote.
        let dir = tempfile::tempdir().unwrap();
        std::os::unix::fs::symlink(repo().join("assets"), dir.path().join("assets")).unwrap();
        std::fs::create_dir(dir.path().join("recordings")).unwrap();
        for b in runnable_blocks(&doc) {
            let script = b
                .script
                .replace("cargo run --release --", "granrheo")
                .replace("cargo run --release", "granrheo");
            let out = if b.python {
                Command::new(&python)
                    .args(["-c", &script])
                    .current_dir(dir.path())
                    .env("PATH", &path)
                    .output()
                    .unwrap_or_else(|e| {
                        panic!("{python} not found ({e}); scripts/test.sh installs it")
                    })
            } else {
                Command::new("bash")
                    .args(["-euo", "pipefail", "-c", &script])
                    .current_dir(dir.path())
                    .env("PATH", &path)
                    .output()
                    .unwrap()
            };
            assert!(
                out.status.success(),
                "{} failed ({}):\n{}\n--- stdout\n{}\n--- stderr\n{}",
                b.origin,
                out.status,
                script,
                String::from_utf8_lossy(&out.stdout),
                String::from_utf8_lossy(&out.stderr)
            );
            commands += if b.python { 1 } else { count_commands(&script) };
            blocks += 1;
        }
    }
    println!("docs test: {commands} commands in {blocks} runnable blocks");
    assert!(
        commands >= 10,
        "only {commands} runnable commands found: the markers were lost?"
    );
}

/// Every `granrheo` command line shown in an `sh` block, runnable or not:
/// its continuation lines joined, a trailing comment dropped.
fn shown_commands(path: &Path) -> Vec<(usize, String)> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut out = Vec::new();
    let mut in_sh = false;
    let mut pending: Option<(usize, String)> = None;
    for (k, line) in text.lines().enumerate() {
        let t = line.trim();
        if t.starts_with("```") {
            in_sh = !in_sh && t.starts_with("```sh");
            continue;
        }
        if !in_sh {
            continue;
        }
        let (start, mut cmd) = pending.take().unwrap_or((k + 1, String::new()));
        let body = t.split(" #").next().unwrap_or("").trim();
        cmd.push_str(body.trim_end_matches('\\'));
        cmd.push(' ');
        if body.ends_with('\\') {
            pending = Some((start, cmd));
        } else {
            let cmd = cmd
                .trim()
                .replace("cargo run --release --", "granrheo")
                .replace("cargo run --release", "granrheo");
            if cmd.starts_with("granrheo") {
                out.push((start, cmd));
            }
        }
    }
    out
}

/// What a shell would pass: words split at blanks, quotes removed.
fn words(cmd: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut word = String::new();
    let mut quote = None;
    for c in cmd.chars() {
        match (quote, c) {
            (None, '"' | '\'') => quote = Some(c),
            (Some(q), c) if c == q => quote = None,
            (None, c) if c.is_whitespace() => {
                if !word.is_empty() {
                    out.push(std::mem::take(&mut word));
                }
            }
            (_, c) => word.push(c),
        }
    }
    if !word.is_empty() {
        out.push(word);
    }
    out
}

#[test]
fn every_command_line_shown_in_the_documents_parses() {
    use clap::Parser;
    let mut parsed = 0;
    for doc in documents() {
        for (line, cmd) in shown_commands(&doc) {
            // Placeholders stand for what a reader fills in.
            if cmd.contains('…') || cmd.contains('<') || cmd.contains("&&") || cmd.contains('|') {
                continue;
            }
            let args = words(&cmd);
            if let Err(e) = granrheo::cli::Cli::try_parse_from(&args) {
                if matches!(
                    e.kind(),
                    clap::error::ErrorKind::DisplayHelp | clap::error::ErrorKind::DisplayVersion
                ) {
                    continue;
                }
                panic!("{}:{line}: `{cmd}` does not parse: {e}", doc.display());
            }
            parsed += 1;
        }
    }
    println!("docs test: {parsed} command lines parse");
    assert!(parsed >= 30, "only {parsed} command lines found");
}

/// Every long flag of every subcommand, by clap's own description.
fn long_flags(cmd: &clap::Command, out: &mut Vec<String>) {
    for a in cmd.get_arguments() {
        if a.is_hide_set() {
            continue;
        }
        if let Some(l) = a.get_long()
            && l != "help"
            && l != "version"
        {
            out.push(format!("--{l}"));
        }
    }
    for s in cmd.get_subcommands() {
        long_flags(s, out);
    }
}

#[test]
fn every_flag_of_the_command_line_is_in_the_cli_reference() {
    use clap::CommandFactory;
    let text = std::fs::read_to_string(repo().join("docs/cli.md")).unwrap();
    let mut flags = Vec::new();
    long_flags(&granrheo::cli::Cli::command(), &mut flags);
    flags.sort();
    flags.dedup();
    assert!(flags.len() > 40, "{flags:?}");
    let missing: Vec<&String> = flags
        .iter()
        .filter(|f| {
            !text.contains(&format!("`{f}`"))
                && !text.contains(&format!("`{f} "))
                && !text.contains(&format!("{f}="))
        })
        .collect();
    assert!(missing.is_empty(), "docs/cli.md lacks {missing:?}");
}

#[test]
fn no_link_in_the_documents_points_outside_the_repository() {
    for doc in documents() {
        let text = std::fs::read_to_string(&doc).unwrap();
        for (k, line) in text.lines().enumerate() {
            assert!(
                !line.contains("../shared") && !line.contains("/work/"),
                "{}:{}: points outside the repository: {line}",
                doc.display(),
                k + 1
            );
            // Relative Markdown links resolve inside the tree.
            let mut rest = line;
            while let Some(at) = rest.find("](") {
                let tail = &rest[at + 2..];
                let Some(close) = tail.find(')') else { break };
                let target = tail[..close].split('#').next().unwrap_or("");
                rest = &tail[close..];
                if target.is_empty() || target.contains("://") || target.starts_with("mailto:") {
                    continue;
                }
                let resolved = doc.parent().unwrap().join(target);
                assert!(
                    resolved.exists(),
                    "{}:{}: broken link {target}",
                    doc.display(),
                    k + 1
                );
            }
        }
    }
}
