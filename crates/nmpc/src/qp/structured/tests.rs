//! The structured interior-point method against clarabel, and against the KKT conditions, on
//! random QPs of the working-set structure.

use super::*;
use crate::qp::CscQp;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A QP of `nb` blocked inputs, owned in CSC form.
struct Owned {
    nb: usize,
    qp: CscQp,
}

impl std::ops::Deref for Owned {
    type Target = CscQp;
    fn deref(&self) -> &CscQp {
        &self.qp
    }
}

impl std::ops::DerefMut for Owned {
    fn deref_mut(&mut self) -> &mut CscQp {
        &mut self.qp
    }
}

impl Owned {
    fn data(&self) -> QpData<'_> {
        self.qp.data(self.nb)
    }

    fn n(&self) -> usize {
        self.qp.q.len()
    }

    fn objective(&self, x: &[f64]) -> f64 {
        let mut px = vec![0.0; self.n()];
        StructuredIp::p_times(&self.data(), x, &mut px);
        x.iter().zip(&px).zip(&self.q).map(|((x, p), q)| x * (0.5 * p + q)).sum()
    }
}

/// A random QP of the condensed structure: `nb` blocked inputs with box and rate rows,
/// `ns` slacks with one or two soft rows each (a lower and an upper bound of one signal,
/// with gradients of opposite sign), causal gradients, bounds violated at ζ = 0 for some
/// rows, and the slacks' sign rows. `quadratic`: whether the slacks carry a quadratic weight;
/// `ridge` is added to the diagonal of P on Δv (the SQP's smallest is 1e-3).
fn random_qp(rng: &mut ChaCha8Rng, nb: usize, ns: usize, quadratic: bool, ridge: f64) -> Owned {
    let n = nb + ns;
    let mut rows: Vec<Vec<(usize, f64)>> = Vec::new();
    let mut b = Vec::new();
    for j in 0..nb {
        rows.push(vec![(j, 1.0)]);
        b.push(rng.random_range(0.5..10.0));
        rows.push(vec![(j, -1.0)]);
        b.push(rng.random_range(0.5..10.0));
    }
    for j in 1..nb {
        rows.push(vec![(j, 1.0), (j - 1, -1.0)]);
        b.push(5.0);
        rows.push(vec![(j, -1.0), (j - 1, 1.0)]);
        b.push(5.0);
    }
    for t in 0..ns {
        let first = rng.random_range(0..nb);
        let g: Vec<(usize, f64)> =
            (first..nb).map(|j| (j, rng.random_range(0.0..0.3) / (1.0 + j as f64))).collect();
        let both = rng.random_bool(0.3);
        let mut lower = g.iter().map(|&(j, v)| (j, -v)).collect::<Vec<_>>();
        lower.push((nb + t, -1.0));
        rows.push(lower);
        let centre: f64 = rng.random_range(-1.5..2.0);
        b.push(centre);
        if both {
            let mut upper = g.clone();
            upper.push((nb + t, -1.0));
            rows.push(upper);
            b.push(rng.random_range(0.5..4.0) - centre);
        }
        rows.push(vec![(nb + t, -1.0)]);
        b.push(0.0);
    }
    // CSC of A.
    let mut cols: Vec<Vec<(usize, f64)>> = vec![Vec::new(); n];
    for (r, row) in rows.iter().enumerate() {
        for &(j, v) in row {
            cols[j].push((r, v));
        }
    }
    let (mut a_colptr, mut a_rowval, mut a_nz) = (vec![0], Vec::new(), Vec::new());
    for col in &cols {
        for &(r, v) in col {
            a_rowval.push(r);
            a_nz.push(v);
        }
        a_colptr.push(a_rowval.len());
    }
    // P: M Mᵀ + ρ I on Δv (upper triangle), the slacks' weights on the diagonal.
    let mm: Vec<f64> = (0..nb * nb).map(|_| rng.random_range(-1.0..1.0)).collect();
    let (mut p_colptr, mut p_rowval, mut p_nz) = (vec![0], Vec::new(), Vec::new());
    for j in 0..nb {
        for i in 0..=j {
            let mut v: f64 = (0..nb).map(|k| mm[i * nb + k] * mm[j * nb + k]).sum();
            if i == j {
                v += ridge;
            }
            p_rowval.push(i);
            p_nz.push(v);
        }
        p_colptr.push(p_rowval.len());
    }
    for t in 0..ns {
        if quadratic {
            p_rowval.push(nb + t);
            p_nz.push(rng.random_range(10.0..200.0));
        }
        p_colptr.push(p_rowval.len());
    }
    let mut q: Vec<f64> = (0..nb).map(|_| rng.random_range(-50.0..50.0)).collect();
    q.extend((0..ns).map(|_| rng.random_range(100.0..1000.0)));
    let m = b.len();
    let p = CscMatrix::new(n, n, p_colptr, p_rowval, p_nz);
    let a = CscMatrix::new(m, n, a_colptr, a_rowval, a_nz);
    Owned { nb, qp: CscQp { p, a, q, b } }
}

