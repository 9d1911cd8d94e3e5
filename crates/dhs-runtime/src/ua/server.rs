//! [`OpcUaServer`]: the [`PlantEmulator`] as an OPC UA server with the tag map's node ids,
//! paced faster than real time, its `disconnect` faults cutting the TCP connections.

use std::net::SocketAddr;
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

use opcua::server::address_space::{AccessLevel, Variable};
use opcua::server::diagnostics::NamespaceMetadata;
use opcua::server::node_manager::memory::{SimpleNodeManager, simple_node_manager};
use opcua::server::{ServerBuilder, ServerHandle};
use opcua::types::{DataValue, NodeId, StatusCode, Variant};
use tokio::sync::watch;

use super::{from_unix_s, parse_node};
use crate::config::RuntimeConfig;
use crate::emulator::{PlantEmulator, PlantSample};
use crate::error::RuntimeError;
use crate::transport::{Command, Mode, Quality, Transport, WriteTags};

/// The emulator's namespace URI; its node ids are `ns=<its index>;s=...` (index 2 on this
/// server: 0 is OPC UA's, 1 the server's own).
pub const NAMESPACE_URI: &str = "urn:dhs-pirnn:plant";

/// How the emulated plant runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ServeOptions {
    /// Plant seconds per wall-clock second: a sample lasts at least `tau_s / speed` wall
    /// seconds (`f64::INFINITY`: no pause).
    pub speed: f64,
    /// Also wait for a new command (a heartbeat that differs from the last one taken) before
    /// each sample, except while a `disconnect` fault is active, and at a finite speed at
    /// most one more sample period: the plant then runs in step with the runtime, however
    /// slow the runtime is (at infinite speed, however long it is away).
    pub lockstep: bool,
    /// Samples to run (pre-run and day); then the plant stops and the server keeps serving
    /// its last values.
    pub samples: usize,
    /// The plant's time 0, s since 1970-01-01 UTC (the clock tag reads `epoch_s + samples
    /// run × tau_s`).
    pub epoch_s: f64,
}

/// The plant and what the written tags hold.
struct Plant {
    emu: PlantEmulator,
    write: WriteTags,
    setpoint_c: f64,
    mode: u32,
    last_heartbeat: Option<u32>,
    /// The last heartbeat taken before each sample ran.
    sample_heartbeats: Vec<Option<u64>>,
    new_command: bool,
    /// Heartbeats written again with their value unchanged.
    repeats: u64,
    epoch_s: f64,
    stop: bool,
    error: Option<String>,
}

struct Shared {
    plant: Mutex<Plant>,
    changed: Condvar,
}

/// What the emulated plant did, when it stops.
#[derive(Debug, Clone, PartialEq)]
pub struct PlantRecord {
    /// Every sample run.
    pub samples: Vec<PlantSample>,
    /// Every command taken (a new heartbeat), in order.
    pub writes: Vec<Command>,
    /// The heartbeat of the last command taken before each sample ran (`None`: none yet).
    pub heartbeats: Vec<Option<u64>>,
    /// Heartbeats written again with their value unchanged (a restarted runtime writing its
    /// pending command again), not taken twice.
    pub repeats: u64,
}

/// The emulated plant behind an OPC UA server (its own tokio runtime and a plant thread).
pub struct OpcUaServer {
    rt: tokio::runtime::Runtime,
    handle: ServerHandle,
    shared: Arc<Shared>,
    plant_thread: Option<std::thread::JoinHandle<()>>,
    addr: SocketAddr,
}

impl std::fmt::Debug for OpcUaServer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OpcUaServer").field("addr", &self.addr).finish_non_exhaustive()
    }
}

fn emu_err(reason: impl Into<String>) -> RuntimeError {
    RuntimeError::Emulator { reason: reason.into() }
}

fn lock(shared: &Shared) -> Result<std::sync::MutexGuard<'_, Plant>, StatusCode> {
    shared.plant.lock().map_err(|_| StatusCode::BadInternalError)
}

