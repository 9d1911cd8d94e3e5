//! A primal-dual interior-point method for the working-set QP that uses its structure.
//!
//! The QP is `min ½ζᵀPζ + qᵀζ  s.t.  Aζ <= b` with ζ = [Δv (n_b), slacks]: P is dense on Δv and
//! diagonal on the slacks, and every row of A holds at most one slack (a soft row its own, a
//! sign row its own, a hard row none). The Newton system of an interior-point iteration,
//! `(P + AᵀDA) dζ = r` with D diagonal, then has a diagonal slack block, and eliminating the
//! slacks leaves a dense n_b × n_b system (the Schur complement) whose assembly costs
//! O(rows · n_b²). Clarabel factors the whole sparse KKT system of rows + variables instead,
//! whose size grows with the working set; on a network of hundreds of loads near their bounds
//! that factorisation is most of a QP.
//!
//! The iteration is Mehrotra's predictor-corrector from the starting point of CVXOPT's
//! `coneqp` (the least-squares point, shifted into the interior), with step lengths 0.99 of
//! the way to the boundary. It stops when the primal and dual residuals and the
//! complementarity `wᵀz` are below [`FEAS_TOL`] and [`GAP_TOL`] relative to the data, the
//! tolerances of clarabel's defaults; it reports a failure (and the caller solves the same QP
//! with clarabel) when it does not get there within [`MAX_ITERATIONS`], or the elimination
//! meets a pivot that is not positive even with a small multiple of the identity added.
//!
//! Near the solution the weights z/w of the rows span many decades and the Schur complement
//! loses digits, so every Newton direction is checked against the first block of the unreduced
//! system, `P dζ + Aᵀdz = −r_d`, with the exact products, and refined with the same factor
//! while that reduces its residual.
//!
//! The Schur complement is assembled without the cancellation of `D − D²a²/(…)` that the
//! textbook elimination suffers when D grows large near the solution: for slack t with rows
//! R_t, `P_tt + Σ_{k∈R_t} D_k a_k²` is summed without row r for row r's diagonal weight.

use clarabel::algebra::CscMatrix;
use faer::{MatMut, MatRef};

use super::CscQp;
use crate::cholesky::Cholesky;

/// Interior-point iterations before the solve is given up.
pub(crate) const MAX_ITERATIONS: usize = 100;
/// Relative tolerance on the primal and dual residuals.
pub(crate) const FEAS_TOL: f64 = 1e-8;
/// Relative tolerance on the complementarity wᵀz (relative to max(1, |objective|)).
pub(crate) const GAP_TOL: f64 = 1e-8;
/// Refinement steps of a Newton direction at most.
const MAX_REFINEMENTS: usize = 3;
/// Fraction of the step to the boundary of the positive orthant taken.
const STEP_FRACTION: f64 = 0.99;

/// Why a structured solve ended without a solution.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum StructuredFailure {
    /// The data is not of the structure (a row with two slacks, P not diagonal on the slacks).
    Structure,
    /// No convergence within [`MAX_ITERATIONS`], a system that is not positive definite or a
    /// non-finite iterate.
    NotConverged,
    /// The time limit was reached.
    TimeLimit,
}

/// The QP `min ½ζᵀPζ + qᵀζ  s.t.  Aζ <= b` of a [`CscQp`] as the method sees it: its first `nb`
/// columns dense.
#[derive(Debug, Clone, Copy)]
pub(crate) struct QpData<'a> {
    pub(crate) nb: usize,
    /// P, upper triangle.
    pub(crate) p: &'a CscMatrix<f64>,
    pub(crate) a: &'a CscMatrix<f64>,
    pub(crate) q: &'a [f64],
    pub(crate) b: &'a [f64],
}

impl QpData<'_> {
    fn n(&self) -> usize {
        self.q.len()
    }
    fn m(&self) -> usize {
        self.b.len()
    }
}

impl CscQp {
    /// The structured method's view, with `nb` dense leading columns.
    pub(crate) fn data(&self, nb: usize) -> QpData<'_> {
        QpData { nb, p: &self.p, a: &self.a, q: &self.q, b: &self.b }
    }
}

const NONE: usize = usize::MAX;

