//! `cargo xtask serve` (the runtime as a long-running process: the OPC UA client, the JSON-lines
//! log, the state file and the HTTP endpoint) and `cargo xtask emulate` (the `dhs-sim` plant as
//! an OPC UA server with the same tag map, faster than real time, with injected faults);
//! `docs/runtime.md`, "OPC UA".

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use dhs_runtime::{
    FaultFile, OpcUaClient, OpcUaServer, PlantEmulator, PlantRecord, Runtime, RuntimeConfig,
    ServeOptions, StateStore, Transport,
};

use crate::control::{load_model, read_scenario};
use crate::fsutil::{read_text, write_atomic};

/// Options of `cargo xtask serve`.
#[derive(clap::Args)]
pub(crate) struct ServeArgs {
    /// Runtime TOML: endpoint, security mode, clock tag, tag map, checks, modes.
    #[arg(long)]
    pub(crate) config: PathBuf,
    /// Network description (TOML): the loads (default the runtime TOML's `files.network`).
    #[arg(long)]
    pub(crate) network: Option<PathBuf>,
    /// Scenario TOML: the day profile (forecasts), pre-run (warm-up), NMPC and deadline
    /// (default `files.scenario`).
    #[arg(long)]
    pub(crate) scenario: Option<PathBuf>,
    /// Model directory (`model.json` + `model.safetensors`; default `files.model`).
    #[arg(long)]
    pub(crate) model: Option<PathBuf>,
    /// Directory of the state file (`state.json`, resumed from at start), the log
    /// (`log.jsonl`, appended) and the OPC UA certificates (`pki/`) (default `files.out`;
    /// `files.state` and `files.log` name the two files elsewhere, unless this flag is given).
    #[arg(long)]
    pub(crate) out: Option<PathBuf>,
    /// Serve `/health` and `/metrics` on this address (e.g. `127.0.0.1:9184`).
    #[arg(long)]
    pub(crate) http: Option<String>,
    /// Stop once this cycle is reached (the state's next cycle); absent: run until killed.
    #[arg(long)]
    pub(crate) until_cycle: Option<u64>,
    /// How often the control system's clock is read while waiting for the next cycle, ms.
    #[arg(long, default_value_t = 100)]
    pub(crate) poll_ms: u64,
    /// Plant seconds per wall second of the control system's clock, for the clock's
    /// extrapolation while it cannot be read (1 for a plant; the emulator's `--speed`).
    #[arg(long, default_value_t = 1.0)]
    pub(crate) clock_rate: f64,
}

/// Options of `cargo xtask emulate`.
#[derive(clap::Args)]
pub(crate) struct EmulateArgs {
    /// Runtime TOML: the endpoint to listen on (host and port), the clock tag and the tag map.
    #[arg(long)]
    pub(crate) config: PathBuf,
    /// Network description (TOML): the plant.
    #[arg(long)]
    pub(crate) network: PathBuf,
    /// Scenario TOML: the plant's day (demands, outdoor temperature), pre-run and simulator.
    #[arg(long)]
    pub(crate) scenario: PathBuf,
    /// Plant seconds per wall second (300: one 300 s sample per second).
    #[arg(long)]
    pub(crate) speed: f64,
    /// Faults TOML (`[[fault]]` tables, docs/runtime.md).
    #[arg(long)]
    pub(crate) faults: Option<PathBuf>,
    /// Also wait for the runtime's new heartbeat before each sample (the plant in step with
    /// the runtime; not while a `disconnect` fault is active).
    #[arg(long)]
    pub(crate) lockstep: bool,
    /// Samples after the pre-run, instead of the scenario's `steps`.
    #[arg(long)]
    pub(crate) cycles: Option<usize>,
    /// Where to write `plant.csv` (every sample's set-point, heartbeat and outputs) when the
    /// day ends, and the server's certificates (`pki/`).
    #[arg(long)]
    pub(crate) out: PathBuf,
}

/// A state store on a file, written atomically; loads the file when it exists.
pub(crate) struct FileStore {
    pub(crate) path: PathBuf,
}

impl StateStore for FileStore {
    fn load(&mut self) -> Result<Option<String>, String> {
        match std::fs::read_to_string(&self.path) {
            Ok(t) => Ok(Some(t)),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(e) => Err(format!("{}: {e}", self.path.display())),
        }
    }

