//! The thermal model of the pipes: the implicit upwind update of each pipe's cells (and walls)
//! and the two network sweeps of an internal step, node by node in the order of a [`Schedule`],
//! with the energy bookkeeping of the ground losses and the stored heat.

use super::outputs::Accum;
use super::schedule::{Port, Schedule};
use super::{FLOW_EPS, Simulator};

/// Geometry and heat data of one pipe (the supply pipe and its return twin are identical).
#[derive(Debug, Clone, Copy)]
pub(super) struct PipeThermal {
    pub(super) from: usize,
    pub(super) to: usize,
    pub(super) offset: usize,
    pub(super) n_cells: usize,
    /// Heat capacity of one cell, rho c_w A dx, J/K.
    pub(super) cap: f64,
    /// Ground conductance of one cell, U pi D dx, W/K.
    pub(super) g: f64,
}

/// Wall data of one pipe's cells (the supply pipe and its return twin are identical), when the
/// network has a [`dhs_graph::PipeWall`].
#[derive(Debug, Clone, Copy)]
pub(super) struct WallThermal {
    /// Heat capacity of the wall of one cell, rho_s c_s pi s (d + s) dx, J/K.
    pub(super) cap: f64,
    /// Film conductance between the water and the wall of one cell, h pi d dx, W/K.
    pub(super) film: f64,
    /// Conductance from the wall of one cell to the ground, W/K: in series with `film` it
    /// gives the cell's overall `U pi D dx`.
    pub(super) g: f64,
}

/// The sweep coefficients of one pipe's wall cells for one internal step length (the
/// elimination of [`sweep_pipe_wall`]): they depend on the pipe and the step only.
#[derive(Debug, Clone, Copy)]
pub(super) struct WallCoef {
    /// `a_w/d_w`, `h/d_w` and `(g_w/d_w) T_g`: the new wall temperature's weights.
    pub(super) wa: f64,
    pub(super) wh: f64,
    pub(super) wg: f64,
    /// `h a_w/d_w` and `h g_w/d_w`.
    pub(super) alpha: f64,
    pub(super) beta: f64,
}

impl WallCoef {
    /// The coefficients of `wall` for `1/dt = inv_dt` and the ground at `t_g`.
    pub(super) fn new(wall: &WallThermal, inv_dt: f64, t_g: f64) -> WallCoef {
        let aw = wall.cap * inv_dt;
        let dw = aw + wall.film + wall.g;
        let inv_w = 1.0 / dw;
        let (wa, wh, wg) = (aw * inv_w, wall.film * inv_w, wall.g * inv_w * t_g);
        WallCoef { wa, wh, wg, alpha: wall.film * wa, beta: wall.film * wall.g * inv_w }
    }
}

/// The fixed geometry the sweeps need besides their [`Schedule`]: the pipes and each node's
/// incident pipes (for a node without inflow, which takes the water next to it).
pub(super) struct Geometry<'a> {
    pub(super) pipes: &'a [PipeThermal],
    pub(super) node_start: &'a [usize],
    pub(super) node_pipe: &'a [usize],
}

/// The coefficients of the implicit upwind update of one pipe's cells in one internal step.
/// They depend on the step length and on `|q|` only, so the supply pipe and its return twin
/// share them (see [`sweep_pipe`] and [`sweep_pipe_wall`] for the equations).
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct CellCoef {
    /// `a/den`: the weight of the cell's old temperature.
    pub(super) ca: f64,
    /// `b/den`: the weight of the upwind (new) temperature.
    pub(super) cb: f64,
    /// `(h a_w/d_w)/den`: the weight of the cell's old wall temperature (0 without walls).
    pub(super) cw: f64,
    /// `(g/den) T_g`, with a wall `((h g_w/d_w)/den) T_g`: the ground's share.
    pub(super) cg: f64,
    /// `|q|`, kg/s: the weight of the pipe's water where it enters a node.
    pub(super) w: f64,
    /// `den > 0`; otherwise (no heat capacity, flow or ground contact) the cells keep their
    /// temperatures.
    pub(super) live: bool,
}

