//! [`Runtime`]: the supervisory controller's cycle, its degraded modes and its state.
//!
//! One [`Runtime::cycle`] per sample time: read every measurement tag → check each
//! ([`crate::Check`]) → observe the sample that just ended (good data only) → decide (the
//! NMPC within its deadline, or the held set-point, or the fallback) → persist the whole
//! state through the [`StateStore`], the cycle's command pending → write set-point,
//! heartbeat and mode → return the cycle's [`CycleRecord`] (the JSON log line). A runtime
//! resumed from a state with a pending command writes it again first.

use std::collections::BTreeMap;
use std::time::Instant;

use dhs_control::{
    ControlModel, ControllerState, DayProfile, DemandForecast, ForecastKind, HeatingCurve,
    NmpcController, Observation, Scenario, StepInput, StepPolicy,
};
use dhs_signals::Signal;
use dhs_sim::Outputs;
use serde::{Deserialize, Serialize};

use crate::checks::{Check, TagHistory, check};
use crate::config::{FallbackKind, Kind, RuntimeConfig, T_OUT, kind_of};
use crate::error::{RuntimeError, field_err};
use crate::transport::{Command, Mode, Transport};

/// Where the runtime keeps its state between cycles and across restarts: one text (JSON)
/// replaced as a whole. The library does no file I/O; the command line's store writes a file
/// atomically (a temporary sibling renamed over it).
pub trait StateStore {
    /// The last saved text, `None` when there is none.
    fn load(&mut self) -> Result<Option<String>, String>;
    /// Replaces the saved text (atomically: a reader sees the old or the new text).
    fn save(&mut self, text: &str) -> Result<(), String>;
}

/// A [`StateStore`] in memory; clones share the text (a restarted runtime reads what the
/// dropped one saved).
#[derive(Debug, Clone, Default)]
pub struct MemoryStore {
    text: std::rc::Rc<std::cell::RefCell<Option<String>>>,
    /// The save that fails (0-based count of saves), to stop a runtime inside its cycle.
    fail_at: std::rc::Rc<std::cell::Cell<Option<usize>>>,
    saves: std::rc::Rc<std::cell::Cell<usize>>,
}

impl MemoryStore {
    /// The saved text.
    pub fn text(&self) -> Option<String> {
        self.text.borrow().clone()
    }

    /// Replaces the saved text.
    pub fn set_text(&self, text: Option<String>) {
        *self.text.borrow_mut() = text;
    }

    /// Makes the next save fail (a process killed inside its cycle before its state was
    /// saved: nothing of the cycle was written).
    pub fn fail_next_save(&self) {
        self.fail_at.set(Some(self.saves.get()));
    }
}

impl StateStore for MemoryStore {
    fn load(&mut self) -> Result<Option<String>, String> {
        Ok(self.text())
    }

    fn save(&mut self, text: &str) -> Result<(), String> {
        let n = self.saves.get();
        self.saves.set(n + 1);
        if self.fail_at.get() == Some(n) {
            self.fail_at.set(None);
            return Err("killed before the state was saved".into());
        }
        *self.text.borrow_mut() = Some(text.to_string());
        Ok(())
    }
}

/// The state file's layout version.
pub const STATE_FORMAT: u32 = 1;

