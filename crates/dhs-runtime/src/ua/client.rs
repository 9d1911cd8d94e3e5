//! [`OpcUaClient`]: the runtime's [`Transport`] over an OPC UA session.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

use opcua::client::{Client, ClientBuilder, IdentityToken, Session};
use opcua::crypto::SecurityPolicy;
use opcua::types::{
    AttributeId, DataValue, MessageSecurityMode, NodeId, NumericRange, ReadValueId, StatusCode,
    TimestampsToReturn, UserTokenPolicy, Variant, WriteValue,
};

use super::{parse_node, to_unix_s};
use crate::config::{Endpoint, SecurityMode};
use crate::transport::{Command, Quality, TagValue, Transport, TransportError, WriteTags};

/// An OPC UA client session to the control system, as a [`Transport`] (blocking: it runs
/// its own tokio runtime with one worker thread, which keeps the session alive between
/// cycles).
///
/// Every request has the time-out `opcua.timeout_s`. A failed request drops the session;
/// [`Transport::reconnect`] opens a new one, no sooner than the back-off allows
/// (`opcua.reconnect_initial_s`, doubled after each failed attempt up to
/// `opcua.reconnect_max_s`, reset by a success). Security mode `none` connects to the
/// endpoint directly; `sign` and `sign_and_encrypt` use the server's `Basic256Sha256`
/// endpoint found by discovery, with a self-signed application certificate that
/// `async-opcua` creates in the PKI directory given to [`OpcUaClient::new`] (it creates that
/// directory in every mode) and trusting the server's certificate.
pub struct OpcUaClient {
    rt: tokio::runtime::Runtime,
    client: Client,
    endpoint: Endpoint,
    session: Option<(Arc<Session>, tokio::task::JoinHandle<StatusCode>)>,
    clock: NodeId,
    /// The last clock reading and when it was taken (for the clock while disconnected).
    last_clock: Option<(f64, Instant)>,
    /// Node ids already parsed, by their text.
    nodes: std::collections::HashMap<String, NodeId>,
    timeout: Duration,
    backoff_s: f64,
    next_attempt: Option<Instant>,
    /// Successful (re)connections.
    connections: u64,
    /// Clock seconds per wall second, for the clock while it cannot be read.
    clock_rate: f64,
}

impl std::fmt::Debug for OpcUaClient {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OpcUaClient")
            .field("endpoint", &self.endpoint.endpoint)
            .field("connected", &self.session.is_some())
            .finish_non_exhaustive()
    }
}

fn err(e: impl std::fmt::Display) -> TransportError {
    TransportError(e.to_string())
}

impl OpcUaClient {
    /// A client of `endpoint` (not connected yet: the first [`Transport::reconnect`] or
    /// request connects). `pki_dir` is where `async-opcua` keeps its certificates.
    pub fn new(endpoint: &Endpoint, pki_dir: PathBuf) -> Result<OpcUaClient, TransportError> {
        let clock = parse_node("opcua.clock", &endpoint.clock).map_err(TransportError)?;
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .enable_all()
            .build()
            .map_err(err)?;
        let client = ClientBuilder::new()
            .application_name("dhs-runtime")
            .application_uri("urn:dhs-pirnn:runtime")
            .product_uri("urn:dhs-pirnn:runtime")
            .pki_dir(pki_dir)
            .create_sample_keypair(endpoint.security_mode != SecurityMode::None)
            .trust_server_certs(true)
            .session_retry_limit(0)
            .request_timeout(Duration::from_secs_f64(endpoint.timeout_s))
            .client()
            .map_err(|e| TransportError(e.join("; ")))?;
        Ok(OpcUaClient {
            rt,
            client,
            endpoint: endpoint.clone(),
            session: None,
            clock,
            last_clock: None,
            nodes: std::collections::HashMap::new(),
            timeout: Duration::from_secs_f64(endpoint.timeout_s),
            backoff_s: endpoint.reconnect_initial_s,
            next_attempt: None,
            connections: 0,
            clock_rate: 1.0,
        })
    }

    /// How fast the control system's clock runs, clock seconds per wall second (1 for a
    /// plant, the emulator's speed otherwise): the rate at which [`Transport::clock_s`]
    /// advances the last clock reading while the clock cannot be read. Default 1.
    pub fn set_clock_rate(&mut self, rate: f64) {
        self.clock_rate = rate;
    }

