//! SQP tests: the damped BFGS update (secant condition, damping, positive definiteness, the
//! curvature cap) and the effect of the curvature correction, the roll-out line search and the
//! second-order correction on a model with curved responses (same solution, fewer iterations
//! than plain Gauss-Newton).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rnn_core::{ModelDims, SequenceModel, StepJacobians};

use super::damped_bfgs;
use crate::config::{NmpcConfig, SignalMap, SqpSettings};
use crate::controller::Controller;
use crate::problem::SolveInput;
use crate::sqp::SolveStatus;

fn mat_vec(m: &[f64], x: &[f64]) -> Vec<f64> {
    let n = x.len();
    (0..n).map(|i| (0..n).map(|j| m[i * n + j] * x[j]).sum()).collect()
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Positive definiteness by an unpivoted Cholesky factorisation (succeeds iff SPD).
fn is_spd(m: &[f64], n: usize) -> bool {
    let mut l = vec![0.0; n * n];
    for j in 0..n {
        let d = m[j * n + j] - (0..j).map(|k| l[j * n + k] * l[j * n + k]).sum::<f64>();
        if d.is_nan() || d <= 0.0 {
            return false;
        }
        l[j * n + j] = d.sqrt();
        for i in j + 1..n {
            let v = m[i * n + j] - (0..j).map(|k| l[i * n + k] * l[j * n + k]).sum::<f64>();
            l[i * n + j] = v / l[j * n + j];
        }
    }
    true
}

// BFGS: M+ = M − M s sᵀM / sᵀMs + r rᵀ / sᵀr gives M+ s = M s − M s + r = r exactly, and
// M+ is SPD when M is and sᵀr > 0. Powell's damping picks r = y when sᵀy >= 0.2 sᵀMs and
// otherwise the convex combination with sᵀr = 0.2 sᵀMs.
#[test]
fn damped_bfgs_secant_damping_and_definiteness() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let n = 6;
    for case in 0..20 {
        let g: Vec<f64> = (0..n * n).map(|_| rng.random_range(-1.0..1.0)).collect();
        let mut m = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                m[i * n + j] = (0..n).map(|k| g[i * n + k] * g[j * n + k]).sum::<f64>()
                    + if i == j { 0.1 } else { 0.0 };
            }
        }
        let s: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
        let ms0 = mat_vec(&m, &s);
        let sms = dot(&s, &ms0);
        // even cases: a curvature pair (y = H s, H SPD); odd: negative curvature sᵀy < 0
        let y: Vec<f64> = if case % 2 == 0 {
            s.iter().zip(&ms0).map(|(a, b)| 2.0 * b + 0.5 * a).collect()
        } else {
            let c = -0.5 * sms / dot(&s, &s);
            s.iter().map(|a| c * a).collect()
        };
        let sy = dot(&s, &y);
        let (mut ms, mut r) = (vec![0.0; n], vec![0.0; n]);
        assert!(damped_bfgs(&mut m, true, &s, &y, 1e6, &mut ms, &mut r), "case {case}");
        let mps = mat_vec(&m, &s);
        if sy >= 0.2 * sms {
            for (a, b) in mps.iter().zip(&y) {
                assert!((a - b).abs() < 1e-9 * (1.0 + b.abs()), "case {case}: secant M s = y");
            }
        } else {
            assert!((dot(&s, &mps) - 0.2 * sms).abs() < 1e-9 * sms, "case {case}: damped");
        }
        for i in 0..n {
            for j in 0..n {
                assert!((m[i * n + j] - m[j * n + i]).abs() < 1e-12, "case {case}: symmetric");
            }
        }
        assert!(is_spd(&m, n), "case {case}: positive definite");
    }
    // initialisation and the cap
    let s = [1.0, 0.0];
    let mut m = vec![0.0; 4];
    let (mut ms, mut r) = ([0.0; 2], [0.0; 2]);
    assert!(!damped_bfgs(&mut m, false, &s, &[-1.0, 0.0], 1e4, &mut ms, &mut r));
    assert!(!damped_bfgs(&mut m, false, &s, &[2e4, 0.0], 1e4, &mut ms, &mut r));
    assert_eq!(m, vec![0.0; 4], "skipped pairs leave M unchanged");
    assert!(damped_bfgs(&mut m, false, &s, &[3.0, 1.0], 1e4, &mut ms, &mut r));
    assert!((m[0] - 3.0).abs() < 1e-12 && (m[2] - 1.0).abs() < 1e-12, "M s = y after init");
}

