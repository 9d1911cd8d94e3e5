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
//! The sparsity pattern of this condensed QP depends only on (N, N_b, n): Δv_j enters the soft
//! rows of the steps k >= j N_b (causality), each slack its one or two soft rows and its sign
//! row. It is built once; the values are refilled in place every SQP iteration.
//!
//! [`QpSolver`] hands clarabel the working-set QP cut out of it ([`WorkingSetQp`]: the soft rows
//! near their bounds and their slacks) and scatters the solution back. While the working set
//! stays the same, clarabel's solver object is updated in place with
//! `update_P`/`update_q`/`update_A`/`update_b` (presolve off, structural zeros kept, so
//! `is_data_update_allowed()` holds; the equilibration computed at its build is reused);
//! otherwise it is rebuilt. With [`QpMethod::Structured`] the working-set QP goes to
//! [`structured`] instead, and to clarabel only when that method fails.

pub(crate) mod structured;

use crate::config::QpMethod;
use structured::{StructuredFailure, StructuredIp};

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

/// A QP `min ½ζᵀPζ + qᵀζ  s.t.  Aζ <= b` with P (upper triangle) and A in clarabel's CSC type,
/// the crate's one sparse matrix form: the working-set QP handed to either method.
#[derive(Debug, Clone)]
pub(crate) struct CscQp {
    pub(crate) p: CscMatrix<f64>,
    pub(crate) a: CscMatrix<f64>,
    pub(crate) q: Vec<f64>,
    pub(crate) b: Vec<f64>,
}

impl Default for CscQp {
    fn default() -> CscQp {
        CscQp {
            p: CscMatrix::zeros((0, 0)),
            a: CscMatrix::zeros((0, 0)),
            q: Vec::new(),
            b: Vec::new(),
        }
    }
}

