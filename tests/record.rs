//! Recordings read back with the real Rerun tools of the same version
//! (`rerun` CLI and the Python SDK's reader, rerun-sdk 0.36.3, installed by
//! `scripts/test.sh`): the file verifies, holds the documented entities,
//! timelines and frame counts, its σ_xy series equals `timeseries.csv`,
//! its force chains carry the `--contacts` dump's numbers, a
//! recording cut by SIGINT still verifies, and `granrheo serve` feeds the
//! web viewer in headless Chromium.
#![cfg(feature = "record")]

use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn granrheo() -> Command {
    Command::new(env!("CARGO_BIN_EXE_granrheo"))
}

/// A tool the tests need; missing means the test environment is broken,
/// which must fail, never skip.
fn tool(env: &str, default: &str) -> PathBuf {
    let p = std::env::var_os(env).map_or_else(|| PathBuf::from(default), PathBuf::from);
    let ok = Command::new(&p)
        .arg("--version")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    assert!(
        ok,
        "{} not found (set {env}); scripts/test.sh installs it",
        p.display()
    );
    p
}

/// Stops a child that leads its own process group: SIGINT, as a user would,
/// then SIGTERM and SIGKILL 5 s apart while it is still there, and SIGKILL
/// for what is left of the group once it is gone. A process started with
/// SIGINT ignored (a shell's background job, some CI runners) passes that
/// on to its children, and the viewer then never exits on it.
fn stop_group(child: &mut std::process::Child) {
    let group = format!("-{}", child.id());
    let signal = |s: &str| {
        let _ = Command::new("kill")
            .args([s, "--", &group])
            .stderr(Stdio::null())
            .status();
    };
    // True while any process of the group is alive.
    let alive = || {
        Command::new("kill")
            .args(["-0", "--", &group])
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success())
    };
    for s in ["-INT", "-TERM", "-KILL"] {
        signal(s);
        let t0 = Instant::now();
        while t0.elapsed() < Duration::from_secs(5) {
            // The wrapper may go first: give the viewer its time too.
            let _ = child.try_wait();
            if !alive() {
                let _ = child.try_wait();
                return;
            }
            std::thread::sleep(Duration::from_millis(100));
        }
    }
    panic!("process group {group} survived SIGKILL");
}

/// A process group that a failing test stops (as [`stop_group`]) on its
/// way out, so that it leaves no server behind.
struct Group(std::process::Child);

impl Drop for Group {
    fn drop(&mut self) {
        if std::thread::panicking() {
            stop_group(&mut self.0);
        }
    }
}

fn rerun_cli() -> PathBuf {
    tool("GRANRHEO_RERUN", "rerun")
}

fn python() -> PathBuf {
    let p = tool("GRANRHEO_PYTHON", "python3");
    let ok = Command::new(&p)
        .args([
            "-c",
            "import rerun, sys; sys.exit(0 if rerun.__version__ == '0.36.3' else 1)",
        ])
        .status()
        .is_ok_and(|s| s.success());
    assert!(
        ok,
        "{} lacks rerun-sdk==0.36.3; scripts/test.sh installs it",
        p.display()
    );
    p
}

fn verify(rrd: &Path) -> bool {
    Command::new(rerun_cli())
        .args(["rrd", "verify"])
        .arg(rrd)
        .stdout(Stdio::null())
        .status()
        .unwrap()
        .success()
}