/// The structured interior-point solver: index maps of one sparsity pattern, and buffers.
#[derive(Debug, Clone, Default)]
pub(crate) struct StructuredIp {
    nb: usize,
    n: usize,
    m: usize,
    /// Row r's Δv entries: `rv_start[r]..rv_start[r + 1]` into `rv_col` / `rv_idx` (index into
    /// `a_nz`).
    rv_start: Vec<usize>,
    rv_col: Vec<usize>,
    rv_idx: Vec<usize>,
    /// Row r's slack (`NONE` without) and its entry in `a_nz`.
    rs_slack: Vec<usize>,
    rs_idx: Vec<usize>,
    /// Slack t's rows: `sr_start[t]..sr_start[t + 1]` into `sr_row` / `sr_idx`.
    sr_start: Vec<usize>,
    sr_row: Vec<usize>,
    sr_idx: Vec<usize>,
    /// Index of P(t, t) in `p_nz` for slack t (`NONE`: zero).
    p_diag: Vec<usize>,
    /// The values behind `rv_idx`, `rs_idx` and `sr_idx`, gathered once per solve.
    rv_val: Vec<f64>,
    rs_val: Vec<f64>,
    sr_val: Vec<f64>,
    /// Per row: the weight of g gᵀ in the Schur complement (g the row's Δv part).
    omega: Vec<f64>,
    /// The pattern the maps were built for.
    seen_a_colptr: Vec<usize>,
    seen_a_rowval: Vec<usize>,
    seen_p_colptr: Vec<usize>,
    seen_p_rowval: Vec<usize>,
    /// Iterate: variables, row slacks b − Aζ, multipliers.
    pub(crate) x: Vec<f64>,
    pub(crate) w: Vec<f64>,
    pub(crate) z: Vec<f64>,
    d: Vec<f64>,
    rp: Vec<f64>,
    rd: Vec<f64>,
    rc: Vec<f64>,
    t: Vec<f64>,
    rhs: Vec<f64>,
    dx: Vec<f64>,
    dw: Vec<f64>,
    dz: Vec<f64>,
    adx: Vec<f64>,
    dw_aff: Vec<f64>,
    dz_aff: Vec<f64>,
    /// The refinement's residual and the direction before a refinement step.
    res: Vec<f64>,
    dx_prev: Vec<f64>,
    dw_prev: Vec<f64>,
    dz_prev: Vec<f64>,
    /// Per slack: the diagonal of the eliminated block and its coupling to Δv (n_b each).
    ss: Vec<f64>,
    vs: Vec<f64>,
    /// The Schur complement (n_b × n_b, row-major) and its Cholesky factor (lower triangle),
    /// and the factorisation's scratch.
    schur: Vec<f64>,
    schur_copy: Vec<f64>,
    chol: Cholesky,
    /// Interior-point iterations of the last solve.
    pub(crate) iterations: usize,
}

