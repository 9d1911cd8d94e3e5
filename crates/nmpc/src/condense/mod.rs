//! Condensing: the multiple-shooting QP of one SQP iteration reduced to the blocked inputs
//! plus slacks, by the forward sensitivity recursion, evaluated as directional derivatives of
//! the model step (the state Jacobians A_k are never formed).
//!
//! Linearised at the iterate (v, x_1..x_N) with defects d_k = f(x_k, u_k) − x_{k+1}
//! (x_0 fixed, Δx_0 = 0), the shooting constraints read
//!
//! ```text
//! Δx_{k+1} = A_k Δx_k + b_k Δv_{j(k)} + d_k,      j(k) = ⌊k / N_b⌋,
//! ```
//!
//! with b_k the T0s column of B_k. Hence Δx_k = g_k + G_k Δv with
//! `[g | G]_{k+1} = A_k [g | G]_k + [d_k | b_k e_{j(k)}ᵀ]`, `[g | G]_0 = 0`; G_k has nonzeros
//! only in the columns of the blocks before step k, which the product skips. The selected
//! outputs follow as Δy_k = C_k Δx_k + D_k e_T0s Δv_{j(k)}, so every signal of step k is affine in
//! Δv: σ(Δv) ≈ σ_0 + σ_m + σ_g Δv, where σ_0 is its value at the iterate and σ_m the effect
//! of closing the defects. P0 = c_w q0 (T0s − T0r) is linearised the same way (its gradient
//! from the product rule).
//!
//! The QP's objective is the Gauss-Newton model of the quadratic terms plus the linearised
//! economic term: `Σ_k w_k (P0_0 + P0_m + P0_g Δv)` (w_k = c_el τs / (3600 η) €/MW), the terminal
//! `c_t Σ_i (Ts_i,0 + Ts_i,m + Ts_i,g Δv − T*)²` expanded exactly (Ts is affine in Δv in the
//! model, so GN is exact for it), the slack penalties `w1 s + w2 s²` exactly, and the step
//! regulariser ½ ρ ‖Δv‖². The bilinear economic term contributes no curvature: its exact Hessian
//! is indefinite (c_w q0 (T0s − T0r) has cross terms ∂q0 ∂(T0s − T0r) of both signs) and the
//! model's second derivatives are not available, so it is kept linear and the Hessian stays
//! positive semidefinite (positive definite with ρ > 0 and the quadratic slack weights).

#[cfg(test)]
mod tests;

use rnn_core::Tangents;

use crate::config::{NmpcConfig, PowerForm, SignalMap};
use crate::problem::{
    ETA_T0R, ETA_T0S, ETA_TS, StepData, eta_len, eta_qc, p0_grad, p0_mw, slack_weights,
};
use crate::qp::CondensedQp;

/// The linearisation of the shooting problem at one iterate (filled by the SQP).
#[derive(Debug, Clone)]
pub(crate) struct Linearisation {
    /// Defects d_k = f(x_k, u_k) − x_{k+1}, row-major N × n_x.
    pub(crate) defect: Vec<f64>,
    /// η_k at the iterate (`crate::problem`), row-major N × `eta_len(n)`.
    pub(crate) eta: Vec<f64>,
}

