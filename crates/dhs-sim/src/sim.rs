//! The [`Simulator`]: state, buffers and internal time stepping. The mathematics lives in the
//! submodules: [`substation`] (loads), [`thermal`] (pipe cells and network sweeps),
//! [`schedule`] (sweep order), [`outputs`] (what a sample reports, snapshots).

mod outputs;
mod schedule;
mod substation;
mod thermal;

use dhs_graph::{Network, NodeId};

pub use outputs::{Outputs, Snapshot};

use crate::hydraulics::Hydraulics;
use crate::{SimConfig, SimError};
use outputs::Accum;
use schedule::Schedule;
use substation::{LoadData, SubModel};
use thermal::{CellCoef, PendingReturn, PipeThermal, WallCoef, WallThermal, sweep, sweep_pair};

/// Flows below this magnitude (kg/s) are treated as stagnant by the thermal model: they carry
/// less than 1e-9 * 4186 * 100 W = 0.4 mW, far below every reported quantity.
pub(crate) const FLOW_EPS: f64 = 1e-9;

/// The thermo-hydraulic plant simulator (crate doc for the model).
///
/// Built once per network ([`Simulator::new`]); every buffer is allocated there, so
/// [`Simulator::step`] does not allocate.
#[derive(Debug, Clone)]
pub struct Simulator {
    config: SimConfig,
    c_w: f64,
    t_ground: f64,
    load_ids: Vec<NodeId>,
    loads: Vec<LoadData>,
    pipes: Vec<PipeThermal>,
    /// One entry per pipe with a wall model, else empty.
    walls: Vec<WallThermal>,
    declared_bidirectional: Vec<bool>,
    station: usize,
    n_nodes: usize,
    node_start: Vec<usize>,
    node_pipe: Vec<usize>,
    hyd: Hydraulics,
    // State.
    supply_cells: Vec<f64>,
    return_cells: Vec<f64>,
    /// Wall temperature of every cell (same layout as the cells; empty without a wall model).
    supply_walls: Vec<f64>,
    return_walls: Vec<f64>,
    node_ts: Vec<f64>,
    node_tr: Vec<f64>,
    qc: Vec<f64>,
    time_s: f64,
    // Buffers.
    withdrawal: Vec<f64>,
    inj_q_s: Vec<f64>,
    inj_t_s: Vec<f64>,
    inj_q_r: Vec<f64>,
    inj_t_r: Vec<f64>,
    dir: Vec<i8>,
    order: Vec<usize>,
    order_valid: bool,
    /// The sweeps' work for the present flow directions, rebuilt with `order`.
    schedule: Schedule,
    indeg: Vec<usize>,
    done: Vec<bool>,
    sum_s: Vec<f64>,
    sum_r: Vec<f64>,
    /// Per pipe: sums of the wall temperatures (empty without a wall model).
    wsum_s: Vec<f64>,
    wsum_r: Vec<f64>,
    demand_w: Vec<f64>,
    tc: Vec<f64>,
    delivered_w: Vec<f64>,
    reversed_steps: Vec<usize>,
    /// Per pipe: ground loss of the last internal step, W.
    pipe_loss_w: Vec<f64>,
    /// Per load: unmet demand summed over the sample's internal steps, W.
    unmet_sum_w: Vec<f64>,
    /// Per load: the demands at the start and the end of a ramp, kW.
    ramp_from_kw: Vec<f64>,
    ramp_to_kw: Vec<f64>,
    /// Per node: the mass balance of the last internal step, kg/s.
    node_net: Vec<f64>,
    /// Loads with a fixed cooling and the controlled ones, ascending.
    fixed_loads: Vec<usize>,
    controlled_loads: Vec<usize>,
    /// Per pipe with a wall: the sweep coefficients for `1/dt = wall_coef_inv_dt`.
    wall_coef: Vec<WallCoef>,
    wall_coef_inv_dt: f64,
    /// Per pipe: the sweep coefficients of the present internal step and of the step whose
    /// return sweep is pending.
    cell_coef: Vec<CellCoef>,
    cell_coef_prev: Vec<CellCoef>,
    /// The supply sums (`sum_s`, `wsum_s`) of the step whose return sweep is pending.
    sum_s_prev: Vec<f64>,
    wsum_s_prev: Vec<f64>,
    /// The step whose return sweep is still to be done, if any ([`Simulator::internal_step`]).
    pending: Option<PendingReturn>,
    out: Outputs,
}

