//! Condensing against the sparse multiple-shooting QP.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus, ZeroConeT,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rnn_core::{SequenceModel, StepJacobians};

use super::soft_bounds;
use crate::bench_models::stacked_gru;
use crate::config::{NmpcConfig, PowerForm, SignalMap};
use crate::problem::{SolveInput, slack_weights};
use crate::qp::{QpOutcome, QpSolver};
use crate::sqp::Workspace;

/// Dense (row-major, m × n) to CSC; `upper` keeps only i <= j (clarabel's P).
fn to_csc(m: usize, n: usize, dense: &[f64], upper: bool) -> CscMatrix<f64> {
    let mut colptr = vec![0];
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    for j in 0..n {
        for i in 0..m {
            let v = dense[i * n + j];
            if v != 0.0 && (!upper || i <= j) {
                rowval.push(i);
                nzval.push(v);
            }
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(m, n, colptr, rowval, nzval)
}

/// Clarabel with tight tolerances, so that the comparison measures the QP data, not the IPM
/// stopping rule.
fn tight_settings() -> clarabel::solver::DefaultSettings<f64> {
    DefaultSettingsBuilder::default()
        .verbose(false)
        .tol_gap_abs(1e-12)
        .tol_gap_rel(1e-12)
        .tol_feas(1e-12)
        .tol_ktratio(1e-10)
        .max_iter(400)
        .build()
        .expect("settings")
}

/// Solves the workspace's condensed QP with [`tight_settings`]; returns ζ = (Δv, s).
fn solve_condensed(ws: &Workspace) -> Vec<f64> {
    let qp = &ws.qp;
    let m = qp.layout.n_con();
    let mut solver =
        DefaultSolver::new(&qp.p, &qp.q, &qp.a, &qp.b, &[NonnegativeConeT(m)], tight_settings())
            .expect("condensed QP");
    solver.solve();
    assert_eq!(solver.solution.status, SolverStatus::Solved);
    solver.solution.x.clone()
}

/// Builds the sparse multiple-shooting QP of the workspace's current linearisation in the
/// variables w = [Δv, Δx_1..Δx_N, s] and solves it with clarabel; returns (Δv, s).
///
/// Constraints: Δx_{k+1} − A_k Δx_k − b_k Δv_{j(k)} = d_k (Δx_0 = 0), the same hard rows as the
/// condensed QP, soft rows ∓σ_k(w) − s <= ±(σ_0 − bound) with σ_k linear in (Δx_k, Δv) through
/// C_k, D_k and the P0 product rule, and s >= 0. Objective: Σ w_k P0_k(w) + c_t Σ_i (Ts_i(w) − T*)²
/// + ½ρ‖Δv‖² + Σ (w1 s + w2 s²), the same terms as the condensed QP before eliminating Δx.
fn solve_sparse(ws: &Workspace, jacs: &[StepJacobians], reg: f64) -> (Vec<f64>, Vec<f64>) {
    let cfg = &ws.cfg;
    let map = &ws.map;
    let d = ws.dims;
    let (nx, n_steps) = (d.n_x, cfg.horizon_steps);
    let nb = cfg.n_blocks();
    let n = map.n_loads();
    let nss = 2 + n;
    let ne = crate::problem::eta_len(n);
    let ns = n_steps * nss;
    let ox = nb;
    let os = nb + n_steps * nx;
    let nv = os + ns;
    let blk = |k: usize| k / cfg.block_steps;
    // σ rows of each step over w, and σ_0.
    let mut sig_rows = vec![vec![vec![0.0; nv]; 2 + n]; n_steps];
    let mut sig0 = vec![vec![0.0; 2 + n]; n_steps];
    for k in 0..n_steps {
        let jac = &jacs[k];
        let eta = &ws.lin.eta[k * ne..(k + 1) * ne];
        let sel: Vec<usize> = [map.y_t0r, map.y_q0]
            .into_iter()
            .chain(map.y_ts.iter().copied())
            .chain(map.y_qc.iter().copied())
            .collect();
        let mut rows = vec![vec![0.0; nv]; sel.len()];
        for (r, &yr) in sel.iter().enumerate() {
            if k >= 1 {
                for c in 0..nx {
                    rows[r][ox + (k - 1) * nx + c] = jac.c[(yr, c)];
                }
            }
            rows[r][blk(k)] += jac.d[(yr, map.u_t0s)];
        }
        // The outputs at the linearisation point (written by `linearise`).
        let y = &ws.ys[k * d.n_y..(k + 1) * d.n_y];
        let (t0s, t0r, q0) = (ws.v[blk(k)], y[map.y_t0r], y[map.y_q0]);
        let cw = cfg.c_w_j_kgk * 1e-6;
        sig_rows[k][0] = rows[0].clone();
        let mut p0 = vec![0.0; nv];
        let p0_value = match cfg.p0_form {
            PowerForm::Station => {
                for c in 0..nv {
                    p0[c] = -cw * q0 * rows[0][c] + cw * (t0s - t0r) * rows[1][c];
                }
                p0[blk(k)] += cw * q0;
                cw * q0 * (t0s - t0r)
            }
            PowerForm::SupplyBalance => {
                let demand: f64 = ws.steps.demand_sum_kw[k];
                let mut value = demand * 1e-3;
                for i in 0..n {
                    let (ts, qc) = (y[map.y_ts[i]], y[map.y_qc[i]]);
                    value += cw * qc * (t0s - ts);
                    for c in 0..nv {
                        p0[c] += cw * ((t0s - ts) * rows[2 + n + i][c] - qc * rows[2 + i][c]);
                    }
                    p0[blk(k)] += cw * qc;
                }
                value
            }
        };
        sig_rows[k][1] = p0;
        sig_rows[k][2..2 + n].clone_from_slice(&rows[2..2 + n]);
        sig0[k][0] = t0r;
        sig0[k][1] = p0_value;
        sig0[k][2..2 + n].copy_from_slice(&eta[crate::problem::ETA_TS..][..n]);
        assert!((eta[crate::problem::ETA_P0] - p0_value).abs() < 1e-12, "step {k}: P0 in η");
    }
    // Objective.
    let mut p = vec![0.0; nv * nv];
    let mut q = vec![0.0; nv];
    for k in 0..n_steps {
        for c in 0..nv {
            q[c] += ws.steps.w_eco[k] * sig_rows[k][1][c];
        }
    }
    let kl = n_steps - 1;
    for i in 0..n {
        let row = &sig_rows[kl][2 + i];
        let r0 = sig0[kl][2 + i] - cfg.t_star_c;
        for a in 0..nv {
            q[a] += 2.0 * cfg.terminal_weight_eur_per_k2 * r0 * row[a];
            for b in 0..nv {
                p[a * nv + b] += 2.0 * cfg.terminal_weight_eur_per_k2 * row[a] * row[b];
            }
        }
    }
    for j in 0..nb {
        p[j * nv + j] += reg;
    }
    for k in 0..n_steps {
        for t in 0..nss {
            let (w1, w2) = slack_weights(cfg, t);
            let c = os + k * nss + t;
            q[c] = w1;
            p[c * nv + c] = 2.0 * w2;
        }
    }
    // Constraints: equalities first (zero cone), then inequalities.
    let mut rows: Vec<Vec<f64>> = Vec::new();
    let mut b = Vec::new();
    for k in 0..n_steps {
        let jac = &jacs[k];
        for r in 0..nx {
            let mut row = vec![0.0; nv];
            row[ox + k * nx + r] = 1.0;
            if k >= 1 {
                for c in 0..nx {
                    row[ox + (k - 1) * nx + c] -= jac.a[(r, c)];
                }
            }
            row[blk(k)] -= jac.b[(r, map.u_t0s)];
            rows.push(row);
            b.push(ws.lin.defect[k * nx + r]);
        }
    }
    let n_eq = rows.len();
    let v = &ws.v;
    for j in 0..nb {
        let mut up = vec![0.0; nv];
        up[j] = 1.0;
        rows.push(up.clone());
        b.push(cfg.t0s_max_c - v[j]);
        rows.push(up.iter().map(|x| -x).collect());
        b.push(v[j] - cfg.t0s_min_c);
        let prev = if j == 0 { ws.last_t0s } else { v[j - 1] };
        let mut rate = vec![0.0; nv];
        rate[j] = 1.0;
        if j > 0 {
            rate[j - 1] = -1.0;
        }
        rows.push(rate.clone());
        b.push(cfg.dt0s_max_k - (v[j] - prev));
        rows.push(rate.iter().map(|x| -x).collect());
        b.push(cfg.dt0s_max_k + (v[j] - prev));
    }
    for k in 0..n_steps {
        for (s, slack_lo, slack_hi) in
            [(0, 0, 0), (1, 1, 1)].into_iter().chain((0..n).map(|i| (2 + i, 2 + i, 2 + i)))
        {
            let (lo, hi) = soft_bounds(cfg, ws.steps.ts_lo_at(k), s);
            let mut low: Vec<f64> = sig_rows[k][s].iter().map(|x| -x).collect();
            low[os + k * nss + slack_lo] = -1.0;
            rows.push(low);
            b.push(sig0[k][s] - lo);
            let mut high = sig_rows[k][s].clone();
            high[os + k * nss + slack_hi] = -1.0;
            rows.push(high);
            b.push(hi - sig0[k][s]);
        }
    }
    for t in 0..ns {
        let mut row = vec![0.0; nv];
        row[os + t] = -1.0;
        rows.push(row);
        b.push(0.0);
    }
    let m = rows.len();
    let dense_a: Vec<f64> = rows.concat();
    let a = to_csc(m, nv, &dense_a, false);
    let pm = to_csc(nv, nv, &p, true);
    let cones = [ZeroConeT(n_eq), NonnegativeConeT(m - n_eq)];
    let settings = tight_settings();
    let mut solver = DefaultSolver::new(&pm, &q, &a, &b, &cones, settings).expect("sparse QP");
    solver.solve();
    assert_eq!(solver.solution.status, SolverStatus::Solved);
    let x = &solver.solution.x;
    (x[..nb].to_vec(), x[os..].to_vec())
}

// Condensing eliminates Δx_1..Δx_N through the shooting equalities exactly
// (Δx_k = g_k + G_k Δv), so the condensed and the sparse QP have the same objective and the
// same feasible set in (Δv, s); both are strictly convex there (ρ > 0, w2 > 0), hence they
// have the same unique minimiser. Checked at random iterates with non-zero defects (random
// shooting states), a horizon not divisible by N_b, and tight soft bounds so that slacks
// are active.
/// A workspace linearised at a random iterate with non-zero defects (random shooting states),
/// a horizon not divisible by N_b and tight soft bounds (so that slacks are active), condensed
/// with regulariser `reg`; with the dense step Jacobians at its nodes.
fn random_condensed(seed: u64, reg: f64) -> (Workspace, Vec<StepJacobians>) {
    random_condensed_with(seed, reg, PowerForm::Station)
}

/// [`random_condensed`] with P0 in the form `p0_form`.
fn random_condensed_with(
    seed: u64,
    reg: f64,
    p0_form: PowerForm,
) -> (Workspace, Vec<StepJacobians>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let model = stacked_gru(4, 2, 2, seed + 10);
    let dims = model.dims();
    let cfg = NmpcConfig {
        horizon_steps: 8,
        block_steps: 3,
        ts_max_c: 79.0,
        t0r_max_c: 42.0,
        p0_form,
        ..NmpcConfig::default()
    };
    let map = SignalMap::contract(2);
    let mut ws = Workspace::new(
        cfg.clone(),
        map,
        dims,
        model.scratch_len().max(model.tangent_scratch_len(1 + cfg.n_blocks())),
    );
    let price: Vec<f64> = (0..8).map(|_| rng.random_range(20.0..120.0)).collect();
    let demand: Vec<f64> = (0..16).map(|_| rng.random_range(400.0..1200.0)).collect();
    let x0: Vec<f64> = (0..dims.n_x).map(|_| rng.random_range(-0.5..0.5)).collect();
    let input = SolveInput {
        x0: &x0,
        last_t0s_c: 75.0,
        price_eur_mwh: &price,
        demand_kw: &demand,
        ts_min_c: &[78.0; 8],
    };
    ws.load(&input);
    for v in ws.v.iter_mut() {
        *v = rng.random_range(66.0..84.0);
    }
    Workspace::project_hard(&cfg, 75.0, &mut ws.v);
    for x in ws.xs[dims.n_x..].iter_mut() {
        *x = rng.random_range(-0.5..0.5);
    }
    ws.linearise(&model);
    ws.condense(reg);
    let jacs = ws.dense_jacobians(&model);
    (ws, jacs)
}

// Condensing eliminates Δx_1..Δx_N through the shooting equalities exactly
// (Δx_k = g_k + G_k Δv), so the condensed and the sparse QP have the same objective and the
// same feasible set in (Δv, s); both are strictly convex there (ρ > 0, w2 > 0), hence they
// have the same unique minimiser. Checked at random iterates with non-zero defects (random
// shooting states), a horizon not divisible by N_b, and tight soft bounds so that slacks
// are active.
#[test]
fn condensed_qp_equals_sparse_multiple_shooting_qp() {
    for (seed, form) in (0..4u64)
        .map(|s| (s, PowerForm::Station))
        .chain((4..8).map(|s| (s, PowerForm::SupplyBalance)))
    {
        let reg = 0.3;
        let (ws, jacs) = random_condensed_with(seed, reg, form);
        let cfg = &ws.cfg;
        let zeta = solve_condensed(&ws);
        let nb = cfg.n_blocks();
        let (dv, s) = solve_sparse(&ws, &jacs, reg);
        let err_v = dv.iter().zip(&zeta[..nb]).fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        let err_s = s.iter().zip(&zeta[nb..]).fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        let smax = s.iter().fold(0.0f64, |m, x| m.max(*x));
        assert!(smax > 1e-3, "seed {seed}: the test should activate slacks, max slack {smax}");
        assert!(dv.iter().any(|x| x.abs() > 1e-3), "seed {seed}: a non-trivial step");
        assert!(err_v < 1e-6 && err_s < 1e-7, "seed {seed}: |Δv| err {err_v:e}, |s| err {err_s:e}");
    }
}

// The working-set QP (soft rows screened, grown by the violated ones) has the condensed QP's
// minimiser, and its scattered multipliers satisfy the condensed QP's KKT conditions:
// stationarity Pζ + q + Aᵀz = 0, primal feasibility b − Aζ >= 0, z >= 0, complementarity.
// With margin 0 only the rows violated at ζ = 0 start in the set; on every other seed the
// bounds of rows that the step moves towards are put between ζ = 0 and the step, so that the
// growth rounds are exercised. The default margin is checked too.
#[test]
fn screened_qp_equals_full_qp_and_satisfies_its_kkt_conditions() {
    let mut grown = 0;
    let mut left_out = 0;
    for seed in 0..6u64 {
        let (ws, _) = random_condensed(seed, 0.3);
        let mut qp = ws.qp.clone();
        let mut full = QpSolver::with_settings(false, tight_settings());
        if seed % 2 == 1 {
            // Soft rows that are slack at ζ = 0 but that the step Δv* of the full QP pushes
            // towards their bound get a bound half way: feasible at ζ = 0, violated by Δv*.
            assert_eq!(full.solve(&qp, f64::INFINITY), QpOutcome::Solved);
            let mut zeta = full.x().to_vec();
            zeta[qp.layout.n_blocks..].fill(0.0);
            let mut rs = vec![0.0; qp.layout.n_con()];
            qp.row_slack(&zeta, &mut rs);
            let soft0 = qp.layout.soft_row0();
            for r in soft0..qp.layout.sign_row0() {
                let push = qp.b[r] - rs[r];
                if qp.b[r] > 0.0 && push > 1e-3 {
                    qp.b[r] = 0.5 * push;
                }
            }
        }
        let qp = &qp;
        assert_eq!(full.solve(qp, f64::INFINITY), QpOutcome::Solved);
        for margin in [0.0, 1.0] {
            let mut screened = QpSolver::with_settings(true, tight_settings());
            screened.margin_k = margin;
            assert_eq!(screened.solve(qp, f64::INFINITY), QpOutcome::Solved);
            grown += screened.stats.clarabel_solves - 1;
            let n_soft = qp.layout.n_steps * qp.layout.soft_rows_per_step();
            left_out += screened.stats.clarabel_solves * n_soft - screened.stats.soft_rows;
            let (x, z) = (screened.x(), screened.z());
            let err = x.iter().zip(full.x()).fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
            assert!(err < 1e-8, "seed {seed} margin {margin}: |ζ − ζ_full| = {err:e}");
            let mut r = vec![0.0; qp.layout.n_var()];
            qp.stationarity(x, z, &mut r);
            let scale = qp.q.iter().fold(1.0f64, |m, v| m.max(v.abs()));
            let stat = r.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            assert!(stat < 1e-9 * scale, "seed {seed} margin {margin}: stationarity {stat:e}");
            let mut slack = vec![0.0; qp.layout.n_con()];
            qp.row_slack(x, &mut slack);
            for (i, (&si, &zi)) in slack.iter().zip(z).enumerate() {
                assert!(si > -1e-9, "seed {seed} margin {margin}: row {i} violated by {si:e}");
                assert!(zi > -1e-9, "seed {seed} margin {margin}: z[{i}] = {zi:e}");
                let sz = (si * zi).abs();
                assert!(sz < 1e-9 * scale, "seed {seed} margin {margin}: row {i}: s z = {sz:e}");
            }
        }
    }
    assert!(grown > 0, "no working set had to grow: the growth path is untested");
    assert!(left_out > 0, "no soft row was ever left out: screening is untested");
}