    /// Successful connections so far (the first one and every reconnect).
    pub fn connections(&self) -> u64 {
        self.connections
    }

    fn node(&mut self, text: &str) -> Result<NodeId, TransportError> {
        if let Some(n) = self.nodes.get(text) {
            return Ok(n.clone());
        }
        let n = parse_node("node id", text).map_err(TransportError)?;
        self.nodes.insert(text.to_string(), n.clone());
        Ok(n)
    }

    /// Opens a session, within the time-out.
    fn connect(&mut self) -> Result<(), TransportError> {
        self.drop_session();
        let url = self.endpoint.endpoint.clone();
        let (policy, mode) = match self.endpoint.security_mode {
            SecurityMode::None => (SecurityPolicy::None, MessageSecurityMode::None),
            SecurityMode::Sign => (SecurityPolicy::Basic256Sha256, MessageSecurityMode::Sign),
            SecurityMode::SignAndEncrypt => {
                (SecurityPolicy::Basic256Sha256, MessageSecurityMode::SignAndEncrypt)
            }
        };
        let timeout = self.timeout;
        let client = &mut self.client;
        let session = self.rt.block_on(async {
            let description = (url.as_str(), policy.to_str(), mode, UserTokenPolicy::anonymous());
            let (session, event_loop) = if mode == MessageSecurityMode::None {
                client
                    .connect_to_endpoint_directly(description, IdentityToken::Anonymous)
                    .map_err(err)?
            } else {
                tokio::time::timeout(
                    timeout,
                    client.connect_to_matching_endpoint(description, IdentityToken::Anonymous),
                )
                .await
                .map_err(|_| TransportError("discovery timed out".into()))?
                .map_err(err)?
            };
            let handle = event_loop.spawn();
            match tokio::time::timeout(timeout, session.wait_for_connection()).await {
                Ok(true) => Ok((session, handle)),
                Ok(false) => {
                    handle.abort();
                    Err(TransportError(format!("{url}: the session could not be opened")))
                }
                Err(_) => {
                    handle.abort();
                    Err(TransportError(format!("{url}: no connection within {timeout:?}")))
                }
            }
        })?;
        self.session = Some(session);
        self.connections += 1;
        Ok(())
    }

    fn drop_session(&mut self) {
        if let Some((session, handle)) = self.session.take() {
            let timeout = self.timeout.min(Duration::from_millis(200));
            self.rt.block_on(async {
                let _ = tokio::time::timeout(timeout, session.disconnect()).await;
            });
            handle.abort();
        }
    }

    /// The session, connecting first if there is none.
    fn session(&mut self) -> Result<Arc<Session>, TransportError> {
        if let Some((s, h)) = &self.session {
            if !h.is_finished() {
                return Ok(s.clone());
            }
            self.session = None;
        }
        self.connect()?;
        self.session
            .as_ref()
            .map(|(s, _)| s.clone())
            .ok_or_else(|| TransportError("not connected".into()))
    }

    /// Reads `nodes` (value attribute, both time stamps) within the time-out; a failure
    /// drops the session.
    fn read_values(&mut self, nodes: Vec<NodeId>) -> Result<Vec<DataValue>, TransportError> {
        let session = self.session()?;
        let ids: Vec<ReadValueId> = nodes.into_iter().map(ReadValueId::from).collect();
        let n = ids.len();
        let res = self.rt.block_on(async {
            tokio::time::timeout(self.timeout, session.read(&ids, TimestampsToReturn::Both, 0.0))
                .await
        });
        match res {
            Ok(Ok(values)) if values.len() == n => Ok(values),
            Ok(Ok(values)) => {
                self.drop_session();
                Err(TransportError(format!("read: {} results for {n} nodes", values.len())))
            }
            Ok(Err(e)) => {
                self.drop_session();
                Err(TransportError(format!("read: {e}")))
            }
            Err(_) => {
                self.drop_session();
                Err(TransportError(format!("read: no answer within {:?}", self.timeout)))
            }
        }
    }
}