impl Simulator {
    /// Builds the simulator for `network`: cells, loops, buffers. The initial state is water at
    /// ground temperature everywhere and every load at its minimum flow; call
    /// [`Simulator::init_steady`] to start from a steady state instead.
    pub fn new(network: &Network, config: SimConfig) -> Result<Simulator, SimError> {
        config.validate()?;
        crate::limits::check_size(network, &config)?;
        let fluid = network.fluid();
        let c_w = fluid.specific_heat_j_kgk;
        let t_ground = network.ground().temperature_c;
        let idx = |id| network.node_index(id).expect("validated network");
        let load_ids = network.load_ids();
        if load_ids.is_empty() {
            return Err(SimError::NoLoads);
        }
        let loads = network
            .loads()
            .map(|(id, spec)| {
                let design_flow = spec.design_power_kw * 1e3 / (c_w * config.design_delta_t_k);
                let q_max =
                    spec.max_flow_kg_s.unwrap_or(config.unlimited_flow_factor * design_flow);
                let q_min = spec.min_flow_kg_s.unwrap_or(config.min_flow_fraction * q_max);
                if q_min > q_max {
                    return Err(SimError::InvalidLoad {
                        load: id,
                        reason: format!(
                            "min_flow_kg_s = {q_min} is above the load's maximum flow {q_max} kg/s"
                        ),
                    });
                }
                let model = SubModel::new(id, spec, design_flow, c_w)?;
                Ok(LoadData { node: idx(id), model, q_min, q_max })
            })
            .collect::<Result<Vec<LoadData>, SimError>>()?;
        let mut pipes = Vec::with_capacity(network.pipes().len());
        let mut walls = Vec::new();
        let mut offset = 0;
        for p in network.pipes() {
            let n_cells = ((p.length_m / config.cell_length_m).round() as usize).max(1);
            let dx = p.length_m / n_cells as f64;
            let area = p.area_m2();
            let g = p.u_w_m2k * std::f64::consts::PI * p.diameter_m * dx;
            pipes.push(PipeThermal {
                from: idx(p.from),
                to: idx(p.to),
                offset,
                n_cells,
                cap: fluid.density_kg_m3 * c_w * area * dx,
                g,
            });
            if let Some(wall) = network.pipe_wall() {
                let s = p.wall_thickness_or_default_m();
                let film = wall.film_coefficient_w_m2k * std::f64::consts::PI * p.diameter_m * dx;
                // 1/g = 1/film + 1/g_wall; the network guarantees u_w_m2k < h, so film > g.
                let g_wall = g * film / (film - g);
                walls.push(WallThermal {
                    cap: wall.density_kg_m3
                        * wall.specific_heat_j_kgk
                        * std::f64::consts::PI
                        * s
                        * (p.diameter_m + s)
                        * dx,
                    film,
                    g: g_wall,
                });
            }
            offset += n_cells;
        }
        let n_wall_cells = if walls.is_empty() { 0 } else { offset };
        let n_nodes = network.nodes().len();
        let mut incident: Vec<Vec<usize>> = vec![Vec::new(); n_nodes];
        for (k, p) in pipes.iter().enumerate() {
            incident[p.from].push(k);
            incident[p.to].push(k);
        }
        let mut node_start = vec![0];
        let mut node_pipe = Vec::new();
        for list in &incident {
            node_pipe.extend_from_slice(list);
            node_start.push(node_pipe.len());
        }
        let n_pipes = pipes.len();
        let n_loads = loads.len();
        let qc: Vec<f64> = loads.iter().map(|l| l.q_min).collect();
        let (fixed_loads, controlled_loads): (Vec<usize>, Vec<usize>) =
            (0..n_loads).partition(|&i| matches!(loads[i].model, SubModel::FixedDeltaT { .. }));
        let wall_coef = walls.iter().map(|w| WallCoef::new(w, 0.0, t_ground)).collect();
        let mut sim = Simulator {
            config,
            c_w,
            t_ground,
            load_ids,
            loads,
            declared_bidirectional: network.pipes().iter().map(|p| p.bidirectional).collect(),
            pipes,
            walls,
            station: idx(network.station()),
            n_nodes,
            node_start,
            node_pipe,
            hyd: Hydraulics::new(network),
            supply_cells: vec![t_ground; offset],
            return_cells: vec![t_ground; offset],
            supply_walls: vec![t_ground; n_wall_cells],
            return_walls: vec![t_ground; n_wall_cells],
            node_ts: vec![t_ground; n_nodes],
            node_tr: vec![t_ground; n_nodes],
            qc,
            time_s: 0.0,
            withdrawal: vec![0.0; n_nodes],
            inj_q_s: vec![0.0; n_nodes],
            inj_t_s: vec![0.0; n_nodes],
            inj_q_r: vec![0.0; n_nodes],
            inj_t_r: vec![0.0; n_nodes],
            dir: vec![0; n_pipes],
            order: Vec::with_capacity(n_nodes),
            order_valid: false,
            schedule: Schedule::with_capacity(n_nodes, n_pipes),
            indeg: vec![0; n_nodes],
            done: vec![false; n_nodes],
            sum_s: vec![0.0; n_pipes],
            sum_r: vec![0.0; n_pipes],
            wsum_s: vec![0.0; if n_wall_cells > 0 { n_pipes } else { 0 }],
            wsum_r: vec![0.0; if n_wall_cells > 0 { n_pipes } else { 0 }],
            demand_w: vec![0.0; n_loads],
            tc: vec![t_ground; n_loads],
            delivered_w: vec![0.0; n_loads],
            reversed_steps: vec![0; n_pipes],
            pipe_loss_w: vec![0.0; n_pipes],
            unmet_sum_w: vec![0.0; n_loads],
            ramp_from_kw: vec![0.0; n_loads],
            ramp_to_kw: vec![0.0; n_loads],
            node_net: vec![0.0; n_nodes],
            fixed_loads,
            controlled_loads,
            wall_coef,
            wall_coef_inv_dt: f64::NAN,
            cell_coef: vec![CellCoef::default(); n_pipes],
            cell_coef_prev: vec![CellCoef::default(); n_pipes],
            sum_s_prev: vec![0.0; n_pipes],
            wsum_s_prev: vec![0.0; if n_wall_cells > 0 { n_pipes } else { 0 }],
            pending: None,
            out: Outputs {
                ts_c: vec![t_ground; n_loads],
                tc_c: vec![t_ground; n_loads],
                qc_kg_s: vec![0.0; n_loads],
                demand_kw: vec![0.0; n_loads],
                delivered_kw: vec![0.0; n_loads],
                unmet_kw: vec![0.0; n_loads],
                pipe_flow_kg_s: vec![0.0; n_pipes],
                pipe_dp_pa: vec![0.0; n_pipes],
                reversed_fraction: vec![0.0; n_pipes],
                pipe_loss_kw: vec![0.0; n_pipes],
                load_supply_pressure_pa: vec![0.0; n_loads],
                load_dp_pa: vec![0.0; n_loads],
                node_ts_c: vec![t_ground; n_nodes],
                node_tr_c: vec![t_ground; n_nodes],
                mean_unmet_load_kw: vec![0.0; n_loads],
                ..Outputs::default()
            },
        };
        for k in 0..n_pipes {
            sim.sum_s[k] = sim.pipes[k].n_cells as f64 * t_ground;
            sim.sum_r[k] = sim.sum_s[k];
        }
        let n_walls = sim.wsum_s.len();
        sim.wsum_s.copy_from_slice(&sim.sum_s[..n_walls]);
        sim.wsum_r.copy_from_slice(&sim.sum_s[..n_walls]);
        Ok(sim)
    }