impl StructuredIp {
    /// Prepares the index maps for the pattern of `qp` (kept while the pattern is the same).
    fn prepare(&mut self, qp: &QpData<'_>) -> Result<(), StructuredFailure> {
        let same = self.seen_a_colptr == qp.a.colptr
            && self.seen_a_rowval == qp.a.rowval
            && self.seen_p_colptr == qp.p.colptr
            && self.seen_p_rowval == qp.p.rowval
            && self.nb == qp.nb;
        if same && self.n == qp.n() && self.m == qp.m() {
            return Ok(());
        }
        let (nb, n, m) = (qp.nb, qp.n(), qp.m());
        if qp.a.colptr.len() != n + 1 || qp.p.colptr.len() != n + 1 || nb > n {
            return Err(StructuredFailure::Structure);
        }
        let ns = n - nb;
        // P: every slack column holds at most its diagonal.
        let mut p_diag = vec![NONE; ns];
        for j in nb..n {
            for idx in qp.p.colptr[j]..qp.p.colptr[j + 1] {
                if qp.p.rowval[idx] != j {
                    return Err(StructuredFailure::Structure);
                }
                p_diag[j - nb] = idx;
            }
        }
        for j in 0..nb {
            for idx in qp.p.colptr[j]..qp.p.colptr[j + 1] {
                if qp.p.rowval[idx] > j {
                    return Err(StructuredFailure::Structure);
                }
            }
        }
        // A by rows: Δv entries, and at most one slack per row.
        let mut count = vec![0usize; m + 1];
        let mut rs_slack = vec![NONE; m];
        let mut rs_idx = vec![NONE; m];
        for j in 0..n {
            for idx in qp.a.colptr[j]..qp.a.colptr[j + 1] {
                let r = qp.a.rowval[idx];
                if r >= m {
                    return Err(StructuredFailure::Structure);
                }
                if j < nb {
                    count[r + 1] += 1;
                } else if rs_slack[r] != NONE {
                    return Err(StructuredFailure::Structure);
                } else {
                    rs_slack[r] = j - nb;
                    rs_idx[r] = idx;
                }
            }
        }
        for r in 0..m {
            count[r + 1] += count[r];
        }
        let rv_start = count;
        let mut fill = rv_start.clone();
        let nnz = rv_start[m];
        let (mut rv_col, mut rv_idx) = (vec![0; nnz], vec![0; nnz]);
        for j in 0..nb {
            for idx in qp.a.colptr[j]..qp.a.colptr[j + 1] {
                let r = qp.a.rowval[idx];
                rv_col[fill[r]] = j;
                rv_idx[fill[r]] = idx;
                fill[r] += 1;
            }
        }
        let mut sr_start = vec![0usize; ns + 1];
        let (mut sr_row, mut sr_idx) = (Vec::new(), Vec::new());
        for t in 0..ns {
            let j = nb + t;
            for idx in qp.a.colptr[j]..qp.a.colptr[j + 1] {
                sr_row.push(qp.a.rowval[idx]);
                sr_idx.push(idx);
            }
            sr_start[t + 1] = sr_row.len();
        }
        let sr_len = sr_row.len();
        *self = StructuredIp {
            nb,
            n,
            m,
            rv_start,
            rv_col,
            rv_idx,
            rs_slack,
            rs_idx,
            sr_start,
            sr_row,
            sr_idx,
            p_diag,
            rv_val: vec![0.0; nnz],
            rs_val: vec![0.0; m],
            sr_val: vec![0.0; sr_len],
            omega: vec![0.0; m],
            seen_a_colptr: qp.a.colptr.to_vec(),
            seen_a_rowval: qp.a.rowval.to_vec(),
            seen_p_colptr: qp.p.colptr.to_vec(),
            seen_p_rowval: qp.p.rowval.to_vec(),
            x: vec![0.0; n],
            w: vec![0.0; m],
            z: vec![0.0; m],
            d: vec![0.0; m],
            rp: vec![0.0; m],
            rd: vec![0.0; n],
            rc: vec![0.0; m],
            t: vec![0.0; m],
            rhs: vec![0.0; n],
            dx: vec![0.0; n],
            dw: vec![0.0; m],
            dz: vec![0.0; m],
            adx: vec![0.0; m],
            dw_aff: vec![0.0; m],
            dz_aff: vec![0.0; m],
            res: vec![0.0; n],
            dx_prev: vec![0.0; n],
            dw_prev: vec![0.0; m],
            dz_prev: vec![0.0; m],
            ss: vec![0.0; ns],
            vs: vec![0.0; ns * nb],
            schur: vec![0.0; nb * nb],
            schur_copy: vec![0.0; nb * nb],
            chol: Cholesky::new(nb, 1),
            iterations: 0,
        };
        Ok(())
    }

    /// Gathers the values of A for the row-wise maps.
    fn gather(&mut self, a_nz: &[f64]) {
        for (v, &idx) in self.rv_val.iter_mut().zip(&self.rv_idx) {
            *v = a_nz[idx];
        }
        for (v, &idx) in self.rs_val.iter_mut().zip(&self.rs_idx) {
            *v = if idx == NONE { 0.0 } else { a_nz[idx] };
        }
        for (v, &idx) in self.sr_val.iter_mut().zip(&self.sr_idx) {
            *v = a_nz[idx];
        }
    }

    /// out = Aζ (from the gathered values).
    fn a_times(&self, x: &[f64], out: &mut [f64]) {
        let (xv, xs) = x.split_at(self.nb);
        for (r, o) in out.iter_mut().enumerate() {
            let es = self.rv_start[r]..self.rv_start[r + 1];
            let mut s = 0.0;
            for (&v, &c) in self.rv_val[es.clone()].iter().zip(&self.rv_col[es]) {
                s += v * xv[c];
            }
            let t = self.rs_slack[r];
            if t != NONE {
                s += self.rs_val[r] * xs[t];
            }
            *o = s;
        }
    }

