//! `granrheo validate --quick`: the invariances that hold at N = 400 pass
//! with the paper's frictionless preparation, and the same checks fail when
//! the packings are made with friction on (so they can fail at all).

use std::process::Command;

fn granrheo() -> Command {
    Command::new(env!("CARGO_BIN_EXE_granrheo"))
}

/// (variable, value, modulus, γ0/P̂, verdict) of every row of the CSV.
fn rows(dir: &std::path::Path) -> Vec<(String, f64, String, f64, String)> {
    let csv = std::fs::read_to_string(dir.join("validation.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |n: &str| header.iter().position(|h| *h == n).unwrap();
    let (iv, ix, im, ir, iverdict) = (
        col("variable"),
        col("value"),
        col("modulus"),
        col("gamma0_over_P"),
        col("verdict"),
    );
    lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (
                f[iv].to_owned(),
                f[ix].parse().unwrap(),
                f[im].to_owned(),
                f[ir].parse().unwrap(),
                f[iverdict].to_owned(),
            )
        })
        .collect()
}

#[test]
fn the_quick_validation_passes_with_the_papers_preparation() {
    let dir = tempfile::tempdir().unwrap();
    let out = granrheo()
        .args(["validate", "--quick", "--quiet", "--out"])
        .arg(dir.path())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    let rows = rows(dir.path());
    let count = |v: &str, verdict: &str| rows.iter().filter(|r| r.0 == v && r.4 == verdict).count();
    // G′ and G″ against μ where contacts stick, G′ against f, G″ ∝ f at
    // the smallest amplitude.
    assert!(count("mu", "PASS") >= 2, "{rows:?}");
    assert!(count("f", "PASS") >= 3, "{rows:?}");
    assert_eq!(rows.iter().filter(|r| r.4 == "FAIL").count(), 0);
    assert!(rows.iter().all(|r| r.4 != "missing"), "{rows:?}");
    let md = std::fs::read_to_string(dir.path().join("validation.md")).unwrap();
    assert!(md.contains("frictionless preparation") && md.contains("## Against μ"));
    for f in ["N", "mu", "f", "slip"] {
        assert!(
            dir.path()
                .join(format!("figures/validation_{f}.png"))
                .exists(),
            "figure {f}"
        );
    }
    // Cached: a second run computes nothing and writes the same table.
    let before = std::fs::read_to_string(dir.path().join("validation.csv")).unwrap();
    let again = granrheo()
        .args(["validate", "--quick", "--quiet", "--out"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(again.status.success());
    assert!(String::from_utf8_lossy(&again.stderr).contains(", 0 to compute"));
    let after = std::fs::read_to_string(dir.path().join("validation.csv")).unwrap();
    assert_eq!(before, after);
}

/// Packings made with friction on jam looser the higher μ: the same strain
/// then meets different packings at μ = 0.1 and μ = 1, and the μ check,
/// which passes for frictionless packings, fails.
#[test]
fn a_frictional_preparation_fails_the_friction_check() {
    let dir = tempfile::tempdir().unwrap();
    let out = granrheo()
        .args([
            "validate",
            "--quick",
            "--quiet",
            "--series",
            "mu",
            "--seeds",
            "2",
            "--preparation",
            "frictional",
            "--out",
        ])
        .arg(dir.path())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("FAIL"), "{err}");
    let rows = rows(dir.path());
    assert!(
        rows.iter()
            .any(|r| r.0 == "mu" && r.1 == 0.1 && r.2 == "G'" && r.4 == "FAIL"),
        "{rows:?}"
    );
    assert!(rows.iter().all(|r| r.0 == "mu"), "only the μ series ran");
}

#[test]
fn a_dry_run_lists_each_run_once_and_computes_nothing() {
    // G′ and G″ share their runs at the quick scale, and the series share
    // their baselines: the work a dry run announces is that of distinct runs.
    let dir = tempfile::tempdir().unwrap();
    let out = granrheo()
        .args(["validate", "--quick", "--dry-run", "--out"])
        .arg(dir.path().join("v"))
        .output()
        .unwrap();
    assert!(out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    let listed: Vec<&str> = err.lines().skip(1).map(str::trim).collect();
    let mut distinct = listed.clone();
    distinct.sort_unstable();
    distinct.dedup();
    assert_eq!(listed.len(), distinct.len(), "{err}");
    assert!(
        err.starts_with(&format!("{} runs to compute", listed.len())),
        "{err}"
    );
    assert!(!dir.path().join("v").exists(), "a dry run wrote its folder");
}
