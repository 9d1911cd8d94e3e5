//! What a sample reports ([`Outputs`]), the per-sample accumulators behind it, and the
//! simulator's full state as a [`Snapshot`] for bit-exact restarts.

use super::Simulator;
use crate::SimError;
use crate::hydraulics::HydraulicStatus;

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
    t_ground: f64,
    outputs: Outputs,
}

/// Per-sample accumulators.
#[derive(Debug, Clone, Copy)]
pub(super) struct Accum {
    pub(super) p0: f64,
    pub(super) load: f64,
    pub(super) loss: f64,
    pub(super) unmet: f64,
    pub(super) last_loss: f64,
    pub(super) stored: f64,
    pub(super) q0: f64,
    pub(super) mass: f64,
    pub(super) converged: bool,
    pub(super) iterations: u32,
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

impl Simulator {
    pub(super) fn finish_outputs(&mut self, t0s_c: f64, acc: &Accum, n_sub: usize) {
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

impl Simulator {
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
            t_ground: self.t_ground,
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
        snap.t_ground = self.t_ground;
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
        self.set_ground_temperature_c(snap.t_ground)?;
        self.out.clone_from(&snap.outputs);
        self.order_valid = false;
        Ok(())
    }
}