    /// out += Aᵀy.
    fn at_times_add(&self, qp: &QpData<'_>, y: &[f64], out: &mut [f64]) {
        for (j, o) in out.iter_mut().enumerate() {
            let mut s = 0.0;
            for idx in qp.a.colptr[j]..qp.a.colptr[j + 1] {
                s += qp.a.nzval[idx] * y[qp.a.rowval[idx]];
            }
            *o += s;
        }
    }

    /// out = Pζ (P symmetric from its upper triangle).
    fn p_times(qp: &QpData<'_>, x: &[f64], out: &mut [f64]) {
        out.fill(0.0);
        for j in 0..qp.n() {
            for idx in qp.p.colptr[j]..qp.p.colptr[j + 1] {
                let i = qp.p.rowval[idx];
                out[i] += qp.p.nzval[idx] * x[j];
                if i != j {
                    out[j] += qp.p.nzval[idx] * x[i];
                }
            }
        }
    }

    /// Assembles and factors the Schur complement of `P + AᵀDA` for the weights `self.d`, and
    /// the eliminated slack block (`ss`, `vs`). False when it is not positive definite.
    fn factor(&mut self, qp: &QpData<'_>) -> bool {
        let nb = self.nb;
        // Each row's weight of g gᵀ: D for a row without a slack; for a slack's row r,
        // D_r (P_tt + Σ_{k≠r} D_k a_k²) / ss_t (module doc). The cross terms of two rows of
        // one slack, −(D_r a_r)(D_k a_k)/ss_t (g_r g_kᵀ + g_k g_rᵀ), are added below.
        self.omega.copy_from_slice(&self.d);
        for t in 0..self.ss.len() {
            let p_tt = match self.p_diag[t] {
                NONE => 0.0,
                idx => qp.p.nzval[idx],
            };
            let rows = self.sr_start[t]..self.sr_start[t + 1];
            let mut ss = p_tt;
            for k in rows.clone() {
                let a = self.sr_val[k];
                ss += self.d[self.sr_row[k]] * a * a;
            }
            self.ss[t] = ss;
            if !(ss > 0.0 && ss.is_finite()) {
                return false;
            }
            let vs = &mut self.vs[t * nb..(t + 1) * nb];
            vs.fill(0.0);
            for k in rows.clone() {
                let r = self.sr_row[k];
                let es = self.rv_start[r]..self.rv_start[r + 1];
                if es.is_empty() {
                    continue;
                }
                let da = self.d[r] * self.sr_val[k];
                for (&v, &c) in self.rv_val[es.clone()].iter().zip(&self.rv_col[es]) {
                    vs[c] += da * v;
                }
                let mut rest = p_tt;
                for k2 in rows.clone() {
                    if k2 != k {
                        let a = self.sr_val[k2];
                        rest += self.d[self.sr_row[k2]] * a * a;
                    }
                }
                self.omega[r] = self.d[r] * rest / ss;
            }
        }
        let s = &mut self.schur;
        s.fill(0.0);
        for j in 0..nb {
            for idx in qp.p.colptr[j]..qp.p.colptr[j + 1] {
                // Upper triangle: row index <= column index.
                s[qp.p.rowval[idx] * nb + j] += qp.p.nzval[idx];
            }
        }
        // Σ_r ω_r g_r g_rᵀ, upper triangle (the columns of a row ascend).
        for r in 0..self.m {
            let es = self.rv_start[r]..self.rv_start[r + 1];
            let (vals, cols) = (&self.rv_val[es.clone()], &self.rv_col[es]);
            let w = self.omega[r];
            for (i1, (&v1, &c1)) in vals.iter().zip(cols).enumerate() {
                let wv = w * v1;
                let row = &mut s[c1 * nb..(c1 + 1) * nb];
                for (&v2, &c2) in vals[i1..].iter().zip(&cols[i1..]) {
                    row[c2] += wv * v2;
                }
            }
        }
        // Cross terms of slacks with two or more rows that touch Δv.
        for t in 0..self.ss.len() {
            let rows = self.sr_start[t]..self.sr_start[t + 1];
            let with_dv = rows
                .clone()
                .filter(|&k| {
                    let r = self.sr_row[k];
                    self.rv_start[r + 1] > self.rv_start[r]
                })
                .count();
            if with_dv < 2 {
                continue;
            }
            for k1 in rows.clone() {
                let r1 = self.sr_row[k1];
                for k2 in rows.clone() {
                    let r2 = self.sr_row[k2];
                    if k2 == k1 {
                        continue;
                    }
                    let e1s = self.rv_start[r1]..self.rv_start[r1 + 1];
                    let e2s = self.rv_start[r2]..self.rv_start[r2 + 1];
                    if e1s.is_empty() || e2s.is_empty() {
                        continue;
                    }
                    let weight = -(self.d[r1] * self.sr_val[k1]) * (self.d[r2] * self.sr_val[k2])
                        / self.ss[t];
                    for e1 in e1s {
                        let (c1, v1) = (self.rv_col[e1], self.rv_val[e1] * weight);
                        for e2 in e2s.clone() {
                            let c2 = self.rv_col[e2];
                            if c1 <= c2 {
                                s[c1 * nb + c2] += v1 * self.rv_val[e2];
                            }
                        }
                    }
                }
            }
        }
        // Mirror the upper triangle into the lower one, which the factorisation reads.
        for i in 0..nb {
            for j in 0..i {
                s[i * nb + j] = s[j * nb + i];
            }
        }
        self.schur_copy.copy_from_slice(&self.schur);
        if self.chol.factor(MatMut::from_row_major_slice_mut(&mut self.schur, nb, nb)) {
            return true;
        }
        // Not positive definite in floating point (weights of many decades): a small multiple
        // of the identity, growing until the factorisation succeeds; the refinement of each
        // direction works with the exact products.
        let max_diag = (0..nb).fold(0.0_f64, |a, i| a.max(self.schur_copy[i * nb + i].abs()));
        for k in 0..4 {
            let delta = max_diag * 1e-14 * 100f64.powi(k);
            self.schur.copy_from_slice(&self.schur_copy);
            for i in 0..nb {
                self.schur[i * nb + i] += delta;
            }
            if self.chol.factor(MatMut::from_row_major_slice_mut(&mut self.schur, nb, nb)) {
                return true;
            }
        }
        false
    }