/// The runtime's whole state between cycles (the state file, JSON).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RuntimeState {
    /// Layout version ([`STATE_FORMAT`]).
    pub format: u32,
    /// The transport's clock when saved, s.
    pub saved_at_s: f64,
    /// The number of the next cycle (cycles completed).
    pub cycle: u64,
    /// The profile sample of the next decision after the warm-up.
    pub next_sample: usize,
    /// Good observations still needed before the NMPC decides (a clean start's washout).
    pub warmup_left: usize,
    /// The mode of the last cycle.
    pub mode: Mode,
    /// Cycles since the NMPC's last set-point.
    pub since_nmpc: usize,
    /// Consecutive cycles of good data.
    pub good_streak: usize,
    /// A data fault was seen and the data have not yet been good for `recover_cycles`.
    pub recovering: bool,
    /// The set-point in effect at the plant (the last one written), °C.
    pub applied_t0s_c: Option<f64>,
    /// The sample the applied set-point was decided for (`None` in the warm-up).
    pub applied_sample: Option<usize>,
    /// The NMPC's last set-point, °C.
    pub last_good_t0s_c: Option<f64>,
    /// The sensor checks' history by signal.
    pub(crate) tags: BTreeMap<String, TagHistory>,
    /// The heating curve's filtered outdoor temperature and last set-point.
    pub heating_curve: Option<(Option<f64>, f64)>,
    /// The NMPC.
    pub controller: ControllerState,
    /// The command of the last cycle, saved before it was written: a runtime restarted from
    /// this state writes it again before its first cycle (the process may have been killed
    /// between its save and its write). `None` when the last write failed.
    #[serde(default)]
    pub pending: Option<Command>,
    /// The set-points in effect over the last `checks.setpoint_window_cycles` samples, the
    /// latest last, °C (absent in older files).
    #[serde(default)]
    pub recent_setpoints_c: Vec<f64>,
}

/// How the runtime started.
#[derive(Debug, Clone, PartialEq)]
pub enum Start {
    /// From the state file, at this cycle.
    Resumed {
        /// The next cycle.
        cycle: u64,
    },
    /// Clean (warm-up first), with the reason.
    Clean {
        /// Why not resumed: no state, too old, another model, unreadable.
        reason: String,
    },
}

/// One cycle's log line.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CycleRecord {
    /// The cycle (the heartbeat's value).
    pub cycle: u64,
    /// The profile sample decided (`None` in the warm-up).
    pub sample: Option<usize>,
    /// The transport's clock at the read, s.
    pub time_s: f64,
    /// The mode.
    pub mode: Mode,
    /// `ok`, or `fault` when any required check, the solve or the write failed.
    pub status: &'static str,
    /// What failed (`Ts_1: stuck`, `solve: TimeBudget`, `write: ...`).
    pub faults: Vec<String>,
    /// The measured values by signal (`null`: missing or not finite).
    pub measurements: BTreeMap<String, Option<f64>>,
    /// The check of every tag by signal.
    pub checks: BTreeMap<String, Check>,
    /// The NMPC's solve time, s (0 when it did not run).
    pub solve_s: f64,
    /// The NMPC's solver status, when it ran.
    pub solver_status: Option<String>,
    /// The set-point of the cycle, °C.
    pub setpoint_c: f64,
    /// Whether the write succeeded.
    pub written: bool,
    /// Read to end of write, without the solve, s.
    pub latency_s: f64,
}

impl CycleRecord {
    /// The record as one JSON line (no newline).
    pub fn to_json_line(&self) -> String {
        serde_json::to_string(self).unwrap_or_else(|e| format!("{{\"error\":\"{e}\"}}"))
    }
}

/// Counts since the process started, for `/health` and `/metrics`.
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct Health {
    /// Cycles run by this process.
    pub cycles: u64,
    /// The last cycle's number.
    pub last_cycle: Option<u64>,
    /// The last mode.
    pub mode: Option<Mode>,
    /// The last cycle's status.
    pub last_status: Option<&'static str>,
    /// Cycles per mode.
    pub mode_cycles: BTreeMap<&'static str, u64>,
    /// Failed checks per check name, plus `solve` and `write`.
    pub faults: BTreeMap<&'static str, u64>,
    /// The last set-point, °C.
    pub setpoint_c: Option<f64>,
    /// The last solve time, s.
    pub solve_s: f64,
    /// The last cycle's latency without the solve, s.
    pub latency_s: f64,
    /// Whether the last read and write succeeded.
    pub connected: bool,
    /// How this process started.
    pub start: String,
}