fn clarabel_solution(qp: &Owned) -> (Vec<f64>, f64) {
    let m = qp.b.len();
    let settings = DefaultSettingsBuilder::default().verbose(false).build().unwrap();
    let mut s =
        DefaultSolver::new(&qp.p, &qp.q, &qp.a, &qp.b, &[NonnegativeConeT(m)], settings).unwrap();
    s.solve();
    assert!(
        matches!(s.solution.status, clarabel::solver::SolverStatus::Solved),
        "{:?}",
        s.solution.status
    );
    let x = s.solution.x.clone();
    let obj = qp.objective(&x);
    (x, obj)
}

/// The KKT residuals of (x, z): stationarity, primal infeasibility and complementarity, each
/// as an ∞-norm.
fn kkt(qp: &Owned, x: &[f64], z: &[f64]) -> (f64, f64, f64) {
    let data = qp.data();
    let mut ip = StructuredIp::default();
    ip.prepare(&data).unwrap();
    ip.gather(&qp.a.nzval);
    let mut st = vec![0.0; qp.n()];
    StructuredIp::p_times(&data, x, &mut st);
    for (s, q) in st.iter_mut().zip(&qp.q) {
        *s += q;
    }
    ip.at_times_add(&data, z, &mut st);
    let mut ax = vec![0.0; qp.b.len()];
    ip.a_times(x, &mut ax);
    let inf = |v: &mut dyn Iterator<Item = f64>| v.fold(0.0_f64, |a, x| a.max(x));
    let stat = inf(&mut st.iter().map(|v| v.abs()));
    let primal = inf(&mut ax.iter().zip(&qp.b).map(|(a, b)| a - b));
    let comp = inf(&mut ax.iter().zip(&qp.b).zip(z).map(|((a, b), z)| (z * (b - a)).abs()));
    (stat, primal, comp)
}

#[test]
fn matches_clarabel_on_random_working_set_qps() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for case in 0..40 {
        let nb = [1, 3, 6, 12][case % 4];
        let ns = [0, 1, 5, 40, 300][case % 5];
        let quadratic = case % 3 != 0;
        // Every other case as ill-conditioned as the SQP's smallest regularisation allows: there
        // the objective, not the minimiser, is what a tolerance on the gap pins down.
        let ridge = if case % 2 == 0 { 1e-3 } else { 0.1 };
        let qp = random_qp(&mut rng, nb, ns, quadratic, ridge);
        let mut ip = StructuredIp::default();
        ip.solve(&qp.data(), None).unwrap_or_else(|e| panic!("case {case}: {e:?}"));
        let (xc, obj_c) = clarabel_solution(&qp);
        let obj = qp.objective(&ip.x);
        let scale = obj_c.abs().max(1.0);
        assert!((obj - obj_c).abs() <= 1e-7 * scale, "case {case}: {obj} vs clarabel {obj_c}");
        let (stat, primal, comp) = kkt(&qp, &ip.x, &ip.z);
        let q_inf = qp.q.iter().fold(0.0_f64, |a, v| a.max(v.abs()));
        assert!(stat <= 1e-7 * (1.0 + q_inf), "case {case}: stationarity {stat}");
        assert!(primal <= 1e-7, "case {case}: infeasibility {primal}");
        assert!(comp <= 1e-6 * scale, "case {case}: complementarity {comp}");
        assert!(ip.z.iter().all(|&z| z >= 0.0), "case {case}");
        // The blocked inputs, on the well-conditioned cases.
        for j in (0..nb).filter(|_| ridge >= 0.1) {
            assert!(
                (ip.x[j] - xc[j]).abs() <= 1e-5 * (1.0 + xc[j].abs()),
                "case {case}, input {j}: {} vs clarabel {}",
                ip.x[j],
                xc[j]
            );
        }
        assert!(ip.iterations < MAX_ITERATIONS, "case {case}");
    }
}