    /// Solves `(P + AᵀDA) dx = rhs` with the factored system (`rhs` is overwritten).
    fn solve_normal(&mut self) {
        let (nb, ns) = (self.nb, self.ss.len());
        let (rv, rs) = self.rhs.split_at_mut(nb);
        for t in 0..ns {
            let f = rs[t] / self.ss[t];
            let vs = &self.vs[t * nb..(t + 1) * nb];
            for (r, &v) in rv.iter_mut().zip(vs) {
                *r -= v * f;
            }
        }
        let l = MatRef::from_row_major_slice(&self.schur, nb, nb);
        self.chol.solve(l, MatMut::from_column_major_slice_mut(rv, nb, 1));
        self.dx[..nb].copy_from_slice(rv);
        for t in 0..ns {
            let vs = &self.vs[t * nb..(t + 1) * nb];
            let dot: f64 = vs.iter().zip(rv.iter()).map(|(a, b)| a * b).sum();
            self.dx[nb + t] = (rs[t] - dot) / self.ss[t];
        }
    }

    /// The direction (dx, dw, dz) for the complementarity target `rc` (w∘z − target).
    fn direction(&mut self, qp: &QpData<'_>, tol: f64) {
        for r in 0..self.m {
            self.t[r] = self.d[r] * self.rp[r] - self.rc[r] / self.w[r];
        }
        for (o, &v) in self.rhs.iter_mut().zip(&self.rd) {
            *o = -v;
        }
        let mut neg_t = std::mem::take(&mut self.t);
        neg_t.iter_mut().for_each(|v| *v = -*v);
        let mut rhs = std::mem::take(&mut self.rhs);
        self.at_times_add(qp, &neg_t, &mut rhs);
        self.rhs = rhs;
        self.t = neg_t;
        self.solve_normal();
        self.complete_direction();
        // Iterative refinement: near the solution the weights z/w span many decades and the
        // Schur complement loses digits; the first block of the Newton system,
        // P dx + Aᵀdz = −r_d, is checked with the exact products and its residual (which equals
        // (P + AᵀDA) dx − rhs) is solved for again with the same factor while that helps.
        let mut norm = self.newton_residual(qp);
        for _ in 0..MAX_REFINEMENTS {
            if norm <= tol {
                break;
            }
            for (o, &v) in self.rhs.iter_mut().zip(&self.res) {
                *o = -v;
            }
            self.dx_prev.copy_from_slice(&self.dx);
            self.solve_normal();
            for (dx, &prev) in self.dx.iter_mut().zip(&self.dx_prev) {
                *dx += prev;
            }
            self.dw_prev.copy_from_slice(&self.dw);
            self.dz_prev.copy_from_slice(&self.dz);
            self.complete_direction();
            let refined = self.newton_residual(qp);
            if refined < norm {
                norm = refined;
            } else {
                self.dx.copy_from_slice(&self.dx_prev);
                self.dw.copy_from_slice(&self.dw_prev);
                self.dz.copy_from_slice(&self.dz_prev);
                break;
            }
        }
    }

