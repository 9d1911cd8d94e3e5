//! Time-series tables of `docs/formats.md` §4: simulation of a given input table and the MPRBS data set.
//!
//! Time stamps: a row at `time_s = t` holds the inputs applied from `t` to the next row's time
//! (`t + tau_s` for the MPRBS data set) and the plant outputs at the end of that interval;
//! sample means (`mean_*` of [`Outputs`], the unmet heat) are over the interval.

use dhs_graph::{Network, NodeKind};

use crate::{
    InputInterpolation, MprbsConfig, MprbsGenerator, Outputs, SimConfig, SimError, Simulator,
};

/// Which output columns a [`Dataset`] records (`docs/formats.md` §4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum OutputSelection {
    /// The input columns and the plant outputs `T0r, q0, P0, P_loss, Ts_<id>, Tc_<id>,
    /// qc_<id>` ([`output_columns`]).
    #[default]
    Standard,
    /// The standard columns, then the pump head, per load the supply pressure, the
    /// differential pressure, the delivered and the unmet heat, per pipe the heat loss and
    /// per junction the supply and return temperatures ([`full_output_columns`]).
    Full,
}

/// A simulated time series: the columns of `docs/formats.md` §4 and run statistics.
#[derive(Debug, Clone, PartialEq)]
pub struct Dataset {
    /// Column names: `time_s, T0s, P_<id>..., T0r, q0, P0, P_loss, Ts_<id>, Tc_<id>, qc_<id>...`,
    /// for [`OutputSelection::Full`] followed by the columns of [`full_output_columns`].
    pub columns: Vec<String>,
    /// Values, row-major (`n_rows * columns.len()`).
    pub values: Vec<f64>,
    /// Per pipe (declaration order): fraction of the recorded simulated time with reversed
    /// supply flow (against the declared `from -> to` direction).
    pub reversed_fraction: Vec<f64>,
    /// Whether each pipe was declared `bidirectional`.
    pub declared_bidirectional: Vec<bool>,
    /// Per load (ascending id): fraction of recorded samples with the valve at its maximum flow.
    pub saturated_fraction: Vec<f64>,
    /// Per load: fraction of recorded samples with the flow at its minimum.
    pub at_min_flow_fraction: Vec<f64>,
    /// Demand that could not be delivered over the recorded samples, kWh.
    pub unmet_kwh: f64,
    /// Per load (ascending id): demand that could not be delivered over the recorded samples,
    /// kWh (their sum is `unmet_kwh`, up to round-off).
    pub unmet_kwh_by_load: Vec<f64>,
    /// Total demand over the recorded samples, kWh.
    pub demand_kwh: f64,
    /// Internal steps simulated (warm-up included).
    pub internal_steps: u64,
    /// Finite volumes of the network (supply plus return).
    pub n_cells: usize,
    /// Simulated time (warm-up included), s.
    pub simulated_s: f64,
    /// Whether every hydraulic solve converged.
    pub hydraulics_converged: bool,
    /// Per pipe: smallest and largest recorded supply flow (declared direction), kg/s.
    pub pipe_flow_range_kg_s: Vec<[f64; 2]>,
    /// Per pipe: largest recorded absolute pressure drop, Pa.
    pub pipe_max_dp_pa: Vec<f64>,
    /// Station pump head over the recorded samples: mean and maximum, Pa.
    pub pump_head_pa: [f64; 2],
}

impl Dataset {
    /// Number of rows.
    pub fn n_rows(&self) -> usize {
        self.values.len() / self.columns.len().max(1)
    }

    /// Row `k`.
    pub fn row(&self, k: usize) -> &[f64] {
        let n = self.columns.len();
        &self.values[k * n..(k + 1) * n]
    }

    /// Index of a column by name.
    pub fn column_index(&self, name: &str) -> Option<usize> {
        self.columns.iter().position(|c| c == name)
    }

    /// Values of one column.
    pub fn column(&self, idx: usize) -> impl Iterator<Item = f64> + '_ {
        let n = self.columns.len();
        self.values.iter().skip(idx).step_by(n).copied()
    }
}