    /// The configuration.
    pub fn config(&self) -> &SimConfig {
        &self.config
    }

    /// Load ids in the order of every per-load vector (ascending).
    pub fn load_ids(&self) -> &[NodeId] {
        &self.load_ids
    }

    /// Minimum and maximum flow (kg/s) of load `i` (ascending id order). Panics if out of range.
    pub fn load_flow_limits(&self, i: usize) -> (f64, f64) {
        (self.loads[i].q_min, self.loads[i].q_max)
    }

    /// The UA (kW/K) of load `i`'s (ascending id order) heat exchanger, as given or as sized
    /// at the design point (crate doc); `None` for the other substation types. Panics if `i`
    /// is out of range.
    pub fn exchanger_ua_kw_k(&self, i: usize) -> Option<f64> {
        match self.loads[i].model {
            SubModel::HeatExchanger { ua_w_k, .. } => Some(ua_w_k * 1e-3),
            _ => None,
        }
    }

    /// Total number of finite volumes (supply plus return).
    pub fn n_cells(&self) -> usize {
        2 * self.supply_cells.len()
    }

    /// Number of independent hydraulic loops.
    pub fn n_loops(&self) -> usize {
        self.hyd.n_loops()
    }

    /// Whether each pipe was declared `bidirectional` (declaration order).
    pub fn declared_bidirectional(&self) -> &[bool] {
        &self.declared_bidirectional
    }