/// A read result as the runtime's value (`None`: the tag is missing).
fn tag_value(v: &DataValue) -> Option<TagValue> {
    let status = v.status.unwrap_or(StatusCode::Good);
    if status == StatusCode::BadNodeIdUnknown || status == StatusCode::BadNodeIdInvalid {
        return None;
    }
    let quality = if status.is_good() {
        Quality::Good
    } else if status.is_uncertain() {
        Quality::Uncertain
    } else {
        Quality::Bad
    };
    let value = match v.value.as_ref().and_then(Variant::as_f64) {
        Some(x) => x,
        None if quality == Quality::Good => return None,
        None => f64::NAN,
    };
    let time = v.source_timestamp.or(v.server_timestamp);
    Some(TagValue { value, quality, source_time_s: time.as_ref().map_or(f64::NAN, to_unix_s) })
}

impl Transport for OpcUaClient {
    /// The clock tag's value; while it cannot be read, the last reading advanced by the wall
    /// time since times the clock rate (the system time before the first reading).
    fn clock_s(&mut self) -> f64 {
        let clock = self.clock.clone();
        let may_try = self.next_attempt.is_none_or(|t| Instant::now() >= t);
        if may_try
            && let Ok(v) = self.read_values(vec![clock])
            && let Some(Variant::DateTime(t)) = v[0].value.as_ref()
        {
            let s = to_unix_s(t);
            if s.is_finite() {
                self.last_clock = Some((s, Instant::now()));
                return s;
            }
        }
        match self.last_clock {
            Some((s, at)) => s + at.elapsed().as_secs_f64() * self.clock_rate,
            None => std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(f64::NAN, |d| d.as_secs_f64()),
        }
    }

    fn read(&mut self, node_ids: &[String]) -> Result<Vec<Option<TagValue>>, TransportError> {
        let nodes = node_ids.iter().map(|n| self.node(n)).collect::<Result<Vec<_>, _>>()?;
        let values = self.read_values(nodes)?;
        Ok(values.iter().map(tag_value).collect())
    }

    fn write(&mut self, tags: &WriteTags, command: &Command) -> Result<(), TransportError> {
        let cycle = u32::try_from(command.cycle)
            .map_err(|_| TransportError(format!("heartbeat {} over u32", command.cycle)))?;
        let values = [
            (self.node(&tags.setpoint)?, Variant::Double(command.setpoint_c)),
            (self.node(&tags.mode)?, Variant::UInt32(command.mode.code())),
            (self.node(&tags.heartbeat)?, Variant::UInt32(cycle)),
        ];
        let writes: Vec<WriteValue> = values
            .into_iter()
            .map(|(node_id, v)| WriteValue {
                node_id,
                attribute_id: AttributeId::Value as u32,
                index_range: NumericRange::None,
                value: DataValue { value: Some(v), ..Default::default() },
            })
            .collect();
        let session = self.session()?;
        let res = self
            .rt
            .block_on(async { tokio::time::timeout(self.timeout, session.write(&writes)).await });
        let statuses = match res {
            Ok(Ok(s)) => s,
            Ok(Err(e)) => {
                self.drop_session();
                return Err(TransportError(format!("{e}")));
            }
            Err(_) => {
                self.drop_session();
                return Err(TransportError(format!("no answer within {:?}", self.timeout)));
            }
        };
        let names = [&tags.setpoint, &tags.mode, &tags.heartbeat];
        for (name, s) in names.iter().zip(&statuses) {
            if !s.is_good() {
                return Err(TransportError(format!("{name}: {s}")));
            }
        }
        if statuses.len() != names.len() {
            return Err(TransportError(format!("{} results for 3 writes", statuses.len())));
        }
        Ok(())
    }

    fn reconnect(&mut self) -> Result<(), TransportError> {
        if let Some(at) = self.next_attempt
            && Instant::now() < at
        {
            return Err(TransportError(format!(
                "next reconnect attempt in {:.2} s",
                (at - Instant::now()).as_secs_f64()
            )));
        }
        match self.connect() {
            Ok(()) => {
                self.backoff_s = self.endpoint.reconnect_initial_s;
                self.next_attempt = None;
                Ok(())
            }
            Err(e) => {
                self.next_attempt = Some(Instant::now() + Duration::from_secs_f64(self.backoff_s));
                self.backoff_s = (self.backoff_s * 2.0).min(self.endpoint.reconnect_max_s);
                Err(e)
            }
        }
    }
}

impl Drop for OpcUaClient {
    fn drop(&mut self) {
        self.drop_session();
    }
}