/// The supervisory controller beside a SCADA, over any [`Transport`].
pub struct Runtime<'a, T: Transport, S: StateStore> {
    cfg: RuntimeConfig,
    sc: &'a Scenario,
    profile: &'a DayProfile,
    model: &'a ControlModel,
    load_ids: Vec<u32>,
    transport: T,
    store: S,
    nmpc: NmpcController<'a>,
    curve: Option<HeatingCurve>,
    forecast: DemandForecast,
    /// Measurement signals in read order, their node ids and kinds.
    names: Vec<String>,
    node_ids: Vec<String>,
    kinds: Vec<Kind>,
    /// How many of `names` the NMPC needs (the rest: `T_out`).
    n_required: usize,
    st: RuntimeState,
    reconnect: bool,
    /// A resumed state's pending command, until it is written again.
    resend: Option<Command>,
    health: Health,
    price_h: Vec<f64>,
    demand_h: Vec<f64>,
    ts_min_h: Vec<f64>,
    outputs: Outputs,
    demand: Vec<f64>,
}

impl<T: Transport, S: StateStore> std::fmt::Debug for Runtime<'_, T, S> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Runtime").field("state_cycle", &self.st.cycle).finish_non_exhaustive()
    }
}

impl<'a, T: Transport, S: StateStore> Runtime<'a, T, S> {
    /// Sets the runtime up for the loads `load_ids` (ascending) and resumes from the store's
    /// state when it is recent (`state.max_age_s`) and fits the model; otherwise starts clean
    /// (a warm-up of `prerun.steps` good observations writing the fallback set-point) and
    /// says why. A tag map without a measurement the model needs, a deadline
    /// (`nmpc.sqp.time_budget_s`) not below the sample time, or a heating-curve fallback
    /// without `[heating_curve]` is an error.
    pub fn start(
        cfg: RuntimeConfig,
        sc: &'a Scenario,
        profile: &'a DayProfile,
        model: &'a ControlModel,
        load_ids: &[u32],
        mut transport: T,
        store: S,
    ) -> Result<(Runtime<'a, T, S>, Start), RuntimeError> {
        cfg.validate()?;
        sc.validate()?;
        if sc.forecast.kind == ForecastKind::Model {
            return Err(field_err(
                "forecast.kind",
                "`model` (the day-ahead forecaster) runs in `control`; the runtime takes \
                 `perfect` or `multiplicative`",
            ));
        }
        let budget = sc.nmpc.sqp.time_budget_s;
        if !(budget > 0.0 && budget < sc.tau_s) {
            return Err(field_err(
                "nmpc.sqp.time_budget_s",
                format!(
                    "the deadline {budget} s must be positive and below tau_s = {} s",
                    sc.tau_s
                ),
            ));
        }
        if profile.n_loads() != load_ids.len() {
            return Err(field_err(
                "day",
                format!(
                    "the profile has {} loads, the plant {}",
                    profile.n_loads(),
                    load_ids.len()
                ),
            ));
        }
        let mut names = cfg.required_tags(&model.outputs, load_ids)?;
        let n_required =
            names.len() - usize::from(cfg.modes.fallback == FallbackKind::HeatingCurve);
        for extra in cfg.tags.keys() {
            if !names.contains(extra) {
                names.push(extra.clone());
            }
        }
        let node_ids = names.iter().map(|n| cfg.tags[n].clone()).collect();
        let kinds = names.iter().map(|n| kind_of(n).unwrap_or(Kind::Power)).collect();
        let nmpc = NmpcController::new(model, sc, load_ids)?;
        let curve = match cfg.modes.fallback {
            FallbackKind::HeatingCurve => Some(HeatingCurve::from_scenario(sc)?),
            FallbackKind::Fixed => None,
        };
        let horizon = nmpc.horizon_steps();
        let n = load_ids.len();
        let clean = RuntimeState {
            format: STATE_FORMAT,
            saved_at_s: 0.0,
            cycle: 0,
            next_sample: 0,
            warmup_left: sc.prerun.steps,
            mode: Mode::Warmup,
            since_nmpc: 0,
            good_streak: 0,
            recovering: false,
            applied_t0s_c: None,
            applied_sample: None,
            last_good_t0s_c: None,
            tags: BTreeMap::new(),
            heating_curve: curve.as_ref().map(|c| c.state()),
            controller: nmpc.save_state(),
            pending: None,
            recent_setpoints_c: Vec::new(),
        };
        let now = transport.clock_s();
        let mut rt = Runtime {
            cfg,
            sc,
            profile,
            model,
            load_ids: load_ids.to_vec(),
            transport,
            store,
            nmpc,
            curve,
            forecast: DemandForecast::new(sc.forecast, sc.seed),
            names,
            node_ids,
            kinds,
            n_required,
            st: clean,
            reconnect: false,
            resend: None,
            health: Health::default(),
            price_h: vec![0.0; horizon],
            demand_h: vec![0.0; horizon * n],
            ts_min_h: vec![0.0; horizon],
            outputs: Outputs {
                ts_c: vec![f64::NAN; n],
                tc_c: vec![f64::NAN; n],
                qc_kg_s: vec![f64::NAN; n],
                ..Outputs::default()
            },
            demand: vec![0.0; n],
        };
        let start = match rt.store.load() {
            Err(e) => Start::Clean { reason: format!("the state could not be read: {e}") },
            Ok(None) => Start::Clean { reason: "no saved state".into() },
            Ok(Some(text)) => match rt.resume(&text, now) {
                Ok(()) => Start::Resumed { cycle: rt.st.cycle },
                Err(reason) => Start::Clean { reason },
            },
        };
        if matches!(start, Start::Resumed { .. }) {
            rt.resend = rt.st.pending;
            rt.write_resend();
        }
        rt.health.start = match &start {
            Start::Resumed { cycle } => format!("resumed at cycle {cycle}"),
            Start::Clean { reason } => format!("clean: {reason}"),
        };
        Ok((rt, start))
    }