    fn save(&mut self, text: &str) -> Result<(), String> {
        write_atomic(&self.path, text.as_bytes()).map_err(|e| format!("{e:#}"))
    }
}

/// `host:port` of an `opc.tcp://host:port/path` endpoint.
pub(crate) fn host_port(endpoint: &str) -> anyhow::Result<String> {
    let rest = endpoint.strip_prefix("opc.tcp://").context("not an opc.tcp:// endpoint")?;
    let hp = rest.split('/').next().unwrap_or("");
    if !hp.contains(':') {
        bail!("`{endpoint}` names no port");
    }
    Ok(hp.to_string())
}

fn read_config(path: &Path) -> anyhow::Result<RuntimeConfig> {
    RuntimeConfig::from_toml_str(&read_text(path)?)
        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))
}

/// The files of a serving process: the flags, else the runtime TOML's `[files]` (relative
/// to its directory).
pub(crate) struct ServeFiles {
    pub(crate) network: PathBuf,
    pub(crate) scenario: PathBuf,
    pub(crate) model: PathBuf,
    pub(crate) out: PathBuf,
    pub(crate) state: PathBuf,
    pub(crate) log: PathBuf,
}

pub(crate) fn serve_files(args: &ServeArgs, cfg: &RuntimeConfig) -> anyhow::Result<ServeFiles> {
    let dir = args.config.parent().unwrap_or(Path::new(""));
    let f = &cfg.files;
    let pick = |flag: &Option<PathBuf>, field: &Option<String>, name: &str| match (flag, field) {
        (Some(p), _) => Ok(p.clone()),
        (None, Some(p)) => Ok(dir.join(p)),
        (None, None) => Err(anyhow::anyhow!(
            "{}: files.{name}: not given (nor --{name})",
            args.config.display()
        )),
    };
    let out = pick(&args.out, &f.out, "out")?;
    let in_out = |field: &Option<String>, default: &str| match (&args.out, field) {
        (None, Some(p)) => dir.join(p),
        _ => out.join(default),
    };
    Ok(ServeFiles {
        network: pick(&args.network, &f.network, "network")?,
        scenario: pick(&args.scenario, &f.scenario, "scenario")?,
        model: pick(&args.model, &f.model, "model")?,
        state: in_out(&f.state, "state.json"),
        log: in_out(&f.log, "log.jsonl"),
        out,
    })
}

pub(crate) fn run_serve(args: ServeArgs) -> anyhow::Result<()> {
    let cfg = read_config(&args.config)?;
    let paths = serve_files(&args, &cfg)?;
    let network = crate::csvio::read_network(&paths.network)?;
    let files = read_scenario(&paths.scenario, &network)?;
    let model = load_model(&paths.model, None)?;
    let load_ids: Vec<u32> = network.load_ids().iter().map(|id| id.0).collect();
    if !(args.clock_rate.is_finite() && args.clock_rate > 0.0) {
        bail!("--clock-rate: must be a positive number");
    }
    for dir in [Some(paths.out.as_path()), paths.state.parent(), paths.log.parent()]
        .into_iter()
        .flatten()
        .filter(|d| !d.as_os_str().is_empty())
    {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("{}: cannot create directory", dir.display()))?;
    }
    let mut client = OpcUaClient::new(&cfg.opcua, paths.out.join("pki"))
        .map_err(|e| anyhow::anyhow!("{}: opcua: {e}", args.config.display()))?;
    client.set_clock_rate(args.clock_rate);
    let store = FileStore { path: paths.state.clone() };
    let sc = &files.scenario;
    let (mut rt, start) = Runtime::start(cfg, sc, &files.profile, &model, &load_ids, client, store)
        .map_err(|e| anyhow::anyhow!("{}: {e}", args.config.display()))?;
    eprintln!("start: {start:?}");
    let health = Arc::new(Mutex::new(rt.health().clone()));
    if let Some(addr) = &args.http {
        let listener =
            std::net::TcpListener::bind(addr).with_context(|| format!("--http {addr}"))?;
        let h = health.clone();
        std::thread::spawn(move || dhs_runtime::http::serve(listener, h));
    }
    let log_path = paths.log;
    let mut log = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&log_path)
        .with_context(|| format!("{}: cannot open", log_path.display()))?;
    let poll = Duration::from_millis(args.poll_ms.max(1));
    loop {
        if args.until_cycle.is_some_and(|n| rt.state().cycle >= n) {
            return Ok(());
        }
        // The next cycle is due one sample time after the last one's read, on the control
        // system's clock (at once after a clean start).
        let due = (rt.state().cycle > 0).then(|| rt.state().saved_at_s + sc.tau_s - 1e-3);
        while let Some(due) = due {
            if rt.transport_mut().clock_s() >= due {
                break;
            }
            std::thread::sleep(poll);
        }
        let rec = rt.cycle().map_err(|e| anyhow::anyhow!("cycle: {e}"))?;
        writeln!(log, "{}", rec.to_json_line())
            .with_context(|| format!("{}: cannot write", log_path.display()))?;
        if let Ok(mut h) = health.lock() {
            *h = rt.health().clone();
        }
    }
}

