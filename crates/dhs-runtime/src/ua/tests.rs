//! The runtime over OPC UA against the emulator's server on localhost (an ephemeral port,
//! the plant in lock-step with the runtime): without faults it applies exactly the set-points
//! of the in-memory loop (the values cross OPC UA as `Double`s, so bit for bit), with injected
//! faults (a dropped tag, an uncertain status) it goes through the same modes as the
//! in-memory loop, and across a disconnect it falls back, reconnects and returns to the NMPC.

use std::time::{Duration, Instant};

use crate::tests::{PRERUN, STEPS, Setup, run, setup};
use crate::*;

struct Loop {
    recs: Vec<CycleRecord>,
    record: PlantRecord,
    connections: u64,
}

/// The day of `s` with `faults` over OPC UA: a cycle whenever the plant has run a new
/// sample, until it has run them all.
fn opc_day(s: &Setup, faults: &str, speed: f64) -> Loop {
    let tmp = tempfile::tempdir().expect("temporary directory");
    let listener = std::net::TcpListener::bind("127.0.0.1:0").expect("listen");
    let port = listener.local_addr().expect("address").port();
    let mut cfg = s.cfg.clone();
    cfg.opcua.endpoint = format!("opc.tcp://127.0.0.1:{port}/");
    cfg.opcua.clock = "ns=2;s=clock".into();
    cfg.opcua.timeout_s = 1.0;
    cfg.opcua.reconnect_initial_s = 0.02;
    cfg.opcua.reconnect_max_s = 0.1;
    let faults = FaultFile::from_toml_str(faults).expect("faults");
    let emu = PlantEmulator::new(&s.net, &s.sc, &s.profile, &cfg, faults).expect("plant");
    let total = PRERUN + STEPS;
    let opts = ServeOptions { speed, lockstep: true, samples: total, epoch_s: 1.7e9 };
    let mut server = OpcUaServer::start(emu, &cfg, listener, tmp.path().join("pki-server"), opts)
        .expect("server starts");
    let client = OpcUaClient::new(&cfg.opcua, tmp.path().join("pki")).expect("client");
    let (mut rt, st) =
        Runtime::start(cfg, &s.sc, &s.profile, &s.model, &[1, 2], client, MemoryStore::default())
            .expect("runtime starts");
    assert!(matches!(st, Start::Clean { .. }), "{st:?}");
    let mut recs = Vec::new();
    let mut cycled = None;
    let t = Instant::now();
    loop {
        let n = server.samples_run();
        if n as usize >= total {
            break;
        }
        if cycled != Some(n) {
            recs.push(rt.cycle().expect("cycle"));
            cycled = Some(n);
        }
        std::thread::sleep(Duration::from_micros(300));
        assert!(t.elapsed() < Duration::from_secs(120), "the day stalled at sample {n}");
    }
    server.wait().expect("plant");
    let connections = rt.transport_mut().connections();
    drop(rt);
    Loop { recs, record: server.finish().expect("record"), connections }
}

#[test]
fn over_opc_ua_the_runtime_applies_the_set_points_of_the_in_memory_loop() {
    let s = setup(&|t| t);
    let (recs, plant) = run(&s, "", PRERUN + STEPS);
    let day = opc_day(&s, "", f64::INFINITY);
    let plant = plant.borrow();
    assert_eq!(day.record.samples.len(), plant.samples.len());
    for (k, (a, b)) in day.record.samples.iter().zip(&plant.samples).enumerate() {
        assert_eq!(a.t0s_c, b.t0s_c, "sample {k}");
        assert_eq!(a.outputs.ts_c, b.outputs.ts_c, "sample {k}");
    }
    let modes = |r: &[CycleRecord]| r.iter().map(|r| r.mode).collect::<Vec<_>>();
    assert_eq!(modes(&day.recs), modes(&recs));
    assert!(day.recs.iter().all(|r| r.status == "ok"), "{:?}", day.recs);
    // Every sample ran with the command of its own cycle, taken once.
    let beats: Vec<u64> = day.record.writes.iter().map(|w| w.cycle).collect();
    assert_eq!(beats, (0..(PRERUN + STEPS) as u64).collect::<Vec<_>>());
    let per_sample: Vec<Option<u64>> = beats.iter().copied().map(Some).collect();
    assert_eq!(day.record.heartbeats, per_sample);
    assert_eq!(day.record.repeats, 0);
    assert_eq!(day.connections, 1);
}

#[test]
fn a_dropped_tag_and_an_uncertain_status_over_opc_ua_give_the_in_memory_modes() {
    let s = setup(&|t| t);
    let faults = format!(
        "[[fault]]\nkind = \"drop\"\ntag = \"P_1\"\nfrom_cycle = {}\ncycles = 1\n\
         [[fault]]\nkind = \"uncertain\"\ntag = \"Ts_2\"\nfrom_cycle = {}\ncycles = 2\n",
        PRERUN + 2,
        PRERUN + 8
    );
    let (recs, plant) = run(&s, &faults, PRERUN + STEPS);
    let day = opc_day(&s, &faults, f64::INFINITY);
    let r = &day.recs[PRERUN + 2];
    assert_eq!(r.checks["P_1"], Check::Missing, "{r:?}");
    assert_eq!(r.measurements["P_1"], None);
    assert_eq!(day.recs[PRERUN + 8].checks["Ts_2"], Check::Uncertain);
    let modes = |r: &[CycleRecord]| r.iter().map(|r| r.mode).collect::<Vec<_>>();
    assert_eq!(modes(&day.recs), modes(&recs));
    assert!(modes(&recs).contains(&Mode::Hold) && modes(&recs).contains(&Mode::Fallback));
    for (a, b) in day.record.samples.iter().zip(&plant.borrow().samples) {
        assert_eq!(a.t0s_c, b.t0s_c);
    }
}

#[test]
fn across_a_disconnect_the_runtime_falls_back_reconnects_and_returns_to_the_nmpc() {
    let s = setup(&|t| t);
    let from = PRERUN + 3;
    let faults = format!("[[fault]]\nkind = \"disconnect\"\nfrom_cycle = {from}\ncycles = 3\n");
    // 100 ms per sample, so that the runtime sees the cut.
    let day = opc_day(&s, &faults, 3000.0);
    let cut: Vec<&CycleRecord> =
        day.recs.iter().filter(|r| r.faults.iter().any(|f| f.starts_with("read:"))).collect();
    assert!(!cut.is_empty(), "no cycle saw the cut: {:?}", day.recs);
    for r in &cut {
        assert!(!r.written);
        assert!(r.checks.values().all(|c| *c == Check::Connection));
        assert!(matches!(r.mode, Mode::Hold | Mode::Fallback), "{r:?}");
    }
    let last = day.recs.last().expect("records");
    assert_eq!(last.mode, Mode::Nmpc, "{:?}", day.recs);
    assert!(day.connections >= 2, "{} connections", day.connections);
    // The plant ran its samples of the cut without commands and took every other one once.
    let beats: Vec<u64> = day.record.writes.iter().map(|w| w.cycle).collect();
    assert!(beats.windows(2).all(|w| w[1] > w[0]), "{beats:?}");
    assert!(beats.len() < PRERUN + STEPS, "{beats:?}");
}
