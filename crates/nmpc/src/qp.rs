//! The condensed QP's data in clarabel's form and the clarabel solver kept between SQP
//! iterations and solves.
//!
//! Clarabel solves `min ½ ζᵀPζ + qᵀζ  s.t.  Aζ + s = b, s ∈ K`; here every row is in the
//! nonnegative cone, i.e. `Aζ <= b`. Variables ζ = [Δv (n_b blocks), slacks (N (2 + n))];
//! rows, in order:
//!
//! - hard bounds, two per block: `Δv_j <= T0s_max − v_j`, `−Δv_j <= v_j − T0s_min`;
//! - hard rate limits, two per block: `±(Δv_j − Δv_{j−1}) <= ΔT_max ∓ (v_j − v_{j−1})`, with
//!   `v_{−1}` the last applied input (a constant);
//! - soft bounds, 4 + 2n per step: T0r low/high, P0 low/high, Ts_i low (n), Ts_i high (n),
//!   each `∓σ_g Δv − s <= ±(σ_lin − bound)`;
//! - slack signs, one per slack: `−s <= 0`.
//!
//! The sparsity pattern depends only on (N, N_b, n): Δv_j enters the soft rows of the steps
//! k >= j N_b (causality), each slack its one or two soft rows and its sign row. The pattern is
//! built once; the values are refilled in place every SQP iteration and passed to clarabel's
//! `update_P`/`update_q`/`update_A`/`update_b` (presolve off, structural zeros kept, so
//! `is_data_update_allowed()` holds; the equilibration computed at the first build is reused).

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT,
    SolverStatus,
};

/// Sizes and index maps of the condensed QP.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct QpLayout {
    pub(crate) n_steps: usize,
    pub(crate) block_steps: usize,
    pub(crate) n_blocks: usize,
    pub(crate) n_loads: usize,
}

impl QpLayout {
    /// Soft rows per step: T0r lo/hi, P0 lo/hi, Ts lo (n), Ts hi (n).
    pub(crate) fn soft_rows_per_step(&self) -> usize {
        4 + 2 * self.n_loads
    }
    /// Slacks per step: T0r, P0, Ts_i (n). A signal's lower and upper bound share one slack:
    /// with min <= max at most one side is violated, so this equals separate slacks.
    pub(crate) fn slacks_per_step(&self) -> usize {
        2 + self.n_loads
    }
    pub(crate) fn n_slacks(&self) -> usize {
        self.n_steps * self.slacks_per_step()
    }
    pub(crate) fn n_var(&self) -> usize {
        self.n_blocks + self.n_slacks()
    }
    pub(crate) fn n_hard_rows(&self) -> usize {
        4 * self.n_blocks
    }
    pub(crate) fn soft_row0(&self) -> usize {
        self.n_hard_rows()
    }
    pub(crate) fn sign_row0(&self) -> usize {
        self.soft_row0() + self.n_steps * self.soft_rows_per_step()
    }
    pub(crate) fn n_con(&self) -> usize {
        self.sign_row0() + self.n_slacks()
    }
    /// The slack used by soft row r of a step.
    pub(crate) fn slack_of_soft_row(&self, r: usize) -> usize {
        match r {
            0 | 1 => 0,
            2 | 3 => 1,
            _ => 2 + (r - 4) % self.n_loads,
        }
    }
    /// The soft signal (index into σ = [T0r, P0, Ts_1..]) of soft row r, and whether the row
    /// is a lower bound.
    pub(crate) fn signal_of_soft_row(&self, r: usize) -> (usize, bool) {
        let n = self.n_loads;
        match r {
            0 => (0, true),
            1 => (0, false),
            2 => (1, true),
            3 => (1, false),
            _ if r < 4 + n => (2 + (r - 4), true),
            _ => (2 + (r - 4 - n), false),
        }
    }
}

/// The condensed QP `min ½ζᵀPζ + qᵀζ + c  s.t.  Aζ <= b` with fixed sparsity.
#[derive(Debug, Clone)]
pub(crate) struct CondensedQp {
    pub(crate) layout: QpLayout,
    /// P, upper triangle, CSC.
    pub(crate) p_colptr: Vec<usize>,
    pub(crate) p_rowval: Vec<usize>,
    pub(crate) p_nz: Vec<f64>,
    /// A, CSC.
    pub(crate) a_colptr: Vec<usize>,
    pub(crate) a_rowval: Vec<usize>,
    pub(crate) a_nz: Vec<f64>,
    pub(crate) q: Vec<f64>,
    pub(crate) b: Vec<f64>,
    /// Constant of the objective model (value of the model at ζ = 0 with zero slacks).
    pub(crate) constant: f64,
}