/// The plant an emulator serves: its files and how long it runs.
#[derive(Clone, Copy)]
pub(crate) struct PlantFiles<'a> {
    /// The runtime TOML (named in the errors about its tag map).
    pub(crate) config: &'a Path,
    pub(crate) network: &'a Path,
    pub(crate) scenario: &'a Path,
    pub(crate) faults: Option<&'a Path>,
    /// Samples after the pre-run (default the scenario's `steps`).
    pub(crate) cycles: Option<usize>,
}

/// The emulated plant of `plant` on `listener`; the server (running) and its samples.
pub(crate) fn start_emulator(
    cfg: &RuntimeConfig,
    plant: &PlantFiles<'_>,
    listener: std::net::TcpListener,
    pki: PathBuf,
    (speed, lockstep): (f64, bool),
) -> anyhow::Result<(OpcUaServer, usize)> {
    let PlantFiles { config, network, scenario, faults, cycles } = *plant;
    let network = crate::csvio::read_network(network)?;
    let files = read_scenario(scenario, &network)?;
    let faults = match faults {
        Some(p) => FaultFile::from_toml_str(&read_text(p)?)
            .map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?,
        None => FaultFile { fault: Vec::new() },
    };
    let in_config = |e: dhs_runtime::RuntimeError| anyhow::anyhow!("{}: {e}", config.display());
    let emu = PlantEmulator::new(&network, &files.scenario, &files.profile, cfg, faults)
        .map_err(in_config)?;
    let samples = files.scenario.prerun.steps + cycles.unwrap_or(files.scenario.steps);
    let epoch_s = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs() as f64);
    let opts = ServeOptions { speed, lockstep, samples, epoch_s };
    let server = OpcUaServer::start(emu, cfg, listener, pki, opts).map_err(in_config)?;
    Ok((server, samples))
}

/// `plant.csv`: every sample's applied set-point, the heartbeat of the last command taken
/// before it ran (empty: none yet), and the plant's outputs.
pub(crate) fn plant_csv(record: &PlantRecord) -> String {
    let mut s = String::from("sample,prerun,T0s,heartbeat,T0r,q0");
    let n = record.samples.first().map_or(0, |p| p.outputs.ts_c.len());
    for i in 0..n {
        s += &format!(",Ts[{i}]");
    }
    s.push('\n');
    for (k, p) in record.samples.iter().enumerate() {
        let hb =
            record.heartbeats.get(k).copied().flatten().map_or(String::new(), |h| h.to_string());
        s += &format!(
            "{k},{},{},{hb},{},{}",
            u8::from(p.prerun),
            p.t0s_c,
            p.outputs.t0r_c,
            p.outputs.q0_kg_s
        );
        for t in &p.outputs.ts_c {
            s += &format!(",{t}");
        }
        s.push('\n');
    }
    s
}