    /// Cell temperatures (C) of the supply and the return pipes, pipe by pipe in declaration
    /// order, each pipe from its `from` end to its `to` end.
    pub fn cell_temperatures(&self) -> (&[f64], &[f64]) {
        (&self.supply_cells, &self.return_cells)
    }

    /// Wall temperatures (C) of the supply and the return pipes in the layout of
    /// [`Simulator::cell_temperatures`]; empty slices when the network has no pipe-wall model.
    pub fn wall_temperatures(&self) -> (&[f64], &[f64]) {
        (&self.supply_walls, &self.return_walls)
    }

    /// Ground temperature, C.
    pub fn ground_temperature_c(&self) -> f64 {
        self.t_ground
    }

    /// Sets the undisturbed ground temperature for the samples from now on (a season's
    /// ground temperature changes slowly; the network's `[ground]` value is the start). The
    /// water and walls keep their temperatures, and the stored heat is counted from 0 °C, so
    /// the energy balance holds across the change. An error, changing nothing, outside
    /// `dhs_graph::limits::GROUND_C`.
    pub fn set_ground_temperature_c(&mut self, t_ground_c: f64) -> Result<(), SimError> {
        let [lo, hi] = dhs_graph::limits::GROUND_C;
        if !(t_ground_c.is_finite() && (lo..=hi).contains(&t_ground_c)) {
            return Err(SimError::InvalidGroundTemperature { value: t_ground_c });
        }
        // Between samples no return sweep is pending (a sample's last step is never deferred),
        // so every loss computed so far used the old value.
        debug_assert!(self.pending.is_none());
        if t_ground_c.to_bits() != self.t_ground.to_bits() {
            self.t_ground = t_ground_c;
            // The wall coefficients hold the ground temperature: rebuilt at the next step.
            self.wall_coef_inv_dt = f64::NAN;
        }
        Ok(())
    }

    /// The outputs of the last step (or of the initialisation).
    pub fn outputs(&self) -> &Outputs {
        &self.out
    }

    /// Simulation time, s.
    pub fn time_s(&self) -> f64 {
        self.time_s
    }

    /// Checks one input (supply temperature and demands) without applying it.
    pub(crate) fn validate_input(&self, t0s_c: f64, demand_kw: &[f64]) -> Result<(), SimError> {
        crate::limits::check_input(t0s_c, demand_kw, &self.load_ids)?;
        if !t0s_c.is_finite() {
            return Err(SimError::InvalidSupplyTemperature { value: t0s_c });
        }
        if demand_kw.len() != self.loads.len() {
            return Err(SimError::DemandCount { expected: self.loads.len(), got: demand_kw.len() });
        }
        for (i, &p) in demand_kw.iter().enumerate() {
            if !(p.is_finite() && p >= 0.0) {
                return Err(SimError::InvalidDemand { load: self.load_ids[i], value: p });
            }
        }
        Ok(())
    }

    fn check_input(&mut self, t0s_c: f64, demand_kw: &[f64]) -> Result<(), SimError> {
        self.validate_input(t0s_c, demand_kw)?;
        for (w, &p) in self.demand_w.iter_mut().zip(demand_kw) {
            *w = p * 1e3;
        }
        Ok(())
    }

    /// Advances one sample of `config.tau_s` seconds with the supply temperature `t0s_c` (C)
    /// and the heat demand of every load `demand_kw` (kW, ascending load id) held constant.
    pub fn step(&mut self, t0s_c: f64, demand_kw: &[f64]) -> Result<&Outputs, SimError> {
        self.step_for(t0s_c, demand_kw, self.config.tau_s)
    }

    /// Like [`Simulator::step`] for a sample of `duration_s` seconds.
    pub fn step_for(
        &mut self,
        t0s_c: f64,
        demand_kw: &[f64],
        duration_s: f64,
    ) -> Result<&Outputs, SimError> {
        if !(duration_s.is_finite() && duration_s > 0.0) {
            return Err(SimError::InvalidDuration { value: duration_s });
        }
        self.check_input(t0s_c, demand_kw)?;
        Ok(self.run_sample(t0s_c, None, duration_s))
    }

