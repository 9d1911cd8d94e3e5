//! Tests of the runtime against the in-memory plant emulator on the two-load network with a
//! seeded untrained GRU: without faults the runtime applies the set-points of `run_day` to
//! the bit; killed at random cycles (between cycles, inside a cycle before its save, or after
//! its save) and restarted from its state it continues the same day (within the restart
//! tolerance of `NmpcController`), losing no cycle and applying none twice; injected faults
//! each lead to their documented mode; a stale, foreign or damaged state starts clean; and
//! `/health` and `/metrics` answer over HTTP.

use std::cell::RefCell;
use std::rc::Rc;

use dhs_control::{ControlModel, DayProfile, Policy, Scenario, run_day};
use dhs_graph::Network;
use rand::{Rng, SeedableRng};

use crate::*;

const TINY: &str = include_str!("../tests/fixtures/tiny_network.toml");
const SCENARIO: &str = include_str!("../tests/fixtures/aroma_day.toml");

/// The tag map of the two-load network (node ids of the emulator's namespace).
const CONFIG: &str = include_str!("../tests/fixtures/tiny_runtime.toml");

/// How far a restarted day may drift from the uninterrupted one, K (`dhs-control`'s restart
/// tolerance: the rebuilt QP solver's equilibration).
const RESTART_TOL_K: f64 = 1e-6;

pub(crate) const PRERUN: usize = 6;
pub(crate) const STEPS: usize = 14;

fn scenario(edit: &dyn Fn(String) -> String) -> Scenario {
    let text = SCENARIO
        .replacen("steps = 288\n", &format!("steps = {STEPS}\n"), 1)
        .replacen("[prerun]\nsteps = 288", &format!("[prerun]\nsteps = {PRERUN}"), 1)
        .replacen("horizon_steps = 72", "horizon_steps = 12", 1)
        .replacen("block_steps = 6", "block_steps = 3", 1);
    Scenario::from_toml_str(&edit(text)).expect("scenario")
}

fn day() -> DayProfile {
    let csv = "hour,price_eur_mwh,demand_frac_1,demand_frac_2\n".to_string()
        + &(0..24)
            .map(|h| format!("{h},{},0.7,0.8\n", if h < 1 { 40.0 } else { 200.0 }))
            .collect::<String>();
    DayProfile::from_csv_str(&csv, &[1, 2], &[100.0, 150.0], 12).expect("day")
}

/// A seeded, untrained 4-state GRU of the two-load network.
fn model() -> ControlModel {
    use pi_rnn::{Architecture, ModelFile};
    use rnn_core::{CellKind, StackedDims, StackedRnn};
    let dims = StackedDims { n_u: 3, hidden: 4, layers: 1, n_y: 8 };
    let rnn = StackedRnn::new(CellKind::Gru, dims, 11).expect("model");
    let stats = [
        ("T0s", [75.0, 5.0]),
        ("P_1", [70.0, 15.0]),
        ("P_2", [100.0, 25.0]),
        ("T0r", [45.0, 2.0]),
        ("q0", [1.5, 0.4]),
        ("Ts_1", [74.0, 5.0]),
        ("Tc_1", [45.0, 1.0]),
        ("qc_1", [0.6, 0.1]),
        ("Ts_2", [73.0, 5.0]),
        ("Tc_2", [45.0, 1.0]),
        ("qc_2", [0.9, 0.2]),
    ];
    let names = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    let file = ModelFile {
        format: pi_rnn::MODEL_FORMAT.to_string(),
        tau_s: 300.0,
        inputs: names(&["T0s", "P_1", "P_2"]),
        outputs: names(&["T0r", "q0", "Ts_1", "Tc_1", "qc_1", "Ts_2", "Tc_2", "qc_2"]),
        signals: stats.iter().map(|(n, s)| (n.to_string(), *s)).collect(),
        architecture: Architecture::Gru { hidden: 4, layers: 1 },
        seed: 11,
    };
    let json = file.to_json_string().expect("json");
    let bytes = rnn.to_safetensors_bytes().expect("safetensors");
    ControlModel::from_model_files(&json, &bytes).expect("model files load")
}