// The round-off guard: M has drifted to an eigenvalue of −1e-3 along e_3 (what accumulated
// round-off did on a nearly singular M, see `damped_bfgs`), and a pair along e_1 that the
// formula accepts would keep that direction negative, M+ = diag(2, 1, −1e-3): the update is
// refused and M left as it was. The same pair on the semidefinite diag(1, 1, 0) is taken.
#[test]
fn damped_bfgs_refuses_updates_that_leave_m_indefinite() {
    let (s, y) = ([1.0, 0.0, 0.0], [2.0, 0.0, 0.0]);
    let (mut ms, mut r) = ([0.0; 3], [0.0; 3]);
    let diag = |d: [f64; 3]| {
        let mut m = vec![0.0; 9];
        for i in 0..3 {
            m[i * 3 + i] = d[i];
        }
        m
    };
    let drifted = diag([1.0, 1.0, -1e-3]);
    let mut m = drifted.clone();
    assert!(!damped_bfgs(&mut m, true, &s, &y, 1e4, &mut ms, &mut r));
    assert_eq!(m, drifted, "a refused update leaves M unchanged");
    let mut m = diag([1.0, 1.0, 0.0]);
    assert!(damped_bfgs(&mut m, true, &s, &y, 1e4, &mut ms, &mut r));
    assert_eq!(m, diag([2.0, 1.0, 0.0]), "secant along e_1, the null direction kept");
}

/// One load with curved responses: Ts+ = 0.6 Ts + 0.4 (T0s − 0.03 (T0s − 75)²) (state Ts),
/// T0r = 45 + 0.2 (Ts − 75), q0 = 30 + 0.05 (T0s − 75)², Tc = 45, qc = 5. Electricity wants
/// T0s low, so the optimum rides the soft bound Ts >= 70 through a curved response, and the
/// economic term has curvature (through q0 and the bilinear P0) that Gauss-Newton leaves out.
struct Curved;

impl SequenceModel for Curved {
    fn dims(&self) -> ModelDims {
        ModelDims { n_x: 1, n_u: 2, n_y: 5 }
    }
    fn scratch_len(&self) -> usize {
        0
    }
    fn step(&self, x: &[f64], u: &[f64], xn: &mut [f64], y: &mut [f64], _: &mut [f64]) {
        let e = u[0] - 75.0;
        xn[0] = 0.6 * x[0] + 0.4 * (u[0] - 0.03 * e * e);
        y.copy_from_slice(&[45.0 + 0.2 * (x[0] - 75.0), 30.0 + 0.05 * e * e, x[0], 45.0, 5.0]);
    }
    fn step_jacobians(
        &self,
        x: &[f64],
        u: &[f64],
        xn: &mut [f64],
        y: &mut [f64],
        j: &mut StepJacobians,
        s: &mut [f64],
    ) {
        self.step(x, u, xn, y, s);
        let e = u[0] - 75.0;
        j.a[(0, 0)] = 0.6;
        j.b[(0, 0)] = 0.4 * (1.0 - 0.06 * e);
        j.c[(0, 0)] = 0.2;
        j.c[(2, 0)] = 1.0;
        j.d[(1, 0)] = 0.1 * e;
    }
}

fn curved_loop(sqp: SqpSettings, steps: usize) -> Vec<(SolveStatus, usize, f64)> {
    let n = 24;
    let cfg = NmpcConfig { horizon_steps: n, sqp, ..NmpcConfig::default() };
    let mut ctl = Controller::new(&Curved, cfg, SignalMap::contract(1)).unwrap();
    let price: Vec<f64> = (0..n + steps).map(|k| 60.0 + 40.0 * (k as f64 * 0.3).sin()).collect();
    let demand = vec![800.0; n + steps];
    let mut x = vec![75.0];
    let mut last = 75.0;
    let mut out = Vec::new();
    let (mut xn, mut y) = ([0.0], [0.0; 5]);
    let ts_min = vec![70.0; n];
    for k in 0..steps {
        let input = SolveInput {
            x0: &x,
            last_t0s_c: last,
            price_eur_mwh: &price[k..k + n],
            demand_kw: &demand[k..k + n],
            ts_min_c: &ts_min,
        };
        let rep = ctl.solve(&Curved, &input).unwrap();
        out.push((rep.status, rep.iterations, rep.objective.total()));
        Curved.step(&x, &[rep.applied_t0s_c, 800.0], &mut xn, &mut y, &mut []);
        x.copy_from_slice(&xn);
        last = rep.applied_t0s_c;
    }
    out
}

// The three devices change the path, not the problem: with and without them the SQP must
// reach the same local solution (objectives equal to the KKT tolerance's order) on a closed
// loop of the curved model, and with them it must need clearly fewer iterations (the
// mechanism of the AROMA day: Gauss-Newton misses the economic curvature, full steps violate
// the active curved soft bound).
#[test]
fn curvature_rollout_and_soc_keep_the_solution_and_save_iterations() {
    let plain = SqpSettings {
        quasi_newton: false,
        rollout_trial: false,
        second_order_correction: false,
        ..SqpSettings::default()
    };
    let base = curved_loop(plain.clone(), 12);
    let new = curved_loop(SqpSettings::default(), 12);
    let (mut it_base, mut it_new) = (0, 0);
    for (k, (b, n)) in base.iter().zip(&new).enumerate() {
        assert_eq!(n.0, SolveStatus::Converged, "step {k}: {new:?}");
        assert!((b.2 - n.2).abs() <= 1e-4 * (1.0 + b.2.abs()), "step {k}: {b:?} vs {n:?}");
        it_base += b.1;
        it_new += n.1;
    }
    // measured: 21 iterations against 41 with plain Gauss-Newton
    assert!(4 * it_new <= 3 * it_base, "iterations {it_new} (new) vs {it_base} (plain GN)");
}