fn read(rrd: &Path, series: &[&str]) -> serde_json::Value {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/read_rrd.py");
    let out = Command::new(python())
        .arg(script)
        .arg(rrd)
        .args(series)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "reader failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// Small and quick: N = 160, f = 1e-2 (2000 steps per cycle), 1 + 2 cycles
/// of M = 40 samples, 10 frames per cycle.
const SMALL: &[&str] = &[
    "--grains",
    "160",
    "--frequency",
    "1e-2",
    "--amplitude",
    "2e-2",
    "--warmup-cycles",
    "1",
    "--cycles",
    "2",
    "--samples-per-cycle",
    "40",
    "--threads",
    "1",
    "--quiet",
];

#[test]
fn a_recording_verifies_and_holds_the_run() {
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("run.rrd");
    let out = dir.path().join("out");
    let contacts = dir.path().join("contacts.dump");
    let c = contacts.to_str().unwrap();
    record_small(
        &rrd,
        &out,
        &[
            "--frames-per-cycle",
            "10",
            "--trajectory-frames",
            "10",
            "--contacts",
            c,
        ],
    );
    let sigma = "/series/sigma_xy";
    let v = read(&rrd, &[sigma, "--chains"]);
    assert_eq!(v["recordings"].as_array().unwrap().len(), 1);
    assert_eq!(v["recordings"][0]["application_id"], "granrheo");
    let e = &v["entities"];
    for path in [
        "/packing/grains",
        "/packing/walls",
        "/packing/chains",
        "/packing/box",
        "/series/sigma_xy",
        "/series/packing_fraction",
        "/series/energy/kinetic",
        "/moduli/storage",
        "/moduli/loss",
        "/lissajous/cycle_0000",
        "/lissajous/cycle_0002",
        "/fabric/phase_0.250",
        "/run/parameters",
    ] {
        assert!(e.get(path).is_some(), "missing entity {path}");
    }
    let grains = &e["/packing/grains"];
    assert!(grains["static"].as_bool().unwrap(), "radii logged static");
    // Frames: 10 per cycle × 3 cycles; positions, then angle/omega rows;
    // strips, then their contact values.
    assert_eq!(e["/packing/chains"]["rows"], 60);
    assert_eq!(e["/packing/walls"]["rows"], 30);
    assert_eq!(e["/packing/grains"]["rows"], 60);
    assert_eq!(e["/moduli/storage"]["rows"], 3);
    // Every sample: 3 cycles × 40; σ̃ too, sent when each cycle ends.
    assert_eq!(e[sigma]["rows"], 120);
    assert_eq!(e["/series/sigma_tilde"]["rows"], 120);
    // The recorded series is timeseries.csv's, bit for bit.
    let rows = sigma_series(&out);
    assert_series_is(&v["series"][sigma], &rows);
    // Every entity is on the drive's clock too, and the chain strips carry
    // the contact numbers the --contacts dump holds at the same steps.
    for path in [
        "/packing/grains",
        "/packing/chains",
        "/series/sigma_xy",
        "/series/sigma_tilde",
        "/moduli/storage",
    ] {
        let timelines = v["entities"][path]["timelines"].as_array().unwrap();
        for t in ["step", "sim_time", "cycle", "phase"] {
            assert!(timelines.iter().any(|x| x == t), "{path}: no timeline {t}");
        }
    }
    let chains = v["chains"].as_object().unwrap();
    let dumped = lammps::frames(&contacts);
    let mut compared = 0;
    for frame in &dumped {
        let Some(rec) = chains.get(&frame.step.to_string()) else {
            continue;
        };
        let rec = rec.as_array().unwrap();
        assert_eq!(
            rec.len(),
            frame.rows.len(),
            "contacts at step {}",
            frame.step
        );
        let col = |name: &str| frame.columns.iter().position(|c| c == name).unwrap();
        let (i1, i2, fnc, ftc, sl) = (col("id1"), col("id2"), col("fn"), col("ft"), col("sliding"));
        for (r, d) in rec.iter().zip(&frame.rows) {
            let r = r.as_array().unwrap();
            // Rerun instances count from 0, LAMMPS ids from 1.
            assert_eq!(r[0].as_f64().unwrap() + 1.0, d[i1]);
            assert_eq!(r[1].as_f64().unwrap() + 1.0, d[i2]);
            assert_eq!(r[2].as_f64().unwrap(), f64::from(d[fnc].abs() as f32));
            assert_eq!(r[3].as_f64().unwrap(), f64::from(d[ftc] as f32));
            assert_eq!(r[4].as_bool().unwrap(), d[sl] == 1.0);
        }
        compared += 1;
    }
    // 10 frames per cycle in each of the 3 cycles, at the same steps.
    assert_eq!(
        compared,
        30,
        "frames compared ({} recorded, {} dumped)",
        chains.len(),
        dumped.len()
    );
}

/// `record` of the SMALL run with `extra` flags into `rrd` and `out`; the
/// file verifies.
fn record_small(rrd: &Path, out: &Path, extra: &[&str]) {
    let st = granrheo()
        .arg("record")
        .args(SMALL)
        .args(extra)
        .arg("--save")
        .arg(rrd)
        .arg("--out")
        .arg(out)
        .status()
        .unwrap();
    assert!(st.success());
    assert!(verify(rrd), "rerun rrd verify");
}

/// A recorded series (`read`'s [step, time, value] rows) is `expected`'s
/// (time, value) pairs: times to 1e-6, values bit for bit.
fn assert_series_is(recorded: &serde_json::Value, expected: &[(f64, f64)]) {
    let rec = recorded.as_array().unwrap();
    assert_eq!(rec.len(), expected.len());
    for (r, (t, s)) in rec.iter().zip(expected) {
        let rt = r[1].as_f64().unwrap();
        let rs: f64 = r[2].as_str().unwrap().parse().unwrap();
        assert!(
            (rt - t).abs() <= 1e-6 * t.abs().max(1.0),
            "time {rt} vs {t}"
        );
        assert_eq!(rs, *s, "value at t = {t}");
    }
}

/// σ_xy and sim_time of a measurement folder's timeseries.csv.
fn sigma_series(out: &Path) -> Vec<(f64, f64)> {
    let csv = std::fs::read_to_string(out.join("timeseries.csv")).unwrap();
    let mut lines = csv.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = head.iter().position(|h| *h == "sigma_xy").unwrap();
    let tcol = head.iter().position(|h| *h == "sim_time").unwrap();
    lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (f[tcol].parse().unwrap(), f[col].parse().unwrap())
        })
        .collect()
}

