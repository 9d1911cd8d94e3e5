//! [`PlantEmulator`]: the `dhs-sim` plant behind the tag map, as an in-memory [`Transport`],
//! with the fault injection of a faults TOML ([`FaultFile`]).
//!
//! The plant runs the day of [`dhs_control::run_day`]: the steady state of the profile's first
//! sample, `prerun.steps` samples over the profile's first samples, then the day from its
//! first sample again, one sample per [`PlantEmulator::advance`] with the set-point last
//! written. The caller advances it (lock-step, as fast as the runtime runs); the tags hold
//! the outputs at the end of the last sample, time-stamped with the plant's clock.

use std::collections::BTreeMap;

use dhs_control::{DayProfile, Scenario};
use dhs_graph::Network;
use dhs_signals::Signal;
use dhs_sim::{Outputs, Simulator};
use serde::Deserialize;

use crate::config::{RuntimeConfig, T_OUT};
use crate::error::RuntimeError;
use crate::transport::{Command, Quality, TagValue, Transport, TransportError, WriteTags};

/// What a fault does to its tag (or, for `disconnect` and `delay`, to every tag).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FaultKind {
    /// The tag is missing.
    Drop,
    /// The value stays at the fault's first cycle's value, with fresh time stamps.
    Freeze,
    /// Value and time stamp stay at the fault's first cycle's.
    Stale,
    /// Quality bad.
    Bad,
    /// Quality uncertain.
    Uncertain,
    /// The value is NaN.
    Nan,
    /// The value plus `value` (a calibration error, a spike over one cycle).
    Offset,
    /// Reads and writes fail.
    Disconnect,
    /// Every tag arrives `value` seconds late: the values of that many seconds ago (whole
    /// samples, rounded up), with their time stamps.
    Delay,
}

/// One injected fault over cycles `from_cycle .. from_cycle + cycles`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultSpec {
    /// What it does.
    pub kind: FaultKind,
    /// The signal (`Ts_3`, `T0r`, ...); not for `disconnect` and `delay`.
    #[serde(default)]
    pub tag: Option<String>,
    /// The first cycle.
    pub from_cycle: u64,
    /// How many cycles.
    pub cycles: u64,
    /// The offset (`offset`, in the signal's unit) or the delay (`delay`, s).
    #[serde(default)]
    pub value: Option<f64>,
}

/// A faults TOML: `[[fault]]` tables.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultFile {
    /// The faults.
    #[serde(default)]
    pub fault: Vec<FaultSpec>,
}

impl FaultFile {
    /// Parses and checks a faults TOML.
    pub fn from_toml_str(text: &str) -> Result<FaultFile, RuntimeError> {
        let f: FaultFile = toml::from_str(text)
            .map_err(|e| RuntimeError::Emulator { reason: format!("faults TOML: {e}") })?;
        for (i, s) in f.fault.iter().enumerate() {
            let bad = |r: &str| RuntimeError::Emulator { reason: format!("fault {}: {r}", i + 1) };
            let global = matches!(s.kind, FaultKind::Disconnect | FaultKind::Delay);
            if global == s.tag.is_some() {
                return Err(bad(if global { "takes no `tag`" } else { "needs a `tag`" }));
            }
            let needs_value = matches!(s.kind, FaultKind::Offset | FaultKind::Delay);
            if needs_value != s.value.is_some_and(f64::is_finite) {
                return Err(bad(if needs_value {
                    "needs a finite `value`"
                } else {
                    "takes no `value`"
                }));
            }
        }
        Ok(f)
    }
}

impl FaultSpec {
    fn active(&self, cycle: u64) -> bool {
        (self.from_cycle..self.from_cycle.saturating_add(self.cycles)).contains(&cycle)
    }
}

/// One sample the plant ran.
#[derive(Debug, Clone, PartialEq)]
pub struct PlantSample {
    /// The set-point applied, °C.
    pub t0s_c: f64,
    /// Whether the sample belongs to the pre-run.
    pub prerun: bool,
    /// The plant's outputs at its end.
    pub outputs: Outputs,
}

