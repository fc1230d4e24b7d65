//! `granrheo record` and `granrheo serve`: a measurement (the flags of
//! `run`) with a Rerun recorder attached: a file, a spawned or remote
//! viewer, or an in-process gRPC server plus the web viewer on 127.0.0.1.

use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use clap::Args;

use super::run::RunArgs;
use crate::protocol::rheometer::RheometerParams;
use crate::protocol::scene::Scene;
use crate::record::{RecordOptions, Recorder, Target};
use crate::stream::Sink;

/// Flags of `record`.
#[derive(Debug, Args)]
pub struct RecordArgs {
    /// The run (same flags as `run`).
    #[command(flatten)]
    pub run: RunArgs,
    /// Stream to a viewer started from `rerun` on PATH instead of a file.
    #[arg(long, conflicts_with_all = ["save", "connect"])]
    pub spawn: bool,
    /// Stream to a running viewer, e.g. rerun+http://127.0.0.1:9876/proxy.
    #[arg(long, value_name = "URL", conflicts_with = "save")]
    pub connect: Option<String>,
    #[command(flatten)]
    pub content: ContentArgs,
}

/// What goes into a recording.
#[derive(Debug, Args, Clone)]
pub struct ContentArgs {
    /// Frames per cycle (must divide the samples per cycle).
    #[arg(long, default_value_t = 20)]
    pub frames_per_cycle: u32,
    /// Record frames of the last K cycles only (scalars always cover all).
    #[arg(long, value_name = "LAST_K")]
    pub cycles_recorded: Option<u32>,
    /// No force chains in the frames.
    #[arg(long)]
    pub no_chains: bool,
    /// Colour rattlers (needs the contact network per frame).
    #[arg(long)]
    pub rattlers: bool,
    /// The instantaneous fabric with every frame.
    #[arg(long)]
    pub fabric_frames: bool,
    /// A fixed recording id: the same run gives the same file contents.
    #[arg(long)]
    pub recording_id: Option<String>,
}

/// Flags of `serve`.
#[derive(Debug, Args)]
pub struct ServeArgs {
    /// The run (same flags as `run`).
    #[command(flatten)]
    pub run: RunArgs,
    #[command(flatten)]
    pub content: ContentArgs,
    /// Address to bind the web server and gRPC server to. Loopback unless
    /// asked otherwise.
    #[arg(long, default_value = "127.0.0.1")]
    pub bind: String,
    /// gRPC port of the data stream.
    #[arg(long, default_value_t = 9876)]
    pub grpc_port: u16,
    /// HTTP port of the web viewer.
    #[arg(long, default_value_t = 9090)]
    pub web_port: u16,
    /// Memory the server keeps for late viewers (e.g. 1GB, 500MB).
    #[arg(long, default_value = "1GB")]
    pub server_memory_limit: String,
    /// Seconds to keep serving after the run ends (default: until Ctrl-C).
    #[arg(long)]
    pub linger: Option<f64>,
}

fn options(
    target: Target,
    c: &ContentArgs,
    scene: &Scene,
    params: &RheometerParams,
    run: &RunArgs,
) -> anyhow::Result<RecordOptions> {
    if let Some(k) = c.cycles_recorded {
        anyhow::ensure!(k >= 1, "invalid --cycles-recorded: must be >= 1 (got {k})");
    }
    let sweep = run.step_sweep.sweep();
    anyhow::ensure!(
        sweep.is_none() || c.cycles_recorded.is_none(),
        "invalid --cycles-recorded: not with a step sweep (--amplitudes, --frequencies), whose every step is recorded"
    );
    let total = u64::from(params.total_cycles());
    // A packing read from a file says itself how it was made.
    let preparation = match &run.packing {
        Some(p) => Some(
            crate::protocol::prepare::Packing::load(p)?
                .report
                .params
                .preparation,
        ),
        None => scene.packing.map(|p| p.preparation),
    };
    let parameters = serde_json::json!({
        "granrheo": crate::VERSION,
        "scene": run.scene.as_ref().map_or("built-in default scene".to_owned(), |p| p.display().to_string()),
        "packing": run.packing.as_ref().map(|p| p.display().to_string()),
        "grains": scene.packing.map(|p| p.grains),
        "seed": scene.packing.map(|p| p.seed),
        "preparation": preparation,
        "pressure": scene.walls.pressure.or(scene.packing.map(|p| p.pressure)),
        "friction_coeff": scene.material.friction_coeff,
        "dt": scene.numerics.dt,
        "strain_amplitude": params.strain_amplitude,
        "frequency": params.frequency,
        "warmup_cycles": params.warmup_cycles,
        "cycles": params.cycles,
        "samples_per_cycle": params.samples_per_cycle,
        "frames_per_cycle": c.frames_per_cycle,
        "sweep": sweep,
    });
    Ok(RecordOptions {
        target,
        frames_per_cycle: c.frames_per_cycle,
        frames_from_cycle: c
            .cycles_recorded
            .map(|k| total.saturating_sub(u64::from(k))),
        chains: !c.no_chains,
        network: c.rattlers,
        fabric_frames: c.fabric_frames,
        recording_id: c.recording_id.clone(),
        parameters,
    })
}

