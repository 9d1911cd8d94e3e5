//! Exact step Jacobians against finite differences, their zero pattern against reduced-graph
//! reachability, and the tape (forward and gradient) against the step.

use super::*;

#[test]
fn pi_jacobians_match_finite_differences() {
    // Central differences with h = 1e-6 have an error O(h²) ≈ 1e-12 times third
    // derivatives of order one, far below the 1e-6 tolerance.
    let (net, reduced) = aroma();
    for (kind, total) in
        [(ModelKind::PiGru, true), (ModelKind::PiLstm, true), (ModelKind::PiGru, false)]
    {
        let cfg = pi_config(kind, HiddenSizes::List(vec![3, 3, 3, 4, 5, 6]), total);
        let file = layout(&net, &reduced, &cfg);
        let model = Model::new(&file, 11).unwrap();
        check_jacobians_fd(&model, 2);
        // In physical units too (Scaled).
        check_jacobians_fd(&model.into_physical(&file).unwrap(), 3);
    }
    // A cyclic network: delayed edges add state entries.
    let net = cyclic_network();
    let reduced = reduce(&net);
    for kind in [ModelKind::PiGru, ModelKind::PiLstm] {
        let file = layout(&net, &reduced, &pi_config(kind, HiddenSizes::Uniform(3), true));
        assert!(file.subnets().iter().any(|s| !s.delayed_inputs.is_empty()));
        let model = Model::new(&file, 12).unwrap();
        let Model::Pi(pi) = &model else { unreachable!() };
        assert!(pi.n_delayed() > 0);
        check_jacobians_fd(&model, 4);
    }
    // The standard GRU of the same layout.
    let (net, reduced) = aroma();
    let file = layout(&net, &reduced, &pi_config(ModelKind::Gru, HiddenSizes::Uniform(4), true));
    assert_eq!(file.architecture.stacked(), Some((4, 6)));
    check_jacobians_fd(&Model::new(&file, 13).unwrap(), 5);
}

/// Nodes from which `to` can be reached along reduced edges (including `to` itself).
fn ancestors(reduced: &ReducedGraph, to: NodeId) -> BTreeSet<NodeId> {
    let mut seen = BTreeSet::from([to]);
    let mut stack = vec![to];
    while let Some(n) = stack.pop() {
        for &p in reduced.predecessors(n) {
            if seen.insert(p) {
                stack.push(p);
            }
        }
    }
    seen
}

#[test]
fn jacobian_zeros_are_exactly_where_the_reduced_graph_has_no_path() {
    // One step: Ts_i, Tc_i, qc_i and the next state of load i depend on the state and the
    // demand of load j iff j = i or j reaches i in the reduced graph (its Ts_j feeds i through
    // a chain of same-step inputs); the return outputs and state depend on everything. With
    // generic random weights every structurally possible entry is non-zero. Without the
    // Ptot input, the demand P_j enters only load j's sub-network.
    let (net, reduced) = aroma();
    let loads = net.load_ids();
    for total in [false, true] {
        let cfg = pi_config(ModelKind::PiGru, HiddenSizes::List(vec![2, 2, 3, 3, 4, 4]), total);
        let file = layout(&net, &reduced, &cfg);
        let Model::Pi(model) = Model::new(&file, 21).unwrap() else { unreachable!() };
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        let d = model.dims();
        let (x, u) = (random(d.n_x, &mut rng, 0.7), random(d.n_u, &mut rng, 1.0));
        let jac = exact_jacobians(&model, &x, &u);
        // Sub-network s (evaluation order = loads ascending, then return for AROMA).
        let load_of = |s: usize| loads.get(s).copied();
        let depends = |s_out: usize, s_src: usize| match (load_of(s_out), load_of(s_src)) {
            (None, _) => true,
            (Some(_), None) => false,
            (Some(i), Some(j)) => ancestors(&reduced, i).contains(&j),
        };
        let owner_of_output = |o: usize| {
            let name = &file.outputs[o];
            file.subnets().iter().position(|s| s.outputs.contains(name)).unwrap()
        };
        for s_src in 0..model.n_subnets() {
            for col in model.state_range(s_src) {
                for o in 0..d.n_y {
                    let want = depends(owner_of_output(o), s_src);
                    assert_eq!(
                        jac.c[(o, col)] != 0.0,
                        want,
                        "C[{}, x of {s_src}]",
                        file.outputs[o]
                    );
                }
                for s_dst in 0..model.n_subnets() {
                    for row in model.state_range(s_dst) {
                        let want = depends(s_dst, s_src);
                        assert_eq!(jac.a[(row, col)] != 0.0, want, "A[{s_dst}, {s_src}]");
                    }
                }
            }
        }
        // D: T0s reaches every output; P_j reaches load i iff j ~> i (without Ptot), all
        // outputs with Ptot.
        for o in 0..d.n_y {
            assert!(jac.d[(o, 0)] != 0.0, "D[{}, T0s]", file.outputs[o]);
            for (jl, _) in loads.iter().enumerate() {
                let want = total || depends(owner_of_output(o), jl);
                assert_eq!(jac.d[(o, 1 + jl)] != 0.0, want, "D[{}, P_{}]", file.outputs[o], jl + 1);
            }
        }
    }
}

