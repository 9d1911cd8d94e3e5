//! Controller tests: a known optimum (affine model), KKT and reduced-gradient checks at the
//! solution of a GRU problem, exact hard bounds, conflicting soft bounds, statuses and
//! fallbacks, warm starts, data errors and config parsing.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus,
};
use faer::Mat;
use rnn_core::SequenceModel;

use super::{Controller, Fallback};
use crate::bench_models::BenchModel;
use crate::condense::soft_bounds;
use crate::config::{DayNightBound, NmpcConfig, PowerForm, QpMethod, SignalMap, SqpSettings};
use crate::error::NmpcError;
use crate::problem::{
    ObjectiveParts, SolveInput, StepData, add_step_objective, gather_eta, slack_weights,
};
use crate::sqp::SolveStatus;
use crate::test_support::{LinearModel, SyntheticScenario};

/// An affine two-load network in °C: x = [Ts_1, Ts_2, T0r];
/// Ts_1+ = 0.8 Ts_1 + 0.2 T0s − 0.002 P_1 (+ 0.8 so that the steady state is about T0s − 4),
/// Ts_2+ = 0.7 Ts_2 + 0.3 Ts_1 − 0.002 P_2 + 0.4, T0r+ = 0.9 T0r + 0.05 (Ts_1 + Ts_2) − 2.5.
/// Outputs [T0r, q0, Ts_1, Tc_1, qc_1, Ts_2, Tc_2, qc_2] with q0 = 30 kg/s constant and
/// Ts_1 read with a direct term 0.9 x_1 + 0.1 T0s.
fn linear_network() -> LinearModel {
    let mut a = Mat::zeros(3, 3);
    a[(0, 0)] = 0.8;
    a[(1, 1)] = 0.7;
    a[(1, 0)] = 0.3;
    a[(2, 2)] = 0.9;
    a[(2, 0)] = 0.05;
    a[(2, 1)] = 0.05;
    let mut b = Mat::zeros(3, 3);
    b[(0, 0)] = 0.2;
    b[(0, 1)] = -0.002;
    b[(1, 2)] = -0.002;
    let mut c = Mat::zeros(8, 3);
    c[(0, 2)] = 1.0;
    c[(2, 0)] = 0.9;
    c[(5, 1)] = 1.0;
    let mut d = Mat::zeros(8, 3);
    d[(2, 0)] = 0.1;
    let e = vec![0.8, 0.4, -2.5];
    let f = vec![0.0, 30.0, 0.0, 45.0, 5.0, 0.0, 45.0, 5.0];
    LinearModel { a, b, c, d, e, f }
}

struct Case {
    price: Vec<f64>,
    demand: Vec<f64>,
    x0: Vec<f64>,
    ts_min: Vec<f64>,
    last: f64,
}

fn linear_case(n_steps: usize) -> Case {
    let price = (0..n_steps).map(|k| 60.0 + 40.0 * (k as f64 * 0.4).sin()).collect();
    let demand =
        (0..n_steps).flat_map(|k| [800.0 + 10.0 * k as f64, 900.0 - 5.0 * k as f64]).collect();
    // The paper's day/night bound from step 80 of the day (06:40) on.
    let ts_min = DayNightBound::default().horizon(80, n_steps);
    Case { price, demand, x0: vec![73.0, 70.0, 47.0], ts_min, last: 72.0 }
}

impl Case {
    fn input(&self) -> SolveInput<'_> {
        SolveInput {
            x0: &self.x0,
            last_t0s_c: self.last,
            price_eur_mwh: &self.price,
            demand_kw: &self.demand,
            ts_min_c: &self.ts_min,
        }
    }
}

