//! `cargo xtask runtime-day`: the runtime (`dhs-runtime`) in lock-step with the in-memory
//! plant emulator (the `dhs-sim` plant behind the same tag map) as fast as it runs, with the
//! faults of a faults TOML; or `--matrix`, the built-in fault matrix. Writes the JSON log
//! (`log.jsonl`, one line per cycle), the state file of every cycle (`state.json`, atomically)
//! and `runtime_summary.json` (modes, latencies, the loads' bound), or `fault_matrix.json` and
//! `fault_matrix.md`. The plant starts fresh, so the runtime always starts clean here.

#[cfg(test)]
mod tests;

use std::cell::RefCell;
use std::path::{Path, PathBuf};
use std::rc::Rc;

use anyhow::{Context, bail};
use dhs_control::{ControlModel, DayProfile, Scenario};
use dhs_graph::Network;
use dhs_runtime::{
    CycleRecord, FaultFile, MemoryStore, Mode, PlantEmulator, Runtime, RuntimeConfig, Start,
    StateStore,
};
use serde::Serialize;

use crate::control::{load_model, read_scenario};
use crate::fsutil::{read_text, write_atomic};

/// Options of `cargo xtask runtime-day`.
#[derive(clap::Args)]
pub(crate) struct RuntimeDayArgs {
    /// Runtime TOML: endpoint, tag map, checks, modes (`configs/runtime/aroma.toml`).
    #[arg(long)]
    config: PathBuf,
    /// Network description (TOML).
    #[arg(long)]
    network: PathBuf,
    /// Scenario TOML (its day profile, pre-run, NMPC and deadline `[nmpc.sqp] time_budget_s`).
    #[arg(long)]
    scenario: PathBuf,
    /// Model directory (`model.json` + `model.safetensors`).
    #[arg(long)]
    model: PathBuf,
    /// Faults TOML (`[[fault]]` tables, docs/runtime.md).
    #[arg(long)]
    faults: Option<PathBuf>,
    /// Cycles after the warm-up, instead of the scenario's `steps`.
    #[arg(long)]
    cycles: Option<usize>,
    /// Run the built-in fault matrix instead of one day (each row a fresh plant and runtime);
    /// faults start at the fourth cycle after the warm-up.
    #[arg(long)]
    matrix: bool,
    /// Run the day over OPC UA instead: `serve` processes against the emulator in lock-step,
    /// each killed with SIGKILL at one of this many random cycles and restarted (0: no
    /// kill), compared with the in-memory day; writes `kill_test.json`.
    #[arg(long)]
    kill_test: Option<usize>,
    /// Seed of the kill cycles.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Output directory.
    #[arg(long)]
    out: PathBuf,
}

/// A state store writing `path` atomically every cycle; it loads nothing (the plant is new).
struct FileStore {
    path: PathBuf,
}

impl StateStore for FileStore {
    fn load(&mut self) -> Result<Option<String>, String> {
        Ok(None)
    }

    fn save(&mut self, text: &str) -> Result<(), String> {
        write_atomic(&self.path, text.as_bytes()).map_err(|e| format!("{e:#}"))
    }
}

/// `runtime_summary.json`.
#[derive(Debug, Clone, Serialize)]
struct DaySummary {
    cycles: usize,
    warmup_cycles: usize,
    mode_cycles: std::collections::BTreeMap<&'static str, usize>,
    fault_cycles: usize,
    /// Read to end of write without the solve, over the cycles after the warm-up, ms.
    latency_p50_ms: f64,
    latency_p99_ms: f64,
    latency_max_ms: f64,
    /// NMPC solve times, s.
    solve_p50_s: f64,
    solve_p99_s: f64,
    /// Largest shortfall of any load's supply temperature under its lower bound after the
    /// warm-up, K (0: kept).
    max_ts_shortfall_k: f64,
    wall_s: f64,
}

