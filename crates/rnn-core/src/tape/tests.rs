//! Gradient checks of every tape op against central finite differences, and the fused
//! GRU/LSTM steps against their composition from elementary ops.
//!
//! For a scalar `L(θ)` built on the tape, the central difference
//! `(L(θ + h e_i) - L(θ - h e_i)) / 2h` has error `O(h²)`; with `h = 1e-5` and values of order
//! one this is ~1e-10, far below the tolerance `1e-6 (1 + |g|)` used here. Each op's output is
//! reduced to a scalar by `Σ w ⊙ out` with fixed random weights `w` (through the `mul` and
//! `sum` ops, so these are exercised too).

use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::*;

type Build<'a> = dyn Fn(&mut Tape, &[NodeId]) -> Result<NodeId, RnnError> + 'a;

fn random(n: usize, rng: &mut ChaCha8Rng, scale: f64) -> Vec<f64> {
    (0..n).map(|_| scale * rng.random_range(-1.0..1.0)).collect()
}

/// Evaluates `Σ w ⊙ build(vars)`; returns the loss and the gradients of all variables.
fn eval(
    shapes: &[(usize, usize)],
    vals: &[Vec<f64>],
    build: &Build<'_>,
    seed: u64,
    grads: bool,
) -> (f64, Vec<Vec<f64>>) {
    let mut tape = Tape::new();
    let vars: Vec<NodeId> =
        shapes.iter().zip(vals).map(|(&(r, c), v)| tape.variable(r, c, v).unwrap()).collect();
    let out = build(&mut tape, &vars).unwrap();
    let (r, c) = tape.shape(out);
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xABCD);
    let w = tape.constant(r, c, &random(r * c, &mut rng, 1.0)).unwrap();
    let prod = tape.mul(out, w).unwrap();
    let loss = tape.sum(prod).unwrap();
    let l = tape.value(loss)[0];
    if !grads {
        return (l, vec![]);
    }
    tape.backward(loss).unwrap();
    (l, vars.iter().map(|&v| tape.grad(v).to_vec()).collect())
}

#[track_caller]
fn check(shapes: &[(usize, usize)], seed: u64, build: &Build) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let vals: Vec<Vec<f64>> = shapes.iter().map(|&(r, c)| random(r * c, &mut rng, 1.0)).collect();
    check_at(shapes, &vals, seed, build);
}

