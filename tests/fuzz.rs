//! Hostile input: byte-level mutations of real scene files, sweep plans and
//! checkpoints (proptest-driven) fed to their parsers. Every input must be
//! accepted or refused with a one-line error; none may panic, and a size
//! field can never make a loader allocate what the file does not hold.
//! `GRANRHEO_FUZZ_CASES` sets the number of inputs per parser (default 3000).

mod common;

use granrheo::protocol::checkpoint;
use granrheo::protocol::scene::Scene;
use granrheo::protocol::sweep::Plan;
use proptest::prelude::*;
use proptest::test_runner::{Config, TestRunner};

fn cases() -> u32 {
    std::env::var("GRANRHEO_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(3000)
}

/// One edit of a byte string.
#[derive(Clone, Debug)]
enum Edit {
    Flip(usize, u8),
    Set(usize, u8),
    Insert(usize, Vec<u8>),
    Delete(usize, usize),
    Truncate(usize),
    Duplicate(usize, usize),
}

fn edit() -> impl Strategy<Value = Edit> {
    prop_oneof![
        (any::<usize>(), any::<u8>()).prop_map(|(i, b)| Edit::Flip(i, b)),
        (any::<usize>(), any::<u8>()).prop_map(|(i, b)| Edit::Set(i, b)),
        (any::<usize>(), prop::collection::vec(any::<u8>(), 1..16))
            .prop_map(|(i, v)| Edit::Insert(i, v)),
        (any::<usize>(), 1usize..64).prop_map(|(i, n)| Edit::Delete(i, n)),
        any::<usize>().prop_map(Edit::Truncate),
        (any::<usize>(), 1usize..64).prop_map(|(i, n)| Edit::Duplicate(i, n)),
    ]
}

fn apply(base: &[u8], edits: &[Edit]) -> Vec<u8> {
    let mut v = base.to_vec();
    for e in edits {
        let n = v.len().max(1);
        match e {
            Edit::Flip(i, b) => {
                if !v.is_empty() {
                    v[i % n] ^= b | 1;
                }
            }
            Edit::Set(i, b) => {
                if !v.is_empty() {
                    v[i % n] = *b;
                }
            }
            Edit::Insert(i, bytes) => {
                let at = i % (v.len() + 1);
                v.splice(at..at, bytes.iter().copied());
            }
            Edit::Delete(i, k) => {
                if !v.is_empty() {
                    let at = i % n;
                    let end = (at + k).min(v.len());
                    v.drain(at..end);
                }
            }
            Edit::Truncate(i) => v.truncate(i % (v.len() + 1)),
            Edit::Duplicate(i, k) => {
                if !v.is_empty() {
                    let at = i % n;
                    let end = (at + k).min(v.len());
                    let chunk: Vec<u8> = v[at..end].to_vec();
                    v.splice(at..at, chunk);
                }
            }
        }
    }
    v
}

fn one_line(msg: &str) {
    assert!(!msg.trim().is_empty(), "empty error message");
    assert!(!msg.contains('\n'), "multi-line error: {msg}");
}

fn run(name: &str, bases: Vec<Vec<u8>>, check: impl Fn(&[u8])) {
    let mut runner = TestRunner::new(Config {
        cases: cases(),
        failure_persistence: None,
        ..Config::default()
    });
    let n = bases.len();
    let strategy = (0..n, prop::collection::vec(edit(), 1..6));
    let t0 = std::time::Instant::now();
    runner
        .run(&strategy, |(k, edits)| {
            check(&apply(&bases[k], &edits));
            Ok(())
        })
        .unwrap_or_else(|e| panic!("{name}: {e}"));
    eprintln!(
        "{name}: {} mutated inputs in {:.1} s",
        cases(),
        t0.elapsed().as_secs_f64()
    );
}

fn files(dir: &str) -> Vec<Vec<u8>> {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(dir);
    let mut out: Vec<Vec<u8>> = std::fs::read_dir(root)
        .unwrap()
        .flatten()
        .filter(|e| e.path().extension().is_some_and(|x| x == "toml"))
        .map(|e| std::fs::read(e.path()).unwrap())
        .collect();
    out.sort();
    assert!(!out.is_empty());
    out
}

#[test]
fn mutated_scene_files_are_parsed_or_refused_in_one_line() {
    let stepped = std::sync::atomic::AtomicUsize::new(0);
    run("scenes", files("assets/scenes"), |bytes| {
        let text = String::from_utf8_lossy(bytes);
        match Scene::parse(&text, "fuzz") {
            Ok(scene) => {
                // What `run` checks before it builds anything.
                if let Err(e) = scene.sim_params().validate() {
                    one_line(&e.to_string());
                }
                if let Some(r) = &scene.rheometer
                    && let Err(e) = r.validate(scene.numerics.dt)
                {
                    one_line(&e.to_string());
                }
                // Scenes of explicit grains are cheap to build: build them
                // and step them, as `run --scene` would (a generated packing
                // would be prepared first, which is too slow here).
                if scene.packing.is_none() {
                    match scene.build(&mut |_| {}) {
                        Ok((mut world, _)) => match world.run(30) {
                            Ok(()) => {
                                _ = stepped.fetch_add(1, std::sync::atomic::Ordering::Relaxed)
                            }
                            Err(e) => one_line(&e.to_string()),
                        },
                        Err(e) => one_line(&e.to_string()),
                    }
                }
            }
            Err(e) => one_line(&e.to_string()),
        }
    });
    eprintln!("scenes: {} built and stepped", stepped.into_inner());
}

#[test]
fn mutated_plans_are_parsed_or_refused_in_one_line() {
    run("plans", files("assets/plans"), |bytes| {
        let text = String::from_utf8_lossy(bytes);
        match Plan::parse(&text) {
            Ok(plan) => {
                // Expanding a plan must stay bounded too.
                let _ = plan.points().len();
            }
            Err(e) => one_line(&e.to_string()),
        }
    });
}

#[test]
fn mutated_checkpoints_are_loaded_or_refused_in_one_line() {
    let world = &common::small_packing().world;
    let good = checkpoint::encode(world, None, "{\"fuzz\": true}");
    run(
        "checkpoints",
        vec![good],
        |bytes| match checkpoint::decode(bytes) {
            Ok(c) => assert_eq!(c.world.n_grains(), c.world.grains.n_grains),
            Err(e) => one_line(&e.to_string()),
        },
    );
}

/// FNV-1a, the checkpoint's checksum.
fn fnv(bytes: &[u8]) -> u64 {
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    for &b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

/// Mutations of the payload behind a valid header, length and checksum:
/// these get past the checksum, so every field's validation is exercised,
/// including size fields that claim more elements than the file holds.
#[test]
fn resealed_mutated_checkpoints_are_loaded_or_refused_in_one_line() {
    let world = &common::small_packing().world;
    let good = checkpoint::encode(world, None, "{}");
    let header = 8 + 4 + 4 + 8;
    let payload = good[header..good.len() - 8].to_vec();
    let stepped = std::sync::atomic::AtomicUsize::new(0);
    run("resealed checkpoints", vec![payload], |p| {
        let mut bytes = good[..header - 8].to_vec();
        bytes.extend_from_slice(&(p.len() as u64).to_le_bytes());
        bytes.extend_from_slice(p);
        bytes.extend_from_slice(&fnv(p).to_le_bytes());
        match checkpoint::decode(&bytes) {
            Ok(mut c) => {
                assert_eq!(c.world.n_grains(), c.world.grains.n_grains);
                // What loads must also step, or stop with a one-line error.
                match c.world.run(30) {
                    Ok(()) => _ = stepped.fetch_add(1, std::sync::atomic::Ordering::Relaxed),
                    Err(e) => one_line(&e.to_string()),
                }
            }
            Err(e) => one_line(&e.to_string()),
        }
    });
    eprintln!(
        "resealed checkpoints: {} loaded and stepped",
        stepped.into_inner()
    );
}