/// The optimum of the OCP for an affine model with constant q0, solved directly as one QP in
/// the absolute block values v and the slacks (no SQP, no condensing): by superposition the
/// outputs are y(v) = y(0) + Σ_j v_j (y(e_j) − y(0)), from 1 + n_b simulations; P0 =
/// c_w q0 (T0s − T0r) is then affine in v (q0 constant), the terminal cost quadratic and the soft
/// bounds affine, so the OCP is this convex QP.
fn direct_qp(model: &LinearModel, cfg: &NmpcConfig, case: &Case) -> Vec<f64> {
    let map = SignalMap::contract(2);
    let d = model.dims();
    let n_steps = cfg.horizon_steps;
    let nb = cfg.n_blocks();
    let n = 2;
    let nss = 2 + n;
    let nv = nb + n_steps * nss;
    let sim = |v: &[f64]| {
        let mut u = Vec::new();
        for k in 0..n_steps {
            u.push(v[k / cfg.block_steps]);
            u.extend_from_slice(&case.demand[k * n..(k + 1) * n]);
        }
        let mut y = vec![0.0; n_steps * d.n_y];
        let mut xf = vec![0.0; d.n_x];
        model.simulate(&case.x0, &u, &mut y, &mut xf);
        y
    };
    let y0 = sim(&vec![0.0; nb]);
    let resp: Vec<Vec<f64>> = (0..nb)
        .map(|j| {
            let mut e = vec![0.0; nb];
            e[j] = 1.0;
            sim(&e).iter().zip(&y0).map(|(a, b)| a - b).collect()
        })
        .collect();
    let mut steps = StepData::new(n_steps, d.n_u, map.n_loads());
    steps.fill(cfg, &map, &case.input());
    // σ(v) = c + g·v for σ = [T0r, P0, Ts_1, Ts_2] at each step
    let sig = |k: usize, s: usize| -> (f64, Vec<f64>) {
        let out = |row: usize| -> (f64, Vec<f64>) {
            (y0[k * d.n_y + row], (0..nb).map(|j| resp[j][k * d.n_y + row]).collect())
        };
        match s {
            0 => out(map.y_t0r),
            1 => {
                let q0 = y0[k * d.n_y + map.y_q0];
                let (c, g) = out(map.y_t0r);
                let f = cfg.c_w_j_kgk * q0 * 1e-6;
                let mut gp: Vec<f64> = g.iter().map(|x| -f * x).collect();
                gp[k / cfg.block_steps] += f;
                (-f * c, gp)
            }
            _ => out(map.y_ts[s - 2]),
        }
    };
    let mut p = vec![0.0; nv * nv];
    let mut q = vec![0.0; nv];
    for k in 0..n_steps {
        let (_, g) = sig(k, 1);
        for j in 0..nb {
            q[j] += steps.w_eco[k] * g[j];
        }
    }
    for i in 0..n {
        let (c, g) = sig(n_steps - 1, 2 + i);
        let ct = cfg.terminal_weight_eur_per_k2;
        for a in 0..nb {
            q[a] += 2.0 * ct * (c - cfg.t_star_c) * g[a];
            for b in 0..nb {
                p[a * nv + b] += 2.0 * ct * g[a] * g[b];
            }
        }
    }
    for k in 0..n_steps {
        for t in 0..nss {
            let (w1, w2) = slack_weights(cfg, t);
            q[nb + k * nss + t] = w1;
            p[(nb + k * nss + t) * (nv + 1)] = 2.0 * w2;
        }
    }
    let mut rows: Vec<Vec<f64>> = Vec::new();
    let mut b = Vec::new();
    let mut push = |coef: Vec<(usize, f64)>, rhs: f64, rows: &mut Vec<Vec<f64>>| {
        let mut r = vec![0.0; nv];
        for (i, c) in coef {
            r[i] += c;
        }
        rows.push(r);
        b.push(rhs);
    };
    for j in 0..nb {
        push(vec![(j, 1.0)], cfg.t0s_max_c, &mut rows);
        push(vec![(j, -1.0)], -cfg.t0s_min_c, &mut rows);
        if j == 0 {
            push(vec![(0, 1.0)], cfg.dt0s_max_k + case.last, &mut rows);
            push(vec![(0, -1.0)], cfg.dt0s_max_k - case.last, &mut rows);
        } else {
            push(vec![(j, 1.0), (j - 1, -1.0)], cfg.dt0s_max_k, &mut rows);
            push(vec![(j, -1.0), (j - 1, 1.0)], cfg.dt0s_max_k, &mut rows);
        }
    }
    for k in 0..n_steps {
        for (s, tl, th) in [(0, 0, 0), (1, 1, 1), (2, 2, 2), (3, 3, 3)] {
            let (c, g) = sig(k, s);
            let (lo, hi) = soft_bounds(cfg, steps.ts_lo_at(k), s);
            let mut low: Vec<(usize, f64)> = g.iter().enumerate().map(|(j, x)| (j, -x)).collect();
            low.push((nb + k * nss + tl, -1.0));
            push(low, c - lo, &mut rows);
            let mut high: Vec<(usize, f64)> = g.iter().enumerate().map(|(j, x)| (j, *x)).collect();
            high.push((nb + k * nss + th, -1.0));
            push(high, hi - c, &mut rows);
        }
    }
    for t in 0..n_steps * nss {
        push(vec![(nb + t, -1.0)], 0.0, &mut rows);
    }
    let m = rows.len();
    let csc = |mm: usize, dense: &dyn Fn(usize, usize) -> f64, upper: bool| {
        let (mut cp, mut rv, mut nz) = (vec![0], Vec::new(), Vec::new());
        for j in 0..nv {
            for i in 0..mm {
                let v = dense(i, j);
                if v != 0.0 && (!upper || i <= j) {
                    rv.push(i);
                    nz.push(v);
                }
            }
            cp.push(rv.len());
        }
        CscMatrix::new(mm, nv, cp, rv, nz)
    };
    let pm = csc(nv, &|i, j| p[i * nv + j], true);
    let am = csc(m, &|i, j| rows[i][j], false);
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .tol_gap_abs(1e-12)
        .tol_gap_rel(1e-12)
        .tol_feas(1e-12)
        .max_iter(400)
        .build()
        .expect("settings");
    let mut solver =
        DefaultSolver::new(&pm, &q, &am, &b, &[NonnegativeConeT(m)], settings).expect("direct QP");
    solver.solve();
    assert!(matches!(solver.solution.status, SolverStatus::Solved | SolverStatus::AlmostSolved));
    solver.solution.x[..nb].to_vec()
}