fn quantile(v: &mut [f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

struct Inputs {
    cfg: RuntimeConfig,
    network: Network,
    sc: Scenario,
    profile: DayProfile,
    model: ControlModel,
    load_ids: Vec<u32>,
}

/// One run: the records and the plant.
fn run_once(
    inp: &Inputs,
    sc: &Scenario,
    faults: FaultFile,
    cycles: usize,
    store: &mut dyn FnMut(&str) -> Result<(), String>,
    initial_state: Option<String>,
    log: &mut dyn FnMut(&CycleRecord),
) -> anyhow::Result<(Vec<CycleRecord>, PlantEmulator, Start)> {
    struct Through<'s> {
        mem: MemoryStore,
        sink: &'s mut dyn FnMut(&str) -> Result<(), String>,
    }
    impl StateStore for Through<'_> {
        fn load(&mut self) -> Result<Option<String>, String> {
            self.mem.load()
        }
        fn save(&mut self, text: &str) -> Result<(), String> {
            (self.sink)(text)
        }
    }
    let plant = Rc::new(RefCell::new(PlantEmulator::new(
        &inp.network,
        sc,
        &inp.profile,
        &inp.cfg,
        faults,
    )?));
    let mem = MemoryStore::default();
    mem.set_text(initial_state);
    let (mut rt, start) = Runtime::start(
        inp.cfg.clone(),
        sc,
        &inp.profile,
        &inp.model,
        &inp.load_ids,
        plant.clone(),
        Through { mem, sink: store },
    )?;
    let total = rt.state().warmup_left + cycles;
    let mut recs = Vec::with_capacity(total);
    for _ in 0..total {
        let r = rt.cycle()?;
        log(&r);
        recs.push(r);
        plant.borrow_mut().advance()?;
    }
    drop(rt);
    let plant = Rc::try_unwrap(plant)
        .map_err(|_| anyhow::anyhow!("the plant is still shared"))?
        .into_inner();
    Ok((recs, plant, start))
}

/// The largest shortfall of a load's Ts under the scenario's bound over the day's samples, K.
fn shortfall(sc: &Scenario, plant: &PlantEmulator) -> f64 {
    let mut worst = 0.0f64;
    for (k, s) in plant.samples.iter().filter(|s| !s.prerun).enumerate() {
        let lo = sc.ts_min.at(k % sc.ts_min.steps_per_day);
        for t in &s.outputs.ts_c {
            worst = worst.max(lo - t);
        }
    }
    worst
}

fn summary(recs: &[CycleRecord], sc: &Scenario, plant: &PlantEmulator, wall_s: f64) -> DaySummary {
    let after: Vec<&CycleRecord> = recs.iter().filter(|r| r.mode != Mode::Warmup).collect();
    let mut lat: Vec<f64> = after.iter().map(|r| r.latency_s * 1e3).collect();
    let mut solve: Vec<f64> =
        after.iter().filter(|r| r.solver_status.is_some()).map(|r| r.solve_s).collect();
    let mut mode_cycles = std::collections::BTreeMap::new();
    for r in recs {
        *mode_cycles.entry(r.mode.name()).or_default() += 1;
    }
    DaySummary {
        cycles: recs.len(),
        warmup_cycles: recs.len() - after.len(),
        mode_cycles,
        fault_cycles: recs.iter().filter(|r| r.status != "ok").count(),
        latency_p50_ms: quantile(&mut lat, 0.5),
        latency_p99_ms: quantile(&mut lat, 0.99),
        latency_max_ms: lat.iter().copied().fold(0.0, f64::max),
        solve_p50_s: quantile(&mut solve, 0.5),
        solve_p99_s: quantile(&mut solve, 0.99),
        max_ts_shortfall_k: shortfall(sc, plant),
        wall_s,
    }
}