pub(crate) struct Setup {
    pub(crate) net: Network,
    pub(crate) sc: Scenario,
    pub(crate) profile: DayProfile,
    pub(crate) model: ControlModel,
    pub(crate) cfg: RuntimeConfig,
}

pub(crate) fn setup(edit: &dyn Fn(String) -> String) -> Setup {
    Setup {
        net: Network::from_toml_str(TINY).expect("network"),
        sc: scenario(edit),
        profile: day(),
        model: model(),
        cfg: RuntimeConfig::from_toml_str(CONFIG).expect("config"),
    }
}

pub(crate) type Plant = Rc<RefCell<PlantEmulator>>;

fn plant(s: &Setup, faults: &str) -> Plant {
    let faults = FaultFile::from_toml_str(faults).expect("faults");
    Rc::new(RefCell::new(
        PlantEmulator::new(&s.net, &s.sc, &s.profile, &s.cfg, faults).expect("plant"),
    ))
}

fn start<'a>(
    s: &'a Setup,
    p: &Plant,
    store: &MemoryStore,
) -> (Runtime<'a, Plant, MemoryStore>, Start) {
    Runtime::start(s.cfg.clone(), &s.sc, &s.profile, &s.model, &[1, 2], p.clone(), store.clone())
        .expect("runtime starts")
}

/// Runs `cycles` cycles, one plant sample after each; the records.
pub(crate) fn run(s: &Setup, faults: &str, cycles: usize) -> (Vec<CycleRecord>, Plant) {
    let p = plant(s, faults);
    let store = MemoryStore::default();
    let (mut rt, st) = start(s, &p, &store);
    assert!(matches!(st, Start::Clean { .. }), "{st:?}");
    let mut recs = Vec::new();
    for _ in 0..cycles {
        recs.push(rt.cycle().expect("cycle"));
        p.borrow_mut().advance().expect("plant");
    }
    (recs, p)
}

fn modes(recs: &[CycleRecord]) -> String {
    recs.iter()
        .map(|r| match r.mode {
            Mode::Warmup => 'w',
            Mode::Nmpc => 'n',
            Mode::Hold => 'h',
            Mode::Fallback => 'f',
        })
        .collect()
}

/// Without faults the runtime's set-points are `run_day`'s to the bit: the same calls to the
/// controller (the pre-run as the warm-up, then decide and observe alternating), with the
/// measurements through the tags.
#[test]
fn without_faults_the_runtime_applies_the_set_points_of_run_day() {
    let s = setup(&|t| t);
    let whole =
        run_day(&s.net, &s.sc, &s.profile, Policy::Nmpc(&s.model), &mut |_, _| {}).expect("day");
    let (recs, p) = run(&s, "", PRERUN + STEPS);
    assert_eq!(modes(&recs), "w".repeat(PRERUN) + &"n".repeat(STEPS));
    assert!(recs.iter().all(|r| r.status == "ok" && r.written), "{:?}", recs[0]);
    let p = p.borrow();
    let applied: Vec<f64> = p.samples.iter().filter(|x| !x.prerun).map(|x| x.t0s_c).collect();
    assert_eq!(applied.len(), STEPS);
    for (k, (a, r)) in applied.iter().zip(&whole.records).enumerate() {
        assert_eq!(a.to_bits(), r.t0s_c.to_bits(), "sample {k}: {a} vs {}", r.t0s_c);
    }
    for (x, r) in p.samples.iter().filter(|x| !x.prerun).zip(&whole.records) {
        assert_eq!(x.outputs.ts_c, r.out.ts_c);
    }
    // The log line is JSON with the documented keys.
    let line: serde_json::Value = serde_json::from_str(&recs[PRERUN].to_json_line()).expect("json");
    for key in [
        "cycle",
        "sample",
        "mode",
        "status",
        "measurements",
        "checks",
        "solve_s",
        "setpoint_c",
        "latency_s",
    ] {
        assert!(line.get(key).is_some(), "{key}");
    }
    assert_eq!(line["mode"], "nmpc");
    assert_eq!(line["checks"]["Ts_1"], "ok");
}