/// A step sweep records as one recording on one clock: every step's
/// samples, cycles and loops, the timelines continuing from one step to
/// the next, the controls showing each step's γ0, and each step's σ_xy
/// the values of its own timeseries.csv.
#[test]
fn a_step_sweep_records_every_step_on_one_clock() {
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("sweep.rrd");
    let out = dir.path().join("out");
    record_small(
        &rrd,
        &out,
        &["--amplitudes", "2e-2,1e-2", "--frames-per-cycle", "4"],
    );
    let (sigma, gamma0) = ("/series/sigma_xy", "/controls/strain_amplitude");
    let v = read(&rrd, &[sigma, gamma0]);
    let e = &v["entities"];
    // Two steps of 1 + 2 cycles, 40 samples and 4 frames each.
    assert_eq!(e["/moduli/storage"]["rows"], 6);
    assert_eq!(e[sigma]["rows"], 240);
    assert_eq!(e["/packing/grains"]["rows"], 48);
    for k in 0..6 {
        let path = format!("/lissajous/cycle_{k:04}");
        assert!(e.get(&path).is_some(), "missing {path}");
    }
    let controls: Vec<f64> = v["series"][gamma0]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r[2].as_str().unwrap().parse().unwrap())
        .collect();
    assert_eq!(controls, [1e-2, 2e-2], "the steps in ascending order");
    // Each step's controls are stamped at its first sample.
    let stamped: Vec<f64> = v["series"][gamma0]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r[1].as_f64().unwrap())
        .collect();
    assert_eq!(stamped, [0.0, 300.0]);
    // Step 1 starts where step 0 ended: 3 cycles at f = 1e-2.
    let mut expected = sigma_series(&out.join("steps/00_g1e-2"));
    expected.extend(
        sigma_series(&out.join("steps/01_g2e-2"))
            .into_iter()
            .map(|(t, s)| (t + 300.0, s)),
    );
    assert_series_is(&v["series"][sigma], &expected);
}

#[test]
fn switches_record_only_what_is_asked() {
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("lean.rrd");
    let st = granrheo()
        .arg("record")
        .args(SMALL)
        .args([
            "--frames-per-cycle",
            "4",
            "--cycles-recorded",
            "1",
            "--no-chains",
            "--save",
        ])
        .arg(&rrd)
        .arg("--out")
        .arg(dir.path().join("out"))
        .status()
        .unwrap();
    assert!(st.success());
    assert!(verify(&rrd));
    let v = read(&rrd, &[]);
    let e = &v["entities"];
    assert!(e.get("/packing/chains").is_none(), "no chains recorded");
    assert_eq!(
        e["/packing/walls"]["rows"], 4,
        "frames of the last cycle only"
    );
    assert_eq!(e["/series/sigma_xy"]["rows"], 120, "scalars of every cycle");
}