/// The plant as an in-memory [`Transport`].
#[derive(Debug)]
pub struct PlantEmulator {
    sim: Simulator,
    profile: DayProfile,
    prerun: usize,
    tau_s: f64,
    /// Node id → signal.
    signal_of: BTreeMap<String, String>,
    write: WriteTags,
    load_ids: Vec<u32>,
    setpoint_c: f64,
    faults: Vec<FaultSpec>,
    /// The published value of every signal after each sample (index: samples run).
    history: Vec<BTreeMap<String, f64>>,
    demand: Vec<f64>,
    /// Every command written, in order.
    pub writes: Vec<Command>,
    /// Every sample run.
    pub samples: Vec<PlantSample>,
}

impl PlantEmulator {
    /// The plant of `network` under scenario `sc` and day `profile`, at the steady state of
    /// the profile's first sample at `prerun.t0s_c`, with the tags of `cfg`.
    pub fn new(
        network: &Network,
        sc: &Scenario,
        profile: &DayProfile,
        cfg: &RuntimeConfig,
        faults: FaultFile,
    ) -> Result<PlantEmulator, RuntimeError> {
        let err = |e: dhs_sim::SimError| RuntimeError::Emulator { reason: e.to_string() };
        let mut sim = Simulator::new(network, sc.sim).map_err(err)?;
        sim.init_steady(sc.prerun.t0s_c, profile.demand(0)).map_err(err)?;
        let load_ids = network.load_ids().iter().map(|id| id.0).collect();
        let mut emu = PlantEmulator {
            sim,
            profile: profile.clone(),
            prerun: sc.prerun.steps,
            tau_s: sc.tau_s,
            signal_of: cfg.tags.iter().map(|(s, n)| (n.clone(), s.clone())).collect(),
            write: cfg.write.clone(),
            load_ids,
            setpoint_c: sc.prerun.t0s_c,
            faults: faults.fault,
            history: Vec::new(),
            demand: profile.demand(0).to_vec(),
            writes: Vec::new(),
            samples: Vec::new(),
        };
        emu.publish();
        Ok(emu)
    }

    /// Samples run so far (the cycle the runtime reads next).
    pub fn samples_run(&self) -> u64 {
        self.samples.len() as u64
    }

    /// The set-point the plant runs its next sample with, °C.
    pub fn setpoint_c(&self) -> f64 {
        self.setpoint_c
    }

    /// The sample time, s.
    pub fn tau_s(&self) -> f64 {
        self.tau_s
    }

    /// Runs one sample with the last written set-point.
    pub fn advance(&mut self) -> Result<(), RuntimeError> {
        let i = self.samples.len();
        let prerun = i < self.prerun;
        let d = if prerun { self.profile.demand(i) } else { self.profile.demand(i - self.prerun) };
        self.demand.copy_from_slice(d);
        let out = self
            .sim
            .step(self.setpoint_c, d)
            .map_err(|e| RuntimeError::Emulator { reason: format!("sample {i}: {e}") })?;
        self.samples.push(PlantSample { t0s_c: self.setpoint_c, prerun, outputs: out.clone() });
        self.publish();
        Ok(())
    }

    /// The day sample of the outdoor temperature now.
    fn t_out(&self) -> Option<f64> {
        let i = self.samples.len();
        let k = if i < self.prerun { i } else { i - self.prerun };
        self.profile.t_out_c(k)
    }

    fn publish(&mut self) {
        let out = self.sim.outputs();
        let load = |id: u32| self.load_ids.iter().position(|&l| l == id);
        let mut values = BTreeMap::new();
        for signal in self.signal_of.values() {
            let v = if signal == T_OUT {
                self.t_out()
            } else {
                match Signal::parse(signal) {
                    Some(Signal::T0r) => Some(out.t0r_c),
                    Some(Signal::Q0) => Some(out.q0_kg_s),
                    Some(Signal::P0) => Some(out.p0_kw),
                    Some(Signal::PLoss) => Some(out.p_loss_kw),
                    Some(Signal::Ts(id)) => load(id).map(|i| out.ts_c[i]),
                    Some(Signal::Tc(id)) => load(id).map(|i| out.tc_c[i]),
                    Some(Signal::Qc(id)) => load(id).map(|i| out.qc_kg_s[i]),
                    Some(Signal::P(id)) => load(id).map(|i| self.demand[i]),
                    _ => None,
                }
            };
            if let Some(v) = v {
                values.insert(signal.clone(), v);
            }
        }
        self.history.push(values);
    }