/// Scratch and results of condensing.
///
/// The recursion `[g | G]_{k+1} = A_k [g | G]_k + [d_k | b_k e_jᵀ]` is evaluated without
/// forming A_k: it is the model's forward-mode step ([`rnn_core::SequenceModel::step_tangents`])
/// along the directions `dx = [g | G]_k`, `du = e_T0s e_{1+j}ᵀ`, plus the defect, and the same
/// call gives `C_k [g | G]_k + D_k e_T0s e_{1+j}ᵀ`. Only the columns that can be non-zero at
/// step k (g and the blocks 0..=j(k)) are propagated: width 2 + j(k).
#[derive(Debug, Clone)]
pub(crate) struct Condenser {
    n_x: usize,
    n_u: usize,
    n_y: usize,
    /// 1 + n_b.
    ncol: usize,
    /// [g | G]_k for k = 0..N, row-major (N + 1) × n_x × (1 + n_b): Δx_k = g_k + G_k Δv.
    pub(crate) gg: Vec<f64>,
    /// The directions of one step at its width w: dx (n_x × w), du (n_u × w), and the
    /// results dx' (n_x × w), dy (n_y × w).
    dx: Vec<f64>,
    du: Vec<f64>,
    dxn: Vec<f64>,
    dy: Vec<f64>,
    /// σ sensitivities, row-major N × (2 + n) × (1 + n_b): column 0 is σ_m, columns 1.. σ_g.
    pub(crate) sig: Vec<f64>,
    /// σ_0 at the iterate, row-major N × (2 + n).
    pub(crate) sig0: Vec<f64>,
}

impl Condenser {
    pub(crate) fn new(
        dims: rnn_core::ModelDims,
        n_blocks: usize,
        n_loads: usize,
        n_steps: usize,
    ) -> Condenser {
        let n_sel = 2 + n_loads;
        let ncol = 1 + n_blocks;
        let (n_x, n_u, n_y) = (dims.n_x, dims.n_u, dims.n_y);
        Condenser {
            n_x,
            n_u,
            n_y,
            ncol,
            gg: vec![0.0; (n_steps + 1) * n_x * ncol],
            dx: vec![0.0; n_x * ncol],
            du: vec![0.0; n_u * ncol],
            dxn: vec![0.0; n_x * ncol],
            dy: vec![0.0; n_y * ncol],
            sig: vec![0.0; n_steps * n_sel * ncol],
            sig0: vec![0.0; n_steps * n_sel],
        }
    }

    /// The width of the directions at step k: g and the blocks 0..=j(k).
    fn width(j: usize) -> usize {
        2 + j
    }