#[track_caller]
fn check_hard(cfg: &NmpcConfig, last: f64, v: &[f64]) {
    let tol = 1e-12;
    let last = last.clamp(cfg.t0s_min_c - cfg.dt0s_max_k, cfg.t0s_max_c + cfg.dt0s_max_k);
    let mut prev = last;
    for (j, &vj) in v.iter().enumerate() {
        assert!(
            vj >= cfg.t0s_min_c - tol && vj <= cfg.t0s_max_c + tol,
            "block {j}: {vj} outside the box"
        );
        assert!(
            (vj - prev).abs() <= cfg.dt0s_max_k + tol,
            "block {j}: step {} exceeds the rate limit",
            vj - prev
        );
        prev = vj;
    }
}

// Known optimum: for an affine model with constant q0 the OCP is a convex QP (see
// `direct_qp`). Gauss-Newton is then exact, the regulariser vanishes at the fixed point, and
// the SQP must return the QP's minimiser. The day step 80 makes the Ts lower bound switch
// from 65 to 70 °C at horizon step 4, and the soft bounds are tightened so that they bind.
#[test]
fn sqp_on_affine_model_equals_the_direct_qp_solution() {
    let model = linear_network();
    for (ts_max, t0r_max) in [(85.0, 70.0), (78.0, 49.0)] {
        let cfg = NmpcConfig {
            horizon_steps: 24,
            ts_max_c: ts_max,
            t0r_max_c: t0r_max,
            ..NmpcConfig::default()
        };
        let case = linear_case(24);
        let mut ctl = Controller::new(&model, cfg.clone(), SignalMap::contract(2)).expect("valid");
        let rep = ctl.solve(&model, &case.input()).expect("valid data");
        assert_eq!(rep.status, SolveStatus::Converged);
        assert!(rep.iterations <= 5, "GN is exact here: {} iterations", rep.iterations);
        let v_ref = direct_qp(&model, &cfg, &case);
        let err =
            rep.plan_blocks_t0s_c.iter().zip(&v_ref).fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        assert!(err < 1e-4, "SQP {:?} vs direct QP {:?}: {err:e}", rep.plan_blocks_t0s_c, v_ref);
        check_hard(&cfg, case.last, &rep.plan_blocks_t0s_c);
    }
}

// Per-load bounds (N × n): the schedule repeated for every load gives the same solve to the
// last bit as the one bound per step; raising load 2's bound by 3 K changes the optimum, which
// is still the direct QP's (whose soft rows read the per-load bounds), and the plan's
// predicted Ts_2 then meets the raised bound (to the slack's tolerance).
#[test]
fn per_load_bounds() {
    let model = linear_network();
    let cfg = NmpcConfig { horizon_steps: 24, ..NmpcConfig::default() };
    let case = linear_case(24);
    let solve = |c: &Case| {
        let mut ctl = Controller::new(&model, cfg.clone(), SignalMap::contract(2)).expect("valid");
        ctl.solve(&model, &c.input()).expect("valid data")
    };
    let common = solve(&case);
    let repeated: Vec<f64> = case.ts_min.iter().flat_map(|&b| [b, b]).collect();
    let per_load = solve(&Case { ts_min: repeated, ..linear_case(24) });
    assert_eq!(common.plan_blocks_t0s_c, per_load.plan_blocks_t0s_c);
    assert_eq!(common.objective, per_load.objective);
    let raised: Vec<f64> = case.ts_min.iter().flat_map(|&b| [b, b + 3.0]).collect();
    let raised_case = Case { ts_min: raised.clone(), ..linear_case(24) };
    let rep = solve(&raised_case);
    assert_eq!(rep.status, SolveStatus::Converged);
    let v_ref = direct_qp(&model, &cfg, &raised_case);
    let err =
        rep.plan_blocks_t0s_c.iter().zip(&v_ref).fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
    assert!(err < 1e-4, "SQP {:?} vs direct QP {:?}", rep.plan_blocks_t0s_c, v_ref);
    let gap = rep.plan_blocks_t0s_c.iter().zip(&common.plan_blocks_t0s_c).map(|(a, b)| a - b);
    assert!(
        gap.clone().any(|g| g > 0.5),
        "the raised bound must cost T0s: {:?}",
        gap.collect::<Vec<_>>()
    );
    // wrong length: neither N nor N × n
    let bad = Case { ts_min: vec![70.0; 30], ..linear_case(24) };
    let mut ctl = Controller::new(&model, cfg.clone(), SignalMap::contract(2)).expect("valid");
    assert_eq!(
        ctl.solve(&model, &bad.input()),
        Err(NmpcError::DimensionMismatch { what: "ts_min_c", expected: 24, got: 30 })
    );
}

