//! `/health` (JSON) and Prometheus-format `/metrics` over a small HTTP/1.1 endpoint on
//! `std::net` (one request per connection, GET only): a monitoring system's view of the
//! runtime, read-only.

use std::io::{BufRead, BufReader, Write};
use std::net::{TcpListener, TcpStream};
use std::sync::{Arc, Mutex};

use crate::runtime::Health;
use crate::transport::Mode;

/// The Prometheus text exposition of `h`.
pub fn metrics_text(h: &Health) -> String {
    let mut s = String::new();
    let mut metric = |name: &str, kind: &str, help: &str, lines: Vec<(String, f64)>| {
        s += &format!("# HELP {name} {help}\n# TYPE {name} {kind}\n");
        for (labels, v) in lines {
            s += &format!("{name}{labels} {v}\n");
        }
    };
    metric(
        "dhs_runtime_cycles_total",
        "counter",
        "Cycles run by this process.",
        vec![(String::new(), h.cycles as f64)],
    );
    let modes = [Mode::Warmup, Mode::Nmpc, Mode::Hold, Mode::Fallback];
    metric(
        "dhs_runtime_mode",
        "gauge",
        "1 for the current mode.",
        modes
            .iter()
            .map(|m| {
                (format!("{{mode=\"{}\"}}", m.name()), f64::from(u8::from(h.mode == Some(*m))))
            })
            .collect(),
    );
    metric(
        "dhs_runtime_mode_cycles_total",
        "counter",
        "Cycles per mode.",
        modes
            .iter()
            .map(|m| {
                let n = h.mode_cycles.get(m.name()).copied().unwrap_or(0);
                (format!("{{mode=\"{}\"}}", m.name()), n as f64)
            })
            .collect(),
    );
    metric(
        "dhs_runtime_faults_total",
        "counter",
        "Failed checks per check, and failed solves, writes and observer updates.",
        h.faults.iter().map(|(k, n)| (format!("{{fault=\"{k}\"}}"), *n as f64)).collect(),
    );
    metric(
        "dhs_runtime_setpoint_celsius",
        "gauge",
        "The last set-point written.",
        h.setpoint_c.map(|v| vec![(String::new(), v)]).unwrap_or_default(),
    );
    metric(
        "dhs_runtime_solve_seconds",
        "gauge",
        "The last NMPC solve time.",
        vec![(String::new(), h.solve_s)],
    );
    metric(
        "dhs_runtime_cycle_latency_seconds",
        "gauge",
        "The last cycle's read-to-write time without the solve.",
        vec![(String::new(), h.latency_s)],
    );
    metric(
        "dhs_runtime_connected",
        "gauge",
        "1 when the last read and write succeeded.",
        vec![(String::new(), f64::from(u8::from(h.connected)))],
    );
    s
}

/// The `/health` JSON of `h`: `status` is `ok` in the NMPC mode, `degraded` in the others,
/// `starting` before the first cycle.
pub fn health_json(h: &Health) -> String {
    let status = match h.mode {
        None => "starting",
        Some(Mode::Nmpc) => "ok",
        Some(_) => "degraded",
    };
    serde_json::json!({
        "status": status,
        "mode": h.mode.map(Mode::name),
        "cycle": h.last_cycle,
        "last_status": h.last_status,
        "connected": h.connected,
        "setpoint_c": h.setpoint_c,
        "start": h.start,
    })
    .to_string()
}

/// Answers one connection: `GET /health`, `GET /metrics`, 404 otherwise.
pub fn answer(stream: &mut TcpStream, h: &Health) -> std::io::Result<()> {
    let mut line = String::new();
    BufReader::new(&mut *stream).read_line(&mut line)?;
    let path = line.split_whitespace().nth(1).unwrap_or("");
    let (code, kind, body) = match (line.starts_with("GET "), path) {
        (true, "/health") => ("200 OK", "application/json", health_json(h)),
        (true, "/metrics") => ("200 OK", "text/plain; version=0.0.4", metrics_text(h)),
        _ => ("404 Not Found", "text/plain", "not found\n".to_string()),
    };
    write!(
        stream,
        "HTTP/1.1 {code}\r\nContent-Type: {kind}\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
        body.len()
    )?;
    stream.flush()
}

/// Serves `/health` and `/metrics` of the shared counts on `listener` until the listener
/// fails (run it on a thread of its own; the runtime updates `health` after every cycle).
pub fn serve(listener: TcpListener, health: Arc<Mutex<Health>>) -> std::io::Result<()> {
    for stream in listener.incoming() {
        let mut stream = stream?;
        let h = health.lock().map(|h| h.clone()).unwrap_or_default();
        // A client that goes away is its own problem, not the endpoint's.
        let _ = answer(&mut stream, &h);
    }
    Ok(())
}
