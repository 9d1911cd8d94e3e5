//! The [`Simulator`]: state, internal time stepping, thermal sweeps, substations, station.

use dhs_graph::{LoadSpec, Network, NodeId, Substation};

use crate::hydraulics::{HydraulicStatus, Hydraulics};
use crate::{SimConfig, SimError};

/// Flows below this magnitude (kg/s) are treated as stagnant by the thermal model: they carry
/// less than 1e-9 * 4186 * 100 W = 0.4 mW, far below every reported quantity.
pub(crate) const FLOW_EPS: f64 = 1e-9;

/// Geometry and heat data of one pipe (the supply pipe and its return twin are identical).
#[derive(Debug, Clone, Copy)]
struct PipeThermal {
    from: usize,
    to: usize,
    offset: usize,
    n_cells: usize,
    /// Heat capacity of one cell, rho c_w A dx, J/K.
    cap: f64,
    /// Ground conductance of one cell, U pi D dx, W/K.
    g: f64,
}

/// Wall data of one pipe's cells (the supply pipe and its return twin are identical), when the
/// network has a [`dhs_graph::PipeWall`].
#[derive(Debug, Clone, Copy)]
struct WallThermal {
    /// Heat capacity of the wall of one cell, rho_s c_s pi s (d + s) dx, J/K.
    cap: f64,
    /// Film conductance between the water and the wall of one cell, h pi d dx, W/K.
    film: f64,
    /// Conductance from the wall of one cell to the ground, W/K: in series with `film` it
    /// gives the cell's overall `U pi D dx`.
    g: f64,
}

/// The sweep coefficients of one pipe's wall cells for one internal step length (the
/// elimination of [`sweep_pipe_wall`]): they depend on the pipe and the step only.
#[derive(Debug, Clone, Copy)]
struct WallCoef {
    /// `a_w/d_w`, `h/d_w` and `(g_w/d_w) T_g`: the new wall temperature's weights.
    wa: f64,
    wh: f64,
    wg: f64,
    /// `h a_w/d_w` and `h g_w/d_w`.
    alpha: f64,
    beta: f64,
}

impl WallCoef {
    /// The coefficients of `wall` for `1/dt = inv_dt` and the ground at `t_g`.
    fn new(wall: &WallThermal, inv_dt: f64, t_g: f64) -> WallCoef {
        let aw = wall.cap * inv_dt;
        let dw = aw + wall.film + wall.g;
        let inv_w = 1.0 / dw;
        let (wa, wh, wg) = (aw * inv_w, wall.film * inv_w, wall.g * inv_w * t_g);
        WallCoef { wa, wh, wg, alpha: wall.film * wa, beta: wall.film * wall.g * inv_w }
    }
}

/// One pipe end at a node in a [`Schedule`]: the pipe, its cells and its cell at that end.
#[derive(Debug, Clone, Copy)]
struct Port {
    /// The pipe (declaration index).
    pipe: u32,
    /// The pipe's cell at this end.
    cell: u32,
    /// The pipe's cells are `offset..offset + n_cells`.
    offset: u32,
    n_cells: u32,
    /// Whether this end is the pipe's `from` end (its first cell).
    at_from: bool,
}

impl Port {
    /// The end of pipe `k` (`p`) at its `to` end (`at_to`) or its `from` end.
    fn new(k: usize, p: &PipeThermal, at_to: bool) -> Port {
        let index = |i: usize| u32::try_from(i).expect("cell and pipe counts fit in u32");
        let cell = if at_to { p.offset + p.n_cells - 1 } else { p.offset };
        Port {
            pipe: index(k),
            cell: index(cell),
            offset: index(p.offset),
            n_cells: index(p.n_cells),
            at_from: !at_to,
        }
    }

    /// The pipe's cells.
    #[inline]
    fn range(&self) -> std::ops::Range<usize> {
        self.offset as usize..(self.offset + self.n_cells) as usize
    }
}

/// The node-by-node work of the two thermal sweeps for one set of flow directions: the nodes
/// in the topological order of the supply flows and, for the node at each position, the pipes
/// whose supply water enters it (`inflow`) and leaves it (`outflow`), in the node's incidence
/// order. The return network's flows are reversed: a node's supply outflows are its return
/// inflows and the other way round. Pipes without a direction are listed apart.
#[derive(Debug, Clone)]
struct Schedule {
    /// `in_start[i]..in_start[i + 1]` into `inflow`: the inflows of the node at position i.
    in_start: Vec<usize>,
    inflow: Vec<Port>,
    /// `out_start[i]..out_start[i + 1]` into `outflow`.
    out_start: Vec<usize>,
    outflow: Vec<Port>,
    /// Pipes whose flow has no direction, ascending, each by its `from` end.
    stagnant: Vec<Port>,
}