/// The single-shooting objective of block values `v` (simulation from x0).
fn objective_of(
    model: &dyn SequenceModel,
    cfg: &NmpcConfig,
    input: &SolveInput<'_>,
    v: &[f64],
) -> f64 {
    let map = SignalMap::contract(5);
    let d = model.dims();
    let mut steps = StepData::new(cfg.horizon_steps, d.n_u, map.n_loads());
    steps.fill(cfg, &map, input);
    let mut x = input.x0.to_vec();
    let mut xn = vec![0.0; d.n_x];
    let mut y = vec![0.0; d.n_y];
    let mut scratch = vec![0.0; model.scratch_len()];
    let mut eta = vec![0.0; crate::problem::eta_len(5)];
    let mut viol = vec![0.0; 7];
    let mut parts = ObjectiveParts::default();
    for k in 0..cfg.horizon_steps {
        let mut u = steps.u_base[k * d.n_u..(k + 1) * d.n_u].to_vec();
        u[0] = v[k / cfg.block_steps];
        model.step(&x, &u, &mut xn, &mut y, &mut scratch);
        let demand: f64 = input.demand_kw[k * 5..(k + 1) * 5].iter().sum();
        gather_eta(cfg, &map, demand, u[0], &y, &mut eta);
        // P0 from the outputs (layout `[T0r, q0, (Ts_i, Tc_i, qc_i)]`), by the formula.
        let cw = cfg.c_w_j_kgk * 1e-6;
        let p0 = match cfg.p0_form {
            PowerForm::Station => cw * y[1] * (u[0] - y[0]),
            PowerForm::SupplyBalance => {
                demand * 1e-3
                    + (0..5).map(|i| cw * y[4 + 3 * i] * (u[0] - y[2 + 3 * i])).sum::<f64>()
            }
        };
        assert!((eta[crate::problem::ETA_P0] - p0).abs() < 1e-12, "P0 {p0} vs η {eta:?}");
        add_step_objective(cfg, &steps, k, &eta, 5, &mut viol, &mut parts);
        x.copy_from_slice(&xn);
    }
    parts.total()
}

// At a converged solution of a GRU problem: the KKT residuals are below the tolerances, and
// the single-shooting objective (an independent evaluation by simulation) is stationary
// along every direction that keeps the active hard constraints active: a run of blocks
// chained by active rate limits, none at a box bound and with inactive rate limits at both
// ends, can be moved rigidly, and the central difference of J along that move is ~0; an
// isolated block at its lower (upper) bound has dJ/dv >= 0 (<= 0).
#[test]
fn kkt_residual_small_and_solution_stationary() {
    for (which, p0_form) in [
        (BenchModel::PiGru30, PowerForm::Station),
        (BenchModel::Gru54, PowerForm::Station),
        (BenchModel::PiGru30, PowerForm::SupplyBalance),
        (BenchModel::Gru54, PowerForm::SupplyBalance),
    ] {
        let model = which.build();
        let cfg = NmpcConfig { horizon_steps: 36, p0_form, ..NmpcConfig::default() };
        let sc = SyntheticScenario::new(36, 5, model.dims().n_x, 3);
        let input = SolveInput {
            x0: &sc.x0,
            last_t0s_c: 75.0,
            price_eur_mwh: &sc.price_eur_mwh,
            demand_kw: &sc.demand_kw,
            ts_min_c: &sc.ts_min_c,
        };
        let mut ctl = Controller::new(&model, cfg.clone(), SignalMap::contract(5)).expect("valid");
        let rep = ctl.solve(&model, &input).expect("valid");
        assert_eq!(rep.status, SolveStatus::Converged, "{which:?} {p0_form:?}");
        let k = rep.kkt;
        let tol = cfg.sqp.kkt_tol * k.scale;
        assert!(
            k.stationarity <= tol && k.complementarity <= tol && k.feasibility <= cfg.sqp.feas_tol,
            "{k:?}"
        );
        let v = rep.plan_blocks_t0s_c.clone();
        let j0 = objective_of(&model, &cfg, &input, &v);
        assert!(
            (j0 - rep.objective.total()).abs() < 1e-4 * j0.abs().max(1.0),
            "J {j0} vs {:?}",
            rep.objective
        );
        let nb = v.len();
        let eps = 1e-6;
        let rate_active = |j: usize| {
            let prev = if j == 0 { 75.0 } else { v[j - 1] };
            (v[j] - prev).abs() >= cfg.dt0s_max_k - eps
        };
        let at_lo = |j: usize| v[j] <= cfg.t0s_min_c + eps;
        let at_hi = |j: usize| v[j] >= cfg.t0s_max_c - eps;
        let h = 1e-4;
        let dd = |dir: &[f64]| {
            let vp: Vec<f64> = v.iter().zip(dir).map(|(a, d)| a + h * d).collect();
            let vm: Vec<f64> = v.iter().zip(dir).map(|(a, d)| a - h * d).collect();
            (objective_of(&model, &cfg, &input, &vp) - objective_of(&model, &cfg, &input, &vm))
                / (2.0 * h)
        };
        let mut checked = 0;
        let mut j = 0;
        while j < nb {
            let mut end = j + 1;
            while end < nb && rate_active(end) {
                end += 1;
            }
            let free = !rate_active(j) && (j..end).all(|i| !at_lo(i) && !at_hi(i));
            let mut dir = vec![0.0; nb];
            dir[j..end].fill(1.0);
            if free {
                let g = dd(&dir);
                // Along m unit block directions, |dJ| is at most m times the stationarity
                // residual (the KKT tolerance), plus the difference's error.
                let bound = (end - j) as f64 * tol + 1e-4;
                assert!(
                    g.abs() < bound,
                    "{which:?} {p0_form:?}: blocks {j}..{end} free but dJ = {g} (bound {bound})"
                );
                checked += 1;
            } else if end == j + 1 && !rate_active(j) && (j + 1 == nb || !rate_active(j + 1)) {
                let g = dd(&dir);
                if at_lo(j) {
                    assert!(g >= -1e-3, "{which:?}: block {j} at the lower bound with dJ = {g}");
                }
                if at_hi(j) {
                    assert!(g <= 1e-3, "{which:?}: block {j} at the upper bound with dJ = {g}");
                }
                checked += 1;
            }
            j = end;
        }
        assert!(checked > 0, "{which:?}: no direction checked in {v:?}");
    }
}