pub(crate) fn run(args: RuntimeDayArgs) -> anyhow::Result<()> {
    let cfg_text = read_text(&args.config)?;
    let cfg = RuntimeConfig::from_toml_str(&cfg_text)
        .map_err(|e| anyhow::anyhow!("{}: {e}", args.config.display()))?;
    let network = crate::csvio::read_network(&args.network)?;
    let files = read_scenario(&args.scenario, &network)?;
    let faults = match &args.faults {
        Some(p) => FaultFile::from_toml_str(&read_text(p)?)
            .map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?,
        None => FaultFile { fault: Vec::new() },
    };
    if args.matrix && args.faults.is_some() {
        bail!("--matrix runs the built-in faults: it takes no --faults");
    }
    let model = load_model(&args.model, None)?;
    let load_ids = network.load_ids().iter().map(|id| id.0).collect();
    let cycles = args.cycles.unwrap_or(files.scenario.steps);
    let inp = Inputs { cfg, network, sc: files.scenario, profile: files.profile, model, load_ids };
    let mut inputs = vec![args.config.as_path(), args.network.as_path(), args.scenario.as_path()];
    inputs.push(args.model.as_path());
    inputs.extend(args.faults.as_deref());
    if let Some(kills) = args.kill_test {
        if args.matrix || args.faults.is_some() {
            bail!("--kill-test runs the day without faults: it takes no --matrix or --faults");
        }
        let (_, plant, _) = run_once(
            &inp,
            &inp.sc,
            FaultFile { fault: Vec::new() },
            cycles,
            &mut |_| Ok(()),
            None,
            &mut |_| {},
        )?;
        let exe = std::env::current_exe().context("the executable's path")?;
        let files = [args.network.as_path(), args.scenario.as_path(), args.model.as_path()];
        let report = crate::serve::kill_test(
            &exe,
            &inp.cfg,
            files,
            Some(cycles),
            &plant.samples,
            inp.sc.tau_s,
            kills,
            args.seed,
            &args.out,
        )?;
        let text = serde_json::to_string_pretty(&report)? + "\n";
        write_atomic(&args.out.join("kill_test.json"), text.as_bytes())?;
        eprintln!("{text}");
        return Ok(());
    }
    if args.matrix {
        let outs = [args.out.join("fault_matrix.json"), args.out.join("fault_matrix.md")];
        crate::fsutil::check_outputs(&outs, &inputs)?;
        return matrix(&inp, cycles, &args.out);
    }
    let outs = [
        args.out.join("log.jsonl"),
        args.out.join("state.json"),
        args.out.join("runtime_summary.json"),
    ];
    crate::fsutil::check_outputs(&outs, &inputs)?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("{}: cannot create directory", args.out.display()))?;
    let mut file_store = FileStore { path: args.out.join("state.json") };
    let mut log = String::new();
    let t = std::time::Instant::now();
    let (recs, plant, _) = run_once(
        &inp,
        &inp.sc,
        faults,
        cycles,
        &mut |text| file_store.save(text),
        None,
        &mut |r| {
            log.push_str(&r.to_json_line());
            log.push('\n');
        },
    )?;
    let s = summary(&recs, &inp.sc, &plant, t.elapsed().as_secs_f64());
    write_atomic(&args.out.join("log.jsonl"), log.as_bytes())?;
    let text = serde_json::to_string_pretty(&s)? + "\n";
    write_atomic(&args.out.join("runtime_summary.json"), text.as_bytes())?;
    eprintln!("{text}");
    Ok(())
}

/// One row of the fault matrix.
#[derive(Debug, Clone, Serialize)]
struct Row {
    fault: String,
    /// Modes other than the NMPC's after the warm-up, in order of appearance.
    modes: Vec<&'static str>,
    /// Cycles from the fault's start to the first cycle out of the NMPC mode (None: never).
    cycles_to_degraded: Option<usize>,
    /// Cycles from the fault's start to the first fallback cycle.
    cycles_to_fallback: Option<usize>,
    /// Cycles after the fault's end until the NMPC decides again.
    cycles_back_to_nmpc: Option<usize>,
    /// The first cycle's failed check or fault.
    detected_as: String,
    max_ts_shortfall_k: f64,
    /// The fault-free run's shortfall, K.
    baseline_shortfall_k: f64,
    start: String,
}