/// Killed at random cycles and restarted from the saved state: between two cycles, inside a
/// cycle before its save (nothing of the cycle was written; it is run again from the previous
/// state), or after its save (its command may or may not have reached the plant; the restart
/// writes it again before the plant's next sample). The plant's day equals the uninterrupted
/// one within the restart tolerance; every heartbeat reaches the plant in order, none is
/// skipped, and a heartbeat repeats only when a restart wrote its pending command again.
#[test]
fn a_runtime_killed_at_random_cycles_continues_the_day() {
    let s = setup(&|t| t);
    let (whole, wp) = run(&s, "", PRERUN + STEPS);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let p = plant(&s, "");
    let store = MemoryStore::default();
    let (mut rt, _) = start(&s, &p, &store);
    let (mut kills, mut before_save, mut after_save, mut resumed) = (0, 0, 0, 0);
    let mut restart = |rt, c: u64| {
        drop(rt);
        let (again, st) = start(&s, &p, &store);
        match st {
            Start::Resumed { cycle } => {
                assert_eq!(cycle, c);
                resumed += 1;
            }
            Start::Clean { .. } => assert_eq!(c, 0, "{st:?}"),
        }
        again
    };
    for (c, expected_rec) in whole.iter().enumerate() {
        let c = c as u64;
        if rng.random_bool(0.3) {
            // Killed inside the cycle, before its save.
            store.fail_next_save();
            assert!(rt.cycle().is_err());
            rt = restart(rt, c);
            before_save += 1;
        }
        let r = rt.cycle().expect("cycle");
        assert_eq!(r.cycle, c);
        assert_eq!(r.mode, expected_rec.mode, "cycle {c}");
        if rng.random_bool(0.2) {
            // Killed after its save, before the plant's next sample.
            rt = restart(rt, c + 1);
            after_save += 1;
        }
        p.borrow_mut().advance().expect("plant");
        if rng.random_bool(0.3) {
            rt = restart(rt, c + 1);
            kills += 1;
        }
    }
    assert!(
        kills >= 3 && before_save >= 3 && after_save >= 2,
        "{kills} kills between cycles, {before_save} before a save, {after_save} after one"
    );
    let (p, wp) = (p.borrow(), wp.borrow());
    assert_eq!(p.samples.len(), wp.samples.len());
    for (k, (a, b)) in p.samples.iter().zip(&wp.samples).enumerate() {
        assert!(
            (a.t0s_c - b.t0s_c).abs() <= RESTART_TOL_K,
            "sample {k}: {} vs {}",
            a.t0s_c,
            b.t0s_c
        );
        for (x, y) in a.outputs.ts_c.iter().zip(&b.outputs.ts_c) {
            assert!((x - y).abs() <= RESTART_TOL_K, "Ts at sample {k}");
        }
    }
    // Heartbeats: 0, 1, 2, ... with a repeat only where a restart wrote its pending command.
    let beats: Vec<u64> = p.writes.iter().map(|w| w.cycle).collect();
    let mut repeats = 0;
    for w in beats.windows(2) {
        assert!(w[1] == w[0] + 1 || w[1] == w[0], "heartbeats {beats:?}");
        repeats += usize::from(w[1] == w[0]);
    }
    assert_eq!(beats.first(), Some(&0));
    assert_eq!(beats.last(), Some(&(PRERUN as u64 + STEPS as u64 - 1)));
    assert_eq!(repeats, resumed);
}