    /// Restores a saved state, or says why not (nothing changes then).
    fn resume(&mut self, text: &str, now_s: f64) -> Result<(), String> {
        let s: RuntimeState =
            serde_json::from_str(text).map_err(|e| format!("the state does not parse: {e}"))?;
        if s.format != STATE_FORMAT {
            return Err(format!("state format {} (this version reads {STATE_FORMAT})", s.format));
        }
        let age = now_s - s.saved_at_s;
        if age.is_nan() || age > self.cfg.state.max_age_s {
            return Err(format!(
                "the state is {age} s old (state.max_age_s = {} s)",
                self.cfg.state.max_age_s
            ));
        }
        let mut nmpc =
            NmpcController::new(self.model, self.sc, &self.load_ids).map_err(|e| e.to_string())?;
        nmpc.restore_state(&s.controller).map_err(|e| e.to_string())?;
        let mut curve = self.curve.clone();
        match (curve.as_mut(), s.heating_curve) {
            (Some(c), Some((f, last))) => c.restore_state(f, last).map_err(|e| e.to_string())?,
            (None, None) => {}
            _ => return Err("the state's heating curve does not fit the fallback".into()),
        }
        // The forecast's random draws, replayed to the saved sample.
        let mut forecast = DemandForecast::new(self.sc.forecast, self.sc.seed);
        if self.sc.forecast.kind == ForecastKind::Multiplicative {
            let order: Vec<usize> = (0..self.load_ids.len()).collect();
            for k in 0..s.next_sample {
                forecast.fill(self.profile, k, self.price_h.len(), &order, &mut self.demand_h);
            }
        }
        self.nmpc = nmpc;
        self.curve = curve;
        self.forecast = forecast;
        self.st = s;
        Ok(())
    }