/// Input columns of `docs/formats.md` §4: `time_s, T0s, P_<id>` (ascending id).
pub fn input_columns(network: &Network) -> Vec<String> {
    dhs_signals::plant_input_columns(&load_ids(network))
}

/// All columns written by `simulate` and `generate-data` (`docs/formats.md` §4) for the
/// standard selection.
pub fn output_columns(network: &Network) -> Vec<String> {
    dhs_signals::plant_output_columns(&load_ids(network))
}

/// All columns of [`OutputSelection::Full`]: the [`output_columns`], then `pump_head_pa`;
/// per load (ascending id) `ps_<id>, dp_<id>, Pdel_<id>, Punmet_<id>`; per pipe (declaration
/// order, 0-based) `Ploss_pipe<k>`; per junction (neither station nor load, declaration
/// order) `Ts_node<id>, Tr_node<id>`. None of the added names is a signal of `dhs-signals`.
pub fn full_output_columns(network: &Network) -> Vec<String> {
    let mut columns = output_columns(network);
    columns.push("pump_head_pa".to_string());
    for id in load_ids(network) {
        columns.extend(["ps", "dp", "Pdel", "Punmet"].map(|prefix| format!("{prefix}_{id}")));
    }
    columns.extend((0..network.pipes().len()).map(|k| format!("Ploss_pipe{k}")));
    for (_, node) in junctions(network) {
        columns.extend(["Ts", "Tr"].map(|prefix| format!("{prefix}_node{}", node.0)));
    }
    columns
}

/// The columns of a selection.
pub fn output_columns_for(network: &Network, selection: OutputSelection) -> Vec<String> {
    match selection {
        OutputSelection::Standard => output_columns(network),
        OutputSelection::Full => full_output_columns(network),
    }
}

fn load_ids(network: &Network) -> Vec<u32> {
    network.load_ids().iter().map(|id| id.0).collect()
}

/// Node index and id of every junction, in declaration order.
fn junctions(network: &Network) -> impl Iterator<Item = (usize, dhs_graph::NodeId)> + '_ {
    network
        .nodes()
        .iter()
        .enumerate()
        .filter(|(_, n)| matches!(n.kind, NodeKind::Junction))
        .map(|(v, n)| (v, n.id))
}

struct Recorder {
    ds: Dataset,
    /// Node indices of the junctions, for [`OutputSelection::Full`] (else empty).
    junctions: Vec<usize>,
    full: bool,
    sat: Vec<usize>,
    minf: Vec<usize>,
    rev_time: Vec<f64>,
    recorded_s: f64,
    limits: Vec<(f64, f64)>,
}

impl Recorder {
    fn new(
        network: &Network,
        sim: &Simulator,
        capacity_rows: usize,
        selection: OutputSelection,
    ) -> Recorder {
        let columns = output_columns_for(network, selection);
        let full = selection == OutputSelection::Full;
        let n_loads = sim.load_ids().len();
        let n_pipes = network.pipes().len();
        Recorder {
            ds: Dataset {
                values: Vec::with_capacity(capacity_rows * columns.len()),
                columns,
                reversed_fraction: vec![0.0; n_pipes],
                declared_bidirectional: sim.declared_bidirectional().to_vec(),
                saturated_fraction: vec![0.0; n_loads],
                at_min_flow_fraction: vec![0.0; n_loads],
                unmet_kwh: 0.0,
                unmet_kwh_by_load: vec![0.0; n_loads],
                demand_kwh: 0.0,
                internal_steps: 0,
                n_cells: sim.n_cells(),
                simulated_s: 0.0,
                hydraulics_converged: true,
                pipe_flow_range_kg_s: vec![[f64::INFINITY, f64::NEG_INFINITY]; n_pipes],
                pipe_max_dp_pa: vec![0.0; n_pipes],
                pump_head_pa: [0.0, 0.0],
            },
            junctions: if full { junctions(network).map(|(v, _)| v).collect() } else { Vec::new() },
            full,
            sat: vec![0; n_loads],
            minf: vec![0; n_loads],
            rev_time: vec![0.0; n_pipes],
            recorded_s: 0.0,
            limits: (0..n_loads).map(|i| sim.load_flow_limits(i)).collect(),
        }
    }