/// One fault each, starting at the third NMPC cycle; the mode sequence of the documented
/// behaviour (`docs/runtime.md`, fault table): a data fault holds the last set-point for two
/// cycles, then falls back; good data for three cycles bring the NMPC back.
#[test]
fn injected_faults_lead_to_their_documented_modes() {
    let s = setup(&|t| t);
    let at = PRERUN + 2;
    let w = "w".repeat(PRERUN);
    let cases: Vec<(&str, String, String, &str)> = vec![
        // (name, faults TOML, expected modes, expected check of the tag at the fault's start)
        ("nan", fault("nan", "Ts_1", at, 4, None), w.clone() + "nnhhffffnnnnnn", "not_finite"),
        ("bad", fault("bad", "T0r", at, 1, None), w.clone() + "nnhhfnnnnnnnnn", "bad"),
        (
            "uncertain",
            fault("uncertain", "q0", at, 5, None),
            w.clone() + "nnhhfffffnnnnn",
            "uncertain",
        ),
        ("missing", fault("drop", "P_2", at, 2, None), w.clone() + "nnhhffnnnnnnnn", "missing"),
        (
            "range",
            fault("offset", "Ts_2", at, 1, Some(500.0)),
            w.clone() + "nnhhfnnnnnnnnn",
            "out_of_range",
        ),
        // A spike fails the jump check on its way up only (the way down starts from a
        // refused value).
        ("jump", fault("offset", "Ts_1", at, 1, Some(40.0)), w.clone() + "nnhhfnnnnnnnnn", "jump"),
        // A step that stays fails once as a jump, and then, from the cycle the window of
        // `setpoint_window_cycles` (12) set-points is known, as long as it lasts as a supply
        // temperature above every recent set-point.
        ("step", fault("offset", "Ts_1", at, 20, Some(20.0)), w.clone() + "nnhhfnhhffffff", "jump"),
        // A step down stays below the set-point: refused once, then accepted.
        (
            "step down",
            fault("offset", "Ts_1", at, 20, Some(-20.0)),
            w.clone() + "nnhhfnnnnnnnnn",
            "jump",
        ),
        // Stale after stale_s = 600 s: the third frozen time stamp is 900 s old.
        ("stale", fault("stale", "T0r", at, 5, None), w.clone() + "nnnnnhhffnnnnn", "ok"),
        (
            "disconnect",
            "[[fault]]\nkind = \"disconnect\"\nfrom_cycle = ".to_string()
                + &format!("{at}\ncycles = 3\n"),
            w.clone() + "nnhhfffnnnnnnn",
            "connection",
        ),
    ];
    for (name, faults, expected, check) in cases {
        let (recs, p) = run(&s, &faults, PRERUN + STEPS);
        assert_eq!(modes(&recs), expected, "{name}");
        let tag = recs[at].checks.iter().find(|(_, c)| **c != Check::Ok).map(|(_, c)| *c);
        assert_eq!(tag.unwrap_or(Check::Ok).name(), check, "{name}: {:?}", recs[at].checks);
        // The mode tag and the log agree; a hold writes the NMPC's last set-point and the
        // fallback the site's.
        for (i, r) in recs.iter().enumerate() {
            match r.mode {
                Mode::Hold => {
                    let last =
                        recs[..i].iter().rev().find(|x| x.mode == Mode::Nmpc).expect("nmpc before");
                    assert_eq!(r.setpoint_c, last.setpoint_c, "{name}");
                }
                Mode::Fallback | Mode::Warmup => assert_eq!(r.setpoint_c, 75.0, "{name}"),
                Mode::Nmpc => assert!(r.solver_status.is_some()),
            }
            assert_eq!(r.status == "ok", r.faults.is_empty());
        }
        let p = p.borrow();
        if name == "disconnect" {
            // Nothing reaches the plant while disconnected: it keeps the last set-point.
            assert!(recs[at..at + 3].iter().all(|r| !r.written));
            assert_eq!(p.samples[at + 1].t0s_c, p.samples[at - 1].t0s_c);
        }
        for r in &recs {
            if r.written {
                assert!(p.writes.iter().any(|w| w.cycle == r.cycle && w.mode == r.mode));
            }
        }
    }
}