impl CellCoef {
    /// The coefficients for `a = C/dt`, `b = c_w |q|`, flow `w = |q|` and the ground terms:
    /// `g` and `g T_g` weights without a wall (`alpha = None`), or `alpha = h a_w/d_w` and
    /// `g = h g_w/d_w` with one. The same operations, in the same order, as the update of a
    /// single pipe, so the results are identical to computing them there.
    #[inline]
    pub(super) fn new(a: f64, b: f64, alpha: Option<f64>, g: f64, t_g: f64, w: f64) -> CellCoef {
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
pub(super) fn sweep_pipe(cells: &mut [f64], forward: bool, t_in: f64, c: &CellCoef) -> f64 {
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
pub(super) fn sweep_pipe_wall(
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
pub(super) struct PendingReturn {
    /// Station flow, kg/s, and supply temperature, C.
    pub(super) q0: f64,
    pub(super) t0s_c: f64,
    /// Whether the step is the last of its sample (or of a steady-state iteration), the only
    /// one whose stored heat is reported.
    pub(super) last: bool,
}

/// The wall state of one network for a [`Side`]: the step's wall coefficients, the wall
/// temperatures and their per-pipe sums.
pub(super) struct WallSide<'a> {
    pub(super) coef: &'a [WallCoef],
    pub(super) temps: &'a mut [f64],
    pub(super) sums: &'a mut [f64],
}

/// One network's part of a thermal sweep: the supply network (`supply`: its nodes in the
/// schedule's order) or the return network (flows reversed, the nodes in the reverse order),
/// with the step's coefficients, its temperatures and injections, and the per-pipe sums it
/// records.
pub(super) struct Side<'a> {
    pub(super) supply: bool,
    pub(super) coef: &'a [CellCoef],
    pub(super) cells: &'a mut [f64],
    pub(super) node_t: &'a mut [f64],
    pub(super) inj_q: &'a [f64],
    pub(super) inj_t: &'a [f64],
    pub(super) sums: &'a mut [f64],
    /// `None` without a wall model.
    pub(super) wall: Option<WallSide<'a>>,
}

impl Side<'_> {
    /// Updates the cells of the port's pipe, the water entering at `t_in` at the port's cell
    /// and flowing towards the pipe's `to` end when `forward`, and records its sums.
    #[inline(always)]
    pub(super) fn update_pipe(&mut self, port: &Port, forward: bool, t_in: f64) {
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
    pub(super) fn stagnant(&mut self, sched: &Schedule) {
        for port in &sched.stagnant {
            self.update_pipe(port, true, 0.0);
        }
    }

    /// The `j`-th node of this side's order: mixes its inflows and updates its outflow pipes.
    #[inline(always)]
    pub(super) fn visit(
        &mut self,
        geo: &Geometry<'_>,
        sched: &Schedule,
        order: &[usize],
        j: usize,
    ) {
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
pub(super) fn sweep(geo: &Geometry<'_>, sched: &Schedule, order: &[usize], side: &mut Side<'_>) {
    side.stagnant(sched);
    for j in 0..order.len() {
        side.visit(geo, sched, order, j);
    }
}

/// Two independent thermal sweeps with the same schedule, node by node in turn: each value is
/// computed as by [`sweep`], and the two dependency chains overlap in the processor.
pub(super) fn sweep_pair(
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

impl Simulator {
    /// The energy bookkeeping of the step whose return sweep has just been done: ground
    /// losses, station power and, for the last step of a sample, the stored heat.
    pub(super) fn return_bookkeeping(&mut self, pending: &PendingReturn, acc: &mut Accum) {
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
    pub(super) fn sweep_sides(
        &mut self,
    ) -> (Geometry<'_>, &Schedule, &[usize], Side<'_>, Side<'_>) {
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
    pub(super) fn update_cell_coefficients(&mut self, inv_dt: f64) {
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
}