    /// dw and dz from dx (the Newton system's second and third blocks).
    fn complete_direction(&mut self) {
        let mut adx = std::mem::take(&mut self.adx);
        self.a_times(&self.dx, &mut adx);
        for r in 0..self.m {
            self.dw[r] = -self.rp[r] - adx[r];
            self.dz[r] = (-self.rc[r] - self.z[r] * self.dw[r]) / self.w[r];
        }
        self.adx = adx;
    }

    /// `res = P dx + Aᵀdz + r_d`, the residual of the Newton system's first block; returns its
    /// ∞-norm.
    fn newton_residual(&mut self, qp: &QpData<'_>) -> f64 {
        let mut res = std::mem::take(&mut self.res);
        Self::p_times(qp, &self.dx, &mut res);
        for (o, &v) in res.iter_mut().zip(&self.rd) {
            *o += v;
        }
        self.at_times_add(qp, &self.dz, &mut res);
        let norm = res.iter().fold(0.0_f64, |a, v| a.max(v.abs()));
        self.res = res;
        if norm.is_nan() { f64::INFINITY } else { norm }
    }

    /// Residuals r_p = Aζ + w − b, r_d = Pζ + q + Aᵀz at the iterate; returns their ∞-norms
    /// and the objective ½ζᵀPζ + qᵀζ.
    fn residuals(&mut self, qp: &QpData<'_>) -> (f64, f64, f64) {
        let mut rp = std::mem::take(&mut self.rp);
        self.a_times(&self.x, &mut rp);
        let mut rp_max = 0.0_f64;
        for r in 0..self.m {
            rp[r] += self.w[r] - qp.b[r];
            rp_max = rp_max.max(rp[r].abs());
        }
        self.rp = rp;
        let mut rd = std::mem::take(&mut self.rd);
        Self::p_times(qp, &self.x, &mut rd);
        let objective: f64 =
            self.x.iter().zip(&rd).zip(qp.q).map(|((x, p), q)| x * (0.5 * p + q)).sum();
        for (o, &qi) in rd.iter_mut().zip(qp.q) {
            *o += qi;
        }
        self.at_times_add(qp, &self.z, &mut rd);
        let rd_max = rd.iter().fold(0.0_f64, |a, v| a.max(v.abs()));
        self.rd = rd;
        (rp_max, rd_max, objective)
    }