// Hard bounds and rate limits hold to rounding (1e-12) on the plan and the applied input, for
// last inputs at and beyond the box (60 and 90 °C lie outside [65, 85]; the rate limit then
// binds from the nearest feasible value), and after warm-started solves.
#[test]
fn hard_bounds_and_rate_limits_hold_exactly() {
    let model = BenchModel::PiGru30.build();
    let cfg = NmpcConfig { horizon_steps: 24, ..NmpcConfig::default() };
    let sc = SyntheticScenario::new(24, 5, model.dims().n_x, 5);
    let mut ctl = Controller::new(&model, cfg.clone(), SignalMap::contract(5)).expect("valid");
    let ts_min = DayNightBound::default().horizon(100, 24);
    for last in [60.0, 65.0, 70.0, 84.0, 85.0, 90.0] {
        for _ in 0..2 {
            let input = SolveInput {
                x0: &sc.x0,
                last_t0s_c: last,
                price_eur_mwh: &sc.price_eur_mwh,
                demand_kw: &sc.demand_kw,
                ts_min_c: &ts_min,
            };
            let rep = ctl.solve(&model, &input).expect("valid");
            assert!(rep.status.is_usable(), "last {last}: {:?}", rep.status);
            check_hard(&cfg, last, &rep.plan_blocks_t0s_c);
            check_hard(&cfg, last, &[rep.applied_t0s_c]);
        }
    }
}

// Conflicting soft bounds: Ts_i >= 84 °C (night bound raised) cannot hold with T0s <= 85 °C
// while T0r <= 41 °C pulls the other way; the slacks absorb the conflict and the SQP still
// converges, with a positive slack cost. The solution equals the direct QP's (affine model).
#[test]
fn conflicting_soft_bounds_are_resolved_by_slacks() {
    let model = linear_network();
    let cfg = NmpcConfig { horizon_steps: 24, t0r_max_c: 41.0, ..NmpcConfig::default() };
    cfg.validate().expect("conflicting but valid bounds");
    let case = Case { ts_min: vec![84.0; 24], ..linear_case(24) };
    let mut ctl = Controller::new(&model, cfg.clone(), SignalMap::contract(2)).expect("valid");
    let rep = ctl.solve(&model, &case.input()).expect("valid data");
    assert_eq!(rep.status, SolveStatus::Converged);
    assert!(rep.fallback.is_none());
    assert!(rep.objective.slack_eur > 100.0, "{:?}", rep.objective);
    let v_ref = direct_qp(&model, &cfg, &case);
    let err =
        rep.plan_blocks_t0s_c.iter().zip(&v_ref).fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
    assert!(err < 1e-4, "{:?} vs {v_ref:?}", rep.plan_blocks_t0s_c);
}