    /// Advances one sample of `duration_s` seconds with the inputs varying linearly from
    /// (`t0s_start_c`, `demand_start_kw`) at its start to (`t0s_end_c`, `demand_end_kw`) at its
    /// end: internal step j of n applies the values interpolated at its midpoint, fraction
    /// `(j + 1/2) / n` of the sample (`SimConfig::input_interpolation`). The result is exactly
    /// that of n held samples of `duration_s / n` with those midpoint values, and a linear
    /// demand ramp that is met delivers its trapezoid integral.
    pub fn step_linear_for(
        &mut self,
        t0s_start_c: f64,
        demand_start_kw: &[f64],
        t0s_end_c: f64,
        demand_end_kw: &[f64],
        duration_s: f64,
    ) -> Result<&Outputs, SimError> {
        if !(duration_s.is_finite() && duration_s > 0.0) {
            return Err(SimError::InvalidDuration { value: duration_s });
        }
        self.validate_input(t0s_end_c, demand_end_kw)?;
        self.check_input(t0s_start_c, demand_start_kw)?;
        self.ramp_from_kw.copy_from_slice(demand_start_kw);
        self.ramp_to_kw.copy_from_slice(demand_end_kw);
        Ok(self.run_sample(t0s_start_c, Some(t0s_end_c), duration_s))
    }

    /// One sample: the internal steps with the inputs held (`ramp_to = None`, the demands in
    /// `demand_w`) or ramped from `t0s_c` to `ramp_to` (the demands from `ramp_from_kw` to
    /// `ramp_to_kw`).
    fn run_sample(&mut self, t0s_c: f64, ramp_to: Option<f64>, duration_s: f64) -> &Outputs {
        let n_sub = self.config.substeps(duration_s);
        let dt = duration_s / n_sub as f64;
        let decay = (-dt / self.config.controller_time_constant_s).exp();
        let mut acc = Accum::default();
        self.reversed_steps.fill(0);
        self.unmet_sum_w.fill(0.0);
        let mut t0s = t0s_c;
        for j in 0..n_sub {
            if let Some(t0s_end) = ramp_to {
                t0s = self.ramp_inputs(t0s_c, t0s_end, (j as f64 + 0.5) / n_sub as f64);
            }
            // The last step's return sweep is not deferred: the sample's outputs need it.
            self.internal_step(t0s, Some(dt), &mut acc, j + 1 < n_sub);
            self.update_controllers(decay);
        }
        self.time_s += duration_s;
        self.finish_outputs(t0s, &acc, n_sub);
        &self.out
    }

    /// Sets the demands to the ramp's values at fraction `s` of the sample and returns the
    /// supply temperature there (`a + (b - a) s` for every input).
    fn ramp_inputs(&mut self, t0s_start: f64, t0s_end: f64, s: f64) -> f64 {
        for (w, (&a, &b)) in
            self.demand_w.iter_mut().zip(self.ramp_from_kw.iter().zip(&self.ramp_to_kw))
        {
            *w = (a + (b - a) * s) * 1e3;
        }
        t0s_start + (t0s_end - t0s_start) * s
    }

    /// Puts the plant in the steady state of the constant inputs (controllers settled, every
    /// cell at its discrete steady temperature) and returns its outputs. The time is kept.
    pub fn init_steady(&mut self, t0s_c: f64, demand_kw: &[f64]) -> Result<&Outputs, SimError> {
        self.check_input(t0s_c, demand_kw)?;
        let mut acc = Accum::default();
        for _ in 0..1000 {
            self.internal_step(t0s_c, None, &mut acc, false);
            let mut change: f64 = 0.0;
            let mut scale: f64 = 0.0;
            for i in 0..self.loads.len() {
                let target = self.flow_target(i);
                change = change.max((target - self.qc[i]).abs());
                scale = scale.max(target.abs());
                self.qc[i] = target;
            }
            if change <= 1e-13 * scale.max(1e-300) {
                break;
            }
        }
        self.reversed_steps.fill(0);
        self.unmet_sum_w.fill(0.0);
        let mut acc = Accum::default();
        self.internal_step(t0s_c, None, &mut acc, false);
        self.finish_outputs(t0s_c, &acc, 1);
        self.out.mean_p0_kw = self.out.p0_kw;
        self.out.mean_load_kw = self.out.delivered_kw.iter().sum();
        self.out.mean_p_loss_kw = self.out.p_loss_kw;
        self.out.mean_unmet_kw = self.out.unmet_kw.iter().sum();
        self.out.mean_unmet_load_kw.copy_from_slice(&self.out.unmet_kw);
        Ok(&self.out)
    }