pub(crate) fn run_emulate(args: EmulateArgs) -> anyhow::Result<()> {
    let cfg = read_config(&args.config)?;
    if args.speed.is_nan() || args.speed <= 0.0 {
        bail!("--speed: must be positive (plant seconds per wall second)");
    }
    let hp = host_port(&cfg.opcua.endpoint)
        .map_err(|e| anyhow::anyhow!("{}: opcua.endpoint: {e}", args.config.display()))?;
    let listener = std::net::TcpListener::bind(&hp).with_context(|| {
        format!("{}: opcua.endpoint: cannot listen on {hp}", args.config.display())
    })?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("{}: cannot create directory", args.out.display()))?;
    let plant = PlantFiles {
        config: &args.config,
        network: &args.network,
        scenario: &args.scenario,
        faults: args.faults.as_deref(),
        cycles: args.cycles,
    };
    let (mut server, samples) =
        start_emulator(&cfg, &plant, listener, args.out.join("pki"), (args.speed, args.lockstep))?;
    eprintln!("emulating {samples} samples on {} at {}x", cfg.opcua.endpoint, args.speed);
    let t = Instant::now();
    server.wait()?;
    let wall = t.elapsed().as_secs_f64();
    // The answers to the last requests (the write that ended the day) still go out.
    std::thread::sleep(Duration::from_millis(500));
    let record = server.finish()?;
    write_atomic(&args.out.join("plant.csv"), plant_csv(&record).as_bytes())?;
    eprintln!(
        "{} samples in {wall:.1} s wall; {} commands taken, {} repeated heartbeats",
        record.samples.len(),
        record.writes.len(),
        record.repeats
    );
    Ok(())
}