#[test]
fn run_with_save_writes_the_same_kind_of_file() {
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("run.rrd");
    let st = granrheo()
        .arg("run")
        .args(SMALL)
        .arg("--save")
        .arg(&rrd)
        .arg("--out")
        .arg(dir.path().join("out"))
        .status()
        .unwrap();
    assert!(st.success());
    assert!(verify(&rrd));
    assert!(dir.path().join("out/summary.json").exists());
}

#[test]
fn bad_record_flags_are_refused_by_name_without_a_file() {
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("bad.rrd");
    let out = granrheo()
        .arg("record")
        .args(SMALL)
        .args(["--frames-per-cycle", "7", "--save"])
        .arg(&rrd)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--frames-per-cycle"), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "one line: {err}");
    assert!(!rrd.exists());
}

#[test]
fn a_recording_interrupted_by_sigint_still_verifies() {
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("cut.rrd");
    let mut child = granrheo()
        .arg("record")
        .args([
            "--grains",
            "400",
            "--frequency",
            "1e-3",
            "--warmup-cycles",
            "2",
            "--cycles",
            "20",
            "--threads",
            "1",
            "--quiet",
            "--save",
        ])
        .arg(&rrd)
        .arg("--out")
        .arg(dir.path().join("out"))
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Wait until the measurement has started writing, then interrupt.
    let t0 = Instant::now();
    while std::fs::metadata(&rrd).map_or(0, |m| m.len()) < 200_000 {
        assert!(
            t0.elapsed() < Duration::from_secs(120),
            "the recording never grew"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    let t0 = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "no exit after SIGINT"
        );
        std::thread::sleep(Duration::from_millis(50));
    };
    assert!(!status.success(), "an interrupted run exits non-zero");
    assert!(verify(&rrd), "the cut recording verifies (footer written)");
    let summary = std::fs::read_to_string(dir.path().join("out/summary.json")).unwrap();
    assert!(summary.contains("\"complete\": false"));
}