    fn now_cycle(&self) -> u64 {
        self.samples.len() as u64
    }

    /// Whether a `disconnect` fault is active now.
    pub fn disconnected(&self) -> bool {
        let c = self.now_cycle();
        self.faults.iter().any(|f| f.kind == FaultKind::Disconnect && f.active(c))
    }
}

impl Transport for PlantEmulator {
    fn clock_s(&mut self) -> f64 {
        self.now_cycle() as f64 * self.tau_s
    }

    fn read(&mut self, node_ids: &[String]) -> Result<Vec<Option<TagValue>>, TransportError> {
        if self.disconnected() {
            return Err(TransportError("the emulated server is unreachable".into()));
        }
        let c = self.now_cycle();
        let mut lag = 0u64;
        for f in self.faults.iter().filter(|f| f.kind == FaultKind::Delay && f.active(c)) {
            lag = lag.max((f.value.unwrap_or(0.0) / self.tau_s).ceil().max(0.0) as u64);
        }
        let mut out = Vec::with_capacity(node_ids.len());
        for node in node_ids {
            let Some(signal) = self.signal_of.get(node) else {
                out.push(None);
                continue;
            };
            let Some(at) = c.checked_sub(lag) else {
                out.push(None);
                continue;
            };
            let value_at = |k: u64| self.history[k as usize].get(signal).copied();
            let Some(mut value) = value_at(at) else {
                out.push(None);
                continue;
            };
            let mut tv =
                TagValue { value, quality: Quality::Good, source_time_s: at as f64 * self.tau_s };
            let mut dropped = false;
            for f in self.faults.iter().filter(|f| f.active(c) && f.tag.as_deref() == Some(signal))
            {
                match f.kind {
                    FaultKind::Drop => dropped = true,
                    FaultKind::Freeze => value = value_at(f.from_cycle).unwrap_or(value),
                    FaultKind::Stale => {
                        value = value_at(f.from_cycle).unwrap_or(value);
                        tv.source_time_s = f.from_cycle as f64 * self.tau_s;
                    }
                    FaultKind::Bad => tv.quality = Quality::Bad,
                    FaultKind::Uncertain => tv.quality = Quality::Uncertain,
                    FaultKind::Nan => value = f64::NAN,
                    FaultKind::Offset => value += f.value.unwrap_or(0.0),
                    FaultKind::Disconnect | FaultKind::Delay => {}
                }
            }
            tv.value = value;
            out.push((!dropped).then_some(tv));
        }
        Ok(out)
    }

    fn write(&mut self, tags: &WriteTags, command: &Command) -> Result<(), TransportError> {
        if self.disconnected() {
            return Err(TransportError("the emulated server is unreachable".into()));
        }
        if *tags != self.write {
            return Err(TransportError("unknown node ids for the written tags".into()));
        }
        self.setpoint_c = command.setpoint_c;
        self.writes.push(*command);
        Ok(())
    }
}

impl<T: Transport> Transport for std::rc::Rc<std::cell::RefCell<T>> {
    fn clock_s(&mut self) -> f64 {
        self.borrow_mut().clock_s()
    }

    fn read(&mut self, node_ids: &[String]) -> Result<Vec<Option<TagValue>>, TransportError> {
        self.borrow_mut().read(node_ids)
    }

    fn write(&mut self, tags: &WriteTags, command: &Command) -> Result<(), TransportError> {
        self.borrow_mut().write(tags, command)
    }

    fn reconnect(&mut self) -> Result<(), TransportError> {
        self.borrow_mut().reconnect()
    }
}