    /// The directions of step k (block j, T0s input `u_t0s`) from [g | G]_k, for the model's
    /// `step_tangents`.
    pub(crate) fn tangents(&mut self, k: usize, j: usize, u_t0s: usize) -> Tangents<'_> {
        let (nx, ncol) = (self.n_x, self.ncol);
        let w = Self::width(j);
        let gg = &self.gg[k * nx * ncol..(k + 1) * nx * ncol];
        for (dst, src) in self.dx.chunks_exact_mut(w).zip(gg.chunks_exact(ncol)) {
            dst.copy_from_slice(&src[..w]);
        }
        let du = &mut self.du[..self.n_u * w];
        du.fill(0.0);
        du[u_t0s * w + 1 + j] = 1.0;
        Tangents {
            width: w,
            dx: &self.dx[..nx * w],
            du,
            dx_next: &mut self.dxn[..nx * w],
            dy: &mut self.dy[..self.n_y * w],
        }
    }

    /// After the model's `step_tangents` on [`Condenser::tangents`]: [g | G]_{k+1} from the
    /// step's directions and its defect `d`, and the σ rows of step k with η_k = `eta`.
    pub(crate) fn finish_step(
        &mut self,
        cfg: &NmpcConfig,
        map: &SignalMap,
        (k, j): (usize, usize),
        eta: &[f64],
        d: &[f64],
    ) {
        let n = map.n_loads();
        let n_sel = 2 + n;
        let (nx, ncol) = (self.n_x, self.ncol);
        let w = Self::width(j);
        let next = &mut self.gg[(k + 1) * nx * ncol..(k + 2) * nx * ncol];
        for ((dst, src), dr) in next.chunks_exact_mut(ncol).zip(self.dxn.chunks_exact(w)).zip(d) {
            dst[..w].copy_from_slice(src);
            dst[w..].fill(0.0);
            dst[0] += dr;
        }
        // σ = [T0r, P0, Ts_i]: rows of dy (T0r, q0, Ts_i) and P0 by the product rule, with
        // ∂T0s = e_j. Station form: ∂P0 = p_T0s ∂T0s + p_T0r ∂T0r + p_q0 ∂q0. Supply balance:
        // ∂P0 = c_w Σ_i [qc_i (∂T0s − ∂Ts_i) + (T0s − Ts_i) ∂qc_i].
        let dy = |row: usize| &self.dy[row * w..(row + 1) * w];
        let sig = &mut self.sig[k * n_sel * ncol..(k + 1) * n_sel * ncol];
        sig.fill(0.0);
        sig[..w].copy_from_slice(dy(map.y_t0r));
        for (i, &row) in map.y_ts.iter().enumerate() {
            sig[(2 + i) * ncol..(2 + i) * ncol + w].copy_from_slice(dy(row));
        }
        match cfg.p0_form {
            PowerForm::Station => {
                let pg = p0_grad(cfg.c_w_j_kgk, eta);
                for (c, (&t0r, &q0)) in dy(map.y_t0r).iter().zip(dy(map.y_q0)).enumerate() {
                    sig[ncol + c] = pg[1] * t0r + pg[2] * q0;
                }
                sig[ncol + 1 + j] += pg[0];
            }
            PowerForm::SupplyBalance => {
                let s = cfg.c_w_j_kgk * 1e-6;
                let qc = &eta[eta_qc(n)..eta_len(n)];
                let p0 = &mut sig[ncol..ncol + w];
                for (i, (&ts_row, &qc_row)) in map.y_ts.iter().zip(&map.y_qc).enumerate() {
                    let (a, b) = (-s * qc[i], s * (eta[ETA_T0S] - eta[ETA_TS + i]));
                    for ((p, &dts), &dqc) in p0.iter_mut().zip(dy(ts_row)).zip(dy(qc_row)) {
                        *p += a * dts + b * dqc;
                    }
                }
                sig[ncol + 1 + j] += s * qc.iter().sum::<f64>();
            }
        }
        let sig0 = &mut self.sig0[k * n_sel..(k + 1) * n_sel];
        sig0[0] = eta[ETA_T0R];
        sig0[1] = p0_mw(eta);
        sig0[2..2 + n].copy_from_slice(&eta[ETA_TS..ETA_TS + n]);
    }

    /// Δx_k = g_k + G_k Δv for k = 0..N into `dx` (row-major (N + 1) × n_x).
    pub(crate) fn expand(&self, dv: &[f64], dx: &mut [f64]) {
        for (out, rows) in dx.iter_mut().zip(self.gg.chunks_exact(self.ncol)) {
            *out = rows[0] + rows[1..].iter().zip(dv).map(|(g, v)| g * v).sum::<f64>();
        }
    }
}