impl Schedule {
    fn with_capacity(n_nodes: usize, n_pipes: usize) -> Schedule {
        Schedule {
            in_start: Vec::with_capacity(n_nodes + 1),
            inflow: Vec::with_capacity(n_pipes),
            out_start: Vec::with_capacity(n_nodes + 1),
            outflow: Vec::with_capacity(n_pipes),
            stagnant: Vec::with_capacity(n_pipes),
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct LoadData {
    node: usize,
    model: SubModel,
    q_min: f64,
    q_max: f64,
}

/// The substation equations of one load (crate doc, "Substations").
#[derive(Debug, Clone, Copy)]
enum SubModel {
    /// Flow controller on the return temperature, set-point C.
    ReturnControl { setpoint_c: f64 },
    /// Fixed cooling, K; the flow follows the demand without lag.
    FixedDeltaT { delta_t_k: f64 },
    /// Counter-flow heat exchanger, UA in W/K, secondary supply and return C.
    HeatExchanger { ua_w_k: f64, sec_supply_c: f64, sec_return_c: f64 },
}

/// Design approach of a sized heat exchanger: the primary leaves it this much above the
/// secondary return at the design point, K.
const HX_DESIGN_APPROACH_K: f64 = 5.0;

/// Effectiveness of a counter-flow heat exchanger with capacity flows `c_min <= c_max` (W/K)
/// and conductance `ua` (W/K): `eps = (1 - e) / (1 - Cr e)`, `e = exp(-NTU (1 - Cr))`,
/// `NTU = ua / c_min`, `Cr = c_min / c_max`; `NTU / (1 + NTU)` for balanced flows.
fn counterflow_effectiveness(ua: f64, c_min: f64, c_max: f64) -> f64 {
    if c_min <= 0.0 {
        return 1.0;
    }
    let ntu = ua / c_min;
    let cr = c_min / c_max;
    if (1.0 - cr).abs() < 1e-9 {
        return ntu / (1.0 + ntu);
    }
    let e = (-ntu * (1.0 - cr)).exp();
    (1.0 - e) / (1.0 - cr * e)
}

impl SubModel {
    /// The equations of `spec`; `design_flow` (kg/s) and `c_w` size an exchanger without UA.
    fn new(id: NodeId, spec: &LoadSpec, design_flow: f64, c_w: f64) -> Result<SubModel, SimError> {
        Ok(match spec.substation {
            Substation::ReturnControl { setpoint_c } => SubModel::ReturnControl { setpoint_c },
            Substation::FixedDeltaT { delta_t_k } => SubModel::FixedDeltaT { delta_t_k },
            Substation::HeatExchanger { secondary_supply_c, secondary_return_c, ua_kw_k } => {
                let ua_w_k = match ua_kw_k {
                    Some(ua) => ua * 1e3,
                    None => {
                        // Design point: P_design with the secondary at its set-points, the
                        // primary at the design flow entering at T_r' + dT_design and leaving
                        // at T_r' = secondary return + approach; UA = P / LMTD.
                        let p = spec.design_power_kw * 1e3;
                        let out = secondary_return_c + HX_DESIGN_APPROACH_K;
                        let inlet = out + p / (c_w * design_flow);
                        let hot_end = inlet - secondary_supply_c;
                        let cold_end = HX_DESIGN_APPROACH_K;
                        if hot_end <= 0.0 {
                            return Err(SimError::InvalidLoad {
                                load: id,
                                reason: format!(
                                    "the heat exchanger cannot be sized: at the design flow the \
                                     primary enters at {inlet:.1} C, not above the secondary \
                                     supply {secondary_supply_c:.1} C; give ua_kw_k"
                                ),
                            });
                        }
                        let lmtd = if (hot_end - cold_end).abs() < 1e-9 {
                            hot_end
                        } else {
                            (hot_end - cold_end) / (hot_end / cold_end).ln()
                        };
                        p / lmtd
                    }
                };
                SubModel::HeatExchanger {
                    ua_w_k,
                    sec_supply_c: secondary_supply_c,
                    sec_return_c: secondary_return_c,
                }
            }
        })
    }
}

/// Everything that one sample of the plant produces (`docs/formats.md` §4 and diagnostics).
///
/// Instantaneous values are taken at the end of the sample (`time_s`): those of the sample's
/// last internal step, whose inputs are the applied `t0s_c` and `demand_kw` (for a ramp,
/// [`Simulator::step_linear_for`], the values interpolated at that step's midpoint); `mean_*`
/// values are averages over the sample's internal steps. Per-load vectors are in ascending
/// load id order, per-pipe vectors in pipe declaration order, per-node vectors in node
/// declaration order. Pressures are relative to the station: its supply outlet is at 0 in the
/// supply network and its return inlet at 0 in the return network, so the station's
/// differential pressure (supply minus return) is the pump head.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Outputs {
    /// Simulation time at the end of the sample, s.
    pub time_s: f64,
    /// Supply temperature applied by the station, C.
    pub t0s_c: f64,
    /// Return temperature arriving at the station, C.
    pub t0r_c: f64,
    /// Station mass flow q0 = sum of load flows, kg/s.
    pub q0_kg_s: f64,
    /// Station heat power P0 = c_w q0 (T0s - T0r), kW.
    pub p0_kw: f64,
    /// Total heat loss of supply and return pipes to the ground, kW.
    pub p_loss_kw: f64,
    /// Supply temperature at each load, C.
    pub ts_c: Vec<f64>,
    /// Outlet (return) temperature of each load, C.
    pub tc_c: Vec<f64>,
    /// Mass flow of each load, kg/s.
    pub qc_kg_s: Vec<f64>,
    /// Heat demand of each load (the input), kW.
    pub demand_kw: Vec<f64>,
    /// Heat delivered to each load, kW.
    pub delivered_kw: Vec<f64>,
    /// Demand minus delivered heat of each load, kW (>= 0).
    pub unmet_kw: Vec<f64>,
    /// Supply flow of each pipe in its declared direction (negative: reversed), kg/s.
    /// The return twin carries the same flow in the opposite direction.
    pub pipe_flow_kg_s: Vec<f64>,
    /// Supply pressure drop of each pipe in its declared direction, Pa (same for the return).
    pub pipe_dp_pa: Vec<f64>,
    /// Station pump head: supply and return drops to the critical load plus its minimum
    /// differential pressure, Pa.
    pub pump_head_pa: f64,
    /// Heat loss of each pipe (supply plus return twin) to the ground, kW; the same
    /// bookkeeping as `p_loss_kw`, which is their sum.
    pub pipe_loss_kw: Vec<f64>,
    /// Supply pressure at each load relative to the station's supply outlet, Pa (<= 0: minus
    /// the supply drop from the station).
    pub load_supply_pressure_pa: Vec<f64>,
    /// Differential pressure of each load, supply minus return, Pa: the pump head minus the
    /// supply and the (identical) return drop, `pump_head_pa + 2 load_supply_pressure_pa`;
    /// `min_substation_dp_pa` at the critical load.
    pub load_dp_pa: Vec<f64>,
    /// Supply temperature at every node (loads, junctions and the station), C.
    pub node_ts_c: Vec<f64>,
    /// Return temperature at every node (mixed inflows of the return network), C.
    pub node_tr_c: Vec<f64>,
    /// Mean unmet demand of each load over the sample, kW (their sum is `mean_unmet_kw`,
    /// up to round-off).
    pub mean_unmet_load_kw: Vec<f64>,
    /// Fraction of the sample's internal steps in which each pipe's supply flow was reversed.
    pub reversed_fraction: Vec<f64>,
    /// Mean station heat power over the sample, kW.
    pub mean_p0_kw: f64,
    /// Mean total heat delivered to the loads over the sample, kW.
    pub mean_load_kw: f64,
    /// Mean ground loss over the sample, kW.
    pub mean_p_loss_kw: f64,
    /// Mean total unmet demand over the sample, kW.
    pub mean_unmet_kw: f64,
    /// Heat stored in the water of all pipes relative to 0 C, kJ.
    pub stored_heat_kj: f64,
    /// Worst hydraulic solve of the sample (converged only if all were; largest iteration count).
    pub hydraulic_status: HydraulicStatus,
    /// Largest mass imbalance at any node in any internal step of the sample, kg/s.
    pub max_mass_imbalance_kg_s: f64,
    /// Internal steps taken in the sample.
    pub internal_steps: usize,
}

/// The full dynamic state of a [`Simulator`], for [`Simulator::restore`].
#[derive(Debug, Clone, PartialEq)]
pub struct Snapshot {
    supply_cells: Vec<f64>,
    return_cells: Vec<f64>,
    supply_walls: Vec<f64>,
    return_walls: Vec<f64>,
    node_ts: Vec<f64>,
    node_tr: Vec<f64>,
    qc: Vec<f64>,
    loop_flows: Vec<f64>,
    time_s: f64,
    outputs: Outputs,
}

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

    /// A copy of the full state.
    pub fn snapshot(&self) -> Snapshot {
        Snapshot {
            supply_cells: self.supply_cells.clone(),
            return_cells: self.return_cells.clone(),
            supply_walls: self.supply_walls.clone(),
            return_walls: self.return_walls.clone(),
            node_ts: self.node_ts.clone(),
            node_tr: self.node_tr.clone(),
            qc: self.qc.clone(),
            loop_flows: self.hyd.x.clone(),
            time_s: self.time_s,
            outputs: self.out.clone(),
        }
    }

    /// Copies the full state into `snap` without allocating (when `snap` came from this
    /// simulator).
    pub fn snapshot_into(&self, snap: &mut Snapshot) {
        snap.supply_cells.clone_from(&self.supply_cells);
        snap.return_cells.clone_from(&self.return_cells);
        snap.supply_walls.clone_from(&self.supply_walls);
        snap.return_walls.clone_from(&self.return_walls);
        snap.node_ts.clone_from(&self.node_ts);
        snap.node_tr.clone_from(&self.node_tr);
        snap.qc.clone_from(&self.qc);
        snap.loop_flows.clone_from(&self.hyd.x);
        snap.time_s = self.time_s;
        snap.outputs.clone_from(&self.out);
    }

    /// Restores a state taken with [`Simulator::snapshot`]: the following steps reproduce the
    /// original run bit for bit.
    pub fn restore(&mut self, snap: &Snapshot) -> Result<(), SimError> {
        if snap.supply_cells.len() != self.supply_cells.len() {
            return Err(SimError::SnapshotMismatch { what: "number of cells" });
        }
        if snap.supply_walls.len() != self.supply_walls.len() {
            return Err(SimError::SnapshotMismatch { what: "number of wall cells" });
        }
        if snap.node_ts.len() != self.n_nodes {
            return Err(SimError::SnapshotMismatch { what: "number of nodes" });
        }
        if snap.qc.len() != self.qc.len() {
            return Err(SimError::SnapshotMismatch { what: "number of loads" });
        }
        if snap.loop_flows.len() != self.hyd.x.len() {
            return Err(SimError::SnapshotMismatch { what: "number of loops" });
        }
        self.supply_cells.copy_from_slice(&snap.supply_cells);
        self.return_cells.copy_from_slice(&snap.return_cells);
        self.supply_walls.copy_from_slice(&snap.supply_walls);
        self.return_walls.copy_from_slice(&snap.return_walls);
        self.node_ts.copy_from_slice(&snap.node_ts);
        self.node_tr.copy_from_slice(&snap.node_tr);
        self.qc.copy_from_slice(&snap.qc);
        self.hyd.x.copy_from_slice(&snap.loop_flows);
        self.time_s = snap.time_s;
        self.out.clone_from(&snap.outputs);
        self.order_valid = false;
        Ok(())
    }

    /// The flow (kg/s) the substation of load `i` steers to at the present supply temperature
    /// and demand, within the valve limits: the flow that makes `T_c = T_c*` (return control),
    /// `P / (c_w dT)` (fixed cooling) or the primary flow at which the exchanger transfers `P`.
    fn flow_target(&self, i: usize) -> f64 {
        let load = &self.loads[i];
        let p = self.demand_w[i];
        let ts = self.node_ts[load.node];
        let target = if p <= 0.0 {
            0.0
        } else {
            match load.model {
                SubModel::ReturnControl { setpoint_c } => {
                    let dt = ts - setpoint_c;
                    if dt <= self.config.controller_min_delta_k {
                        load.q_max
                    } else {
                        p / (self.c_w * dt)
                    }
                }
                SubModel::FixedDeltaT { delta_t_k } => p / (self.c_w * delta_t_k),
                SubModel::HeatExchanger { ua_w_k, sec_supply_c, sec_return_c } => {
                    hx_flow_for(p, ts, ua_w_k, sec_supply_c, sec_return_c, self.c_w, load.q_max)
                }
            }
        };
        target.clamp(load.q_min, load.q_max)
    }

    /// Controlled loads follow the first-order closed loop q <- q* + (q - q*) exp(-dt / tau_c),
    /// exact for q* held; fixed-cooling loads take their flow at the start of each internal
    /// step ([`Simulator::set_uncontrolled_flows`]).
    fn update_controllers(&mut self, decay: f64) {
        for j in 0..self.controlled_loads.len() {
            let i = self.controlled_loads[j];
            let target = self.flow_target(i);
            self.qc[i] = target + (self.qc[i] - target) * decay;
        }
    }

    /// Fixed-cooling loads draw `P / (c_w dT)` of the present demand at once (no controller,
    /// no dependence on the supply temperature).
    fn set_uncontrolled_flows(&mut self) {
        for j in 0..self.fixed_loads.len() {
            let i = self.fixed_loads[j];
            self.qc[i] = self.flow_target(i);
        }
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
        self.inj_q_r.fill(0.0);
        self.inj_t_r.fill(0.0);
        let mut load_w = 0.0;
        for (i, load) in self.loads.iter().enumerate() {
            let ts = self.node_ts[load.node];
            let q = self.qc[i];
            let p = self.demand_w[i];
            let c = q * self.c_w;
            let tc = match load.model {
                _ if p <= 0.0 => ts,
                // Without flow the exchanger's outlet sits at its lowest temperature.
                SubModel::ReturnControl { .. } => {
                    let raw = if q > 0.0 { ts - p / c } else { f64::NEG_INFINITY };
                    raw.max(self.config.min_outlet_c.min(ts))
                }
                _ if q <= 0.0 => ts,
                // The consumer takes P / (c_w dT) at T_s - dT; flow above that bypasses it.
                SubModel::FixedDeltaT { delta_t_k } => ts - p.min(c * delta_t_k) / c,
                SubModel::HeatExchanger { ua_w_k, sec_supply_c, sec_return_c } => {
                    let q_hx = hx_heat(c, p, ts, ua_w_k, sec_supply_c, sec_return_c);
                    ts - p.min(q_hx) / c
                }
            };
            self.tc[i] = tc;
            self.delivered_w[i] = q * self.c_w * (ts - tc);
            load_w += self.delivered_w[i];
            // Each load is its own node: it injects its flow at T_c into the return network.
            self.inj_q_r[load.node] = q;
            self.inj_t_r[load.node] = tc;
        }
        for (u, (&p, &d)) in
            self.unmet_sum_w.iter_mut().zip(self.demand_w.iter().zip(&self.delivered_w))
        {
            *u += (p - d).max(0.0);
        }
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

    /// The energy bookkeeping of the step whose return sweep has just been done: ground
    /// losses, station power and, for the last step of a sample, the stored heat.
    fn return_bookkeeping(&mut self, pending: &PendingReturn, acc: &mut Accum) {
        let t0r = self.node_tr[self.station];
        let mut loss = 0.0;
        for (k, p) in self.pipes.iter().enumerate() {
            let sum = self.sum_s_prev[k] + self.sum_r[k];
            // With a wall model the water exchanges heat with its wall only and the wall loses
            // it to the ground: the loss goes through the wall's conductance and temperatures.
            let (g, ground_side) = match self.walls.get(k) {
                None => (p.g, sum),
                Some(w) => (w.g, self.wsum_s_prev[k] + self.wsum_r[k]),
            };
            let pipe_loss = g * (ground_side - 2.0 * p.n_cells as f64 * self.t_ground);
            self.pipe_loss_w[k] = pipe_loss;
            loss += pipe_loss;
        }
        acc.p0 += self.c_w * pending.q0 * (pending.t0s_c - t0r);
        acc.loss += loss;
        acc.last_loss = loss;
        if pending.last {
            let mut stored = 0.0;
            for (k, p) in self.pipes.iter().enumerate() {
                let sum = self.sum_s_prev[k] + self.sum_r[k];
                let wall_stored = match self.walls.get(k) {
                    None => 0.0,
                    Some(w) => w.cap * (self.wsum_s_prev[k] + self.wsum_r[k]),
                };
                stored += p.cap * sum + wall_stored;
            }
            acc.stored = stored;
        }
    }

    /// The fixed geometry, the schedule and the two sides of the thermal sweeps: the supply
    /// network with the present coefficients and the return network with those of the
    /// pending step (`_prev`).
    fn sweep_sides(&mut self) -> (Geometry<'_>, &Schedule, &[usize], Side<'_>, Side<'_>) {
        let geo = Geometry {
            pipes: &self.pipes,
            node_start: &self.node_start,
            node_pipe: &self.node_pipe,
        };
        let has_walls = !self.walls.is_empty();
        let supply = Side {
            supply: true,
            coef: &self.cell_coef,
            cells: &mut self.supply_cells,
            node_t: &mut self.node_ts,
            inj_q: &self.inj_q_s,
            inj_t: &self.inj_t_s,
            sums: &mut self.sum_s,
            wall: has_walls.then_some(WallSide {
                coef: &self.wall_coef,
                temps: &mut self.supply_walls,
                sums: &mut self.wsum_s,
            }),
        };
        let ret = Side {
            supply: false,
            coef: &self.cell_coef_prev,
            cells: &mut self.return_cells,
            node_t: &mut self.node_tr,
            inj_q: &self.inj_q_r,
            inj_t: &self.inj_t_r,
            sums: &mut self.sum_r,
            wall: has_walls.then_some(WallSide {
                coef: &self.wall_coef,
                temps: &mut self.return_walls,
                sums: &mut self.wsum_r,
            }),
        };
        (geo, &self.schedule, &self.order, supply, ret)
    }

    /// Fills `cell_coef` for the present flows and `1/dt = inv_dt`: the work of both sweeps
    /// that does not depend on the temperatures, done once per internal step. A pipe without
    /// a flow direction gets `b = 0` (it only relaxes towards the ground).
    fn update_cell_coefficients(&mut self, inv_dt: f64) {
        let t_g = self.t_ground;
        let c_w = self.c_w;
        let flows = self.pipes.iter().zip(&self.hyd.q).zip(&self.dir);
        if self.walls.is_empty() {
            for (c, ((p, &q), &d)) in self.cell_coef.iter_mut().zip(flows) {
                let b = if d == 0 { 0.0 } else { c_w * q.abs() };
                *c = CellCoef::new(p.cap * inv_dt, b, None, p.g, t_g, q.abs());
            }
        } else {
            for ((c, ((p, &q), &d)), wc) in
                self.cell_coef.iter_mut().zip(flows).zip(&self.wall_coef)
            {
                let b = if d == 0 { 0.0 } else { c_w * q.abs() };
                *c = CellCoef::new(p.cap * inv_dt, b, Some(wc.alpha), wc.beta, t_g, q.abs());
            }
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

    /// Kahn's algorithm on the supply flow directions. A directed cycle cannot occur (flow
    /// runs from high to low pressure); if round-off ever produced one, the lowest unprocessed
    /// node is taken next and its inflows are used at their previous values.
    fn topological_order(&mut self) {
        self.order.clear();
        self.indeg.fill(0);
        self.done.fill(false);
        for (k, p) in self.pipes.iter().enumerate() {
            match self.dir[k] {
                1 => self.indeg[p.to] += 1,
                -1 => self.indeg[p.from] += 1,
                _ => {}
            }
        }
        for v in 0..self.n_nodes {
            if self.indeg[v] == 0 {
                self.order.push(v);
                self.done[v] = true;
            }
        }
        let mut head = 0;
        while self.order.len() < self.n_nodes {
            if head == self.order.len() {
                let v = (0..self.n_nodes).find(|&v| !self.done[v]).expect("unprocessed node");
                self.order.push(v);
                self.done[v] = true;
            }
            let v = self.order[head];
            head += 1;
            for &k in &self.node_pipe[self.node_start[v]..self.node_start[v + 1]] {
                let p = &self.pipes[k];
                let w = match self.dir[k] {
                    1 if p.from == v => p.to,
                    -1 if p.to == v => p.from,
                    _ => continue,
                };
                self.indeg[w] = self.indeg[w].saturating_sub(1);
                if self.indeg[w] == 0 && !self.done[w] {
                    self.order.push(w);
                    self.done[w] = true;
                }
            }
        }
        self.order_valid = true;
        self.build_schedule();
    }

    /// Fills `schedule` for `order` and the flow directions `dir`.
    fn build_schedule(&mut self) {
        let s = &mut self.schedule;
        s.in_start.clear();
        s.inflow.clear();
        s.out_start.clear();
        s.outflow.clear();
        s.stagnant.clear();
        s.in_start.push(0);
        s.out_start.push(0);
        for &v in &self.order {
            for &k in &self.node_pipe[self.node_start[v]..self.node_start[v + 1]] {
                let p = &self.pipes[k];
                // The cell at v's end, and the direction in which supply water enters v there.
                let entering = if p.to == v { 1 } else { -1 };
                let port = Port::new(k, p, p.to == v);
                match self.dir[k] {
                    0 => {}
                    d if d == entering => s.inflow.push(port),
                    _ => s.outflow.push(port),
                }
            }
            s.in_start.push(s.inflow.len());
            s.out_start.push(s.outflow.len());
        }
        let stagnant = (0..self.pipes.len()).filter(|&k| self.dir[k] == 0);
        s.stagnant.extend(stagnant.map(|k| Port::new(k, &self.pipes[k], false)));
    }

    fn finish_outputs(&mut self, t0s_c: f64, acc: &Accum, n_sub: usize) {
        let inv = 1.0 / n_sub as f64;
        let out = &mut self.out;
        out.time_s = self.time_s;
        out.t0s_c = t0s_c;
        out.t0r_c = self.node_tr[self.station];
        out.q0_kg_s = acc.q0;
        out.p0_kw = self.c_w * acc.q0 * (t0s_c - out.t0r_c) * 1e-3;
        out.p_loss_kw = acc.last_loss * 1e-3;
        for (i, load) in self.loads.iter().enumerate() {
            out.ts_c[i] = self.node_ts[load.node];
            out.tc_c[i] = self.tc[i];
            // The flow that produced T_c (the controller has already moved on by one step).
            out.qc_kg_s[i] = self.withdrawal[load.node];
            out.demand_kw[i] = self.demand_w[i] * 1e-3;
            out.delivered_kw[i] = self.delivered_w[i] * 1e-3;
            out.unmet_kw[i] = (out.demand_kw[i] - out.delivered_kw[i]).max(0.0);
        }
        out.pipe_flow_kg_s.copy_from_slice(&self.hyd.q);
        self.hyd.update_pressures();
        out.pipe_dp_pa.copy_from_slice(&self.hyd.dp);
        let worst = self.loads.iter().map(|l| -self.hyd.pressure[l.node]).fold(0.0_f64, f64::max);
        out.pump_head_pa = 2.0 * worst + self.config.min_substation_dp_pa;
        for (i, load) in self.loads.iter().enumerate() {
            let p = self.hyd.pressure[load.node];
            out.load_supply_pressure_pa[i] = p;
            out.load_dp_pa[i] = out.pump_head_pa + 2.0 * p;
            out.mean_unmet_load_kw[i] = self.unmet_sum_w[i] * inv * 1e-3;
        }
        for (o, &w) in out.pipe_loss_kw.iter_mut().zip(&self.pipe_loss_w) {
            *o = w * 1e-3;
        }
        out.node_ts_c.copy_from_slice(&self.node_ts);
        out.node_tr_c.copy_from_slice(&self.node_tr);
        for (k, f) in out.reversed_fraction.iter_mut().enumerate() {
            *f = self.reversed_steps[k] as f64 * inv;
        }
        out.mean_p0_kw = acc.p0 * inv * 1e-3;
        out.mean_load_kw = acc.load * inv * 1e-3;
        out.mean_p_loss_kw = acc.loss * inv * 1e-3;
        out.mean_unmet_kw = acc.unmet * inv * 1e-3;
        out.stored_heat_kj = acc.stored * 1e-3;
        out.hydraulic_status =
            HydraulicStatus { converged: acc.converged, iterations: acc.iterations };
        out.max_mass_imbalance_kg_s = acc.mass;
        out.internal_steps = n_sub;
    }
}

/// Heat (W) a counter-flow exchanger passes from a primary capacity flow `c_p` (W/K) entering
/// at `ts` (C) to a secondary circuit that needs `p` (W) between `sec_return` and `sec_supply`
/// (C): `eps C_min (T_s - T_sr)` with the secondary capacity flow `p / (T_ss - T_sr)`.
fn hx_heat(c_p: f64, p: f64, ts: f64, ua: f64, sec_supply: f64, sec_return: f64) -> f64 {
    let lift = ts - sec_return;
    if lift <= 0.0 || c_p <= 0.0 || p <= 0.0 {
        return 0.0;
    }
    let c_s = p / (sec_supply - sec_return);
    let (c_min, c_max) = if c_p < c_s { (c_p, c_s) } else { (c_s, c_p) };
    counterflow_effectiveness(ua, c_min, c_max) * c_min * lift
}

/// The primary flow (kg/s, at most `q_max`) at which the exchanger of [`hx_heat`] passes `p`
/// W: the heat is strictly increasing in the flow, so the root is bracketed in `[0, q_max]`
/// and found by the Illinois variant of regula falsi (`q_max` if even it cannot pass `p`).
fn hx_flow_for(
    p: f64,
    ts: f64,
    ua: f64,
    sec_supply: f64,
    sec_return: f64,
    c_w: f64,
    q_max: f64,
) -> f64 {
    let f = |q: f64| hx_heat(c_w * q, p, ts, ua, sec_supply, sec_return) - p;
    let (mut a, mut fa) = (0.0, -p);
    let (mut b, mut fb) = (q_max, f(q_max));
    if fb <= 0.0 {
        return q_max;
    }
    let mut side = 0;
    for _ in 0..100 {
        let q = (a * fb - b * fa) / (fb - fa);
        let fq = f(q);
        if fq.abs() <= 1e-12 * p || (b - a) <= 1e-14 * q_max {
            return q;
        }
        if fq > 0.0 {
            (b, fb) = (q, fq);
            if side == 1 {
                fa *= 0.5;
            }
            side = 1;
        } else {
            (a, fa) = (q, fq);
            if side == -1 {
                fb *= 0.5;
            }
            side = -1;
        }
    }
    0.5 * (a + b)
}

/// Per-sample accumulators.
#[derive(Debug, Clone, Copy)]
struct Accum {
    p0: f64,
    load: f64,
    loss: f64,
    unmet: f64,
    last_loss: f64,
    stored: f64,
    q0: f64,
    mass: f64,
    converged: bool,
    iterations: u32,
}

impl Default for Accum {
    fn default() -> Self {
        Accum {
            p0: 0.0,
            load: 0.0,
            loss: 0.0,
            unmet: 0.0,
            last_loss: 0.0,
            stored: 0.0,
            q0: 0.0,
            mass: 0.0,
            converged: true,
            iterations: 0,
        }
    }
}

/// The fixed geometry the sweeps need besides their [`Schedule`]: the pipes and each node's
/// incident pipes (for a node without inflow, which takes the water next to it).
struct Geometry<'a> {
    pipes: &'a [PipeThermal],
    node_start: &'a [usize],
    node_pipe: &'a [usize],
}

/// The coefficients of the implicit upwind update of one pipe's cells in one internal step.
/// They depend on the step length and on `|q|` only, so the supply pipe and its return twin
/// share them (see [`sweep_pipe`] and [`sweep_pipe_wall`] for the equations).
#[derive(Debug, Clone, Copy, Default)]
struct CellCoef {
    /// `a/den`: the weight of the cell's old temperature.
    ca: f64,
    /// `b/den`: the weight of the upwind (new) temperature.
    cb: f64,
    /// `(h a_w/d_w)/den`: the weight of the cell's old wall temperature (0 without walls).
    cw: f64,
    /// `(g/den) T_g`, with a wall `((h g_w/d_w)/den) T_g`: the ground's share.
    cg: f64,
    /// `|q|`, kg/s: the weight of the pipe's water where it enters a node.
    w: f64,
    /// `den > 0`; otherwise (no heat capacity, flow or ground contact) the cells keep their
    /// temperatures.
    live: bool,
}

impl CellCoef {
    /// The coefficients for `a = C/dt`, `b = c_w |q|`, flow `w = |q|` and the ground terms:
    /// `g` and `g T_g` weights without a wall (`alpha = None`), or `alpha = h a_w/d_w` and
    /// `g = h g_w/d_w` with one. The same operations, in the same order, as the update of a
    /// single pipe, so the results are identical to computing them there.
    #[inline]
    fn new(a: f64, b: f64, alpha: Option<f64>, g: f64, t_g: f64, w: f64) -> CellCoef {
        let den = match alpha {
            None => a + b + g,
            Some(alpha) => a + b + alpha + g,
        };
        if den <= 0.0 {
            return CellCoef { w, ..CellCoef::default() };
        }
        let inv = 1.0 / den;
        CellCoef {
            ca: a * inv,
            cb: b * inv,
            cw: alpha.map_or(0.0, |alpha| alpha * inv),
            cg: g * inv * t_g,
            w,
            live: true,
        }
    }
}

/// Implicit upwind update of one pipe's `cells`, the water entering at `t_in` at the first
/// cell (`forward`) or at the last. Returns the sum of the new cell temperatures, in cell
/// order from the inlet (from the first cell when the coefficients are not live).
///
/// Cell k (counted from the inlet): `a (T_k - T_k_old) = b (T_{k-1} - T_k) - g (T_k - T_g)`,
/// `a = C/dt`, `b = c_w |q|`, `g = U pi D dx`, i.e. the convex combination
/// `T_k = ca T_k_old + cb T_{k-1} + cg` of `T_k_old`, `T_{k-1}` and `T_g` ([`CellCoef`]).
#[inline]
fn sweep_pipe(cells: &mut [f64], forward: bool, t_in: f64, c: &CellCoef) -> f64 {
    if !c.live {
        return cells.iter().sum();
    }
    let (ca, cb, cg) = (c.ca, c.cb, c.cg);
    let mut prev = t_in;
    let mut sum = 0.0;
    let mut update = |t: &mut f64| {
        let new = ca * *t + cb * prev + cg;
        *t = new;
        prev = new;
        sum += new;
    };
    if forward {
        cells.iter_mut().for_each(&mut update);
    } else {
        cells.iter_mut().rev().for_each(&mut update);
    }
    sum
}

/// Implicit upwind update of one pipe with wall temperatures `walls` (crate doc, "Pipe
/// walls"), as [`sweep_pipe`]. Returns the sums of the new water and wall temperatures.
///
/// Cell k: `a (T_k - T_k_old) = b (T_{k-1} - T_k) - h (T_k - W_k)` and
/// `a_w (W_k - W_k_old) = h (T_k - W_k) - g_w (W_k - T_g)`, `a_w = C_w/dt`. Eliminating
/// `W_k = (a_w W_k_old + h T_k + g_w T_g) / d_w`, `d_w = a_w + h + g_w`, leaves
/// `(a + b + h a_w/d_w + h g_w/d_w) T_k = a T_k_old + b T_{k-1} + (h a_w/d_w) W_k_old +
/// (h g_w/d_w) T_g`: both new values are convex combinations of old values, the upwind value
/// and `T_g` ([`CellCoef`] for the water, [`WallCoef`] for the wall).
#[inline]
fn sweep_pipe_wall(
    cells: &mut [f64],
    walls: &mut [f64],
    forward: bool,
    t_in: f64,
    c: &CellCoef,
    wc: &WallCoef,
) -> (f64, f64) {
    if !c.live {
        return (cells.iter().sum(), walls.iter().sum());
    }
    let (ca, cb, cw, cg) = (c.ca, c.cb, c.cw, c.cg);
    let WallCoef { wa, wh, wg, .. } = *wc;
    let mut prev = t_in;
    let (mut sum, mut wall_sum) = (0.0, 0.0);
    let mut update = |(t, wt): (&mut f64, &mut f64)| {
        let new = ca * *t + cb * prev + cw * *wt + cg;
        let new_wall = wa * *wt + wh * new + wg;
        *t = new;
        *wt = new_wall;
        prev = new;
        sum += new;
        wall_sum += new_wall;
    };
    if forward {
        cells.iter_mut().zip(walls.iter_mut()).for_each(&mut update);
    } else {
        cells.iter_mut().zip(walls.iter_mut()).rev().for_each(&mut update);
    }
    (sum, wall_sum)
}

/// A step whose return sweep is pending: what its bookkeeping needs besides the sweep.
#[derive(Debug, Clone, Copy)]
struct PendingReturn {
    /// Station flow, kg/s, and supply temperature, C.
    q0: f64,
    t0s_c: f64,
    /// Whether the step is the last of its sample (or of a steady-state iteration), the only
    /// one whose stored heat is reported.
    last: bool,
}

/// The wall state of one network for a [`Side`]: the step's wall coefficients, the wall
/// temperatures and their per-pipe sums.
struct WallSide<'a> {
    coef: &'a [WallCoef],
    temps: &'a mut [f64],
    sums: &'a mut [f64],
}

/// One network's part of a thermal sweep: the supply network (`supply`: its nodes in the
/// schedule's order) or the return network (flows reversed, the nodes in the reverse order),
/// with the step's coefficients, its temperatures and injections, and the per-pipe sums it
/// records.
struct Side<'a> {
    supply: bool,
    coef: &'a [CellCoef],
    cells: &'a mut [f64],
    node_t: &'a mut [f64],
    inj_q: &'a [f64],
    inj_t: &'a [f64],
    sums: &'a mut [f64],
    /// `None` without a wall model.
    wall: Option<WallSide<'a>>,
}

impl Side<'_> {
    /// Updates the cells of the port's pipe, the water entering at `t_in` at the port's cell
    /// and flowing towards the pipe's `to` end when `forward`, and records its sums.
    #[inline(always)]
    fn update_pipe(&mut self, port: &Port, forward: bool, t_in: f64) {
        let k = port.pipe as usize;
        let range = port.range();
        match &mut self.wall {
            None => {
                self.sums[k] = sweep_pipe(&mut self.cells[range], forward, t_in, &self.coef[k]);
            }
            Some(wall) => {
                let (sum, wall_sum) = sweep_pipe_wall(
                    &mut self.cells[range.clone()],
                    &mut wall.temps[range],
                    forward,
                    t_in,
                    &self.coef[k],
                    &wall.coef[k],
                );
                self.sums[k] = sum;
                wall.sums[k] = wall_sum;
            }
        }
    }