impl OpcUaServer {
    /// Serves `emu` on `listener` (its address is the endpoint's host and port) with the
    /// node ids of `cfg` (each in [`NAMESPACE_URI`]'s namespace, the clock tag
    /// `opcua.clock` too), and starts the plant. `pki_dir`: where `async-opcua` keeps the
    /// server's certificates. Security mode `none` only.
    pub fn start(
        emu: PlantEmulator,
        cfg: &RuntimeConfig,
        listener: std::net::TcpListener,
        pki_dir: std::path::PathBuf,
        opts: ServeOptions,
    ) -> Result<OpcUaServer, RuntimeError> {
        if cfg.opcua.security_mode != crate::SecurityMode::None {
            return Err(emu_err("the emulator serves security mode `none` only"));
        }
        if opts.speed.is_nan() || opts.speed <= 0.0 {
            return Err(emu_err("--speed must be positive"));
        }
        let addr = listener.local_addr().map_err(|e| emu_err(e.to_string()))?;
        listener.set_nonblocking(true).map_err(|e| emu_err(e.to_string()))?;
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_all()
            .build()
            .map_err(|e| emu_err(e.to_string()))?;
        let tau_s = emu.tau_s();
        let setpoint_c = emu.setpoint_c();
        let shared = Arc::new(Shared {
            plant: Mutex::new(Plant {
                emu,
                write: cfg.write.clone(),
                setpoint_c,
                mode: 0,
                last_heartbeat: None,
                sample_heartbeats: Vec::new(),
                new_command: false,
                repeats: 0,
                epoch_s: opts.epoch_s,
                stop: false,
                error: None,
            }),
            changed: Condvar::new(),
        });
        // The server's builder spawns its samplers: inside the runtime.
        let guard = rt.enter();
        let (server, handle) = ServerBuilder::new_anonymous("dhs-pirnn plant emulator")
            .application_uri("urn:dhs-pirnn:emulator")
            .product_uri("urn:dhs-pirnn:emulator")
            .create_sample_keypair(false)
            .pki_dir(pki_dir)
            .host(addr.ip().to_string())
            .port(addr.port())
            .trust_client_certs(true)
            .diagnostics_enabled(false)
            .with_node_manager(simple_node_manager(
                NamespaceMetadata { namespace_uri: NAMESPACE_URI.to_owned(), ..Default::default() },
                "plant",
            ))
            .build()
            .map_err(emu_err)?;
        drop(guard);
        let ns = handle
            .get_namespace_index(NAMESPACE_URI)
            .ok_or_else(|| emu_err("the plant namespace is not registered"))?;
        let manager = handle
            .node_managers()
            .get_of_type::<SimpleNodeManager>()
            .ok_or_else(|| emu_err("no plant node manager"))?;
        add_nodes(&manager, ns, cfg, &shared).map_err(emu_err)?;
        let (cut_tx, cut_rx) = watch::channel(false);
        let internal = rt
            .block_on(tokio::net::TcpListener::bind("127.0.0.1:0"))
            .map_err(|e| emu_err(e.to_string()))?;
        let internal_addr = internal.local_addr().map_err(|e| emu_err(e.to_string()))?;
        let public = {
            let _guard = rt.enter();
            tokio::net::TcpListener::from_std(listener).map_err(|e| emu_err(e.to_string()))?
        };
        rt.spawn(async move {
            // The server stops when the handle is cancelled; its error has no one to go to.
            let _ = server.run_with(internal).await;
        });
        rt.spawn(proxy(public, internal_addr, cut_rx));
        let thread_shared = shared.clone();
        let plant_thread = std::thread::Builder::new()
            .name("plant".into())
            .spawn(move || run_plant(&thread_shared, tau_s, opts, &cut_tx))
            .map_err(|e| emu_err(e.to_string()))?;
        Ok(OpcUaServer { rt, handle, shared, plant_thread: Some(plant_thread), addr })
    }

    /// The address the server listens on.
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// Samples the plant has run.
    pub fn samples_run(&self) -> u64 {
        self.shared.plant.lock().map_or(0, |p| p.emu.samples_run())
    }

    /// Waits until the plant has run its samples (or failed).
    pub fn wait(&mut self) -> Result<(), RuntimeError> {
        if let Some(t) = self.plant_thread.take() {
            t.join().map_err(|_| emu_err("the plant thread panicked"))?;
        }
        match self.shared.plant.lock() {
            Ok(p) => p.error.clone().map_or(Ok(()), |e| Err(emu_err(e))),
            Err(_) => Err(emu_err("the plant lock is poisoned")),
        }
    }

    /// Stops the plant and the server; what the plant did.
    pub fn finish(mut self) -> Result<PlantRecord, RuntimeError> {
        if let Ok(mut p) = self.shared.plant.lock() {
            p.stop = true;
        }
        self.shared.changed.notify_all();
        let waited = self.wait();
        self.handle.cancel();
        let mut p = self.shared.plant.lock().map_err(|_| emu_err("the plant lock is poisoned"))?;
        let record = PlantRecord {
            samples: std::mem::take(&mut p.emu.samples),
            writes: std::mem::take(&mut p.emu.writes),
            heartbeats: std::mem::take(&mut p.sample_heartbeats),
            repeats: p.repeats,
        };
        drop(p);
        self.rt.shutdown_timeout(Duration::from_millis(500));
        waited.map(|()| record)
    }
}