    fn count(&mut self, out: &Outputs, duration_s: f64) {
        self.ds.internal_steps += out.internal_steps as u64;
        self.ds.simulated_s += duration_s;
        self.ds.hydraulics_converged &= out.hydraulic_status.converged;
    }

    /// Records one row: its time, its inputs (`t0s_c`, `demand_kw`), the outputs at the end of
    /// its interval, the interval's length and its mean total demand (kW).
    fn record(&mut self, row: RowInputs<'_>, out: &Outputs, duration_s: f64) {
        let v = &mut self.ds.values;
        v.push(row.time_s);
        v.push(row.t0s_c);
        v.extend_from_slice(row.demand_kw);
        v.extend_from_slice(&[out.t0r_c, out.q0_kg_s, out.p0_kw, out.p_loss_kw]);
        for i in 0..out.ts_c.len() {
            v.extend_from_slice(&[out.ts_c[i], out.tc_c[i], out.qc_kg_s[i]]);
            let (q_min, q_max) = self.limits[i];
            if out.qc_kg_s[i] >= q_max * (1.0 - 1e-6) {
                self.sat[i] += 1;
            }
            if out.qc_kg_s[i] <= q_min * (1.0 + 1e-6) {
                self.minf[i] += 1;
            }
        }
        if self.full {
            v.push(out.pump_head_pa);
            for i in 0..out.ts_c.len() {
                v.extend_from_slice(&[
                    out.load_supply_pressure_pa[i],
                    out.load_dp_pa[i],
                    out.delivered_kw[i],
                    out.unmet_kw[i],
                ]);
            }
            v.extend_from_slice(&out.pipe_loss_kw);
            for &node in &self.junctions {
                v.extend_from_slice(&[out.node_ts_c[node], out.node_tr_c[node]]);
            }
        }
        for (k, (&q, &dp)) in out.pipe_flow_kg_s.iter().zip(&out.pipe_dp_pa).enumerate() {
            let r = &mut self.ds.pipe_flow_range_kg_s[k];
            *r = [r[0].min(q), r[1].max(q)];
            self.ds.pipe_max_dp_pa[k] = self.ds.pipe_max_dp_pa[k].max(dp.abs());
        }
        self.ds.pump_head_pa[0] += out.pump_head_pa;
        self.ds.pump_head_pa[1] = self.ds.pump_head_pa[1].max(out.pump_head_pa);
        for (t, f) in self.rev_time.iter_mut().zip(&out.reversed_fraction) {
            *t += f * duration_s;
        }
        self.recorded_s += duration_s;
        self.ds.unmet_kwh += out.mean_unmet_kw * duration_s / 3600.0;
        for (e, &p) in self.ds.unmet_kwh_by_load.iter_mut().zip(&out.mean_unmet_load_kw) {
            *e += p * duration_s / 3600.0;
        }
        self.ds.demand_kwh += row.mean_demand_kw * duration_s / 3600.0;
    }

    fn finish(mut self) -> Dataset {
        let rows = self.ds.n_rows().max(1) as f64;
        self.ds.pump_head_pa[0] /= rows;
        for (f, &n) in self.ds.saturated_fraction.iter_mut().zip(&self.sat) {
            *f = n as f64 / rows;
        }
        for (f, &n) in self.ds.at_min_flow_fraction.iter_mut().zip(&self.minf) {
            *f = n as f64 / rows;
        }
        let total = self.recorded_s.max(f64::MIN_POSITIVE);
        for (f, &t) in self.ds.reversed_fraction.iter_mut().zip(&self.rev_time) {
            *f = t / total;
        }
        self.ds
    }
}

/// The time and the inputs of one recorded row.
struct RowInputs<'a> {
    time_s: f64,
    t0s_c: f64,
    demand_kw: &'a [f64],
    /// Total demand averaged over the row's interval, kW.
    mean_demand_kw: f64,
}