/// [`check`] at given variable values.
#[track_caller]
fn check_at(shapes: &[(usize, usize)], vals: &[Vec<f64>], seed: u64, build: &Build) {
    let vals = vals.to_vec();
    let (_, grads) = eval(shapes, &vals, build, seed, true);
    let h = 1e-5;
    for (vi, v) in vals.iter().enumerate() {
        for i in 0..v.len() {
            let mut plus = vals.clone();
            plus[vi][i] += h;
            let mut minus = vals.clone();
            minus[vi][i] -= h;
            let fd = (eval(shapes, &plus, build, seed, false).0
                - eval(shapes, &minus, build, seed, false).0)
                / (2.0 * h);
            let g = grads[vi][i];
            assert!(
                (fd - g).abs() <= 1e-6 * (1.0 + g.abs()),
                "variable {vi} element {i}: tape {g}, fd {fd}"
            );
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(12))]

    #[test]
    fn matmul_ops(m in 1usize..4, k in 1usize..5, n in 1usize..4, seed in any::<u64>()) {
        check(&[(m, k), (k, n)], seed, &|t, v| t.matmul(v[0], v[1]));
        check(&[(m, k), (n, k)], seed, &|t, v| t.matmul_t(v[0], v[1]));
        check(&[(m, k), (n, k), (1, n)], seed, &|t, v| t.linear(v[0], v[1], v[2]));
    }

    #[test]
    fn elementwise_ops(m in 1usize..4, n in 1usize..5, seed in any::<u64>()) {
        check(&[(m, n), (m, n)], seed, &|t, v| t.add(v[0], v[1]));
        check(&[(m, n), (1, n)], seed, &|t, v| t.add(v[0], v[1]));
        check(&[(m, n), (m, n)], seed, &|t, v| t.sub(v[0], v[1]));
        check(&[(m, n), (1, n)], seed, &|t, v| t.sub(v[0], v[1]));
        check(&[(m, n), (m, n)], seed, &|t, v| t.mul(v[0], v[1]));
        check(&[(m, n)], seed, &|t, v| t.mul(v[0], v[0]));
        check(&[(m, n), (1, n)], seed, &|t, v| t.mul(v[0], v[1]));
        check(&[(m, n)], seed, &|t, v| t.one_minus(v[0]));
        check(&[(m, n)], seed, &|t, v| t.sigmoid(v[0]));
        check(&[(m, n)], seed, &|t, v| t.tanh(v[0]));
        // relu has a kink at 0: its values are kept at least 0.01 away from it, so the
        // central difference with h = 1e-5 never straddles it.
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let a: Vec<f64> = random(m * n, &mut rng, 1.0)
            .into_iter()
            .map(|x| if x.abs() < 0.01 { 0.01f64.copysign(x) } else { x })
            .collect();
        check_at(&[(m, n)], std::slice::from_ref(&a), seed, &|t, v| t.relu(v[0]));
        // The penalty of the trainer: mse(relu(y M + c), 0) over two steps. The squared hinge
        // is continuously differentiable, so a difference across the kink errs by O(h) only
        // within h of it.
        let (mm, c) = (random(n * 2, &mut rng, 1.0), random(2, &mut rng, 1.0));
        check_at(&[(m, n), (m, n)], &[a.clone(), a], seed, &move |t, v| {
            let (w, b) = (t.constant(n, 2, &mm)?, t.constant(1, 2, &c)?);
            let mut hinges = Vec::new();
            for &y in v {
                let lin = t.matmul(y, w)?;
                let lin = t.add(lin, b)?;
                hinges.push(t.relu(lin)?);
            }
            t.mse(&hinges, &vec![0.0; 2 * m * 2], None)
        });
    }

    #[test]
    fn structural_ops(m in 1usize..4, a in 1usize..4, b in 1usize..4, seed in any::<u64>()) {
        check(&[(m, a), (m, b)], seed, &|t, v| t.concat(&[v[0], v[1], v[0]]));
        check(&[(m, a + b)], seed, &|t, v| t.slice(v[0], a, b));
        check(&[(m, a)], seed, &|t, v| t.sum(v[0]));
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let target = random(m * (a + b), &mut rng, 1.0);
        let mask: Vec<f64> = (0..m * (a + b)).map(|i| if i % 3 == 1 { 0.0 } else { 1.0 }).collect();
        let (t2, m2) = (target.clone(), mask.clone());
        check(&[(m, a), (m, b)], seed, &move |t, v| t.mse(&[v[0], v[1]], &t2, Some(&m2)));
        check(&[(m, a), (m, b)], seed, &move |t, v| t.mse(&[v[0], v[1]], &target, None));
    }

    #[test]
    fn fused_cells(bsz in 1usize..4, ni in 1usize..4, hd in 1usize..4, seed in any::<u64>()) {
        check(&[(bsz, ni), (bsz, hd), (3 * hd, ni), (3 * hd, hd), (1, 3 * hd), (1, 3 * hd)], seed,
            &|t, v| t.gru_step(v[0], v[1], v[2], v[3], v[4], v[5]));
        check(&[(bsz, ni), (bsz, 2 * hd), (4 * hd, ni), (4 * hd, hd), (1, 4 * hd), (1, 4 * hd)], seed,
            &|t, v| t.lstm_step(v[0], v[1], v[2], v[3], v[4], v[5]));
    }
}