fn matrix(inp: &Inputs, cycles: usize, out: &Path) -> anyhow::Result<()> {
    let warmup = inp.sc.prerun.steps;
    let at = warmup + 3;
    let first_ts = format!("Ts_{}", inp.load_ids[0]);
    let last_ts = format!("Ts_{}", inp.load_ids[inp.load_ids.len() - 1]);
    let first_p = format!("P_{}", inp.load_ids[0]);
    let f = |kind: &str, tag: &str, n: usize, value: Option<f64>| {
        let v = value.map_or(String::new(), |v| format!("value = {v}\n"));
        format!(
            "[[fault]]\nkind = \"{kind}\"\ntag = \"{tag}\"\nfrom_cycle = {at}\ncycles = {n}\n{v}"
        )
    };
    let g = |kind: &str, n: usize, value: Option<f64>| {
        let v = value.map_or(String::new(), |v| format!("value = {v}\n"));
        format!("[[fault]]\nkind = \"{kind}\"\nfrom_cycle = {at}\ncycles = {n}\n{v}")
    };
    // (name, faults TOML, (fault start, end) in cycles, scenario edit, initial state)
    let mut rows: Vec<(String, String, usize)> = vec![
        (format!("NaN {first_ts}, 1 cycle"), f("nan", &first_ts, 1, None), 1),
        (format!("NaN {first_ts}, 4 cycles"), f("nan", &first_ts, 4, None), 4),
        ("bad status T0r, 1 cycle".into(), f("bad", "T0r", 1, None), 1),
        ("bad status q0, 6 cycles".into(), f("bad", "q0", 6, None), 6),
        (format!("uncertain status {last_ts}, 2 cycles"), f("uncertain", &last_ts, 2, None), 2),
        (format!("missing tag {first_p}, 3 cycles"), f("drop", &first_p, 3, None), 3),
        ("missing tag T0r, 8 cycles".into(), f("drop", "T0r", 8, None), 8),
        (
            format!("out of range {first_ts} +500 K, 1 cycle"),
            f("offset", &first_ts, 1, Some(500.0)),
            1,
        ),
        ("out of range q0 -300 kg/s, 2 cycles".into(), f("offset", "q0", 2, Some(-300.0)), 2),
        (format!("spike {last_ts} +40 K, 1 cycle"), f("offset", &last_ts, 1, Some(40.0)), 1),
        (format!("step {first_ts} +20 K, 12 cycles"), f("offset", &first_ts, 12, Some(20.0)), 12),
        (format!("frozen {first_ts}, 12 cycles"), f("freeze", &first_ts, 12, None), 12),
        ("stale time stamp T0r, 6 cycles".into(), f("stale", "T0r", 6, None), 6),
        (format!("stale time stamp {first_p}, 6 cycles"), f("stale", &first_p, 6, None), 6),
        ("disconnect, 1 cycle".into(), g("disconnect", 1, None), 1),
        ("disconnect, 6 cycles".into(), g("disconnect", 6, None), 6),
        ("delay 600 s, 4 cycles".into(), g("delay", 4, Some(600.0)), 4),
        ("delay 1200 s, 4 cycles".into(), g("delay", 4, Some(1200.0)), 4),
        (
            format!("NaN {first_ts} and bad {last_ts}, 3 cycles"),
            f("nan", &first_ts, 3, None) + &f("bad", &last_ts, 3, None),
            3,
        ),
    ];
    rows.insert(0, ("none".into(), String::new(), 0));
    let mut table = Vec::new();
    let mut baseline = f64::NAN;
    let mut baseline_state = None;
    for (name, faults, n) in &rows {
        let ff = FaultFile::from_toml_str(faults)?;
        let mut last_state = None;
        let (recs, plant, start) = run_once(
            inp,
            &inp.sc,
            ff,
            cycles,
            &mut |t| {
                last_state = Some(t.to_string());
                Ok(())
            },
            None,
            &mut |_| {},
        )?;
        let shortfall_k = shortfall(&inp.sc, &plant);
        if name == "none" {
            baseline = shortfall_k;
            baseline_state = last_state;
        }
        table.push(row(name, &recs, at, at + n, shortfall_k, baseline, &start));
        eprintln!("{name}: {:?}", table.last().map(|r| &r.modes));
    }
    // The deadline: a time budget no solve meets.
    let mut late = inp.sc.clone();
    late.nmpc.sqp.time_budget_s = 1e-9;
    let (recs, plant, start) = run_once(
        inp,
        &late,
        FaultFile { fault: Vec::new() },
        cycles,
        &mut |_| Ok(()),
        None,
        &mut |_| {},
    )?;
    table.push(row(
        "solve over its deadline, every cycle",
        &recs,
        warmup,
        warmup + cycles,
        shortfall(&late, &plant),
        baseline,
        &start,
    ));
    // Model mismatch and a state too old at start.
    if let Some(state) = baseline_state {
        type Edit = fn(&mut serde_json::Value);
        let edits: [(&str, Edit); 2] = [
            ("state of another model at start", |v| {
                v["controller"]["model"] = serde_json::json!("another model")
            }),
            ("state file too old at start", |v| v["saved_at_s"] = serde_json::json!(-1.0e6)),
        ];
        for (label, edit) in edits {
            let mut v: serde_json::Value = serde_json::from_str(&state)?;
            edit(&mut v);
            let (recs, plant, start) = run_once(
                inp,
                &inp.sc,
                FaultFile { fault: Vec::new() },
                cycles,
                &mut |_| Ok(()),
                Some(v.to_string()),
                &mut |_| {},
            )?;
            table.push(row(label, &recs, 0, 0, shortfall(&inp.sc, &plant), baseline, &start));
        }
    }
    let json = serde_json::to_string_pretty(&table)? + "\n";
    write_atomic(&out.join("fault_matrix.json"), json.as_bytes())?;
    let mut md = String::from(
        "| fault | modes after the warm-up | cycles to degraded | to fallback | back to NMPC after the fault | detected as | max Ts shortfall, K (no fault) | start |\n|---|---|---|---|---|---|---|---|\n",
    );
    let o = |v: Option<usize>| v.map_or("–".to_string(), |v| v.to_string());
    for r in &table {
        md += &format!(
            "| {} | {} | {} | {} | {} | {} | {:.3} ({:.3}) | {} |\n",
            r.fault,
            if r.modes.is_empty() { "nmpc only".to_string() } else { r.modes.join(", ") },
            o(r.cycles_to_degraded),
            o(r.cycles_to_fallback),
            o(r.cycles_back_to_nmpc),
            r.detected_as,
            r.max_ts_shortfall_k,
            r.baseline_shortfall_k,
            r.start
        );
    }
    write_atomic(&out.join("fault_matrix.md"), md.as_bytes())?;
    eprintln!("{md}");
    Ok(())
}

