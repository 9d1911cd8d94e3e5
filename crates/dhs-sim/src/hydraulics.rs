//! Loop hydraulics of the supply network: tree flows by mass conservation, loop flows by
//! Newton on the loop head-loss equations, Darcy-Weisbach friction (crate doc, "Hydraulics").

use dhs_graph::Network;
use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::cholesky::llt;
use faer::{Mat, MatMut, Par};

/// Reynolds number below which the flow is laminar (f = 64/Re).
const RE_LAMINAR: f64 = 2000.0;
/// Reynolds number above which Swamee-Jain is used.
const RE_TURBULENT: f64 = 4000.0;

/// Friction data of one pipe. The pressure drop in the declared direction is
/// `dp(q) = sign(q) k phi(Re)`, `Re = re_per_q |q|`, with `phi(Re) = f(Re) Re^2`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Friction {
    /// `L / (2 rho A^2 D re_per_q^2)`, Pa.
    k: f64,
    /// `4 / (pi D mu)`, 1/(kg/s).
    re_per_q: f64,
    /// Relative roughness eps / D.
    rel_roughness: f64,
}

impl Friction {
    pub(crate) fn new(length_m: f64, diameter_m: f64, roughness_m: f64, rho: f64, mu: f64) -> Self {
        let area = std::f64::consts::PI * diameter_m * diameter_m / 4.0;
        let re_per_q = 4.0 / (std::f64::consts::PI * diameter_m * mu);
        let k = length_m / (2.0 * rho * area * area * diameter_m * re_per_q * re_per_q);
        Friction { k, re_per_q, rel_roughness: roughness_m / diameter_m }
    }

    /// Pressure drop (Pa) in the declared direction and its derivative d dp / dq (Pa s/kg).
    /// Odd, C1 and strictly increasing in q; finite slope `64 k re_per_q` at q = 0.
    pub(crate) fn dp(&self, q: f64) -> (f64, f64) {
        let re = self.re_per_q * q.abs();
        let (phi, dphi) = phi(re, self.rel_roughness);
        (self.k * phi * q.signum_or_zero(), self.k * dphi * self.re_per_q)
    }
}

trait SignumOrZero {
    fn signum_or_zero(self) -> f64;
}

impl SignumOrZero for f64 {
    fn signum_or_zero(self) -> f64 {
        if self > 0.0 {
            1.0
        } else if self < 0.0 {
            -1.0
        } else {
            0.0
        }
    }
}

/// Swamee-Jain friction factor and its derivative with respect to Re.
pub(crate) fn swamee_jain(re: f64, rel_roughness: f64) -> (f64, f64) {
    // Re^-0.9 through one exp and one ln (cheaper than powf, same accuracy).
    let re_m09 = (-0.9 * re.ln()).exp();
    let a = rel_roughness / 3.7 + 5.74 * re_m09;
    let ln10 = std::f64::consts::LN_10;
    let l = a.ln() / ln10;
    let f = 0.25 / (l * l);
    let da = -0.9 * 5.74 * re_m09 / re;
    let dl = da / (a * ln10);
    (f, -0.5 / (l * l * l) * dl)
}

/// `phi(Re) = f(Re) Re^2` and `d phi / d Re`: laminar `64 Re` up to Re = 2000, Swamee-Jain
/// from Re = 4000, a cubic Hermite interpolant of the two (values and slopes) in between.
pub(crate) fn phi(re: f64, rel_roughness: f64) -> (f64, f64) {
    if re <= RE_LAMINAR {
        (64.0 * re, 64.0)
    } else if re >= RE_TURBULENT {
        let (f, df) = swamee_jain(re, rel_roughness);
        (f * re * re, df * re * re + 2.0 * f * re)
    } else {
        let (f1, df1) = swamee_jain(RE_TURBULENT, rel_roughness);
        let (y0, m0) = (64.0 * RE_LAMINAR, 64.0);
        let y1 = f1 * RE_TURBULENT * RE_TURBULENT;
        let m1 = df1 * RE_TURBULENT * RE_TURBULENT + 2.0 * f1 * RE_TURBULENT;
        let h = RE_TURBULENT - RE_LAMINAR;
        let s = (re - RE_LAMINAR) / h;
        let (s2, s3) = (s * s, s * s * s);
        let h00 = 2.0 * s3 - 3.0 * s2 + 1.0;
        let h10 = s3 - 2.0 * s2 + s;
        let h01 = -2.0 * s3 + 3.0 * s2;
        let h11 = s3 - s2;
        let y = h00 * y0 + h10 * h * m0 + h01 * y1 + h11 * h * m1;
        let d00 = 6.0 * s2 - 6.0 * s;
        let d10 = 3.0 * s2 - 4.0 * s + 1.0;
        let d01 = -6.0 * s2 + 6.0 * s;
        let d11 = 3.0 * s2 - 2.0 * s;
        let dy = (d00 * y0 + d01 * y1) / h + d10 * m0 + d11 * m1;
        (y, dy)
    }
}