/// `granrheo serve` on the small state point with `args`, and the line of
/// the web viewer's address it prints once both servers are up.
fn serve(args: &[&str], out: &Path) -> (std::process::Child, String) {
    let mut server = granrheo()
        .arg("serve")
        .args(SMALL)
        .args(args)
        .arg("--out")
        .arg(out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stdout = std::io::BufReader::new(server.stdout.take().unwrap());
    let mut line = String::new();
    let t0 = Instant::now();
    while !line.starts_with("web viewer: ") {
        line.clear();
        let n = std::io::BufRead::read_line(&mut stdout, &mut line).unwrap();
        assert!(
            n > 0 && t0.elapsed() < Duration::from_secs(120),
            "no URL printed"
        );
    }
    (server, line)
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// Pixels within ±16 of a grain colour of the annotation context.
fn grain_pixels(png: &Path) -> usize {
    let img = image::open(png).unwrap().to_rgb8();
    img.pixels()
        .filter(|p| {
            [
                granrheo::stream::palette::SMALL_GRAIN,
                granrheo::stream::palette::LARGE_GRAIN,
            ]
            .iter()
            .any(|c| (0..3).all(|k| (i32::from(p.0[k]) - i32::from(c[k])).abs() <= 16))
        })
        .count()
}

#[test]
fn serve_feeds_the_web_viewer_in_headless_chromium() {
    let python = python();
    let dir = tempfile::tempdir().unwrap();
    let (grpc, web) = (free_port(), free_port());
    let (mut server, url) = serve(
        &[
            "--grpc-port",
            &grpc.to_string(),
            "--web-port",
            &web.to_string(),
            "--linger",
            "300",
        ],
        &dir.path().join("out"),
    );
    let url = url.trim_start_matches("web viewer: ").trim().to_owned();
    assert!(
        url.starts_with(&format!("http://127.0.0.1:{web}/")),
        "{url}"
    );
    let shots = dir.path().join("web");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/web_screenshot.py");
    let out = Command::new(&python)
        .arg(script)
        .arg(&url)
        .arg(&shots)
        .arg("60")
        .output()
        .unwrap();
    Command::new("kill")
        .args(["-INT", &server.id().to_string()])
        .status()
        .unwrap();
    let _ = server.wait();
    assert!(
        out.status.success(),
        "browser: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let best = String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|p| grain_pixels(Path::new(p.trim())))
        .max()
        .unwrap_or(0);
    // 160 grains of ≥ 4 px radius at the smallest: thousands of pixels.
    assert!(best > 2000, "the viewer drew {best} grain-coloured pixels");
}

/// `record --connect URL` streams to a running Rerun server (the Python
/// CLI's, saving what it receives): every sample and frame arrives.
#[test]
fn record_connects_to_a_running_viewer() {
    let dir = tempfile::tempdir().unwrap();
    let saved = dir.path().join("received.rrd");
    let port = free_port();
    // Its own process group: `rerun` is a Python wrapper around the viewer
    // binary, and both must go when it is stopped.
    let mut server = Group(
        Command::new(rerun_cli())
            .args(["--bind", "127.0.0.1", "--port", &port.to_string(), "--save"])
            .arg(&saved)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .process_group(0)
            .spawn()
            .unwrap(),
    );
    // The server is up when it accepts connections.
    let t0 = Instant::now();
    while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "rerun server did not start"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    let st = granrheo()
        .arg("record")
        .args(SMALL)
        .args(["--frames-per-cycle", "10", "--connect"])
        .arg(format!("rerun+http://127.0.0.1:{port}/proxy"))
        .arg("--out")
        .arg(dir.path().join("out"))
        .status()
        .unwrap();
    assert!(st.success());
    // Let the server write what it received, then stop it.
    std::thread::sleep(Duration::from_secs(2));
    stop_group(&mut server.0);
    let v = read(&saved, &["/series/sigma_xy"]);
    assert_eq!(
        v["series"]["/series/sigma_xy"].as_array().unwrap().len(),
        120
    );
    assert_eq!(v["entities"]["/packing/chains"]["rows"], 60);
}

/// A run that blows up mid-measurement still finalises its recording and
/// writes its partial results.
#[test]
fn a_recording_of_a_failed_run_still_verifies() {
    let dir = tempfile::tempdir().unwrap();
    let packing = dir.path().join("p160.ckpt");
    let st = granrheo()
        .args(["prepare", "--grains", "160", "--quiet", "--packing"])
        .arg(&packing)
        .status()
        .unwrap();
    assert!(st.success());
    let rrd = dir.path().join("failed.rrd");
    let out = dir.path().join("out");
    // P̂ = 1 squeezes the packing: the overlap guard stops it within a few
    // dozen steps of the measurement.
    let run = granrheo()
        .arg("record")
        .arg("--packing")
        .arg(&packing)
        .args([
            "--pressure",
            "1",
            "--frequency",
            "1e-2",
            "--samples-per-cycle",
            "40",
        ])
        .args(["--warmup-cycles", "1", "--cycles", "1", "--quiet", "--save"])
        .arg(&rrd)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(!run.status.success());
    assert!(String::from_utf8_lossy(&run.stderr).contains("blow-up at step"));
    assert!(verify(&rrd), "the recording of the failed run verifies");
    let summary = std::fs::read_to_string(out.join("summary.json")).unwrap();
    assert!(summary.contains("\"complete\": false"));
}

/// A viewer that is not there does not hold the process: the measurement's
/// results are written and the recording gives up after its flush timeout
/// with one line (without the timeout it would wait for ever, Ctrl-C or
/// not).
#[test]
fn recording_to_an_absent_viewer_gives_up_with_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    // A port nobody listens on: bound, then released.
    let url = format!("rerun+http://127.0.0.1:{}/proxy", free_port());
    let mut child = granrheo()
        .args([
            "record",
            "--grains",
            "100",
            "--warmup-cycles",
            "1",
            "--cycles",
            "1",
        ])
        .args(["--quiet", "--connect", &url, "--out"])
        .arg(&out)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if t0.elapsed() > Duration::from_secs(120) {
            child.kill().ok();
            panic!("still waiting for the absent viewer after 120 s");
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    let mut err = String::new();
    std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut err).unwrap();
    assert!(!status.success());
    assert!(err.contains("did not take the data"), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(out.join("summary.json").exists(), "the results are kept");
}

/// `serve --bind ADDR` puts both servers on ADDR: the gRPC server answers
/// on 127.0.0.2 and not on 127.0.0.1.
#[test]
fn serve_binds_the_grpc_server_where_it_is_asked() {
    use std::net::{SocketAddr, TcpStream};
    let dir = tempfile::tempdir().unwrap();
    let (grpc, web) = (free_port(), free_port());
    let (mut server, line) = serve(
        &[
            "--bind",
            "127.0.0.2",
            "--grpc-port",
            &grpc.to_string(),
            "--web-port",
            &web.to_string(),
            "--linger",
            "60",
        ],
        &dir.path().join("out"),
    );
    assert!(line.contains("http://127.0.0.2:"), "{line}");
    // The viewer is sent to the gRPC server's address (URL-encoded).
    assert!(line.contains(&format!("127.0.0.2%3A{grpc}")), "{line}");
    let at = |ip: &str| {
        let addr: SocketAddr = format!("{ip}:{grpc}").parse().unwrap();
        TcpStream::connect_timeout(&addr, Duration::from_secs(2)).is_ok()
    };
    let (there, loopback) = (at("127.0.0.2"), at("127.0.0.1"));
    Command::new("kill")
        .args(["-INT", &server.id().to_string()])
        .status()
        .unwrap();
    let _ = server.wait();
    assert!(there, "gRPC does not answer on 127.0.0.2:{grpc}");
    assert!(
        !loopback,
        "gRPC answers on 127.0.0.1:{grpc}, not only where it was bound"
    );
}

#[path = "common/lammps.rs"]
mod lammps;

/// The panel's record button: the recorder knows only its file, the
/// simulation thread tells it the state point and the packing's origin,
/// and tells it again when the panel prepares another packing.
#[test]
fn a_recording_from_the_panel_holds_the_state_point() {
    use granrheo::stream::{Command, Event, RunnerConfig, Source};
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("live.rrd");
    let scene = granrheo::protocol::scene::Scene::parse(
        "[packing]\ngrains = 48\nseed = 2\npressure = 1e-3\n\n[rheometer]\nstrain_amplitude = 1e-2\nfrequency = 1e-2\nsamples_per_cycle = 40\n",
        "test scene",
    )
    .unwrap();
    let h = granrheo::stream::spawn(
        RunnerConfig {
            source: Source::Scene {
                scene: Box::new(scene),
                origin: "test scene".into(),
            },
            threads: 1,
            paused: true,
            ..Default::default()
        },
        None,
    )
    .unwrap();
    let wait = |what: &dyn Fn(&Event) -> bool| {
        let t0 = Instant::now();
        loop {
            assert!(t0.elapsed() < Duration::from_secs(60), "timed out");
            if let Ok(e) = h.events.recv_timeout(Duration::from_millis(50))
                && what(&e)
            {
                return;
            }
        }
    };
    wait(&|e| matches!(e, Event::World { .. }));
    let options = granrheo::record::RecordOptions {
        target: granrheo::record::Target::File(rrd.clone()),
        parameters: serde_json::json!({ "source": "granrheo view" }),
        ..Default::default()
    };
    let recorder = granrheo::record::Recorder::start(options, 40).unwrap();
    h.send(Command::StartRecording(Box::new(recorder)));
    h.send(Command::Reset {
        grains: 40,
        seed: 7,
    });
    wait(&|e| matches!(e, Event::World { grains: 40, .. }));
    h.send(Command::StopRecording);
    wait(&|e| matches!(e, Event::RecordingStopped(_)));
    assert!(verify(&rrd));
    let v = read(&rrd, &[]);
    let table = v["texts"]["/run/parameters"].as_str().unwrap();
    for row in [
        "| `source` | granrheo view |",
        "| `grains` | 40 |",
        "| `samples_per_cycle` | 40 |",
        "| `packing.kind` | prepared in the viewer |",
        "| `packing.preparation.seed` | 7 |",
        "| `packing.preparation.preparation` | frictionless |",
        "| `sim.material.friction_coeff` | 1.0 |",
    ] {
        assert!(table.contains(row), "no {row} in\n{table}");
    }
}