impl<'a> RowInputs<'a> {
    /// A row whose inputs were held: those the plant reports it applied.
    fn held(time_s: f64, out: &'a Outputs) -> RowInputs<'a> {
        RowInputs {
            time_s,
            t0s_c: out.t0s_c,
            demand_kw: &out.demand_kw,
            mean_demand_kw: out.demand_kw.iter().sum(),
        }
    }
}

/// Simulates an input table: `times_s` strictly increasing, `t0s_c[k]` and
/// `demand_kw[k * n_loads..]` (ascending load id) applied from `times_s[k]` to `times_s[k + 1]`
/// (the last row for the previous interval, or `config.tau_s` for a single row), held or, with
/// `config.input_interpolation = Linear`, ramped linearly to row k + 1's values (the last row
/// held). The plant starts in the steady state of the first row; output row k has row k's
/// time and inputs and the plant outputs at the end of its interval. The standard columns
/// ([`simulate_table_with`] for a selection).
pub fn simulate_table(
    network: &Network,
    config: SimConfig,
    times_s: &[f64],
    t0s_c: &[f64],
    demand_kw: &[f64],
) -> Result<Dataset, SimError> {
    simulate_table_with(network, config, OutputSelection::Standard, times_s, t0s_c, demand_kw)
}

/// [`simulate_table`] recording the columns of `selection`.
pub fn simulate_table_with(
    network: &Network,
    config: SimConfig,
    selection: OutputSelection,
    times_s: &[f64],
    t0s_c: &[f64],
    demand_kw: &[f64],
) -> Result<Dataset, SimError> {
    let mut sim = Simulator::new(network, config)?;
    let n_loads = sim.load_ids().len();
    let n = times_s.len();
    if t0s_c.len() != n || demand_kw.len() != n * n_loads {
        return Err(SimError::DemandCount { expected: n * n_loads, got: demand_kw.len() });
    }
    crate::limits::check_values(n, output_columns_for(network, selection).len())?;
    crate::limits::check_table(network, &config, times_s)?;
    let mut rec = Recorder::new(network, &sim, n, selection);
    if n == 0 {
        return Ok(rec.finish());
    }
    for k in 1..n {
        if times_s[k].partial_cmp(&times_s[k - 1]) != Some(std::cmp::Ordering::Greater) {
            return Err(SimError::NonIncreasingTime { row: k });
        }
    }
    let at_row = |row: usize| move |e: SimError| SimError::Row { row, source: Box::new(e) };
    sim.init_steady(t0s_c[0], &demand_kw[..n_loads]).map_err(at_row(0))?;
    for k in 0..n {
        let duration = if k + 1 < n {
            times_s[k + 1] - times_s[k]
        } else if n > 1 {
            times_s[k] - times_s[k - 1]
        } else {
            config.tau_s
        };
        let demand = &demand_kw[k * n_loads..(k + 1) * n_loads];
        if config.input_interpolation == InputInterpolation::Linear && k + 1 < n {
            let next = &demand_kw[(k + 1) * n_loads..(k + 2) * n_loads];
            sim.validate_input(t0s_c[k + 1], next).map_err(at_row(k + 1))?;
            let out = sim
                .step_linear_for(t0s_c[k], demand, t0s_c[k + 1], next, duration)
                .map_err(at_row(k))?;
            rec.count(out, duration);
            // The trapezoid: the mean of the midpoint values of a linear ramp.
            let mean_demand = 0.5 * (demand.iter().sum::<f64>() + next.iter().sum::<f64>());
            let row = RowInputs {
                time_s: times_s[k],
                t0s_c: t0s_c[k],
                demand_kw: demand,
                mean_demand_kw: mean_demand,
            };
            rec.record(row, out, duration);
        } else {
            let out = sim.step_for(t0s_c[k], demand, duration).map_err(at_row(k))?;
            rec.count(out, duration);
            rec.record(RowInputs::held(times_s[k], out), out, duration);
        }
    }
    Ok(rec.finish())
}

/// Generates the MPRBS identification data set: `n_samples` rows at `config.sim.tau_s`, after
/// the steady-state initialisation at the first input and `config.warmup_samples` discarded
/// samples. `time_s` starts at 0 with the first recorded row: row k holds the inputs applied
/// from `k tau_s` to `(k + 1) tau_s` and the outputs at `(k + 1) tau_s`. Deterministic in
/// `seed`. The standard columns ([`generate_mprbs_with`] for a selection).
pub fn generate_mprbs(
    network: &Network,
    config: &MprbsConfig,
    n_samples: usize,
    seed: u64,
) -> Result<Dataset, SimError> {
    generate_mprbs_with(network, config, n_samples, seed, OutputSelection::Standard)
}

/// [`generate_mprbs`] recording the columns of `selection`.
pub fn generate_mprbs_with(
    network: &Network,
    config: &MprbsConfig,
    n_samples: usize,
    seed: u64,
    selection: OutputSelection,
) -> Result<Dataset, SimError> {
    generate_mprbs_inner(network, config, n_samples, seed, selection, None)
}

/// [`generate_mprbs_with`] with the loads' demands given instead of drawn: `demand_kw` holds
/// one demand per load (ascending id) for each of its samples, row-major; recorded row r
/// takes sample r (wrapping past the end), the steady-state initialisation and the warm-up
/// take sample 0. T0s is the same MPRBS sequence as [`generate_mprbs_with`] gives for the
/// seed (the demand channels are still drawn, and discarded).
pub fn generate_mprbs_with_demand(
    network: &Network,
    config: &MprbsConfig,
    n_samples: usize,
    seed: u64,
    selection: OutputSelection,
    demand_kw: &[f64],
) -> Result<Dataset, SimError> {
    let n_loads = network.load_ids().len();
    if n_loads == 0 {
        return Err(SimError::NoLoads);
    }
    if demand_kw.is_empty() || !demand_kw.len().is_multiple_of(n_loads) {
        return Err(SimError::DemandCount { expected: n_loads, got: demand_kw.len() });
    }
    let ids = network.load_ids();
    for (i, &p) in demand_kw.iter().enumerate() {
        if !(p.is_finite() && (0.0..=crate::limits::MAX_DEMAND_KW).contains(&p)) {
            return Err(SimError::InvalidDemand { load: ids[i % n_loads], value: p });
        }
    }
    generate_mprbs_inner(network, config, n_samples, seed, selection, Some(demand_kw))
}

fn generate_mprbs_inner(
    network: &Network,
    config: &MprbsConfig,
    n_samples: usize,
    seed: u64,
    selection: OutputSelection,
    given: Option<&[f64]>,
) -> Result<Dataset, SimError> {
    config.validate()?;
    crate::limits::check_samples(n_samples.saturating_add(config.warmup_samples as usize))?;
    crate::limits::check_values(n_samples, output_columns_for(network, selection).len())?;
    let mut sim = Simulator::new(network, config.sim)?;
    let design: Vec<f64> = network.loads().map(|(_, s)| s.design_power_kw).collect();
    let mut generator = MprbsGenerator::new(config, &design, seed)?;
    let mut demand = vec![0.0; design.len()];
    let tau = config.sim.tau_s;
    let mut rec = Recorder::new(network, &sim, n_samples, selection);
    let n_loads = design.len();
    let warmup = config.warmup_samples as usize;
    // the given demands of sample k of the run (warm-up included), when given
    let take = |k: usize, demand: &mut [f64]| {
        if let Some(series) = given {
            let s = k.saturating_sub(warmup) % (series.len() / n_loads);
            demand.copy_from_slice(&series[s * n_loads..(s + 1) * n_loads]);
        }
    };
    let mut t0s = generator.next_sample(&mut demand);
    take(0, &mut demand);
    sim.init_steady(t0s, &demand)?;
    let total = warmup + n_samples;
    for k in 0..total {
        if k > 0 {
            t0s = generator.next_sample(&mut demand);
            take(k, &mut demand);
        }
        let out = sim.step(t0s, &demand)?;
        rec.count(out, tau);
        if k >= config.warmup_samples as usize {
            let row = k - config.warmup_samples as usize;
            rec.record(RowInputs::held(row as f64 * tau, out), out, tau);
        }
    }
    Ok(rec.finish())
}