/// The condensed QP `min ½ζᵀPζ + qᵀζ + c  s.t.  Aζ <= b` with fixed sparsity.
#[derive(Debug, Clone)]
pub(crate) struct CondensedQp {
    pub(crate) layout: QpLayout,
    /// P, upper triangle.
    pub(crate) p: CscMatrix<f64>,
    pub(crate) a: CscMatrix<f64>,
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
        let (n, m) = (layout.n_var(), layout.n_con());
        CondensedQp {
            layout,
            p: CscMatrix::new(n, n, p_colptr, p_rowval, vec![0.0; p_nnz]),
            a: CscMatrix::new(m, n, a_colptr, a_rowval, vec![0.0; a_nnz]),
            q: vec![0.0; layout.n_var()],
            b: vec![0.0; layout.n_con()],
            constant: 0.0,
        }
    }

    /// Index of P(i, j), i <= j <= n_b, in `p.nzval` for the Δv block.
    pub(crate) fn p_vv_index(&self, i: usize, j: usize) -> usize {
        debug_assert!(i <= j && j < self.layout.n_blocks);
        self.p.colptr[j] + i
    }

    /// The objective model ½ζᵀPζ + qᵀζ + c at ζ.
    pub(crate) fn model_value(&self, zeta: &[f64]) -> f64 {
        let mut v = self.constant;
        for (j, &zj) in zeta.iter().enumerate() {
            v += self.q[j] * zj;
            for idx in self.p.colptr[j]..self.p.colptr[j + 1] {
                let i = self.p.rowval[idx];
                let w = self.p.nzval[idx] * zeta[i] * zj;
                v += if i == j { 0.5 * w } else { w };
            }
        }
        v
    }

    /// r = Pζ + q + Aᵀz (the QP's stationarity residual at ζ with multipliers z).
    ///
    /// The rows with z = 0 are skipped: with screening, the multipliers of the soft rows far
    /// from their bounds (most of them on a large network) are exactly zero, and their terms
    /// would add nothing.
    pub(crate) fn stationarity(&self, zeta: &[f64], z: &[f64], out: &mut [f64]) {
        out.copy_from_slice(&self.q);
        for j in 0..zeta.len() {
            for idx in self.p.colptr[j]..self.p.colptr[j + 1] {
                let i = self.p.rowval[idx];
                out[i] += self.p.nzval[idx] * zeta[j];
                if i != j {
                    out[j] += self.p.nzval[idx] * zeta[i];
                }
            }
            let range = self.a.colptr[j]..self.a.colptr[j + 1];
            for (&a, &row) in self.a.nzval[range.clone()].iter().zip(&self.a.rowval[range]) {
                let zr = z[row];
                if zr != 0.0 {
                    out[j] += a * zr;
                }
            }
        }
    }

    /// out = b − Aζ (the row slacks, >= 0 when feasible). The columns with ζ_j = 0 are
    /// skipped (the blocked inputs at ζ₀ = (0, s) of the KKT test).
    pub(crate) fn row_slack(&self, zeta: &[f64], out: &mut [f64]) {
        out.copy_from_slice(&self.b);
        for (j, &zj) in zeta.iter().enumerate() {
            if zj == 0.0 {
                continue;
            }
            for idx in self.a.colptr[j]..self.a.colptr[j + 1] {
                out[self.a.rowval[idx]] -= self.a.nzval[idx] * zj;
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

/// A soft row left out of the working set counts as violated when its row slack `b − Aζ` is
/// below −`SCREEN_VIOLATION_TOL` (K or MW) at the working-set solution.
const SCREEN_VIOLATION_TOL: f64 = 1e-7;

/// Working-set rounds before the QP is solved with every soft row.
const SCREEN_MAX_ROUNDS: usize = 6;

/// Marks a row or column left out of the working-set QP.
const OUT: usize = usize::MAX;

/// The working-set QP handed to clarabel: every variable and row of the condensed QP except
/// the soft rows outside the working set and the slacks none of whose soft rows is in it.
///
/// Why this is exact. Leaving soft rows out, together with the slacks that only they use,
/// gives a relaxation of the condensed QP (a dropped slack only adds its penalty, which is
/// least at s = 0). If the relaxation's minimiser satisfies every left-out row, it is feasible
/// for the condensed QP with the same objective, hence its minimiser (unique: P is positive
/// definite). Otherwise the violated rows join the set and the QP is solved again.
#[derive(Debug, Clone, Default)]
struct WorkingSetQp {
    /// Working set, one flag per soft row (soft-row order of [`QpLayout`]).
    soft_in: Vec<bool>,
    /// The set clarabel's solver object was built for.
    built_for: Vec<bool>,
    slack_in: Vec<bool>,
    /// Condensed-QP row / column → working-set row / column, or [`OUT`].
    row_map: Vec<usize>,
    col_map: Vec<usize>,
    /// The working-set QP.
    qp: CscQp,
    /// Σ_j |A_rj| over the Δv columns, per condensed-QP row.
    row_abs: Vec<f64>,
    /// b − Aζ of the condensed QP at the working-set solution.
    row_slack: Vec<f64>,
}

impl WorkingSetQp {
    fn resize(&mut self, layout: QpLayout) {
        let n_soft = layout.n_steps * layout.soft_rows_per_step();
        if self.soft_in.len() != n_soft || self.row_map.len() != layout.n_con() {
            *self = WorkingSetQp {
                soft_in: vec![true; n_soft],
                slack_in: vec![true; layout.n_slacks()],
                row_map: vec![OUT; layout.n_con()],
                col_map: vec![OUT; layout.n_var()],
                row_abs: vec![0.0; layout.n_con()],
                row_slack: vec![0.0; layout.n_con()],
                ..WorkingSetQp::default()
            };
        }
    }

    /// The initial working set: the soft rows that a step of `margin` (K) in every block
    /// could violate, `b_r < margin Σ_j |A_rj|` (those violated at ζ = 0 among them).
    fn start(&mut self, qp: &CondensedQp, margin: f64) {
        let l = qp.layout;
        self.row_abs.fill(0.0);
        for j in 0..l.n_blocks {
            for idx in qp.a.colptr[j]..qp.a.colptr[j + 1] {
                self.row_abs[qp.a.rowval[idx]] += qp.a.nzval[idx].abs();
            }
        }
        let soft0 = l.soft_row0();
        for (i, flag) in self.soft_in.iter_mut().enumerate() {
            *flag = qp.b[soft0 + i] < margin * self.row_abs[soft0 + i];
        }
    }

    /// Adds the left-out soft rows that the solution `x` violates; when there are any, also
    /// those within `margin` of their bound (as in [`WorkingSetQp::start`]), to spare rounds.
    /// Returns the number of violated rows.
    fn grow(&mut self, qp: &CondensedQp, x: &[f64], margin: f64) -> usize {
        let l = qp.layout;
        let soft0 = l.soft_row0();
        qp.row_slack(x, &mut self.row_slack);
        let mut violated = 0;
        for (i, flag) in self.soft_in.iter_mut().enumerate() {
            if !*flag && self.row_slack[soft0 + i] < -SCREEN_VIOLATION_TOL {
                *flag = true;
                violated += 1;
            }
        }
        if violated > 0 {
            for (i, flag) in self.soft_in.iter_mut().enumerate() {
                let r = soft0 + i;
                *flag |= self.row_slack[r] < margin * self.row_abs[r];
            }
        }
        violated
    }

    /// Copies the working-set QP out of `qp` (pattern and values, in the condensed QP's order).
    fn extract(&mut self, qp: &CondensedQp) {
        let l = qp.layout;
        let (nb, nsr, nss) = (l.n_blocks, l.soft_rows_per_step(), l.slacks_per_step());
        let (soft0, sign0) = (l.soft_row0(), l.sign_row0());
        self.slack_in.fill(false);
        for (i, &inside) in self.soft_in.iter().enumerate() {
            if inside {
                self.slack_in[(i / nsr) * nss + l.slack_of_soft_row(i % nsr)] = true;
            }
        }
        let mut m = 0;
        let mut map_row = |r: usize, keep: bool, row_map: &mut [usize]| {
            row_map[r] = if keep {
                m += 1;
                m - 1
            } else {
                OUT
            };
        };
        for r in 0..soft0 {
            map_row(r, true, &mut self.row_map);
        }
        for (i, &inside) in self.soft_in.iter().enumerate() {
            map_row(soft0 + i, inside, &mut self.row_map);
        }
        for (t, &inside) in self.slack_in.iter().enumerate() {
            map_row(sign0 + t, inside, &mut self.row_map);
        }
        let mut n = 0;
        for c in 0..l.n_var() {
            let keep = c < nb || self.slack_in[c - nb];
            self.col_map[c] = if keep {
                n += 1;
                n - 1
            } else {
                OUT
            };
        }
        for v in [&mut self.qp.p.colptr, &mut self.qp.a.colptr] {
            v.clear();
            v.push(0);
        }
        for v in [&mut self.qp.p.rowval, &mut self.qp.a.rowval] {
            v.clear();
        }
        for v in [&mut self.qp.p.nzval, &mut self.qp.a.nzval, &mut self.qp.q] {
            v.clear();
        }
        for c in 0..l.n_var() {
            if self.col_map[c] == OUT {
                continue;
            }
            for idx in qp.p.colptr[c]..qp.p.colptr[c + 1] {
                self.qp.p.rowval.push(self.col_map[qp.p.rowval[idx]]);
                self.qp.p.nzval.push(qp.p.nzval[idx]);
            }
            self.qp.p.colptr.push(self.qp.p.rowval.len());
            for idx in qp.a.colptr[c]..qp.a.colptr[c + 1] {
                let r = self.row_map[qp.a.rowval[idx]];
                if r != OUT {
                    self.qp.a.rowval.push(r);
                    self.qp.a.nzval.push(qp.a.nzval[idx]);
                }
            }
            self.qp.a.colptr.push(self.qp.a.rowval.len());
            self.qp.q.push(qp.q[c]);
        }
        self.qp.b.clear();
        for (r, &rm) in self.row_map.iter().enumerate() {
            if rm != OUT {
                self.qp.b.push(qp.b[r]);
            }
        }
        (self.qp.p.m, self.qp.p.n) = (n, n);
        (self.qp.a.m, self.qp.a.n) = (m, n);
    }

    fn n_con(&self) -> usize {
        self.qp.b.len()
    }
}

/// The clarabel solver of the condensed QP, with optional screening of the soft rows.
///
/// With screening on (the default), each QP is solved on a working set of soft rows: those
/// within a margin of their bound at ζ = 0, grown by the rows the solution violates until it
/// violates none ([`WorkingSetQp`] explains why the result is the condensed QP's minimiser).
/// On the AROMA problem 1008 soft rows (72 steps × 14) shrink to the few dozen near the
/// supply-temperature bounds, and clarabel's KKT system with them. The solver object is kept and updated in place
/// while the working set stays the same (in particular over the repeated solves of one
/// iterate, as the second-order correction does) and rebuilt when it changes. With screening
/// off every soft row is in the set, the pattern never changes, and the solver is built once.
/// Either way [`QpSolver::x`] and [`QpSolver::z`] are the condensed QP's primal and dual
/// solutions (left-out rows have z = 0, left-out slacks s = 0 and a sign-row multiplier equal
/// to their linear weight, which satisfies the condensed QP's KKT conditions).
pub(crate) struct QpSolver {
    solver: Option<DefaultSolver<f64>>,
    settings: DefaultSettings<f64>,
    /// Whether soft rows are screened (see the type's doc).
    pub(crate) screening: bool,
    /// Screening margin in K of a step in every block.
    pub(crate) margin_k: f64,
    /// The method of each working-set solve.
    pub(crate) method: QpMethod,
    structured: StructuredIp,
    /// Whether the last working-set solution is the structured method's.
    solved_by_structured: bool,
    set: WorkingSetQp,
    x: Vec<f64>,
    z: Vec<f64>,
    /// Counters summed over every QP this solver has solved.
    pub(crate) stats: QpStats,
}

/// Counters of the clarabel work behind the QPs of one [`crate::Controller::solve`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct QpStats {
    /// Clarabel solves: one per QP without screening, one per working-set round with it.
    pub clarabel_solves: usize,
    /// Soft rows of the working sets, summed over the working-set solves of either method
    /// (divide by `clarabel_solves + structured_solves - structured_fallbacks` for the mean
    /// working-set size).
    pub soft_rows: usize,
    /// Interior-point iterations, summed over the solves of either method.
    pub interior_point_iterations: usize,
    /// Clarabel solver objects built (a change of the working set rebuilds it).
    pub solver_builds: usize,
    /// Clarabel solves that updated the existing solver object's data in place.
    pub in_place_updates: usize,
    /// Working-set solves of the structured interior-point method
    /// ([`crate::QpMethod::Structured`]); its iterations count in
    /// `interior_point_iterations`, its working sets in `soft_rows`.
    pub structured_solves: usize,
    /// Structured solves that failed and were solved again by clarabel (also counted in
    /// `clarabel_solves`).
    pub structured_fallbacks: usize,
}

impl QpStats {
    /// The counts of `self` minus those of an earlier snapshot `before`.
    pub(crate) fn since(&self, before: &QpStats) -> QpStats {
        QpStats {
            clarabel_solves: self.clarabel_solves - before.clarabel_solves,
            soft_rows: self.soft_rows - before.soft_rows,
            interior_point_iterations: self.interior_point_iterations
                - before.interior_point_iterations,
            solver_builds: self.solver_builds - before.solver_builds,
            in_place_updates: self.in_place_updates - before.in_place_updates,
            structured_solves: self.structured_solves - before.structured_solves,
            structured_fallbacks: self.structured_fallbacks - before.structured_fallbacks,
        }
    }

    /// Working-set solves, of either method (a fallback counts once).
    pub fn working_set_solves(&self) -> usize {
        self.clarabel_solves + self.structured_solves - self.structured_fallbacks
    }

    /// The mean number of soft rows per working-set solve (0 without solves).
    pub fn mean_soft_rows(&self) -> f64 {
        match self.working_set_solves() {
            0 => 0.0,
            k => self.soft_rows as f64 / k as f64,
        }
    }
}

impl std::fmt::Debug for QpSolver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("QpSolver")
            .field("built", &self.solver.is_some())
            .field("screening", &self.screening)
            .field("stats", &self.stats)
            .finish()
    }
}