/// The fused GRU/LSTM steps give the same value and the same gradients (w.r.t. input, state
/// and all four parameters) as the composition of elementary ops, to rounding.
#[test]
fn fused_matches_composed() {
    use crate::cells::{Cell, CellKind};
    use crate::params::ParamStore;
    for kind in [CellKind::Gru, CellKind::Lstm] {
        let (bsz, ni, hd) = (3, 4, 5);
        let mut params = ParamStore::new();
        let cell = Cell::new(kind, &mut params, "c.", 0, ni, hd).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        cell.init_pytorch(&mut params, &mut rng);
        let x = random(bsz * ni, &mut rng, 1.0);
        let s = random(bsz * cell.state_size(), &mut rng, 1.0);
        let w = random(bsz * cell.state_size(), &mut rng, 1.0);
        let mut results = Vec::new();
        for fused in [true, false] {
            let mut tape = Tape::new();
            tape.begin(&params);
            let xv = tape.variable(bsz, ni, &x).unwrap();
            let sv = tape.variable(bsz, cell.state_size(), &s).unwrap();
            let out = if fused {
                cell.step_tape(&mut tape, xv, sv)
            } else {
                cell.step_tape_composed(&mut tape, xv, sv)
            }
            .unwrap();
            let wv = tape.constant(bsz, cell.state_size(), &w).unwrap();
            let p = tape.mul(out, wv).unwrap();
            let l = tape.sum(p).unwrap();
            tape.backward(l).unwrap();
            results.push((
                tape.value(out).to_vec(),
                tape.grad(xv).to_vec(),
                tape.grad(sv).to_vec(),
                tape.param_grads().to_vec(),
            ));
        }
        let close = |a: &[f64], b: &[f64]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-12);
        let (f, c) = (&results[0], &results[1]);
        assert!(close(&f.0, &c.0), "{kind:?} value");
        assert!(close(&f.1, &c.1), "{kind:?} d/dx");
        assert!(close(&f.2, &c.2), "{kind:?} d/dstate");
        assert!(close(&f.3, &c.3), "{kind:?} d/dparams");
    }
}

/// Shape mismatches are typed errors, not panics.
#[test]
fn shape_errors_are_typed() {
    let mut tape = Tape::new();
    let a = tape.constant(2, 3, &[0.0; 6]).unwrap();
    let b = tape.constant(2, 2, &[0.0; 4]).unwrap();
    assert!(matches!(tape.matmul(a, b), Err(RnnError::ShapeMismatch { op: "matmul", .. })));
    assert!(matches!(tape.add(a, b), Err(RnnError::ShapeMismatch { op: "add", .. })));
    assert!(matches!(tape.mul(a, b), Err(RnnError::ShapeMismatch { op: "mul", .. })));
    let row = tape.constant(1, 2, &[0.0; 2]).unwrap();
    assert!(matches!(tape.mul(a, row), Err(RnnError::ShapeMismatch { op: "mul", .. })));
    assert!(matches!(tape.slice(a, 2, 2), Err(RnnError::ShapeMismatch { op: "slice", .. })));
    assert!(matches!(tape.constant(2, 2, &[0.0; 3]), Err(RnnError::ShapeMismatch { .. })));
    assert!(matches!(tape.backward(a), Err(RnnError::ShapeMismatch { op: "backward", .. })));
    assert!(matches!(tape.mse(&[a], &[0.0; 5], None), Err(RnnError::ShapeMismatch { .. })));
    let w = tape.constant(6, 2, &[0.0; 12]).unwrap();
    let bias = tape.constant(1, 6, &[0.0; 6]).unwrap();
    assert!(matches!(
        tape.gru_step(a, b, w, w, bias, bias),
        Err(RnnError::ShapeMismatch { op: "gru_step", .. })
    ));
}

/// Reusing a tape: after `reset` the second pass gives identical results and the buffers
/// do not grow (no allocation in steady state).
#[test]
fn tape_reuse_keeps_capacity() {
    let mut tape = Tape::new();
    let run = |tape: &mut Tape| {
        tape.reset();
        let x = tape.variable(2, 3, &[0.1, 0.2, 0.3, -0.4, 0.5, 0.6]).unwrap();
        let mut h = x;
        for _ in 0..50 {
            h = tape.tanh(h).unwrap();
        }
        let l = tape.sum(h).unwrap();
        tape.backward(l).unwrap();
        (tape.grad(x).to_vec(), tape.vals.capacity(), tape.nodes.capacity(), tape.grads.capacity())
    };
    let first = run(&mut tape);
    let second = run(&mut tape);
    assert_eq!(first, second);
}