/// The plant's loop: a sample every `tau_s / speed` wall seconds at most, in lock-step with
/// new commands if asked; a `disconnect` fault cuts the connections.
fn run_plant(shared: &Shared, tau_s: f64, opts: ServeOptions, cut: &watch::Sender<bool>) {
    let period = if opts.speed.is_finite() {
        Duration::from_secs_f64(tau_s / opts.speed)
    } else {
        Duration::ZERO
    };
    let mut next = Instant::now() + period;
    loop {
        let Ok(mut p) = shared.plant.lock() else { return };
        loop {
            if p.stop {
                return;
            }
            let now = Instant::now();
            let paced = now >= next;
            // In lock-step, a sample waits for a new command at most one more period.
            let late = !period.is_zero() && now >= next + period;
            let commanded = !opts.lockstep || p.new_command || p.emu.disconnected() || late;
            if paced && commanded {
                break;
            }
            let wait = if paced { Duration::from_millis(50) } else { next - now };
            let Ok((g, _)) = shared.changed.wait_timeout(p, wait.min(Duration::from_millis(50)))
            else {
                return;
            };
            p = g;
        }
        p.new_command = false;
        let hb = p.last_heartbeat.map(u64::from);
        p.sample_heartbeats.push(hb);
        if let Err(e) = p.emu.advance() {
            p.error = Some(e.to_string());
            return;
        }
        let _ = cut.send(p.emu.disconnected());
        if p.emu.samples_run() as usize >= opts.samples {
            return;
        }
        drop(p);
        next = Instant::now() + period;
    }
}

/// Forwards every connection to the server, and drops them all while a fault cuts them.
async fn proxy(public: tokio::net::TcpListener, server: SocketAddr, cut: watch::Receiver<bool>) {
    loop {
        let Ok((mut inbound, _)) = public.accept().await else { continue };
        let mut cut = cut.clone();
        if *cut.borrow_and_update() {
            drop(inbound);
            continue;
        }
        tokio::spawn(async move {
            let Ok(mut outbound) = tokio::net::TcpStream::connect(server).await else { return };
            let _ = inbound.set_nodelay(true);
            let _ = outbound.set_nodelay(true);
            tokio::select! {
                _ = tokio::io::copy_bidirectional(&mut inbound, &mut outbound) => {}
                _ = async {
                    // A plant that has stopped (its sender dropped) cuts nothing.
                    if cut.wait_for(|c| *c).await.is_err() {
                        std::future::pending::<()>().await;
                    }
                } => {}
            }
        });
    }
}

fn node_in(ns: u16, field: &str, text: &str) -> Result<NodeId, String> {
    let id = parse_node(field, text)?;
    if id.namespace != ns {
        return Err(format!(
            "{field}: `{text}` is not in the emulator's namespace ns={ns} ({NAMESPACE_URI})"
        ));
    }
    Ok(id)
}

fn quality_status(q: Quality) -> StatusCode {
    match q {
        Quality::Good => StatusCode::Good,
        Quality::Uncertain => StatusCode::Uncertain,
        Quality::Bad => StatusCode::Bad,
    }
}