/// Result of one hydraulic solve.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct HydraulicStatus {
    /// Whether every loop equation met its tolerance.
    pub converged: bool,
    /// Newton iterations used (0 for a tree network or a warm start that already met it).
    pub iterations: u32,
}

/// The hydraulic model: a spanning forest, its fundamental loops and all buffers.
#[derive(Debug, Clone)]
pub(crate) struct Hydraulics {
    pub(crate) friction: Vec<Friction>,
    /// Nodes in breadth-first order of the spanning forest (parents before children).
    bfs: Vec<usize>,
    /// Tree pipe joining a node to its parent (`usize::MAX` for roots).
    parent_pipe: Vec<usize>,
    parent: Vec<usize>,
    /// +1 when the parent pipe's declared direction is parent -> child.
    tree_sign: Vec<f64>,
    /// Fundamental loops: `loop_start[l]..loop_start[l+1]` into `loop_pipe`/`loop_sign`.
    loop_start: Vec<usize>,
    loop_pipe: Vec<usize>,
    loop_sign: Vec<f64>,
    /// Loops through each pipe: `pl_start[p]..pl_start[p+1]` into `pl_loop`/`pl_sign`.
    pl_start: Vec<usize>,
    pl_loop: Vec<usize>,
    pl_sign: Vec<f64>,
    /// Pipes that belong to at least one loop (the only drops the Newton solve needs).
    loop_pipes: Vec<usize>,
    station: usize,
    /// Net withdrawal per node (kg/s), then the subtree sums.
    subtree: Vec<f64>,
    q_tree: Vec<f64>,
    /// Pipe flows in the declared direction, kg/s.
    pub(crate) q: Vec<f64>,
    /// Pressure drops in the declared direction, Pa.
    pub(crate) dp: Vec<f64>,
    ddp: Vec<f64>,
    /// Loop flows (the Newton unknowns), kg/s.
    pub(crate) x: Vec<f64>,
    x_trial: Vec<f64>,
    r: Vec<f64>,
    scale: Vec<f64>,
    jac: Mat<f64>,
    /// Scratch of the Cholesky factorisation and solve.
    chol_mem: CholScratch,
    dx: Vec<f64>,
    /// Supply pressure relative to the station, Pa.
    pub(crate) pressure: Vec<f64>,
}