    /// One internal step of length `dt` (`None`: the steady state for the present flows).
    ///
    /// With `defer`, the step's return sweep and the bookkeeping that needs it are left
    /// pending: the next internal step does them interleaved with its supply sweep (the two
    /// are independent, and two independent recurrences run faster side by side than one
    /// after the other), or [`Simulator::finish_pending`] does them alone. Either way every
    /// value is computed by the same operations from the same operands as without `defer`.
    fn internal_step(&mut self, t0s_c: f64, dt: Option<f64>, acc: &mut Accum, defer: bool) {
        let inv_dt = dt.map_or(0.0, |dt| 1.0 / dt);
        self.set_uncontrolled_flows();
        // Hydraulics.
        self.withdrawal.fill(0.0);
        let mut q0 = 0.0;
        for (i, load) in self.loads.iter().enumerate() {
            self.withdrawal[load.node] += self.qc[i];
            q0 += self.qc[i];
        }
        let status = self.hyd.solve(
            &self.withdrawal,
            self.config.newton_tolerance,
            self.config.newton_max_iterations,
        );
        acc.converged &= status.converged;
        acc.iterations = acc.iterations.max(status.iterations);
        let mut changed = !self.order_valid;
        for (k, &q) in self.hyd.q.iter().enumerate() {
            let d = if q > FLOW_EPS {
                1
            } else if q < -FLOW_EPS {
                -1
            } else {
                0
            };
            if d < 0 {
                self.reversed_steps[k] += 1;
            }
            if d != self.dir[k] {
                self.dir[k] = d;
                changed = true;
            }
        }
        if changed {
            // The pending return sweep needs the schedule of its own flow directions.
            self.finish_pending(acc);
            self.topological_order();
        }
        acc.mass = acc.mass.max(self.mass_imbalance(q0));
        // Supply network: the station injects q0 at T0s.
        self.inj_q_s.fill(0.0);
        self.inj_q_s[self.station] = q0;
        self.inj_t_s[self.station] = t0s_c;
        if !self.walls.is_empty() && self.wall_coef_inv_dt.to_bits() != inv_dt.to_bits() {
            self.finish_pending(acc);
            for (c, w) in self.wall_coef.iter_mut().zip(&self.walls) {
                *c = WallCoef::new(w, inv_dt, self.t_ground);
            }
            self.wall_coef_inv_dt = inv_dt;
        }
        self.update_cell_coefficients(inv_dt);
        match self.pending.take() {
            None => {
                let (geo, sched, order, mut supply, _) = self.sweep_sides();
                sweep(&geo, sched, order, &mut supply);
            }
            Some(pending) => {
                let (geo, sched, order, mut supply, mut ret) = self.sweep_sides();
                sweep_pair(&geo, sched, order, &mut supply, &mut ret);
                self.return_bookkeeping(&pending, acc);
            }
        }
        // Substations (eq:Tci) with the heat exchanger limit.
        let load_w = self.substation_outlets();
        let demand: f64 = self.demand_w.iter().sum();
        acc.load += load_w;
        acc.unmet += (demand - load_w).max(0.0);
        acc.q0 = q0;
        // The return sweep of this step: its coefficients and the supply sums it needs move to
        // the `_prev` buffers, where the next supply sweep does not overwrite them.
        std::mem::swap(&mut self.cell_coef, &mut self.cell_coef_prev);
        std::mem::swap(&mut self.sum_s, &mut self.sum_s_prev);
        std::mem::swap(&mut self.wsum_s, &mut self.wsum_s_prev);
        self.pending = Some(PendingReturn { q0, t0s_c, last: !defer });
        if !defer {
            self.finish_pending(acc);
        }
    }

    /// Does the pending return sweep, if any, and its bookkeeping.
    fn finish_pending(&mut self, acc: &mut Accum) {
        if let Some(pending) = self.pending.take() {
            let (geo, sched, order, _, mut ret) = self.sweep_sides();
            sweep(&geo, sched, order, &mut ret);
            self.return_bookkeeping(&pending, acc);
        }
    }

    /// The largest net mass flow into a node (kg/s): the station's injection `q0`, minus the
    /// withdrawal, plus the pipe flows in ascending pipe order.
    fn mass_imbalance(&mut self, q0: f64) -> f64 {
        for (n, &w) in self.node_net.iter_mut().zip(&self.withdrawal) {
            *n = -w;
        }
        self.node_net[self.station] += q0;
        for (p, &q) in self.pipes.iter().zip(&self.hyd.q) {
            self.node_net[p.to] += q;
            self.node_net[p.from] -= q;
        }
        self.node_net.iter().fold(0.0_f64, |worst, n| worst.max(n.abs()))
    }
}