impl CondensedQp {
    /// Builds the sparsity pattern; values are zero.
    pub(crate) fn new(layout: QpLayout) -> CondensedQp {
        let nb = layout.n_blocks;
        let nsr = layout.soft_rows_per_step();
        let nss = layout.slacks_per_step();
        // P: dense upper triangle on Δv, diagonal on the slacks.
        let mut p_colptr = vec![0];
        let mut p_rowval = Vec::new();
        for j in 0..nb {
            p_rowval.extend(0..=j);
            p_colptr.push(p_rowval.len());
        }
        for t in 0..layout.n_slacks() {
            p_rowval.push(nb + t);
            p_colptr.push(p_rowval.len());
        }
        // A: see the module doc for the row order.
        let mut a_colptr = vec![0];
        let mut a_rowval = Vec::new();
        for j in 0..nb {
            a_rowval.extend([2 * j, 2 * j + 1, 2 * nb + 2 * j, 2 * nb + 2 * j + 1]);
            if j + 1 < nb {
                a_rowval.extend([2 * nb + 2 * j + 2, 2 * nb + 2 * j + 3]);
            }
            for k in j * layout.block_steps..layout.n_steps {
                a_rowval.extend((0..nsr).map(|r| layout.soft_row0() + k * nsr + r));
            }
            a_colptr.push(a_rowval.len());
        }
        for k in 0..layout.n_steps {
            for t in 0..nss {
                for r in 0..nsr {
                    if layout.slack_of_soft_row(r) == t {
                        a_rowval.push(layout.soft_row0() + k * nsr + r);
                    }
                }
                a_rowval.push(layout.sign_row0() + k * nss + t);
                a_colptr.push(a_rowval.len());
            }
        }
        let p_nnz = p_rowval.len();
        let a_nnz = a_rowval.len();
        CondensedQp {
            layout,
            p_colptr,
            p_rowval,
            p_nz: vec![0.0; p_nnz],
            a_colptr,
            a_rowval,
            a_nz: vec![0.0; a_nnz],
            q: vec![0.0; layout.n_var()],
            b: vec![0.0; layout.n_con()],
            constant: 0.0,
        }
    }

    /// Index of P(i, j), i <= j <= n_b, in `p_nz` for the Δv block.
    pub(crate) fn p_vv_index(&self, i: usize, j: usize) -> usize {
        debug_assert!(i <= j && j < self.layout.n_blocks);
        self.p_colptr[j] + i
    }

    /// The objective model ½ζᵀPζ + qᵀζ + c at ζ.
    pub(crate) fn model_value(&self, zeta: &[f64]) -> f64 {
        let mut v = self.constant;
        for (j, &zj) in zeta.iter().enumerate() {
            v += self.q[j] * zj;
            for idx in self.p_colptr[j]..self.p_colptr[j + 1] {
                let i = self.p_rowval[idx];
                let w = self.p_nz[idx] * zeta[i] * zj;
                v += if i == j { 0.5 * w } else { w };
            }
        }
        v
    }

    /// r = Pζ + q + Aᵀz (the QP's stationarity residual at ζ with multipliers z).
    pub(crate) fn stationarity(&self, zeta: &[f64], z: &[f64], out: &mut [f64]) {
        out.copy_from_slice(&self.q);
        for j in 0..zeta.len() {
            for idx in self.p_colptr[j]..self.p_colptr[j + 1] {
                let i = self.p_rowval[idx];
                out[i] += self.p_nz[idx] * zeta[j];
                if i != j {
                    out[j] += self.p_nz[idx] * zeta[i];
                }
            }
            for idx in self.a_colptr[j]..self.a_colptr[j + 1] {
                out[j] += self.a_nz[idx] * z[self.a_rowval[idx]];
            }
        }
    }

    /// out = b − Aζ (the row slacks, >= 0 when feasible).
    pub(crate) fn row_slack(&self, zeta: &[f64], out: &mut [f64]) {
        out.copy_from_slice(&self.b);
        for (j, &zj) in zeta.iter().enumerate() {
            for idx in self.a_colptr[j]..self.a_colptr[j + 1] {
                out[self.a_rowval[idx]] -= self.a_nz[idx] * zj;
            }
        }
    }
}