// Statuses: an iteration limit of 1 gives MaxIterations and the iterate is applied; a zero
// time budget gives TimeBudget and the rule-based value (75 °C, within the rate limit from
// 72 °C) when there is no plan, and the previous plan shifted by one step after a solve.
#[test]
fn statuses_and_fallbacks() {
    let model = BenchModel::PiGru30.build();
    let cfg = NmpcConfig { horizon_steps: 24, ..NmpcConfig::default() };
    let sc = SyntheticScenario::new(24, 5, model.dims().n_x, 2);
    let input = SolveInput {
        x0: &sc.x0,
        last_t0s_c: 72.0,
        price_eur_mwh: &sc.price_eur_mwh,
        demand_kw: &sc.demand_kw,
        ts_min_c: &sc.ts_min_c,
    };
    let mut ctl = Controller::new(&model, cfg.clone(), SignalMap::contract(5)).expect("valid");
    let zero = SqpSettings { time_budget_s: 0.0, ..SqpSettings::default() };
    ctl.set_sqp_settings(zero.clone()).expect("valid");
    let rep = ctl.solve(&model, &input).expect("valid");
    assert_eq!(rep.status, SolveStatus::TimeBudget);
    assert_eq!(rep.fallback, Some(Fallback::RuleBased));
    assert_eq!(rep.applied_t0s_c, 75.0);
    ctl.set_sqp_settings(SqpSettings { max_iterations: 1, ..SqpSettings::default() })
        .expect("valid");
    let rep = ctl.solve(&model, &input).expect("valid");
    assert_eq!(rep.status, SolveStatus::MaxIterations);
    assert_eq!(rep.iterations, 1);
    assert!(rep.fallback.is_none());
    ctl.set_sqp_settings(SqpSettings::default()).expect("valid");
    let rep = ctl.solve(&model, &input).expect("valid");
    assert_eq!(rep.status, SolveStatus::Converged);
    let plan = ctl.plan_t0s_c().to_vec();
    assert_eq!(rep.applied_t0s_c, plan[0]);
    ctl.set_sqp_settings(zero).expect("valid");
    let next = SolveInput { last_t0s_c: rep.applied_t0s_c, ..input };
    let fb = ctl.solve(&model, &next).expect("valid");
    assert_eq!(fb.status, SolveStatus::TimeBudget);
    assert_eq!(fb.fallback, Some(Fallback::ShiftedPlan));
    assert_eq!(fb.applied_t0s_c, plan[1]);
    assert_eq!(ctl.plan_t0s_c()[..23], plan[1..]);
    assert!(
        ctl.set_sqp_settings(SqpSettings { max_iterations: 0, ..SqpSettings::default() }).is_err()
    );
}

// Warm start: the next step's solve (state advanced by the model under the applied input,
// data shifted by one step) starts from the shifted plan and needs no more iterations than
// the cold one. Without screening the clarabel solver is built once and then only updated in
// place; with it, every clarabel solve either builds or updates, and both give the same plan.
#[test]
fn warm_start_and_in_place_qp_updates() {
    let mut plans = Vec::new();
    for screening in [false, true] {
        let mut b = crate::test_support::BenchSetup::new(BenchModel::PiGru30.build(), 24);
        let sqp = SqpSettings { qp_screening: screening, ..SqpSettings::default() };
        b.controller.set_sqp_settings(sqp).expect("valid settings");
        let cold = b.solve_cold();
        assert_eq!(cold.status, SolveStatus::Converged);
        let x1 = b.next_state(cold.applied_t0s_c);
        let warm = b.solve_warm(&x1, cold.applied_t0s_c);
        assert_eq!(warm.status, SolveStatus::Converged);
        assert!(
            warm.iterations <= cold.iterations,
            "warm {} cold {}",
            warm.iterations,
            cold.iterations
        );
        for rep in [&cold, &warm] {
            let q = rep.qp;
            assert!(q.clarabel_solves >= rep.qp_solves, "{q:?}");
            assert_eq!(q.solver_builds + q.in_place_updates, q.clarabel_solves, "{q:?}");
            assert!(q.interior_point_iterations >= q.clarabel_solves, "{q:?}");
            let n_soft = 24 * 2 * (2 + 5); // both bounds of T0r, P0 and five Ts per step
            assert!(q.soft_rows <= q.clarabel_solves * n_soft, "{q:?}");
            if !screening {
                assert_eq!(q.soft_rows, q.clarabel_solves * n_soft, "every soft row, {q:?}");
            }
        }
        if !screening {
            // One build for the cold solve; every later QP updates the solver in place.
            assert_eq!(cold.qp.solver_builds + warm.qp.solver_builds, 1);
        }
        assert!(b.controller.qp_data_update_allowed());
        plans.push(b.controller.plan_t0s_c().to_vec());
    }
    let diff = plans[0].iter().zip(&plans[1]).fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
    assert!(diff < 1e-4, "screening changed the plan by {diff} K");
}