fn default_path(run: &RunArgs) -> PathBuf {
    let stem = run.scene.as_ref().and_then(|p| p.file_stem()).map_or_else(
        || "default".to_owned(),
        |s| s.to_string_lossy().into_owned(),
    );
    PathBuf::from("recordings").join(format!("{stem}.rrd"))
}

/// The recorder of `run --save FILE`.
pub(crate) fn file_sink(
    path: &Path,
    scene: &Scene,
    params: &RheometerParams,
    run: &RunArgs,
) -> anyhow::Result<Box<dyn Sink>> {
    let c = ContentArgs {
        frames_per_cycle: 20,
        cycles_recorded: None,
        no_chains: false,
        rattlers: false,
        fabric_frames: false,
        recording_id: None,
    };
    let o = options(Target::File(path.to_owned()), &c, scene, params, run)?;
    Ok(Box::new(
        Recorder::start(o, params.samples_per_cycle).map_err(anyhow::Error::msg)?,
    ))
}

/// `granrheo record`.
pub fn record(a: RecordArgs) -> anyhow::Result<()> {
    let target = if a.spawn {
        Target::Spawn
    } else if let Some(url) = &a.connect {
        Target::Connect(url.clone())
    } else {
        Target::File(a.run.save.clone().unwrap_or_else(|| default_path(&a.run)))
    };
    if let Target::File(path) = &target {
        super::refuse_overwriting_inputs(&a.run.input_files(), &[("--save", Some(path))])?;
    }
    let content = a.content.clone();
    super::run::run_with_sink(
        a.run,
        Some("record"),
        move |scene, params, run| {
            let o = options(target, &content, scene, params, run)?;
            let sink: Box<dyn Sink> =
                Box::new(Recorder::start(o, params.samples_per_cycle).map_err(anyhow::Error::msg)?);
            Ok(Some(sink))
        },
        |_| {},
    )
}

/// `granrheo serve`.
pub fn serve(a: ServeArgs) -> anyhow::Result<()> {
    if a.bind != "127.0.0.1" && a.bind != "localhost" {
        errln!(
            "warning: serving on {} — reachable from other machines",
            a.bind
        );
    }
    let memory = rerun::MemoryLimit::parse(&a.server_memory_limit)
        .map_err(|e| anyhow::anyhow!("invalid --server-memory-limit: {e}"))?;
    let memory_limit = memory.as_bytes();
    if let Some(l) = a.linger {
        anyhow::ensure!(
            l.is_finite() && l >= 0.0,
            "invalid --linger: must be >= 0 seconds (got {l})"
        );
    }
    // Port 0 would bind some free port that the printed addresses could
    // not name.
    for (port, flag) in [(a.grpc_port, "--grpc-port"), (a.web_port, "--web-port")] {
        anyhow::ensure!(port != 0, "invalid {flag}: must be in [1, 65535] (got 0)");
    }
    let grpc_url = format!("rerun+http://{}:{}/proxy", a.bind, a.grpc_port);
    let content = a.content.clone();
    let grpc_port = a.grpc_port;
    let bind = a.bind.clone();
    let web_port = a.web_port;
    let linger = a.linger;
    let url = grpc_url.clone();
    super::run::run_with_sink(
        a.run,
        Some("serve"),
        move |scene, params, run| {
            let o = options(
                Target::Serve {
                    bind: bind.clone(),
                    grpc_port,
                    memory_limit,
                },
                &content,
                scene,
                params,
                run,
            )?;
            let rec = Recorder::start(o, params.samples_per_cycle).map_err(anyhow::Error::msg)?;
            let web = rerun::serve_web_viewer(rerun::web_viewer::WebViewerConfig {
                bind_ip: bind.clone(),
                web_port: web_port.into(),
                connect_to: vec![url.clone()],
                open_browser: false,
                ..Default::default()
            })
            .map_err(|e| anyhow::anyhow!("web viewer on {bind}:{web_port}: {e}"))?;
            let encoded: String = url
                .chars()
                .map(|c| match c {
                    ':' => "%3A".to_owned(),
                    '/' => "%2F".to_owned(),
                    '+' => "%2B".to_owned(),
                    c => c.to_string(),
                })
                .collect();
            outln!("web viewer: http://{bind}:{web_port}/?url={encoded}");
            outln!("gRPC stream: {url}  (native viewer: rerun --connect {url})");
            web.detach();
            let sink: Box<dyn Sink> = Box::new(rec);
            Ok(Some(sink))
        },
        move |stop| {
            outln!(
                "run finished; serving until Ctrl-C{}",
                linger.map_or(String::new(), |l| format!(" or {l} s"))
            );
            let t0 = Instant::now();
            while !stop.load(Ordering::Relaxed)
                && linger.is_none_or(|l| t0.elapsed().as_secs_f64() < l)
            {
                std::thread::sleep(Duration::from_millis(100));
            }
        },
    )
}