/// The plant folder, a variable per tag with a read callback into the plant, the clock, and
/// the three written tags with write callbacks.
fn add_nodes(
    manager: &SimpleNodeManager,
    ns: u16,
    cfg: &RuntimeConfig,
    shared: &Arc<Shared>,
) -> Result<(), String> {
    let folder = NodeId::new(ns, "Plant");
    let clock = node_in(ns, "opcua.clock", &cfg.opcua.clock)?;
    let setpoint = node_in(ns, "write.setpoint", &cfg.write.setpoint)?;
    let heartbeat = node_in(ns, "write.heartbeat", &cfg.write.heartbeat)?;
    let mode = node_in(ns, "write.mode", &cfg.write.mode)?;
    let mut tags = Vec::new();
    for (signal, text) in &cfg.tags {
        tags.push((signal.clone(), text.clone(), node_in(ns, &format!("tags.{signal}"), text)?));
    }
    {
        let space = manager.address_space();
        let mut space = space.write();
        space.add_folder(&folder, "Plant", "Plant", &NodeId::objects_folder_id());
        let mut vars: Vec<Variable> =
            tags.iter().map(|(s, _, id)| Variable::new(id, s.as_str(), s.as_str(), 0f64)).collect();
        vars.push(Variable::new(&clock, "clock", "clock", opcua::types::DateTime::now()));
        for (id, name, v) in [
            (&setpoint, "T0s_setpoint", Variant::Double(0.0)),
            (&mode, "mode", Variant::UInt32(0)),
            (&heartbeat, "heartbeat", Variant::UInt32(0)),
        ] {
            let mut var = Variable::new(id, name, name, v);
            var.set_access_level(AccessLevel::CURRENT_READ | AccessLevel::CURRENT_WRITE);
            var.set_user_access_level(AccessLevel::CURRENT_READ | AccessLevel::CURRENT_WRITE);
            vars.push(var);
        }
        space.add_variables(vars, &folder);
    }
    let inner = manager.inner();
    for (_, text, id) in tags {
        let sh = shared.clone();
        let node = [text];
        inner.add_read_callback(id, move |_, _, _| {
            let mut p = lock(&sh)?;
            let now = p.epoch_s + p.emu.clock_s();
            let epoch = p.epoch_s;
            match p.emu.read(&node) {
                Err(_) => Err(StatusCode::BadCommunicationError),
                Ok(v) => match v.first().copied().flatten() {
                    None => Err(StatusCode::BadNodeIdUnknown),
                    Some(tv) => Ok(DataValue {
                        value: Some(Variant::Double(tv.value)),
                        status: Some(quality_status(tv.quality)),
                        source_timestamp: Some(from_unix_s(epoch + tv.source_time_s)),
                        server_timestamp: Some(from_unix_s(now)),
                        ..Default::default()
                    }),
                },
            }
        });
    }
    let sh = shared.clone();
    inner.add_read_callback(clock, move |_, _, _| {
        let mut p = lock(&sh)?;
        let now = from_unix_s(p.epoch_s + p.emu.clock_s());
        Ok(DataValue {
            value: Some(Variant::DateTime(Box::new(now))),
            status: Some(StatusCode::Good),
            source_timestamp: Some(now),
            server_timestamp: Some(now),
            ..Default::default()
        })
    });
    let value_of = |name: &'static str| {
        let sh = shared.clone();
        move |_: &_, _, _| {
            let p = lock(&sh)?;
            let v = match name {
                "setpoint" => Variant::Double(p.setpoint_c),
                "mode" => Variant::UInt32(p.mode),
                _ => Variant::UInt32(p.last_heartbeat.unwrap_or(0)),
            };
            Ok(DataValue::new_now(v))
        }
    };
    inner.add_read_callback(setpoint.clone(), value_of("setpoint"));
    inner.add_read_callback(mode.clone(), value_of("mode"));
    inner.add_read_callback(heartbeat.clone(), value_of("heartbeat"));
    let sh = shared.clone();
    inner.add_write_callback(setpoint, move |dv, _| {
        let Some(x) = dv.value.as_ref().and_then(Variant::as_f64).filter(|x| x.is_finite()) else {
            return StatusCode::BadTypeMismatch;
        };
        match lock(&sh) {
            Ok(mut p) => {
                p.setpoint_c = x;
                StatusCode::Good
            }
            Err(e) => e,
        }
    });
    let sh = shared.clone();
    inner.add_write_callback(mode, move |dv, _| {
        let code = dv.value.as_ref().and_then(Variant::as_f64).map(|x| x as u32);
        let Some(code) = code.filter(|c| Mode::from_code(*c).is_some()) else {
            return StatusCode::BadOutOfRange;
        };
        match lock(&sh) {
            Ok(mut p) => {
                p.mode = code;
                StatusCode::Good
            }
            Err(e) => e,
        }
    });
    let sh = shared.clone();
    inner.add_write_callback(heartbeat, move |dv, _| {
        let Some(hb) = dv.value.as_ref().and_then(Variant::as_f64).map(|x| x as u32) else {
            return StatusCode::BadTypeMismatch;
        };
        let mut p = match lock(&sh) {
            Ok(p) => p,
            Err(e) => return e,
        };
        if p.last_heartbeat == Some(hb) {
            p.repeats += 1;
            return StatusCode::Good;
        }
        let Some(mode) = Mode::from_code(p.mode) else { return StatusCode::BadOutOfRange };
        let command = Command { cycle: u64::from(hb), setpoint_c: p.setpoint_c, mode };
        let tags = p.write.clone();
        if p.emu.write(&tags, &command).is_err() {
            return StatusCode::BadCommunicationError;
        }
        p.last_heartbeat = Some(hb);
        p.new_command = true;
        drop(p);
        sh.changed.notify_all();
        StatusCode::Good
    });
    Ok(())
}