fn fault(kind: &str, tag: &str, at: usize, cycles: usize, value: Option<f64>) -> String {
    let v = value.map_or(String::new(), |v| format!("value = {v}\n"));
    format!(
        "[[fault]]\nkind = \"{kind}\"\ntag = \"{tag}\"\nfrom_cycle = {at}\ncycles = {cycles}\n{v}"
    )
}

/// A sensor frozen while the set-point moves is stuck after `stuck_cycles` unchanged cycles;
/// a solve over its deadline is a fault every cycle (hold, then the fallback).
#[test]
fn a_frozen_sensor_is_stuck_and_a_late_solve_falls_back() {
    let s = setup(&|t| t);
    let mut cfg = s.cfg.clone();
    cfg.checks.stuck_cycles = 2;
    let s2 = Setup { cfg, ..setup(&|t| t) };
    // The NMPC moves the set-point from 75 C to 70 C and 65 C in cycles PRERUN and
    // PRERUN + 1. Frozen from cycle PRERUN + 1 on (at the value of the sample at 70 C), Ts_1
    // has not answered the move to 65 C in effect from cycle PRERUN + 2 on two cycles
    // later.
    let (recs, _) = run(&s2, &fault("freeze", "Ts_1", PRERUN + 1, 20, None), PRERUN + STEPS);
    let first = recs.iter().position(|r| r.checks["Ts_1"] == Check::Stuck).expect("stuck");
    assert_eq!(first, PRERUN + 4, "{:?}", modes(&recs));
    assert!(recs[first..].iter().all(|r| r.mode != Mode::Nmpc && r.checks["Ts_1"] == Check::Stuck));
    // Unfrozen, the plant's values are never stuck with the default window of six cycles.
    let (recs, _) = run(&s, "", PRERUN + STEPS);
    assert!(recs.iter().all(|r| r.checks.values().all(|c| *c == Check::Ok)));
    // The deadline: a time budget no solve meets.
    let late = setup(&|t| t.replacen("time_budget_s = 30.0", "time_budget_s = 1e-9", 1));
    let (recs, _) = run(&late, "", PRERUN + 6);
    assert_eq!(modes(&recs), "w".repeat(PRERUN) + "ffffff");
    assert!(recs[PRERUN].faults[0].starts_with("solve: TimeBudget"), "{:?}", recs[PRERUN].faults);
    // A deadline at or above the sample time is refused.
    let bad = setup(&|t| t.replacen("time_budget_s = 30.0", "time_budget_s = 300.0", 1));
    let p = plant(&bad, "");
    let e = Runtime::start(
        bad.cfg.clone(),
        &bad.sc,
        &bad.profile,
        &bad.model,
        &[1, 2],
        p,
        MemoryStore::default(),
    )
    .expect_err("deadline");
    assert!(e.to_string().contains("nmpc.sqp.time_budget_s"), "{e}");
}