#[test]
fn tape_forward_equals_free_run_of_the_step() {
    // The training forward pass (tape, batched, time-major) and the controller's step
    // (one sample, zero initial state) are two implementations of the same map.
    let cyclic = cyclic_network();
    let (aroma_net, aroma_red) = aroma();
    let cyclic_red = reduce(&cyclic);
    for (net, reduced) in [(&aroma_net, &aroma_red), (&cyclic, &cyclic_red)] {
        for kind in [ModelKind::PiGru, ModelKind::PiLstm] {
            let file = layout(net, reduced, &pi_config(kind, HiddenSizes::Uniform(3), true));
            check_tape_matches_step(&Model::new(&file, 31).unwrap(), &format!("{kind:?}"));
        }
    }
}

#[test]
fn tape_gradient_matches_finite_differences() {
    // d(loss)/d(theta) of the windowed MSE through the wiring (slices, concats, delayed
    // edges) against central differences on a few parameters of every tensor.
    let net = cyclic_network();
    let reduced = reduce(&net);
    let file = layout(&net, &reduced, &pi_config(ModelKind::PiGru, HiddenSizes::Uniform(2), true));
    let mut model = Model::new(&file, 41).unwrap();
    let (batch, steps, n_u, n_y) = (2, 5, model.n_inputs(), model.n_outputs());
    let mut rng = ChaCha8Rng::seed_from_u64(10);
    let u = random(batch * steps * n_u, &mut rng, 1.0);
    let target = random(batch * steps * n_y, &mut rng, 1.0);
    let loss = |m: &Model, tape: &mut Tape| {
        let window = WindowInputs::new(&u, batch, steps, n_u).unwrap();
        tape.begin(m.params());
        let mut outs = Vec::new();
        m.forward_window(tape, &window, &mut outs).unwrap();
        tape.mse(&outs, &target, None).unwrap()
    };
    let mut tape = Tape::new();
    let l = loss(&model, &mut tape);
    tape.backward(l).unwrap();
    let grads = tape.param_grads().to_vec();
    let ids: Vec<_> = model.params().ids().collect();
    for id in ids {
        let off = model.params().offset(id);
        let len = model.params().get(id).len();
        for k in [0, len / 2, len - 1] {
            let i = off + k;
            let h = 1e-6;
            let v0 = model.params().values()[i];
            model.params_mut().values_mut()[i] = v0 + h;
            let lp = loss(&model, &mut tape);
            let lp = tape.value(lp)[0];
            model.params_mut().values_mut()[i] = v0 - h;
            let lm = loss(&model, &mut tape);
            let lm = tape.value(lm)[0];
            model.params_mut().values_mut()[i] = v0;
            let fd = (lp - lm) / (2.0 * h);
            let name = model.params().name(id).to_string();
            assert!(
                (grads[i] - fd).abs() <= 1e-6 * (1.0 + fd.abs()),
                "{name}[{k}]: {} vs {fd}",
                grads[i]
            );
        }
    }
}