    /// Solves the QP from CVXOPT's starting point. On success the solution is in `x`, the
    /// multipliers in `z` (KKT: Pζ + q + Aᵀz = 0, z >= 0, z ∘ (b − Aζ) = 0).
    pub(crate) fn solve(
        &mut self,
        qp: &QpData<'_>,
        deadline: Option<std::time::Instant>,
    ) -> Result<(), StructuredFailure> {
        self.prepare(qp)?;
        self.gather(&qp.a.nzval);
        self.iterations = 0;
        let m = self.m;
        let inf = |v: &[f64]| v.iter().fold(0.0_f64, |a, x| a.max(x.abs()));
        let (b_inf, q_inf) = (inf(qp.b), inf(qp.q));
        // A direction's first-block residual below this needs no refinement.
        let refine_tol = 1e-3 * FEAS_TOL * (1.0 + q_inf);
        // Starting point: (P + AᵀA) ζ = Aᵀb − q, w̃ = b − Aζ, z̃ = −w̃, each shifted into the
        // interior (CVXOPT's coneqp).
        self.d.fill(1.0);
        if !self.factor(qp) {
            return Err(StructuredFailure::NotConverged);
        }
        let mut rhs = std::mem::take(&mut self.rhs);
        for (o, &qi) in rhs.iter_mut().zip(qp.q) {
            *o = -qi;
        }
        self.at_times_add(qp, qp.b, &mut rhs);
        self.rhs = rhs;
        self.solve_normal();
        self.x.copy_from_slice(&self.dx);
        let mut w = std::mem::take(&mut self.w);
        self.a_times(&self.x, &mut w);
        for (wr, &br) in w.iter_mut().zip(qp.b) {
            *wr = br - *wr;
        }
        self.w = w;
        for r in 0..m {
            self.z[r] = -self.w[r];
        }
        for v in [&mut self.w, &mut self.z] {
            let most_negative = v.iter().fold(f64::INFINITY, |a, &x| a.min(x));
            if m > 0 && most_negative >= 0.0 {
                // Strictly inside already when positive; a zero gets the same shift as CVXOPT.
                if most_negative == 0.0 {
                    v.iter_mut().for_each(|x| *x += 1.0);
                }
            } else if m > 0 {
                let shift = 1.0 - most_negative;
                v.iter_mut().for_each(|x| *x += shift);
            }
        }
        loop {
            if deadline.is_some_and(|d| std::time::Instant::now() >= d) {
                return Err(StructuredFailure::TimeLimit);
            }
            let (rp_inf, rd_inf, objective) = self.residuals(qp);
            let gap: f64 = self.w.iter().zip(&self.z).map(|(a, b)| a * b).sum();
            if !(gap.is_finite() && rp_inf.is_finite() && rd_inf.is_finite()) {
                return Err(StructuredFailure::NotConverged);
            }
            if rp_inf <= FEAS_TOL * (1.0 + b_inf)
                && rd_inf <= FEAS_TOL * (1.0 + q_inf)
                && gap <= GAP_TOL * objective.abs().max(1.0)
            {
                return Ok(());
            }
            if self.iterations >= MAX_ITERATIONS {
                return Err(StructuredFailure::NotConverged);
            }
            self.iterations += 1;
            let mu = if m > 0 { gap / m as f64 } else { 0.0 };
            for r in 0..m {
                self.d[r] = self.z[r] / self.w[r];
            }
            if !self.factor(qp) {
                return Err(StructuredFailure::NotConverged);
            }
            // Predictor (affine scaling).
            for r in 0..m {
                self.rc[r] = self.w[r] * self.z[r];
            }
            self.direction(qp, refine_tol);
            let alpha_aff = self.step_to_boundary().min(1.0);
            let mut mu_aff = 0.0;
            for r in 0..m {
                mu_aff +=
                    (self.w[r] + alpha_aff * self.dw[r]) * (self.z[r] + alpha_aff * self.dz[r]);
            }
            let sigma =
                if mu > 0.0 { (mu_aff / m as f64 / mu).clamp(0.0, 1.0).powi(3) } else { 0.0 };
            self.dw_aff.copy_from_slice(&self.dw);
            self.dz_aff.copy_from_slice(&self.dz);
            // Corrector, with the centring term.
            for r in 0..m {
                self.rc[r] = self.w[r] * self.z[r] + self.dw_aff[r] * self.dz_aff[r] - sigma * mu;
            }
            self.direction(qp, refine_tol);
            let alpha = (STEP_FRACTION * self.step_to_boundary()).min(1.0);
            for (x, dx) in self.x.iter_mut().zip(&self.dx) {
                *x += alpha * dx;
            }
            for r in 0..m {
                self.w[r] += alpha * self.dw[r];
                self.z[r] += alpha * self.dz[r];
            }
        }
    }

    /// The largest α with w + α dw >= 0 and z + α dz >= 0 (at most 1 / STEP_FRACTION, so
    /// that the corrector's fraction of it can still be a full step).
    fn step_to_boundary(&self) -> f64 {
        let mut alpha = 1.0 / STEP_FRACTION;
        for r in 0..self.m {
            if self.dw[r] < 0.0 {
                alpha = alpha.min(-self.w[r] / self.dw[r]);
            }
            if self.dz[r] < 0.0 {
                alpha = alpha.min(-self.z[r] / self.dz[r]);
            }
        }
        alpha
    }
}

#[cfg(test)]
mod tests;