/// A state too old, of another model, or damaged starts clean and says so; a tag map without
/// a measurement the model needs is refused.
#[test]
fn a_stale_foreign_or_damaged_state_starts_clean() {
    let s = setup(&|t| t);
    let p = plant(&s, "");
    let store = MemoryStore::default();
    let (mut rt, _) = start(&s, &p, &store);
    for _ in 0..3 {
        rt.cycle().expect("cycle");
        p.borrow_mut().advance().expect("plant");
    }
    drop(rt);
    let saved = store.text().expect("saved");
    let clean = |text: String, needle: &str| {
        let st = MemoryStore::default();
        st.set_text(Some(text));
        let (_, start) = start(&s, &p, &st);
        match start {
            Start::Clean { reason } => assert!(reason.contains(needle), "{needle}: {reason}"),
            other => panic!("{needle}: {other:?}"),
        }
    };
    let mut v: serde_json::Value = serde_json::from_str(&saved).expect("json");
    v["saved_at_s"] = serde_json::json!(-1.0e4);
    clean(v.to_string(), "old");
    let mut v: serde_json::Value = serde_json::from_str(&saved).expect("json");
    v["controller"]["model"] = serde_json::json!("pi_gru (30 states)");
    clean(v.to_string(), "model");
    clean(saved[..saved.len() / 2].to_string(), "does not parse");
    let st = MemoryStore::default();
    st.set_text(Some(saved));
    let (_, start) = start(&s, &p, &st);
    assert_eq!(start, Start::Resumed { cycle: 3 });
    // The model needs Tc_2.
    let mut cfg = s.cfg.clone();
    cfg.tags.remove("Tc_2");
    let e = Runtime::start(
        cfg,
        &s.sc,
        &s.profile,
        &s.model,
        &[1, 2],
        p.clone(),
        MemoryStore::default(),
    )
    .expect_err("missing tag");
    assert!(e.to_string().contains("tags.Tc_2"), "{e}");
    // Unknown fields are refused.
    let e = RuntimeConfig::from_toml_str(&CONFIG.replacen("[modes]", "[modes]\nhold = 3", 1))
        .expect_err("unknown field");
    assert!(e.to_string().contains("hold"), "{e}");
    let e = RuntimeConfig::from_toml_str(&CONFIG.replacen(
        "[checks]",
        "[checks]\nabove_setpoint_k = -1.0",
        1,
    ))
    .expect_err("negative tolerance");
    assert!(e.to_string().contains("checks.above_setpoint_k"), "{e}");
    let e = RuntimeConfig::from_toml_str(&(CONFIG.to_string() + "[files]\nmodel = \"\"\n"))
        .expect_err("empty path");
    assert!(e.to_string().contains("files.model"), "{e}");
}

/// The heating curve as the fallback: it follows the `T_out` tag, and a bad `T_out` falls
/// back to the site's fixed set-point without taking the NMPC out.
#[test]
fn the_heating_curve_is_the_fallback_and_t_out_is_not_the_nmpcs() {
    let curve = "[heating_curve]\npoints = [[-10.0, 90.0], [0.0, 80.0], [15.0, 68.0]]\n";
    let mut s = setup(&|t| t.replacen("[nmpc]", &format!("{curve}\n[nmpc]"), 1));
    s.profile = s.profile.clone().with_t_out(vec![0.0; s.profile.len()]).expect("T_out");
    s.cfg.modes.fallback = FallbackKind::HeatingCurve;
    s.cfg.tags.insert(T_OUT.into(), "ns=2;s=T_out".into());
    let faults =
        fault("nan", "Ts_1", PRERUN + 2, 4, None) + &fault("bad", "T_out", PRERUN + 9, 2, None);
    let (recs, _) = run(&s, &faults, PRERUN + STEPS);
    assert_eq!(modes(&recs), "w".repeat(PRERUN) + "nnhhffffnnnnnn");
    // The curve asks for 80 C at 0 C outdoors, reached from 75 C at 5 K per sample.
    assert_eq!(recs[0].setpoint_c, 80.0);
    assert_eq!(recs[PRERUN + 4].setpoint_c, 80.0);
    assert!(recs[PRERUN + 9].faults.is_empty() && recs[PRERUN + 9].mode == Mode::Nmpc);
    assert_eq!(recs[PRERUN + 9].checks[T_OUT], Check::Bad);
}