impl Hydraulics {
    pub(crate) fn new(net: &Network) -> Hydraulics {
        let n_nodes = net.nodes().len();
        let fluid = net.fluid();
        let idx = |id| net.node_index(id).expect("validated network");
        let ends: Vec<(usize, usize)> =
            net.pipes().iter().map(|p| (idx(p.from), idx(p.to))).collect();
        let friction = net
            .pipes()
            .iter()
            .map(|p| {
                Friction::new(
                    p.length_m,
                    p.diameter_m,
                    p.roughness_m,
                    fluid.density_kg_m3,
                    fluid.viscosity_pa_s,
                )
            })
            .collect();
        let mut incident: Vec<Vec<usize>> = vec![Vec::new(); n_nodes];
        for (p, &(a, b)) in ends.iter().enumerate() {
            incident[a].push(p);
            incident[b].push(p);
        }
        let station = idx(net.station());
        // Spanning forest by BFS, the station's component first.
        let mut parent = vec![usize::MAX; n_nodes];
        let mut parent_pipe = vec![usize::MAX; n_nodes];
        let mut depth = vec![0usize; n_nodes];
        let mut seen = vec![false; n_nodes];
        let mut in_tree = vec![false; ends.len()];
        let mut bfs = Vec::with_capacity(n_nodes);
        let roots = std::iter::once(station).chain(0..n_nodes);
        for root in roots {
            if seen[root] {
                continue;
            }
            seen[root] = true;
            let start = bfs.len();
            bfs.push(root);
            let mut head = start;
            while head < bfs.len() {
                let v = bfs[head];
                head += 1;
                for &p in &incident[v] {
                    let (a, b) = ends[p];
                    let w = if a == v { b } else { a };
                    if !seen[w] {
                        seen[w] = true;
                        parent[w] = v;
                        parent_pipe[w] = p;
                        depth[w] = depth[v] + 1;
                        in_tree[p] = true;
                        bfs.push(w);
                    }
                }
            }
        }
        let tree_sign = (0..n_nodes)
            .map(|v| {
                let p = parent_pipe[v];
                if p == usize::MAX || ends[p].0 == parent[v] { 1.0 } else { -1.0 }
            })
            .collect();
        // Fundamental loop of each chord a -> b: the chord, then the tree path b -> a.
        let mut loop_start = vec![0];
        let mut loop_pipe = Vec::new();
        let mut loop_sign = Vec::new();
        for (p, &(a, b)) in ends.iter().enumerate() {
            if in_tree[p] {
                continue;
            }
            loop_pipe.push(p);
            loop_sign.push(1.0);
            let (mut u, mut w) = (b, a);
            let mut down = Vec::new();
            while u != w {
                if depth[u] >= depth[w] {
                    // Traverse u -> parent(u).
                    let tp = parent_pipe[u];
                    loop_pipe.push(tp);
                    loop_sign.push(if ends[tp].0 == u { 1.0 } else { -1.0 });
                    u = parent[u];
                } else {
                    // The loop traverses parent(w) -> w (recorded, appended in reverse later).
                    let tp = parent_pipe[w];
                    down.push((tp, if ends[tp].0 == parent[w] { 1.0 } else { -1.0 }));
                    w = parent[w];
                }
            }
            for &(tp, s) in down.iter().rev() {
                loop_pipe.push(tp);
                loop_sign.push(s);
            }
            loop_start.push(loop_pipe.len());
        }
        let n_loops = loop_start.len() - 1;
        let mut per_pipe: Vec<Vec<(usize, f64)>> = vec![Vec::new(); ends.len()];
        for l in 0..n_loops {
            for k in loop_start[l]..loop_start[l + 1] {
                per_pipe[loop_pipe[k]].push((l, loop_sign[k]));
            }
        }
        let mut pl_start = vec![0];
        let mut pl_loop = Vec::new();
        let mut pl_sign = Vec::new();
        for entries in &per_pipe {
            for &(l, s) in entries {
                pl_loop.push(l);
                pl_sign.push(s);
            }
            pl_start.push(pl_loop.len());
        }
        let n_pipes = ends.len();
        let loop_pipes = (0..n_pipes).filter(|&p| pl_start[p + 1] > pl_start[p]).collect();
        Hydraulics {
            friction,
            bfs,
            parent_pipe,
            parent,
            tree_sign,
            loop_start,
            loop_pipe,
            loop_sign,
            pl_start,
            pl_loop,
            pl_sign,
            loop_pipes,
            station,
            subtree: vec![0.0; n_nodes],
            q_tree: vec![0.0; n_pipes],
            q: vec![0.0; n_pipes],
            dp: vec![0.0; n_pipes],
            ddp: vec![0.0; n_pipes],
            x: vec![0.0; n_loops],
            x_trial: vec![0.0; n_loops],
            r: vec![0.0; n_loops],
            scale: vec![0.0; n_loops],
            jac: Mat::zeros(n_loops, n_loops),
            chol_mem: CholScratch::new(n_loops),
            dx: vec![0.0; n_loops],
            pressure: vec![0.0; n_nodes],
        }
    }

    pub(crate) fn n_loops(&self) -> usize {
        self.x.len()
    }

    /// Solves for the pipe flows given the withdrawal (kg/s) of every node (loads > 0; the
    /// station's injection follows). Warm-starts from the previous loop flows.
    pub(crate) fn solve(&mut self, withdrawal: &[f64], tol: f64, max_iter: u32) -> HydraulicStatus {
        // Tree flows: the subtree sums of the withdrawals, leaves first.
        let total: f64 = withdrawal.iter().sum();
        self.subtree.copy_from_slice(withdrawal);
        self.subtree[self.station] -= total;
        for &v in self.bfs.iter().rev() {
            let p = self.parent_pipe[v];
            if p != usize::MAX {
                let s = self.subtree[v];
                self.subtree[self.parent[v]] += s;
                self.q_tree[p] = self.tree_sign[v] * s;
            }
        }
        for l in 0..self.n_loops() {
            self.q_tree[self.loop_pipe[self.loop_start[l]]] = 0.0;
        }
        let mut status = HydraulicStatus { converged: false, iterations: 0 };
        let mut res = self.evaluate_scaled(tol);
        loop {
            if res <= 0.0 {
                status.converged = true;
                break;
            }
            if status.iterations >= max_iter {
                break;
            }
            status.iterations += 1;
            self.newton_direction();
            // Backtracking on the scaled residual.
            let mut alpha = 1.0;
            let mut accepted = false;
            for _ in 0..30 {
                for l in 0..self.n_loops() {
                    self.x_trial[l] = self.x[l] - alpha * self.dx[l];
                }
                std::mem::swap(&mut self.x, &mut self.x_trial);
                let trial = self.evaluate_scaled(tol);
                if trial < res || trial <= 0.0 {
                    res = trial;
                    accepted = true;
                    break;
                }
                std::mem::swap(&mut self.x, &mut self.x_trial);
                alpha *= 0.5;
            }
            if !accepted {
                // No decrease possible at round-off level: keep the best point.
                res = self.evaluate_scaled(tol);
                status.converged = res <= 0.0;
                break;
            }
        }
        if self.n_loops() == 0 {
            status.converged = true;
        }
        status
    }