/// Outcome of one QP solve.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum QpOutcome {
    /// Solved (or solved to reduced accuracy); the solution is in [`QpSolver::x`]/[`QpSolver::z`].
    Solved,
    /// Primal infeasible (cannot happen with a feasible hard set; reported, never panicked).
    Infeasible,
    /// Time limit of the solve reached.
    TimeLimit,
    /// Any other failure.
    Failed,
}

/// The clarabel solver of one QP structure, created at the first solve and updated in place.
pub(crate) struct QpSolver {
    solver: Option<DefaultSolver<f64>>,
    settings: DefaultSettings<f64>,
    /// Number of times the clarabel solver object was built (1 in normal operation).
    pub(crate) builds: usize,
    /// Interior-point iterations summed over all solves.
    pub(crate) ip_iterations: usize,
}

impl std::fmt::Debug for QpSolver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("QpSolver")
            .field("built", &self.solver.is_some())
            .field("builds", &self.builds)
            .finish()
    }
}

impl QpSolver {
    pub(crate) fn new() -> QpSolver {
        let settings = DefaultSettingsBuilder::default()
            .verbose(false)
            .presolve_enable(false)
            .input_sparse_dropzeros(false)
            .equilibrate_enable(true)
            .max_iter(100)
            // clarabel's tolerances (1e-8) are kept: 1e-6 on the gap and the feasibility saved
            // only 6 % of the interior-point iterations on the AROMA day (17.1 instead of 18.1
            // per QP) and left the SQP unable to meet its KKT test on problems with large
            // slack penalties (the QP's gap, relative to an objective of 1e4 €, exceeds the
            // complementarity tolerance). Equilibration off saved nothing either.
            .build()
            .expect("static clarabel settings are valid");
        QpSolver { solver: None, settings, builds: 0, ip_iterations: 0 }
    }

    /// Solves the QP within `time_limit_s` seconds.
    pub(crate) fn solve(&mut self, qp: &CondensedQp, time_limit_s: f64) -> QpOutcome {
        let mut settings = self.settings.clone();
        settings.time_limit = time_limit_s.max(1e-6);
        let updated = match self.solver.as_mut() {
            Some(s) => {
                s.update_settings(settings.clone()).is_ok()
                    && s.is_data_update_allowed()
                    && s.update_P(&qp.p_nz).is_ok()
                    && s.update_q(&qp.q).is_ok()
                    && s.update_A(&qp.a_nz).is_ok()
                    && s.update_b(&qp.b).is_ok()
            }
            None => false,
        };
        if !updated {
            let n = qp.layout.n_var();
            let m = qp.layout.n_con();
            let p = CscMatrix::new(n, n, qp.p_colptr.clone(), qp.p_rowval.clone(), qp.p_nz.clone());
            let a = CscMatrix::new(m, n, qp.a_colptr.clone(), qp.a_rowval.clone(), qp.a_nz.clone());
            let cones = [NonnegativeConeT(m)];
            match DefaultSolver::new(&p, &qp.q, &a, &qp.b, &cones, settings) {
                Ok(s) => {
                    self.solver = Some(s);
                    self.builds += 1;
                }
                Err(_) => return QpOutcome::Failed,
            }
        }
        let Some(s) = self.solver.as_mut() else { return QpOutcome::Failed };
        s.solve();
        self.ip_iterations += s.solution.iterations as usize;
        match s.solution.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => {
                if s.solution.x.iter().all(|v| v.is_finite()) {
                    QpOutcome::Solved
                } else {
                    QpOutcome::Failed
                }
            }
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
                QpOutcome::Infeasible
            }
            SolverStatus::MaxTime => QpOutcome::TimeLimit,
            _ => QpOutcome::Failed,
        }
    }

    /// Primal solution ζ of the last solve.
    pub(crate) fn x(&self) -> &[f64] {
        self.solver.as_ref().map_or(&[], |s| &s.solution.x)
    }

    /// Dual solution z >= 0 of the last solve (KKT: Pζ + q + Aᵀz = 0).
    pub(crate) fn z(&self) -> &[f64] {
        self.solver.as_ref().map_or(&[], |s| &s.solution.z)
    }

    /// Whether clarabel accepts in-place data updates (presolve off, zeros kept).
    pub(crate) fn is_data_update_allowed(&self) -> bool {
        self.solver.as_ref().is_some_and(|s| s.is_data_update_allowed())
    }
}