/// Relative perturbation of the copies of a base gradient in [`clustered_qp`].
const PERTURB: f64 = 1e-13;
/// Spread of their bounds, K.
const SPREAD: f64 = 1e-3;

/// Loads of one cluster have nearly the same sensitivities: `copies` soft rows per base
/// gradient, perturbed by [`PERTURB`], their bounds within ±[`SPREAD`] of each other, so that
/// many are active together (more active rows than blocks, nearly dependent).
fn clustered_qp(rng: &mut ChaCha8Rng, nb: usize, bases: usize, copies: usize) -> Owned {
    let mut qp = random_qp(rng, nb, bases * copies, true, 1e-3);
    let base: Vec<Vec<f64>> = (0..bases)
        .map(|_| (0..nb).map(|j| rng.random_range(0.05..0.3) / (1.0 + j as f64)).collect())
        .collect();
    let centres: Vec<f64> = (0..bases).map(|_| rng.random_range(0.5..1.5)).collect();
    // Every slack's rows get its base's gradient (sign kept: lower rows negative).
    let ns = bases * copies;
    let mut row_base = vec![usize::MAX; qp.b.len()];
    for t in 0..ns {
        let c = nb + t;
        for idx in qp.a.colptr[c]..qp.a.colptr[c + 1] {
            row_base[qp.a.rowval[idx]] = t / copies;
        }
    }
    for j in 0..nb {
        for idx in qp.qp.a.colptr[j]..qp.qp.a.colptr[j + 1] {
            let r = qp.qp.a.rowval[idx];
            let k = row_base[r];
            if k != usize::MAX {
                let sign = qp.qp.a.nzval[idx].signum();
                let v = base[k][j] * (1.0 + PERTURB * rng.random_range(-1.0..1.0));
                qp.qp.a.nzval[idx] = if sign == 0.0 { 0.0 } else { sign * v };
            }
        }
    }
    for (r, &k) in row_base.iter().enumerate() {
        let is_sign_row = qp.qp.b[r] == 0.0;
        if k != usize::MAX && !is_sign_row {
            qp.qp.b[r] = centres[k] + rng.random_range(-SPREAD..SPREAD);
        }
    }
    qp
}

#[test]
fn solves_nearly_dependent_active_rows_without_clarabel() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for case in 0..30 {
        let qp = clustered_qp(&mut rng, 12, 2 + case % 5, 200);
        let mut ip = StructuredIp::default();
        ip.solve(&qp.data(), None).unwrap_or_else(|e| panic!("case {case}: {e:?}"));
        let (_, obj_c) = clarabel_solution(&qp);
        let obj = qp.objective(&ip.x);
        assert!(
            (obj - obj_c).abs() <= 1e-7 * obj_c.abs().max(1.0),
            "case {case}: {obj} vs {obj_c}"
        );
        let (stat, primal, _) = kkt(&qp, &ip.x, &ip.z);
        let q_inf = qp.q.iter().fold(0.0_f64, |a, v| a.max(v.abs()));
        assert!(stat <= 1e-7 * (1.0 + q_inf), "case {case}: stationarity {stat}");
        assert!(primal <= 1e-7, "case {case}: infeasibility {primal}");
    }
}

#[test]
fn refuses_rows_with_two_slacks() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut qp = random_qp(&mut rng, 2, 2, true, 0.1);
    // Put slack 1 into the first soft row (which holds slack 0): column 3 gets row of column 2.
    let first_soft = qp.a.rowval[qp.a.colptr[2]];
    let c3 = qp.a.colptr[3];
    qp.a.rowval.insert(c3, first_soft);
    qp.a.nzval.insert(c3, -1.0);
    for p in &mut qp.a.colptr[4..] {
        *p += 1;
    }
    let mut ip = StructuredIp::default();
    assert_eq!(ip.solve(&qp.data(), None), Err(StructuredFailure::Structure));
}

#[test]
fn reuses_its_maps_for_new_values() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let qp = random_qp(&mut rng, 6, 30, true, 1e-3);
    let mut ip = StructuredIp::default();
    ip.solve(&qp.data(), None).unwrap();
    let mut other = qp;
    for v in &mut other.b {
        *v += 0.3;
    }
    for v in &mut other.q[..6] {
        *v = -*v;
    }
    ip.solve(&other.data(), None).unwrap();
    let (_, obj_c) = clarabel_solution(&other);
    let obj = other.objective(&ip.x);
    assert!((obj - obj_c).abs() <= 1e-7 * obj_c.abs().max(1.0), "{obj} vs {obj_c}");
}