// The structured interior-point method solves the same QPs as clarabel: with and without
// screening, cold and warm, the SQP converges to the same plan, and no QP falls back to
// clarabel.
#[test]
fn structured_qp_method_gives_clarabel_plans() {
    for screening in [false, true] {
        let mut plans = Vec::new();
        for method in [QpMethod::Clarabel, QpMethod::Structured] {
            let mut b = crate::test_support::BenchSetup::new(BenchModel::PiGru30.build(), 24);
            let sqp = SqpSettings {
                qp_screening: screening,
                qp_solver: method,
                ..SqpSettings::default()
            };
            b.controller.set_sqp_settings(sqp).expect("valid settings");
            let cold = b.solve_cold();
            assert_eq!(cold.status, SolveStatus::Converged, "{method:?}");
            let x1 = b.next_state(cold.applied_t0s_c);
            let warm = b.solve_warm(&x1, cold.applied_t0s_c);
            assert_eq!(warm.status, SolveStatus::Converged, "{method:?}");
            for rep in [&cold, &warm] {
                let q = rep.qp;
                match method {
                    QpMethod::Clarabel => assert_eq!(q.structured_solves, 0, "{q:?}"),
                    QpMethod::Structured => {
                        assert!(q.structured_solves >= rep.qp_solves, "{q:?}");
                        assert_eq!(q.structured_fallbacks, 0, "{q:?}");
                        assert_eq!(q.clarabel_solves, 0, "{q:?}");
                        assert!(q.interior_point_iterations >= q.structured_solves, "{q:?}");
                    }
                }
            }
            plans.push((
                b.controller.plan_t0s_c().to_vec(),
                cold.objective.total(),
                warm.objective.total(),
            ));
        }
        let (a, b) = (&plans[0], &plans[1]);
        let diff = a.0.iter().zip(&b.0).fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
        assert!(diff < 1e-4, "screening {screening}: plans differ by {diff} K");
        for (x, y) in [(a.1, b.1), (a.2, b.2)] {
            assert!((x - y).abs() <= 1e-6 * x.abs().max(1.0), "objectives {x} and {y}");
        }
    }
}

// Invalid data is an error naming the input, and leaves the controller usable.
#[test]
fn invalid_data_gives_errors() {
    let model = linear_network();
    let cfg = NmpcConfig { horizon_steps: 12, ..NmpcConfig::default() };
    let mut ctl = Controller::new(&model, cfg, SignalMap::contract(2)).expect("valid");
    let case = linear_case(12);
    let mut price = case.price.clone();
    price[3] = f64::NAN;
    let bad = SolveInput { price_eur_mwh: &price, ..case.input() };
    assert_eq!(
        ctl.solve(&model, &bad),
        Err(NmpcError::NonFinite { what: "price_eur_mwh", index: 3 })
    );
    let mut demand = case.demand.clone();
    demand[5] = f64::INFINITY;
    let bad = SolveInput { demand_kw: &demand, ..case.input() };
    assert_eq!(ctl.solve(&model, &bad), Err(NmpcError::NonFinite { what: "demand_kw", index: 5 }));
    let x0 = [f64::NAN, 0.0, 0.0];
    let bad = SolveInput { x0: &x0, ..case.input() };
    assert_eq!(ctl.solve(&model, &bad), Err(NmpcError::NonFinite { what: "x0", index: 0 }));
    let bad = SolveInput { last_t0s_c: f64::NAN, ..case.input() };
    assert!(matches!(
        ctl.solve(&model, &bad),
        Err(NmpcError::NonFinite { what: "last_t0s_c", .. })
    ));
    let bad = SolveInput { price_eur_mwh: &case.price[..11], ..case.input() };
    assert_eq!(
        ctl.solve(&model, &bad),
        Err(NmpcError::DimensionMismatch { what: "price_eur_mwh", expected: 12, got: 11 })
    );
    let other = BenchModel::PiGru30.build();
    assert!(matches!(ctl.solve(&other, &case.input()), Err(NmpcError::DimensionMismatch { .. })));
    let rep = ctl.solve(&model, &case.input()).expect("still usable");
    assert_eq!(rep.status, SolveStatus::Converged);
    // configs and signal maps
    let bad_cfg = NmpcConfig { block_steps: 0, ..NmpcConfig::default() };
    assert!(matches!(
        bad_cfg.validate(),
        Err(NmpcError::InvalidConfig { field: "block_steps", .. })
    ));
    let bad_cfg = NmpcConfig { t0s_min_c: 90.0, ..NmpcConfig::default() };
    assert!(matches!(
        bad_cfg.validate(),
        Err(NmpcError::InvalidConfig { field: "t0s_min_c/t0s_max_c", .. })
    ));
    let bad_cfg = NmpcConfig { eta: f64::NAN, ..NmpcConfig::default() };
    assert!(matches!(bad_cfg.validate(), Err(NmpcError::InvalidConfig { field: "eta", .. })));
    assert!(Controller::new(&model, NmpcConfig::default(), SignalMap::contract(3)).is_err());
    let mut map = SignalMap::contract(2);
    map.y_ts[1] = 8;
    assert!(matches!(
        map.validate(3, 8),
        Err(NmpcError::SignalIndex { what: "y_ts", index: 8, len: 8 })
    ));
}