    /// Flows, drops, loop residuals; returns the largest `|r_l| - tol scale_l` (<= 0 means
    /// converged).
    fn evaluate_scaled(&mut self, tol: f64) -> f64 {
        self.q.copy_from_slice(&self.q_tree);
        for l in 0..self.n_loops() {
            for k in self.loop_start[l]..self.loop_start[l + 1] {
                self.q[self.loop_pipe[k]] += self.loop_sign[k] * self.x[l];
            }
        }
        for &p in &self.loop_pipes {
            let (dp, ddp) = self.friction[p].dp(self.q[p]);
            self.dp[p] = dp;
            self.ddp[p] = ddp;
        }
        let mut worst = f64::NEG_INFINITY;
        for l in 0..self.n_loops() {
            let (mut r, mut scale) = (0.0, 0.0);
            for k in self.loop_start[l]..self.loop_start[l + 1] {
                let p = self.loop_pipe[k];
                r += self.loop_sign[k] * self.dp[p];
                scale += self.dp[p].abs();
            }
            self.r[l] = r;
            self.scale[l] = scale;
            // 1e-9 Pa absolute floor: below any physical significance.
            worst = worst.max(r.abs() - tol * scale - 1e-9);
        }
        if self.n_loops() == 0 { 0.0 } else { worst }
    }

    /// Solves `J dx = r` with `J = B diag(dp') B^T` (symmetric positive definite because
    /// dp' > 0) by faer's in-place Cholesky factorisation (no allocation: the scratch is
    /// `chol_mem`). A pivot that round-off makes non-positive (impossible in exact arithmetic)
    /// is replaced by a tiny positive one (faer's dynamic regularisation).
    fn newton_direction(&mut self) {
        let n = self.n_loops();
        self.jac.fill(0.0);
        for &p in &self.loop_pipes {
            let (s, e) = (self.pl_start[p], self.pl_start[p + 1]);
            for i in s..e {
                for j in s..e {
                    let (l, m) = (self.pl_loop[i], self.pl_loop[j]);
                    self.jac[(l, m)] += self.pl_sign[i] * self.pl_sign[j] * self.ddp[p];
                }
            }
        }
        let stack = MemStack::new(&mut self.chol_mem.mem);
        let reg = llt::factor::LltRegularization {
            dynamic_regularization_delta: 1e-300,
            dynamic_regularization_epsilon: 1e-300,
        };
        let factored = llt::factor::cholesky_in_place(
            self.jac.as_mut(),
            reg,
            Par::Seq,
            stack,
            Default::default(),
        );
        self.dx.copy_from_slice(&self.r);
        if factored.is_err() {
            // Non-finite J: no direction; the line search then ends the solve unconverged.
            self.dx.fill(0.0);
            return;
        }
        let rhs = MatMut::from_column_major_slice_mut(&mut self.dx, n, 1);
        llt::solve::solve_in_place(self.jac.as_ref(), rhs, Par::Seq, stack);
    }

    /// Drops of every pipe (the solve only updates loop pipes) and the supply pressures
    /// relative to the station (Pa).
    pub(crate) fn update_pressures(&mut self) {
        for p in 0..self.q.len() {
            self.dp[p] = self.friction[p].dp(self.q[p]).0;
        }
        for &v in &self.bfs {
            let p = self.parent_pipe[v];
            self.pressure[v] = if p == usize::MAX {
                0.0
            } else {
                self.pressure[self.parent[v]] - self.tree_sign[v] * self.dp[p]
            };
        }
    }
}

/// faer's scratch for the Cholesky factorisation and solve of `n` loops (a `MemBuffer`, which
/// is neither `Clone` nor `Debug`; a clone gets a fresh buffer of the same size).
struct CholScratch {
    req: StackReq,
    mem: MemBuffer,
}

impl CholScratch {
    fn new(n: usize) -> CholScratch {
        let req = StackReq::any_of(&[
            llt::factor::cholesky_in_place_scratch::<f64>(n, Par::Seq, Default::default()),
            llt::solve::solve_in_place_scratch::<f64>(n, 1, Par::Seq),
        ]);
        CholScratch { req, mem: MemBuffer::new(req) }
    }
}

impl Clone for CholScratch {
    fn clone(&self) -> CholScratch {
        CholScratch { req: self.req, mem: MemBuffer::new(self.req) }
    }
}

impl std::fmt::Debug for CholScratch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CholScratch").field("req", &self.req).finish()
    }
}

#[cfg(test)]
mod tests;