/// Waits for `child` at most `limit`; kills it after.
pub(crate) fn wait_child(child: &mut std::process::Child, limit: Duration) -> anyhow::Result<()> {
    let t = Instant::now();
    loop {
        if let Some(status) = child.try_wait()? {
            if !status.success() {
                bail!("serve exited with {status}");
            }
            return Ok(());
        }
        if t.elapsed() > limit {
            child.kill()?;
            child.wait()?;
            bail!("serve did not finish within {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// `kill_test.json`: a day of `serve` processes over OPC UA against the emulator in step with
/// them, each killed with SIGKILL at a random cycle and restarted, against the in-memory day.
#[derive(Debug, Clone, serde::Serialize)]
pub(crate) struct KillReport {
    /// Samples the plant ran (pre-run and day).
    pub(crate) samples: usize,
    /// The plant's sample count when each kill was sent.
    pub(crate) killed_at: Vec<u64>,
    /// Largest |T0s| difference of a sample to the in-memory day, K.
    pub(crate) max_setpoint_diff_k: f64,
    /// Largest |Ts| difference of a load at a sample to the in-memory day, K.
    pub(crate) max_ts_diff_k: f64,
    /// Heartbeats the plant took, in order: 0, 1, ..., samples - 1 when no cycle was lost or
    /// applied twice.
    pub(crate) heartbeats_in_order: bool,
    /// Heartbeats written again unchanged by a restarted runtime (not taken twice).
    pub(crate) repeated_heartbeats: u64,
    /// Cycle latencies (read to end of write, without the solve) over the logged cycles
    /// after the warm-up, ms.
    pub(crate) latency_p50_ms: f64,
    pub(crate) latency_p99_ms: f64,
    pub(crate) latency_max_ms: f64,
    /// Wall time of the OPC UA day, s, and plant seconds per wall second.
    pub(crate) wall_s: f64,
    pub(crate) speed_x: f64,
}

/// Runs `serve` (the executable `exe`) against an in-process emulator in lock-step for the
/// day of `cfg`'s scenario, killing it with SIGKILL at `kills` random cycles (seed `seed`)
/// and restarting it; compares the plant's day with `reference` (the in-memory day's
/// samples).
#[allow(clippy::too_many_arguments)]
pub(crate) fn kill_test(
    exe: &Path,
    cfg: &RuntimeConfig,
    files: [&Path; 3],
    cycles: Option<usize>,
    reference: &[dhs_runtime::PlantSample],
    tau_s: f64,
    kills: usize,
    seed: u64,
    out: &Path,
) -> anyhow::Result<KillReport> {
    use rand::{Rng, SeedableRng};
    let [network, scenario, model] = files;
    std::fs::create_dir_all(out)
        .with_context(|| format!("{}: cannot create directory", out.display()))?;
    for f in ["state.json", "log.jsonl"] {
        let _ = std::fs::remove_file(out.join(f));
    }
    let listener = std::net::TcpListener::bind("127.0.0.1:0").context("listen")?;
    let port = listener.local_addr()?.port();
    let mut cfg = cfg.clone();
    cfg.opcua.endpoint = format!("opc.tcp://127.0.0.1:{port}/");
    // The copy's files are the flags below.
    cfg.files = dhs_runtime::Files::default();
    let cfg_path = out.join("runtime.toml");
    write_atomic(&cfg_path, toml::to_string(&cfg)?.as_bytes())?;
    let plant = PlantFiles { config: &cfg_path, network, scenario, faults: None, cycles };
    let (mut server, samples) =
        start_emulator(&cfg, &plant, listener, out.join("pki-emulator"), (f64::INFINITY, true))?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut at: Vec<u64> = Vec::new();
    while at.len() < kills.min(samples.saturating_sub(2)) {
        let c = rng.random_range(1..samples as u64 - 1);
        if !at.contains(&c) {
            at.push(c);
        }
    }
    at.sort_unstable();
    let stderr = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(out.join("serve.stderr"))
        .context("serve.stderr")?;
    let spawn = || -> anyhow::Result<std::process::Child> {
        let mut cmd = std::process::Command::new(exe);
        cmd.arg("serve")
            .arg("--config")
            .arg(&cfg_path)
            .arg("--network")
            .arg(network)
            .arg("--scenario")
            .arg(scenario)
            .arg("--model")
            .arg(model)
            .arg("--out")
            .arg(out)
            .arg("--until-cycle")
            .arg(samples.to_string())
            .arg("--poll-ms")
            .arg("1")
            .stdout(std::process::Stdio::null())
            .stderr(stderr.try_clone()?);
        cmd.spawn().with_context(|| format!("{}: cannot start", exe.display()))
    };
    let t = Instant::now();
    let mut child = spawn()?;
    let mut killed_at = Vec::new();
    let limit = Duration::from_secs(60 + 2 * samples as u64);
    for &c in &at {
        while server.samples_run() < c {
            if t.elapsed() > limit {
                child.kill()?;
                bail!("the plant stalled at sample {}", server.samples_run());
            }
            if let Some(status) = child.try_wait()? {
                bail!("serve exited with {status} before cycle {c}");
            }
            std::thread::sleep(Duration::from_micros(200));
        }
        // Somewhere inside the next cycle.
        std::thread::sleep(Duration::from_micros(rng.random_range(0..3000)));
        killed_at.push(server.samples_run());
        child.kill()?; // SIGKILL
        child.wait()?;
        child = spawn()?;
    }
    wait_child(&mut child, limit.saturating_sub(t.elapsed()))?;
    server.wait()?;
    let wall_s = t.elapsed().as_secs_f64();
    let record = server.finish()?;
    let mut max_sp = 0.0f64;
    let mut max_ts = 0.0f64;
    if record.samples.len() != reference.len() {
        bail!(
            "the plant ran {} samples, the in-memory day {}",
            record.samples.len(),
            reference.len()
        );
    }
    for (a, b) in record.samples.iter().zip(reference) {
        max_sp = max_sp.max((a.t0s_c - b.t0s_c).abs());
        for (x, y) in a.outputs.ts_c.iter().zip(&b.outputs.ts_c) {
            max_ts = max_ts.max((x - y).abs());
        }
    }
    let in_order = record.writes.len() == samples
        && record.writes.iter().enumerate().all(|(k, w)| w.cycle == k as u64);
    let log = read_text(&out.join("log.jsonl"))?;
    let mut lat: Vec<f64> = log
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter(|v| v["mode"] != "warmup")
        .filter_map(|v| v["latency_s"].as_f64())
        .map(|s| s * 1e3)
        .collect();
    lat.sort_by(f64::total_cmp);
    let q = |p: f64| lat.get(((lat.len().max(1) - 1) as f64 * p).round() as usize).copied();
    Ok(KillReport {
        samples,
        killed_at,
        max_setpoint_diff_k: max_sp,
        max_ts_diff_k: max_ts,
        heartbeats_in_order: in_order,
        repeated_heartbeats: record.repeats,
        latency_p50_ms: q(0.5).unwrap_or(f64::NAN),
        latency_p99_ms: q(0.99).unwrap_or(f64::NAN),
        latency_max_ms: lat.last().copied().unwrap_or(f64::NAN),
        wall_s,
        speed_x: samples as f64 * tau_s / wall_s,
    })
}