    /// Writes a resumed state's pending command again (a repeated command is harmless: the
    /// same set-point, the same heartbeat). A failure leaves it for the next cycle.
    fn write_resend(&mut self) -> Option<String> {
        let cmd = self.resend?;
        match self.transport.write(&self.cfg.write, &cmd) {
            Ok(()) => {
                self.resend = None;
                None
            }
            Err(e) => {
                self.reconnect = true;
                Some(format!("write: the pending command of cycle {}: {e}", cmd.cycle))
            }
        }
    }

    /// The state as the store keeps it.
    pub fn state(&self) -> &RuntimeState {
        &self.st
    }

    /// The counts for `/health` and `/metrics`.
    pub fn health(&self) -> &Health {
        &self.health
    }

    /// The transport.
    pub fn transport_mut(&mut self) -> &mut T {
        &mut self.transport
    }

    /// The largest set-point in effect over the last `checks.setpoint_window_cycles` samples,
    /// once that many are known.
    fn supply_max(&self) -> Option<f64> {
        let w = &self.st.recent_setpoints_c;
        let n = self.cfg.checks.setpoint_window_cycles;
        (n > 0 && w.len() >= n).then(|| w.iter().copied().fold(f64::NEG_INFINITY, f64::max))
    }

    /// One cycle: read, check, observe, decide, write, persist. Faults of the data, the
    /// solve or the connection are the record's; an error (the state could not be saved)
    /// stops the runtime.
    pub fn cycle(&mut self) -> Result<CycleRecord, RuntimeError> {
        let t_read = Instant::now();
        let c = self.st.cycle;
        let mut faults = Vec::new();
        if self.reconnect {
            match self.transport.reconnect() {
                Ok(()) => self.reconnect = false,
                Err(e) => faults.push(format!("connection: {e}")),
            }
        }
        if !self.reconnect {
            faults.extend(self.write_resend());
        }
        let now = self.transport.clock_s();
        if let Some(applied) = self.st.applied_t0s_c {
            let w = &mut self.st.recent_setpoints_c;
            w.push(applied);
            let n = self.cfg.checks.setpoint_window_cycles;
            if w.len() > n {
                w.drain(..w.len() - n);
            }
        }
        let read = if self.reconnect {
            Err(crate::TransportError("not connected".into()))
        } else {
            self.transport.read(&self.node_ids)
        };
        let mut checks = BTreeMap::new();
        let mut measurements = BTreeMap::new();
        let mut values = vec![f64::NAN; self.names.len()];
        let mut ok = vec![false; self.names.len()];
        match read {
            Err(e) => {
                self.reconnect = true;
                faults.push(format!("read: {e}"));
                for n in &self.names {
                    checks.insert(n.clone(), Check::Connection);
                }
            }
            Ok(vals) => {
                let supply_max = self.supply_max();
                for (i, name) in self.names.iter().enumerate() {
                    let v = vals.get(i).copied().flatten();
                    let h = self.st.tags.entry(name.clone()).or_default();
                    let sp = (self.st.applied_t0s_c, supply_max);
                    let r = check(v.as_ref(), self.kinds[i], (c, now), sp, &self.cfg.checks, h);
                    values[i] = v.map_or(f64::NAN, |v| v.value);
                    ok[i] = r == Check::Ok;
                    if r != Check::Ok && i < self.n_required {
                        faults.push(format!("{name}: {}", r.name()));
                    }
                    checks.insert(name.clone(), r);
                }
            }
        }
        for (name, &v) in self.names.iter().zip(&values) {
            measurements.insert(name.clone(), v.is_finite().then_some(v));
        }
        let mut data_ok = ok[..self.n_required].iter().all(|&g| g);
        // Observe the sample that just ended.
        if data_ok && let Some(applied) = self.st.applied_t0s_c {
            self.fill_outputs(&values);
            let obs = Observation {
                sample: self.st.applied_sample,
                t0s_c: applied,
                outputs: &self.outputs,
                demand_kw: &self.demand,
            };
            if let Err(e) = self.nmpc.observe(&obs) {
                faults.push(format!("observer: {e}"));
                data_ok = false;
            } else if self.st.warmup_left > 0 {
                self.st.warmup_left -= 1;
            }
        }
        let mut curve_sp = None;
        if let Some(curve) = self.curve.as_mut() {
            if let Some(applied) = self.st.applied_t0s_c {
                let obs = Observation {
                    sample: self.st.applied_sample,
                    t0s_c: applied,
                    outputs: &self.outputs,
                    demand_kw: &self.demand,
                };
                curve.observe(&obs)?;
            }
            let i_out = self.names.iter().position(|n| n == T_OUT);
            if let Some(i) = i_out.filter(|&i| ok[i]) {
                let input = StepInput {
                    sample: self.st.next_sample,
                    price_eur_mwh: &[],
                    demand_kw: &[],
                    ts_min_c: &[],
                    t_out_c: Some(values[i]),
                };
                curve_sp = curve.decide(&input).ok().map(|d| d.t0s_c);
            }
        }
        if data_ok {
            self.st.good_streak += 1;
        } else {
            self.st.good_streak = 0;
            self.st.recovering = true;
        }
        if self.st.recovering && self.st.good_streak >= self.cfg.modes.recover_cycles {
            self.st.recovering = false;
        }
        let fallback_sp = curve_sp.unwrap_or(self.cfg.modes.fallback_t0s_c);
        // Decide.
        let mut solve_s = 0.0;
        let mut solver_status = None;
        let warmup = self.st.warmup_left > 0;
        let sample = (!warmup).then_some(self.st.next_sample);
        let mut nmpc_sp = None;
        if let Some(k) = sample {
            let steps_per_day = self.sc.ts_min.steps_per_day;
            for (j, v) in self.price_h.iter_mut().enumerate() {
                *v = self.profile.price(k + j);
            }
            let order: Vec<usize> = (0..self.load_ids.len()).collect();
            let horizon = self.price_h.len();
            self.forecast.fill(self.profile, k, horizon, &order, &mut self.demand_h);
            self.sc.ts_min.fill(k % steps_per_day, &mut self.ts_min_h);
            if data_ok && !self.st.recovering {
                let input = StepInput {
                    sample: k,
                    price_eur_mwh: &self.price_h,
                    demand_kw: &self.demand_h,
                    ts_min_c: &self.ts_min_h,
                    t_out_c: self.profile.t_out_c(k),
                };
                let t = Instant::now();
                let dec = self.nmpc.decide(&input);
                solve_s = t.elapsed().as_secs_f64();
                match dec {
                    Err(e) => faults.push(format!("solve: {e}")),
                    Ok(d) => {
                        solver_status = Some(d.status.label());
                        let deadline = self.sc.nmpc.sqp.time_budget_s;
                        if d.fallback.is_some() || !d.t0s_c.is_finite() {
                            faults.push(format!("solve: {}", d.status.label()));
                        } else if solve_s > deadline {
                            faults
                                .push(format!("solve: {solve_s} s over the deadline {deadline} s"));
                        } else {
                            nmpc_sp = Some(d.t0s_c);
                        }
                    }
                }
            }
        }
        let (mode, setpoint) = if warmup {
            (Mode::Warmup, fallback_sp)
        } else if let Some(sp) = nmpc_sp {
            self.st.since_nmpc = 0;
            self.st.last_good_t0s_c = Some(sp);
            (Mode::Nmpc, sp)
        } else {
            self.st.since_nmpc += 1;
            match self.st.last_good_t0s_c {
                Some(sp) if self.st.since_nmpc <= self.cfg.modes.hold_cycles => (Mode::Hold, sp),
                _ => (Mode::Fallback, fallback_sp),
            }
        };
        // Persist, then write: the state saved holds the command as written and pending, so
        // that a process killed between the two writes it again when it restarts.
        let command = Command { cycle: c, setpoint_c: setpoint, mode };
        let before = (self.st.applied_t0s_c, self.st.applied_sample);
        let attempt = !self.reconnect;
        if attempt {
            self.st.applied_t0s_c = Some(setpoint);
            self.st.applied_sample = sample;
        }
        self.st.pending = attempt.then_some(command);
        if !warmup {
            self.st.next_sample += 1;
        }
        self.st.mode = mode;
        self.st.cycle = c + 1;
        self.st.saved_at_s = now;
        self.st.controller = self.nmpc.save_state();
        self.st.heating_curve = self.curve.as_ref().map(|c| c.state());
        let text = serde_json::to_string(&self.st)
            .map_err(|e| RuntimeError::Store { reason: e.to_string() })?;
        self.store.save(&text).map_err(|reason| RuntimeError::Store { reason })?;
        let written = attempt
            && match self.transport.write(&self.cfg.write, &command) {
                Ok(()) => true,
                Err(e) => {
                    self.reconnect = true;
                    faults.push(format!("write: {e}"));
                    false
                }
            };
        if attempt && !written {
            // The plant keeps its last set-point: the state says so.
            (self.st.applied_t0s_c, self.st.applied_sample) = before;
            self.st.pending = None;
            let text = serde_json::to_string(&self.st)
                .map_err(|e| RuntimeError::Store { reason: e.to_string() })?;
            self.store.save(&text).map_err(|reason| RuntimeError::Store { reason })?;
        }
        let latency_s = (t_read.elapsed().as_secs_f64() - solve_s).max(0.0);
        let status = if faults.is_empty() { "ok" } else { "fault" };
        let h = &mut self.health;
        h.cycles += 1;
        h.last_cycle = Some(c);
        h.mode = Some(mode);
        h.last_status = Some(status);
        *h.mode_cycles.entry(mode.name()).or_default() += 1;
        for r in checks.values().filter(|r| **r != Check::Ok) {
            *h.faults.entry(r.name()).or_default() += 1;
        }
        for f in &faults {
            for kind in ["solve", "write", "observer"] {
                if f.starts_with(kind) {
                    *h.faults.entry(kind).or_default() += 1;
                }
            }
        }
        h.setpoint_c = Some(setpoint);
        h.solve_s = solve_s;
        h.latency_s = latency_s;
        h.connected = !self.reconnect;
        Ok(CycleRecord {
            cycle: c,
            sample,
            time_s: now,
            mode,
            status,
            faults,
            measurements,
            checks,
            solve_s,
            solver_status,
            setpoint_c: setpoint,
            written,
            latency_s,
        })
    }

    /// The plant outputs and demands of the checked measurements, for the observer.
    fn fill_outputs(&mut self, values: &[f64]) {
        let load = |id: u32| self.load_ids.iter().position(|&l| l == id);
        for (name, &v) in self.names.iter().zip(values) {
            match Signal::parse(name) {
                Some(Signal::T0r) => self.outputs.t0r_c = v,
                Some(Signal::Q0) => self.outputs.q0_kg_s = v,
                Some(Signal::P0) => self.outputs.p0_kw = v,
                Some(Signal::PLoss) => self.outputs.p_loss_kw = v,
                Some(Signal::Ts(id)) => {
                    if let Some(i) = load(id) {
                        self.outputs.ts_c[i] = v;
                    }
                }
                Some(Signal::Tc(id)) => {
                    if let Some(i) = load(id) {
                        self.outputs.tc_c[i] = v;
                    }
                }
                Some(Signal::Qc(id)) => {
                    if let Some(i) = load(id) {
                        self.outputs.qc_kg_s[i] = v;
                    }
                }
                Some(Signal::P(id)) => {
                    if let Some(i) = load(id) {
                        self.demand[i] = v;
                    }
                }
                _ => {}
            }
        }
    }
}