impl QpSolver {
    pub(crate) fn new(screening: bool) -> QpSolver {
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
        QpSolver::with_settings(screening, settings)
    }

    /// A solver with other clarabel settings (presolve must stay off for in-place updates).
    pub(crate) fn with_settings(screening: bool, settings: DefaultSettings<f64>) -> QpSolver {
        QpSolver {
            solver: None,
            settings,
            screening,
            margin_k: 1.0,
            method: QpMethod::Clarabel,
            structured: StructuredIp::default(),
            solved_by_structured: false,
            set: WorkingSetQp::default(),
            x: Vec::new(),
            z: Vec::new(),
            stats: QpStats::default(),
        }
    }

    /// Solves the QP within `time_limit_s` seconds.
    pub(crate) fn solve(&mut self, qp: &CondensedQp, time_limit_s: f64) -> QpOutcome {
        let start = std::time::Instant::now();
        let l = qp.layout;
        self.set.resize(l);
        self.x.resize(l.n_var(), 0.0);
        self.z.resize(l.n_con(), 0.0);
        if self.screening {
            self.set.start(qp, self.margin_k);
        } else {
            self.set.soft_in.fill(true);
        }
        for round in 0..SCREEN_MAX_ROUNDS {
            self.set.extract(qp);
            let left = time_limit_s - start.elapsed().as_secs_f64();
            let outcome = self.solve_set(l.n_blocks, left);
            if outcome != QpOutcome::Solved {
                return outcome;
            }
            self.scatter(qp);
            if !self.screening || self.set.soft_in.iter().all(|&f| f) {
                return outcome;
            }
            if self.set.grow(qp, &self.x, self.margin_k) == 0 {
                return outcome;
            }
            if round + 2 == SCREEN_MAX_ROUNDS {
                self.set.soft_in.fill(true);
            }
        }
        QpOutcome::Solved
    }