// Names from model.json give the `docs/formats.md` §5 map; a missing Ts is an error naming it.
#[test]
fn signal_map_from_names() {
    let inputs = ["T0s", "P_1", "P_2"];
    let outputs = ["T0r", "q0", "Ts_1", "Tc_1", "qc_1", "Ts_2", "Tc_2", "qc_2"];
    assert_eq!(SignalMap::from_names(&inputs, &outputs), Ok(SignalMap::contract(2)));
    let shuffled = ["P_2", "T0s", "P_1"];
    let m = SignalMap::from_names(&shuffled, &outputs).expect("valid");
    assert_eq!((m.u_t0s, m.u_demand.clone(), m.y_ts.clone()), (1, vec![0, 2], vec![5, 2]));
    assert_eq!(
        SignalMap::from_names(&inputs, &outputs[..5]),
        Err(NmpcError::MissingSignal { name: "Ts_2".into() })
    );
    assert_eq!(m.y_qc, vec![7, 4], "the flows in the order of the supply temperatures");
    // Without every load's flow the map has none, and the supply balance is refused.
    let no_qc = ["T0r", "q0", "Ts_1", "Tc_1", "qc_1", "Ts_2", "Tc_2", "x"];
    let m = SignalMap::from_names(&inputs, &no_qc).expect("valid without flows");
    assert!(m.y_qc.is_empty());
    let model = linear_network();
    let balance = NmpcConfig { p0_form: PowerForm::SupplyBalance, ..NmpcConfig::default() };
    assert!(Controller::new(&model, NmpcConfig::default(), m.clone()).is_ok());
    let err = Controller::new(&model, balance.clone(), m).expect_err("no flows");
    assert!(matches!(err, NmpcError::InvalidConfig { field: "p0_form", .. }), "{err}");
    assert!(Controller::new(&model, balance, SignalMap::contract(2)).is_ok());
    let bad = SignalMap { y_qc: vec![4], ..SignalMap::contract(2) };
    assert!(matches!(bad.validate(3, 8), Err(NmpcError::DimensionMismatch { .. })));
    let form: NmpcConfig = toml::from_str("p0_form = \"supply_balance\"").expect("valid");
    assert_eq!(form.p0_form, PowerForm::SupplyBalance);
    assert!(toml::from_str::<NmpcConfig>("p0_form = \"loads\"").is_err());
}

// The TOML form: omitted fields take the defaults, unknown fields are rejected.
#[test]
fn config_from_toml() {
    let cfg: NmpcConfig =
        toml::from_str("horizon_steps = 48\n[sqp]\nmax_iterations = 5\n").expect("valid toml");
    assert_eq!(cfg.horizon_steps, 48);
    assert_eq!(cfg.sqp.max_iterations, 5);
    assert_eq!(cfg.block_steps, 6);
    assert_eq!(cfg.n_blocks(), 8);
    let d = NmpcConfig::default();
    assert_eq!(
        (d.horizon_steps, d.n_blocks(), d.tau_s, d.eta, d.terminal_weight_eur_per_k2),
        (72, 12, 300.0, 2.5, 10.0)
    );
    d.validate().expect("defaults are valid");
    // The paper's schedule: 70 °C from 07:00 (step 84) to 19:00 (step 228), 65 °C otherwise,
    // wrapping at midnight.
    let b = DayNightBound::default();
    assert_eq!(
        (b.at(83), b.at(84), b.at(228), b.at(229), b.at(288 + 100)),
        (65.0, 70.0, 70.0, 65.0, 70.0)
    );
    assert_eq!(b.horizon(226, 4), vec![70.0, 70.0, 70.0, 65.0]);
    assert_eq!(b.horizon(286, 3), vec![65.0, 65.0, 65.0]);
    b.validate(85.0).expect("defaults are valid");
    assert!(b.validate(68.0).is_err(), "a day bound above Ts_max is an error");
    let late = DayNightBound { day_last_step: 288, ..b.clone() };
    assert!(late.validate(85.0).is_err());
    let parsed: DayNightBound = toml::from_str(
        "ts_min_day_c = 72.0
",
    )
    .expect("valid toml");
    assert_eq!((parsed.ts_min_day_c, parsed.day_first_step), (72.0, 84));
    // Serialisable: a config written out reads back the same.
    let text = toml::to_string(&d).expect("serialisable");
    assert_eq!(toml::from_str::<NmpcConfig>(&text).expect("round trip"), d);
    assert!(toml::from_str::<NmpcConfig>("horizon = 3\n").is_err());
}