/// Fills the condensed QP's values from the sensitivities.
///
/// `v` are the current block values, `last_t0s` the last applied input, `reg` the step
/// regulariser ρ (€/K²).
#[allow(clippy::too_many_arguments)]
pub(crate) fn assemble(
    cfg: &NmpcConfig,
    steps: &StepData,
    cond: &Condenser,
    v: &[f64],
    last_t0s: f64,
    reg: f64,
    qp: &mut CondensedQp,
) {
    let layout = qp.layout;
    let nb = layout.n_blocks;
    let n = layout.n_loads;
    let n_sel = 2 + n;
    let ncol = 1 + nb;
    let nsr = layout.soft_rows_per_step();
    let nss = layout.slacks_per_step();
    let n_steps = layout.n_steps;
    qp.p.nzval.fill(0.0);
    qp.q.fill(0.0);
    qp.constant = 0.0;
    // Economic term (linear).
    for k in 0..n_steps {
        let sig = &cond.sig[k * n_sel * ncol..(k + 1) * n_sel * ncol];
        let w = steps.w_eco[k];
        qp.constant += w * (cond.sig0[k * n_sel + 1] + sig[ncol]);
        for j in 0..nb {
            qp.q[j] += w * sig[ncol + 1 + j];
        }
    }
    // Terminal term, exact in the affine Ts model: c_t Σ (r0 + g Δv)².
    let k = n_steps - 1;
    let sig = &cond.sig[k * n_sel * ncol..(k + 1) * n_sel * ncol];
    let ct = cfg.terminal_weight_eur_per_k2;
    for i in 0..n {
        let row = &sig[(2 + i) * ncol..(3 + i) * ncol];
        let r0 = cond.sig0[k * n_sel + 2 + i] + row[0] - cfg.t_star_c;
        qp.constant += ct * r0 * r0;
        for jj in 0..nb {
            qp.q[jj] += 2.0 * ct * r0 * row[1 + jj];
            for ii in 0..=jj {
                let idx = qp.p_vv_index(ii, jj);
                qp.p.nzval[idx] += 2.0 * ct * row[1 + ii] * row[1 + jj];
            }
        }
    }
    for j in 0..nb {
        let idx = qp.p_vv_index(j, j);
        qp.p.nzval[idx] += reg;
    }
    // Slack penalties: w1 s + w2 s² = ½ (2 w2) s² + w1 s.
    let p_slack0 = qp.p.colptr[nb];
    for k in 0..n_steps {
        for t in 0..nss {
            let (w1, w2) = slack_weights(cfg, t);
            let col = nb + k * nss + t;
            qp.q[col] = w1;
            qp.p.nzval[p_slack0 + (col - nb)] = 2.0 * w2;
        }
    }
    // A values, column by column in the pattern's order.
    let mut idx = 0;
    for j in 0..nb {
        qp.a.nzval[idx] = 1.0;
        qp.a.nzval[idx + 1] = -1.0;
        qp.a.nzval[idx + 2] = 1.0;
        qp.a.nzval[idx + 3] = -1.0;
        idx += 4;
        if j + 1 < nb {
            qp.a.nzval[idx] = -1.0;
            qp.a.nzval[idx + 1] = 1.0;
            idx += 2;
        }
        for k in j * layout.block_steps..n_steps {
            let sig = &cond.sig[k * n_sel * ncol..(k + 1) * n_sel * ncol];
            for r in 0..nsr {
                let (s, lower) = layout.signal_of_soft_row(r);
                let g = sig[s * ncol + 1 + j];
                qp.a.nzval[idx] = if lower { -g } else { g };
                idx += 1;
            }
        }
    }
    for a in &mut qp.a.nzval[idx..] {
        *a = -1.0;
    }
    // b.
    let rate = cfg.dt0s_max_k;
    for j in 0..nb {
        qp.b[2 * j] = cfg.t0s_max_c - v[j];
        qp.b[2 * j + 1] = v[j] - cfg.t0s_min_c;
        let prev = if j == 0 { last_t0s } else { v[j - 1] };
        qp.b[2 * nb + 2 * j] = rate - (v[j] - prev);
        qp.b[2 * nb + 2 * j + 1] = rate + (v[j] - prev);
    }
    for k in 0..n_steps {
        let sig = &cond.sig[k * n_sel * ncol..(k + 1) * n_sel * ncol];
        for r in 0..nsr {
            let (s, lower) = layout.signal_of_soft_row(r);
            let lin = cond.sig0[k * n_sel + s] + sig[s * ncol];
            let (lo, hi) = soft_bounds(cfg, steps.ts_lo_at(k), s);
            qp.b[layout.soft_row0() + k * nsr + r] = if lower { lin - lo } else { hi - lin };
        }
    }
    let sign0 = layout.sign_row0();
    for b in &mut qp.b[sign0..] {
        *b = 0.0;
    }
}

/// Bounds of soft signal s (σ = [T0r, P0 (MW), Ts_1..]); `ts_lo` holds the lower bounds of
/// Ts_1..n at this step.
pub(crate) fn soft_bounds(cfg: &NmpcConfig, ts_lo: &[f64], s: usize) -> (f64, f64) {
    match s {
        0 => (cfg.t0r_min_c, cfg.t0r_max_c),
        1 => (cfg.p0_min_kw * 1e-3, cfg.p0_max_kw * 1e-3),
        _ => (ts_lo[s - 2], cfg.ts_max_c),
    }
}