fn row(
    name: &str,
    recs: &[CycleRecord],
    from: usize,
    to: usize,
    shortfall_k: f64,
    baseline: f64,
    start: &Start,
) -> Row {
    let mut modes = Vec::new();
    for r in recs.iter().skip_while(|r| r.mode == Mode::Warmup) {
        if r.mode != Mode::Nmpc && !modes.contains(&r.mode.name()) {
            modes.push(r.mode.name());
        }
    }
    let first = |pred: &dyn Fn(&CycleRecord) -> bool| recs.iter().skip(from).position(pred);
    let detected =
        recs.get(from).and_then(|r| r.faults.first().cloned()).unwrap_or_else(|| "–".to_string());
    Row {
        fault: name.to_string(),
        modes,
        cycles_to_degraded: if to > from {
            first(&|r| matches!(r.mode, Mode::Hold | Mode::Fallback))
        } else {
            None
        },
        cycles_to_fallback: if to > from { first(&|r| r.mode == Mode::Fallback) } else { None },
        cycles_back_to_nmpc: if to > from {
            recs.iter().skip(to).position(|r| r.mode == Mode::Nmpc)
        } else {
            None
        },
        detected_as: detected,
        max_ts_shortfall_k: shortfall_k,
        baseline_shortfall_k: baseline,
        start: match start {
            Start::Resumed { cycle } => format!("resumed at {cycle}"),
            Start::Clean { reason } => format!("clean: {reason}"),
        },
    }
}