/// `/health` and `/metrics` over HTTP on localhost.
#[test]
fn health_and_metrics_answer_over_http() {
    let s = setup(&|t| t);
    let (recs, _) = run(&s, &fault("nan", "Ts_1", PRERUN + 1, 1, None), PRERUN + 3);
    let p = plant(&s, "");
    let (mut rt, _) = start(&s, &p, &MemoryStore::default());
    for _ in 0..PRERUN + 1 {
        rt.cycle().expect("cycle");
        p.borrow_mut().advance().expect("plant");
    }
    assert_eq!(recs.len(), PRERUN + 3);
    let health = std::sync::Arc::new(std::sync::Mutex::new(rt.health().clone()));
    let listener = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
    let addr = listener.local_addr().expect("addr");
    let shared = health.clone();
    std::thread::spawn(move || http::serve(listener, shared));
    let get = |path: &str| {
        use std::io::{Read, Write};
        let mut c = std::net::TcpStream::connect(addr).expect("connect");
        write!(c, "GET {path} HTTP/1.1\r\nHost: x\r\n\r\n").expect("request");
        let mut text = String::new();
        c.read_to_string(&mut text).expect("response");
        text
    };
    let m = get("/metrics");
    assert!(m.starts_with("HTTP/1.1 200 OK"), "{m}");
    assert!(m.contains(&format!("dhs_runtime_cycles_total {}", PRERUN + 1)), "{m}");
    assert!(m.contains("dhs_runtime_mode{mode=\"nmpc\"} 1"), "{m}");
    assert!(
        m.contains(&format!("dhs_runtime_mode_cycles_total{{mode=\"warmup\"}} {PRERUN}")),
        "{m}"
    );
    let h = get("/health");
    let body: serde_json::Value =
        serde_json::from_str(h.split("\r\n\r\n").nth(1).expect("body")).expect("json");
    assert_eq!(body["status"], "ok");
    assert_eq!(body["mode"], "nmpc");
    assert!(get("/nothing").starts_with("HTTP/1.1 404"));
}

/// `above_setpoint` on its own: a temperature more than `above_setpoint_k` above the largest
/// recent set-point is refused, one within it or below it passes, and so does any value
/// while the window is not yet known; flows and powers are not checked against it.
#[test]
fn a_temperature_above_every_recent_set_point_is_refused() {
    use crate::checks::{TagHistory, check};
    use crate::config::Kind;
    let cfg = Checks { above_setpoint_k: 2.0, setpoint_window_cycles: 12, ..Checks::default() };
    let read = |value: f64, kind: Kind, supply_max: Option<f64>| {
        let v = TagValue { value, quality: Quality::Good, source_time_s: 1000.0 };
        let mut h = TagHistory::default();
        check(Some(&v), kind, (20, 1000.0), (Some(70.0), supply_max), &cfg, &mut h)
    };
    // The largest set-point of the window 72 °C: 74 is the limit.
    assert_eq!(read(74.5, Kind::Temperature, Some(72.0)), Check::AboveSetpoint);
    assert_eq!(read(92.0, Kind::Temperature, Some(72.0)), Check::AboveSetpoint);
    assert_eq!(read(73.9, Kind::Temperature, Some(72.0)), Check::Ok);
    assert_eq!(read(45.0, Kind::Temperature, Some(72.0)), Check::Ok);
    // Not yet known, or not a temperature: not checked.
    assert_eq!(read(92.0, Kind::Temperature, None), Check::Ok);
    assert_eq!(read(92.0, Kind::Flow, Some(72.0)), Check::Ok);
    // Over the range the range check names it first.
    assert_eq!(read(500.0, Kind::Temperature, Some(72.0)), Check::OutOfRange);
    // The window's bound on the config.
    let too_long = format!("setpoint_window_cycles = {}", MAX_SETPOINT_WINDOW + 1);
    let e =
        RuntimeConfig::from_toml_str(&CONFIG.replacen("setpoint_window_cycles = 12", &too_long, 1))
            .expect_err("window too long");
    assert!(e.to_string().contains("checks.setpoint_window_cycles"), "{e}");
}