    /// One solve of the extracted working-set QP (`nb` blocked inputs) by the configured
    /// method; a structured solve that fails is done again by clarabel.
    fn solve_set(&mut self, nb: usize, time_limit_s: f64) -> QpOutcome {
        if self.method == QpMethod::Structured {
            let data = self.set.qp.data(nb);
            // No deadline for an unlimited (or unrepresentably long) time.
            let deadline = std::time::Duration::try_from_secs_f64(time_limit_s.max(0.0))
                .ok()
                .and_then(|d| std::time::Instant::now().checked_add(d));
            let result = self.structured.solve(&data, deadline);
            self.stats.structured_solves += 1;
            self.stats.interior_point_iterations += self.structured.iterations;
            match result {
                Ok(()) => {
                    self.stats.soft_rows += self.set.soft_in.iter().filter(|&&f| f).count();
                    self.solved_by_structured = true;
                    return QpOutcome::Solved;
                }
                Err(StructuredFailure::TimeLimit) => return QpOutcome::TimeLimit,
                Err(StructuredFailure::Structure | StructuredFailure::NotConverged) => {
                    self.stats.structured_fallbacks += 1;
                }
            }
        }
        self.solved_by_structured = false;
        self.solve_set_clarabel(time_limit_s)
    }

    /// One clarabel solve of the extracted working-set QP.
    fn solve_set_clarabel(&mut self, time_limit_s: f64) -> QpOutcome {
        let mut settings = self.settings.clone();
        settings.time_limit = time_limit_s.max(1e-6);
        let w = &self.set;
        let same_set = w.built_for == w.soft_in;
        let updated = match self.solver.as_mut() {
            Some(s) if same_set => {
                s.update_settings(settings.clone()).is_ok()
                    && s.is_data_update_allowed()
                    && s.update_P(&w.qp.p.nzval).is_ok()
                    && s.update_q(&w.qp.q).is_ok()
                    && s.update_A(&w.qp.a.nzval).is_ok()
                    && s.update_b(&w.qp.b).is_ok()
            }
            _ => false,
        };
        if updated {
            self.stats.in_place_updates += 1;
        } else {
            let cones = [NonnegativeConeT(w.n_con())];
            self.solver = None;
            match DefaultSolver::new(&w.qp.p, &w.qp.q, &w.qp.a, &w.qp.b, &cones, settings) {
                Ok(s) => {
                    self.solver = Some(s);
                    self.set.built_for.clone_from(&self.set.soft_in);
                    self.stats.solver_builds += 1;
                }
                Err(_) => return QpOutcome::Failed,
            }
        }
        let Some(s) = self.solver.as_mut() else { return QpOutcome::Failed };
        s.solve();
        self.stats.clarabel_solves += 1;
        self.stats.soft_rows += self.set.soft_in.iter().filter(|&&f| f).count();
        self.stats.interior_point_iterations += s.solution.iterations as usize;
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

    /// The condensed QP's (x, z) from the working-set solution.
    fn scatter(&mut self, qp: &CondensedQp) {
        let (x, z) = if self.solved_by_structured {
            (&self.structured.x, &self.structured.z)
        } else {
            let Some(s) = self.solver.as_ref() else { return };
            (&s.solution.x, &s.solution.z)
        };
        let w = &self.set;
        for (xc, &cm) in self.x.iter_mut().zip(&w.col_map) {
            *xc = if cm == OUT { 0.0 } else { x[cm] };
        }
        for (zr, &rm) in self.z.iter_mut().zip(&w.row_map) {
            *zr = if rm == OUT { 0.0 } else { z[rm] };
        }
        // A left-out slack (s = 0, its soft rows out): stationarity q_t − z_sign = 0.
        let l = qp.layout;
        let (nb, sign0) = (l.n_blocks, l.sign_row0());
        for (t, &inside) in w.slack_in.iter().enumerate() {
            if !inside {
                self.z[sign0 + t] = qp.q[nb + t];
            }
        }
    }

    /// Primal solution ζ of the last successful solve (the condensed QP's variables; empty
    /// before the first solve).
    pub(crate) fn x(&self) -> &[f64] {
        &self.x
    }

    /// Dual solution z >= 0 of the last successful solve (KKT: Pζ + q + Aᵀz = 0; the condensed
    /// QP's rows; empty before the first solve).
    pub(crate) fn z(&self) -> &[f64] {
        &self.z
    }

    /// Whether clarabel accepts in-place data updates (presolve off, zeros kept).
    pub(crate) fn is_data_update_allowed(&self) -> bool {
        self.solver.as_ref().is_some_and(|s| s.is_data_update_allowed())
    }
}