    /// The pipes without a flow direction, first: they only relax towards the ground (no
    /// inflow, coefficients of `b = 0`).
    fn stagnant(&mut self, sched: &Schedule) {
        for port in &sched.stagnant {
            self.update_pipe(port, true, 0.0);
        }
    }

    /// The `j`-th node of this side's order: mixes its inflows and updates its outflow pipes.
    #[inline(always)]
    fn visit(&mut self, geo: &Geometry<'_>, sched: &Schedule, order: &[usize], j: usize) {
        let i = if self.supply { j } else { order.len() - 1 - j };
        let v = order[i];
        let supply_in = &sched.inflow[sched.in_start[i]..sched.in_start[i + 1]];
        let supply_out = &sched.outflow[sched.out_start[i]..sched.out_start[i + 1]];
        let (inflow, outflow) =
            if self.supply { (supply_in, supply_out) } else { (supply_out, supply_in) };
        // Ideal mixing of the inflows (each enters with |q|).
        let (inj_q, inj_t) = (self.inj_q[v], self.inj_t[v]);
        let mut m = inj_q;
        let mut e = inj_q * inj_t;
        for port in inflow {
            let w = self.coef[port.pipe as usize].w;
            m += w;
            e += w * self.cells[port.cell as usize];
        }
        if m > FLOW_EPS {
            self.node_t[v] = e / m;
        } else {
            let incident = &geo.node_pipe[geo.node_start[v]..geo.node_start[v + 1]];
            if !incident.is_empty() {
                // Stagnant node: the water next to it.
                let mut s = 0.0;
                for &k in incident {
                    let p = &geo.pipes[k];
                    s += if p.to == v {
                        self.cells[p.offset + p.n_cells - 1]
                    } else {
                        self.cells[p.offset]
                    };
                }
                self.node_t[v] = s / incident.len() as f64;
            } else if inj_q > 0.0 {
                self.node_t[v] = inj_t;
            }
        }
        let t_in = self.node_t[v];
        for port in outflow {
            // The water leaves v at the port's cell: forward from the pipe's `from` end.
            self.update_pipe(port, port.at_from, t_in);
        }
    }
}

/// One thermal sweep of `side` with the work of `sched` (nodes in `order`).
fn sweep(geo: &Geometry<'_>, sched: &Schedule, order: &[usize], side: &mut Side<'_>) {
    side.stagnant(sched);
    for j in 0..order.len() {
        side.visit(geo, sched, order, j);
    }
}

/// Two independent thermal sweeps with the same schedule, node by node in turn: each value is
/// computed as by [`sweep`], and the two dependency chains overlap in the processor.
fn sweep_pair(
    geo: &Geometry<'_>,
    sched: &Schedule,
    order: &[usize],
    a: &mut Side<'_>,
    b: &mut Side<'_>,
) {
    a.stagnant(sched);
    b.stagnant(sched);
    for j in 0..order.len() {
        a.visit(geo, sched, order, j);
        b.visit(geo, sched, order, j);
    }
}
