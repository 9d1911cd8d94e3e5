//! Unit tests of `pi-rnn`: wiring on AROMA, exact Jacobians against finite differences, the
//! zero pattern of the Jacobians against reduced-graph reachability, tape/step agreement,
//! save/load, the state-size rule and the typed errors.

use std::collections::BTreeSet;

use dhs_graph::generate::{GenConfig, random_network};
use dhs_graph::{Network, NodeId, ReducedGraph, reduce};
use faer::Mat;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rnn_core::{SequenceModel, StepJacobians, Tape, TrainableModel, WindowInputs};

use crate::{
    HiddenRule, HiddenSizes, Model, ModelConfig, ModelFile, ModelKind, PiRnn, PiRnnError,
    SplitConfig, SubnetSpec, Table, check_loads, free_run_metrics, model_file, rule_hidden,
    signal_names,
};

pub(crate) fn aroma() -> (Network, ReducedGraph) {
    let net = dhs_graph::aroma();
    let reduced = reduce(&net);
    (net, reduced)
}

pub(crate) fn pi_config(kind: ModelKind, hidden: HiddenSizes, total_power: bool) -> ModelConfig {
    ModelConfig {
        kind,
        hidden,
        layers: None,
        total_power_input: total_power,
        clusters: None,
        substation_hidden: None,
    }
}

/// The sub-networks of a PI model file, to edit.
pub(crate) fn subnets_mut(file: &mut ModelFile) -> &mut Vec<SubnetSpec> {
    match &mut file.architecture {
        crate::Architecture::PiGru { subnets } | crate::Architecture::PiLstm { subnets } => subnets,
        other => panic!("not a PI model: {other:?}"),
    }
}

/// A layout with made-up statistics (mean 10 j, std 1 + j/4 for the j-th signal) so that
/// the `Ptot` maps are not the identity.
pub(crate) fn layout(net: &Network, reduced: &ReducedGraph, cfg: &ModelConfig) -> ModelFile {
    let mut file = model_file(net, reduced, cfg, 300.0, 3).expect("layout");
    for (j, name) in signal_names(&file).into_iter().enumerate() {
        file.signals.insert(name, [10.0 * j as f64, 1.0 + j as f64 / 4.0]);
    }
    file
}

pub(crate) fn random(n: usize, rng: &mut ChaCha8Rng, scale: f64) -> Vec<f64> {
    (0..n).map(|_| scale * rng.random_range(-1.0..1.0)).collect()
}

/// A generated network with at least one delayed reduced edge into a load (a supply cycle).
pub(crate) fn cyclic_network() -> Network {
    for seed in 0..500 {
        let net = random_network(&GenConfig {
            n_nodes: 9,
            n_loads: 5,
            n_extra_loops: 3,
            n_bidirectional: 2,
            seed,
        });
        let reduced = reduce(&net);
        if reduced.delayed_edges().iter().any(|&(_, to)| to != reduced.station()) {
            return net;
        }
    }
    unreachable!("some seed below 500 gives a cyclic reduced graph")
}

#[test]
fn aroma_wiring_follows_the_reduced_graph() {
    // Paper, "PI-RNN modelling applied to the AROMA DHS": v1 = v2 = T0s, v3 = Ts_1,
    // v4 = v5 = [Ts_2, Ts_3], the return network takes (Tc_l, qc_l) of every load.
    let (net, reduced) = aroma();
    let cfg = pi_config(ModelKind::PiGru, HiddenSizes::List(vec![6, 6, 6, 8, 12, 16]), true);
    let file = model_file(&net, &reduced, &cfg, 300.0, 1).unwrap();
    let prefixes: Vec<&str> = file.subnets().iter().map(|s| s.prefix.as_str()).collect();
    assert_eq!(prefixes, ["load1.", "load2.", "load3.", "load4.", "load5.", "return."]);
    let inputs = |i: usize| file.subnets()[i].inputs.clone();
    assert_eq!(inputs(0), ["T0s", "P_1", "Ptot_1"]);
    assert_eq!(inputs(1), ["T0s", "P_2", "Ptot_2"]);
    assert_eq!(inputs(2), ["Ts_1", "P_3", "Ptot_3"]);
    assert_eq!(inputs(3), ["Ts_2", "Ts_3", "P_4", "Ptot_4"]);
    assert_eq!(inputs(4), ["Ts_2", "Ts_3", "P_5", "Ptot_5"]);
    assert_eq!(
        inputs(5),
        ["Tc_1", "qc_1", "Tc_2", "qc_2", "Tc_3", "qc_3", "Tc_4", "qc_4", "Tc_5", "qc_5"]
    );
    assert_eq!(file.subnets()[3].outputs, ["Ts_4", "Tc_4", "qc_4"]);
    assert_eq!(file.subnets()[5].outputs, ["T0r", "q0"]);
    let hidden: Vec<usize> = file.subnets().iter().map(|s| s.hidden).collect();
    assert_eq!(hidden, [6, 6, 6, 8, 12, 16]);
    assert!(file.subnets().iter().all(|s| s.delayed_inputs.is_empty()));
    assert_eq!(file.inputs, ["T0s", "P_1", "P_2", "P_3", "P_4", "P_5"]);
    assert_eq!(file.outputs[..5], ["T0r", "q0", "Ts_1", "Tc_1", "qc_1"]);
    assert_eq!(file.outputs.len(), 17);
}

#[test]
fn aroma_load4_sees_ts2_ts3_p4_and_the_other_demands() {
    // Numerically: at one step the input vector of load 4 (normalised) must be exactly
    // [Ts_2(k), Ts_3(k), P_4(k), Ptot_4(k)] where Ts_2, Ts_3 are the model's outputs of the
    // same step and, de-normalised, Ptot_4 = P_1 + P_2 + P_3 + P_5.
    let (net, reduced) = aroma();
    let cfg = pi_config(ModelKind::PiGru, HiddenSizes::List(vec![3, 3, 3, 4, 8, 9]), true);
    let file = layout(&net, &reduced, &cfg);
    let Model::Pi(model) = Model::new(&file, 5).unwrap() else { unreachable!() };
    let d = model.dims();
    assert_eq!(d.n_x, 30);
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let (x, u) = (random(d.n_x, &mut rng, 0.8), random(d.n_u, &mut rng, 1.5));
    let seen = model.subnet_inputs(&x, &u);
    let (mut x_next, mut y) = (vec![0.0; d.n_x], vec![0.0; d.n_y]);
    model.step(&x, &u, &mut x_next, &mut y, &mut vec![0.0; model.scratch_len()]);
    let out = |name: &str| y[file.outputs.iter().position(|o| o == name).unwrap()];
    let stat = |name: &str| file.signals[name];
    let phys = |j: usize| u[j] * stat(&file.inputs[j])[1] + stat(&file.inputs[j])[0];
    let ptot4_phys = phys(1) + phys(2) + phys(3) + phys(5);
    let [m, s] = stat("Ptot_4");
    let want = [out("Ts_2"), out("Ts_3"), u[4], (ptot4_phys - m) / s];
    assert_eq!(seen[3].len(), 4);
    for (a, b) in seen[3].iter().zip(want) {
        assert!((a - b).abs() <= 1e-12 * (1.0 + b.abs()), "load 4 input {a} != {b}");
    }
}

fn fd_jacobians(model: &dyn SequenceModel, x: &[f64], u: &[f64]) -> StepJacobians {
    let d = model.dims();
    let mut jac = StepJacobians::zeros(d);
    let mut scratch = vec![0.0; model.scratch_len()];
    let h = 1e-6;
    let eval = |x: &[f64], u: &[f64], scratch: &mut [f64]| {
        let (mut xn, mut y) = (vec![0.0; d.n_x], vec![0.0; d.n_y]);
        model.step(x, u, &mut xn, &mut y, scratch);
        (xn, y)
    };
    for j in 0..d.n_x + d.n_u {
        let (mut xp, mut up) = (x.to_vec(), u.to_vec());
        let (mut xm, mut um) = (x.to_vec(), u.to_vec());
        if j < d.n_x {
            xp[j] += h;
            xm[j] -= h;
        } else {
            up[j - d.n_x] += h;
            um[j - d.n_x] -= h;
        }
        let (xnp, yp) = eval(&xp, &up, &mut scratch);
        let (xnm, ym) = eval(&xm, &um, &mut scratch);
        for i in 0..d.n_x {
            let v = (xnp[i] - xnm[i]) / (2.0 * h);
            if j < d.n_x { jac.a[(i, j)] = v } else { jac.b[(i, j - d.n_x)] = v }
        }
        for i in 0..d.n_y {
            let v = (yp[i] - ym[i]) / (2.0 * h);
            if j < d.n_x { jac.c[(i, j)] = v } else { jac.d[(i, j - d.n_x)] = v }
        }
    }
    jac
}

pub(crate) fn exact_jacobians(model: &dyn SequenceModel, x: &[f64], u: &[f64]) -> StepJacobians {
    let d = model.dims();
    let mut jac = StepJacobians::zeros(d);
    let (mut xn, mut y) = (vec![0.0; d.n_x], vec![0.0; d.n_y]);
    let (mut xn2, mut y2) = (vec![0.0; d.n_x], vec![0.0; d.n_y]);
    let mut scratch = vec![0.0; model.scratch_len()];
    model.step_jacobians(x, u, &mut xn, &mut y, &mut jac, &mut scratch);
    model.step(x, u, &mut xn2, &mut y2, &mut scratch);
    assert_eq!(xn, xn2, "step_jacobians and step give the same next state");
    assert_eq!(y, y2, "step_jacobians and step give the same output");
    jac
}

#[track_caller]
fn check_close(name: &str, a: &Mat<f64>, b: &Mat<f64>) {
    for i in 0..a.nrows() {
        for j in 0..a.ncols() {
            let (p, q) = (a[(i, j)], b[(i, j)]);
            assert!((p - q).abs() <= 1e-6 * (1.0 + q.abs()), "{name}[{i},{j}]: {p} vs fd {q}");
        }
    }
}

#[track_caller]
pub(crate) fn check_jacobians_fd(model: &dyn SequenceModel, seed: u64) {
    let d = model.dims();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (x, u) = (random(d.n_x, &mut rng, 0.7), random(d.n_u, &mut rng, 1.5));
    let (ex, fd) = (exact_jacobians(model, &x, &u), fd_jacobians(model, &x, &u));
    check_close("A", &ex.a, &fd.a);
    check_close("B", &ex.b, &fd.b);
    check_close("C", &ex.c, &fd.c);
    check_close("D", &ex.d, &fd.d);
    // The forward-mode directions of the controller against the dense Jacobians.
    let w = 4;
    let (dx, du) = (random(d.n_x * w, &mut rng, 1.0), random(d.n_u * w, &mut rng, 1.0));
    let err = rnn_core::tangent_mismatch(model, &x, &u, w, &dx, &du);
    assert!(err < 1e-12, "step_tangents against the Jacobians: {err:e}");
}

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

pub(crate) fn tape_outputs(model: &Model, u: &[f64], batch: usize, steps: usize) -> Vec<f64> {
    let n_u = model.n_inputs();
    let window = WindowInputs::new(u, batch, steps, n_u).unwrap();
    let mut tape = Tape::new();
    tape.begin(model.params());
    let mut outs = Vec::new();
    model.forward_window(&mut tape, &window, &mut outs).unwrap();
    outs.iter().flat_map(|&o| tape.value(o).to_vec()).collect()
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

/// The tape forward of `model` over a random batch of 2 windows of 6 steps equals, sample by
/// sample, the free run of its f64 step from the zero state (to 1e-12).
#[track_caller]
pub(crate) fn check_tape_matches_step(model: &Model, label: &str) {
    let d = model.dims();
    let (batch, steps) = (2, 6);
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let u = random(batch * steps * d.n_u, &mut rng, 1.0);
    let tape = tape_outputs(model, &u, batch, steps);
    for b in 0..batch {
        let ub: Vec<f64> = (0..steps)
            .flat_map(|k| u[(k * batch + b) * d.n_u..(k * batch + b + 1) * d.n_u].to_vec())
            .collect();
        let mut y = vec![0.0; steps * d.n_y];
        model.simulate(&vec![0.0; d.n_x], &ub, &mut y, &mut vec![0.0; d.n_x]);
        for k in 0..steps {
            for j in 0..d.n_y {
                let (a, e) = (tape[(k * batch + b) * d.n_y + j], y[k * d.n_y + j]);
                assert!((a - e).abs() < 1e-12, "{label} step {k} batch {b} out {j}");
            }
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

#[test]
fn parameter_names_follow_the_contract() {
    let (net, reduced) = aroma();
    let file = layout(&net, &reduced, &pi_config(ModelKind::PiGru, HiddenSizes::Uniform(2), true));
    let model = Model::new(&file, 1).unwrap();
    let p = model.params();
    let names: Vec<&str> = p.ids().map(|id| p.name(id)).collect();
    for n in [
        "load3.gru.weight_ih_l0",
        "load3.gru.bias_hh_l0",
        "return.head.bias",
        "return.gru.weight_hh_l0",
    ] {
        assert!(names.contains(&n), "{n} in {names:?}");
    }
    // load4 sees 4 inputs: weight_ih [3H, 4]; return sees 10.
    assert_eq!(p.shape(p.id("load4.gru.weight_ih_l0").unwrap()), (6, 4));
    assert_eq!(p.shape(p.id("return.gru.weight_ih_l0").unwrap()), (6, 10));
    assert_eq!(p.shape(p.id("load1.head.weight").unwrap()), (3, 2));
    let lstm = layout(&net, &reduced, &pi_config(ModelKind::PiLstm, HiddenSizes::Uniform(2), true));
    let m = Model::new(&lstm, 1).unwrap();
    assert!(m.params().id("load2.lstm.weight_ih_l0").is_some());
}

#[test]
fn save_and_load_round_trip() {
    let (net, reduced) = aroma();
    for cfg in [
        pi_config(ModelKind::PiGru, HiddenSizes::List(vec![3, 3, 3, 4, 8, 9]), true),
        pi_config(ModelKind::Gru, HiddenSizes::Uniform(5), true),
    ] {
        let file = layout(&net, &reduced, &cfg);
        let model = Model::new(&file, 7).unwrap();
        let json = file.to_json_string().unwrap();
        let bytes = model.to_safetensors_bytes().unwrap();
        let (file2, model2) = Model::load(&json, &bytes).unwrap();
        assert_eq!(file2, file);
        assert_eq!(model2, model);
    }
}

#[test]
fn state_size_rule_grows_with_distance() {
    let (net, reduced) = aroma();
    let rule = HiddenRule { min: 4, max: 12, return_hidden: 16 };
    let sizes = rule_hidden(&net, &reduced, &rule);
    let loads = net.load_ids();
    assert_eq!(sizes.len(), loads.len() + 1);
    assert_eq!(sizes[loads.len()], 16);
    let dist: Vec<f64> = loads.iter().map(|&l| reduced.distance_m(l).unwrap()).collect();
    for a in 0..loads.len() {
        for b in 0..loads.len() {
            if dist[a] < dist[b] {
                assert!(sizes[a] <= sizes[b], "farther load {b} gets fewer states");
            }
        }
    }
    assert_eq!(*sizes[..loads.len()].iter().min().unwrap(), 4);
    assert_eq!(*sizes[..loads.len()].iter().max().unwrap(), 12);
}

#[test]
fn free_run_of_the_model_itself_fits_perfectly() {
    // y = the model's own free-run outputs: FIT and every R² are 100 %.
    let (net, reduced) = aroma();
    let file = layout(&net, &reduced, &pi_config(ModelKind::PiGru, HiddenSizes::Uniform(3), true));
    let model = Model::new(&file, 2).unwrap();
    let d = model.dims();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let t = 50;
    let u = random(t * d.n_u, &mut rng, 1.0);
    let mut y = vec![0.0; t * d.n_y];
    model.simulate(&vec![0.0; d.n_x], &u, &mut y, &mut vec![0.0; d.n_x]);
    let (m, _) = free_run_metrics(&model, &file.outputs, &u, &y, 5).unwrap();
    assert!((m.fit_mean - 100.0).abs() < 1e-9 && (m.r2_min - 100.0).abs() < 1e-9);
    assert_eq!(m.per_output.len(), 17);
}

/// The error quantiles against data built from the model's own free run: y = ŷ − δ with a
/// known δ per output, so e = δ σ in physical units. A constant δ gives every free-run
/// quantile δ σ and a zero horizon statistic; a ramp δ(k) = a k gives the type-7 quantiles of
/// a k σ over the block, and of a j σ with j = 1..=H taken (n − j) times (the starts that
/// reach j steps) for the horizon.
#[test]
fn error_quantiles_of_a_known_error() {
    let (net, reduced) = aroma();
    let file = layout(&net, &reduced, &pi_config(ModelKind::PiGru, HiddenSizes::Uniform(3), true));
    let model = Model::new(&file, 2).unwrap();
    let d = model.dims();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let (t, washout, h) = (60, 5, 7);
    let u = random(t * d.n_u, &mut rng, 1.0);
    let mut pred = vec![0.0; t * d.n_y];
    model.simulate(&vec![0.0; d.n_x], &u, &mut pred, &mut vec![0.0; d.n_x]);
    let std: Vec<f64> = (0..d.n_y).map(|j| 0.5 + j as f64).collect();
    let (c, a) = (0.3, 0.01);
    // output 0: constant δ = c; output 1: ramp δ = a (k − washout); the rest exact.
    let mut y = pred.clone();
    for k in 0..t {
        y[k * d.n_y] -= c;
        y[k * d.n_y + 1] -= a * (k as f64 - washout as f64);
    }
    let q =
        crate::ErrorQuantiles::compute(&model, &file.outputs, &std, &u, &y, washout, h).unwrap();
    q.validate().unwrap();
    assert_eq!((q.levels.as_slice(), q.horizon_steps), (&crate::QUANTILE_LEVELS[..], h));
    let type7 = |mut v: Vec<f64>, p: f64| {
        v.sort_by(f64::total_cmp);
        let hh = p * (v.len() - 1) as f64;
        let lo = hh.floor() as usize;
        v[lo] + (hh - lo as f64) * (v[(lo + 1).min(v.len() - 1)] - v[lo])
    };
    let n = t - washout;
    let ramp: Vec<f64> = (0..n).map(|k| a * k as f64 * std[1]).collect();
    let steps: Vec<f64> =
        (1..=h).flat_map(|j| std::iter::repeat_n(a * j as f64 * std[1], n - j)).collect();
    use crate::ErrorStatistic::{FreeRun, Horizon};
    for &p in &crate::QUANTILE_LEVELS {
        let close = |x: Option<f64>, want: f64| {
            let x = x.expect("recorded");
            assert!((x - want).abs() < 1e-9, "level {p}: {x} vs {want}");
        };
        close(q.quantile(FreeRun, &file.outputs[0], p), c * std[0]);
        close(q.quantile(Horizon, &file.outputs[0], p), 0.0);
        close(q.quantile(FreeRun, &file.outputs[1], p), type7(ramp.clone(), p));
        close(q.quantile(Horizon, &file.outputs[1], p), type7(steps.clone(), p));
        close(q.quantile(FreeRun, &file.outputs[2], p), 0.0);
    }
    assert_eq!(q.quantile(FreeRun, &file.outputs[0], 0.97), None);
    assert_eq!(q.quantile(FreeRun, "Ts_99", 0.95), None);
    assert!(
        crate::ErrorQuantiles::compute(&model, &file.outputs, &std, &u, &y, washout, 0).is_err()
    );
    let mut bad = q.clone();
    bad.levels[0] = 0.9;
    assert!(bad.validate().is_err());
}

#[test]
fn typed_errors() {
    let (net, reduced) = aroma();
    // Wrong number of hidden sizes.
    let cfg = pi_config(ModelKind::PiGru, HiddenSizes::List(vec![3, 3, 3]), true);
    assert!(matches!(
        model_file(&net, &reduced, &cfg, 300.0, 1),
        Err(PiRnnError::Config { field: "hidden", .. })
    ));
    // A distance rule for a standard model, an inverted rule.
    let rule = HiddenSizes::DistanceRule(HiddenRule { min: 1, max: 2, return_hidden: 3 });
    let cfg = pi_config(ModelKind::Gru, rule, true);
    assert!(matches!(cfg.validate(), Err(PiRnnError::Config { field: "hidden_rule", .. })));
    let rule = HiddenSizes::DistanceRule(HiddenRule { min: 3, max: 2, return_hidden: 3 });
    let cfg = pi_config(ModelKind::PiGru, rule, true);
    assert!(matches!(cfg.validate(), Err(PiRnnError::Config { field: "hidden_rule", .. })));
    // A sub-network input that nothing produces, and one produced later but not delayed.
    let good = layout(&net, &reduced, &pi_config(ModelKind::PiGru, HiddenSizes::Uniform(3), true));
    let mut bad = good.clone();
    subnets_mut(&mut bad)[3].inputs[0] = "Ts_9".into();
    let err = PiRnn::from_file(&bad).unwrap_err();
    assert!(
        matches!(&err, PiRnnError::Wiring { prefix, input, .. } if prefix == "load4." && input == "Ts_9")
    );
    assert!(err.to_string().contains("Ts_9"));
    let mut bad = good.clone();
    subnets_mut(&mut bad)[0].inputs[0] = "Ts_5".into();
    assert!(matches!(PiRnn::from_file(&bad), Err(PiRnnError::Wiring { .. })));
    // Missing tensor in safetensors.
    let std_file =
        layout(&net, &reduced, &pi_config(ModelKind::Gru, HiddenSizes::Uniform(3), true));
    let bytes = Model::new(&std_file, 1).unwrap().to_safetensors_bytes().unwrap();
    assert!(matches!(
        Model::load(&good.to_json_string().unwrap(), &bytes),
        Err(PiRnnError::Rnn(_))
    ));
    // Data columns for other loads than the network's.
    let cols: Vec<String> = ["time_s", "T0s", "P_1", "P_2", "P_7"].map(String::from).to_vec();
    assert!(matches!(check_loads(&net, &cols), Err(PiRnnError::LoadMismatch { .. })));
    // A missing column, a ragged table, a bad split.
    let table = Table::new(cols.clone(), vec![0.0; 10]).unwrap();
    assert!(matches!(table.signal("Ts_1", 0..2), Err(PiRnnError::MissingColumn { .. })));
    assert!(matches!(Table::new(cols, vec![0.0; 7]), Err(PiRnnError::Data { .. })));
    let split = SplitConfig { samples: None, train: 0.9, val: 0.2 };
    assert!(matches!(split.split(100, 5), Err(PiRnnError::Config { .. })));
}

#[test]
fn ptot_signal_of_a_table_sums_the_other_demands() {
    let cols: Vec<String> = ["T0s", "P_1", "P_2", "P_3"].map(String::from).to_vec();
    let table = Table::new(cols, vec![70.0, 1.0, 2.0, 4.0, 71.0, 10.0, 20.0, 40.0]).unwrap();
    assert_eq!(table.signal("Ptot_2", 0..2).unwrap(), [5.0, 50.0]);
    let split = SplitConfig { samples: Some(100), train: 0.7, val: 0.15 }.split(200, 5).unwrap();
    assert_eq!((split.train, split.val, split.test), ([0, 70], [70, 85], [85, 100]));
}

/// The two golden models: AROMA's PI-GRU30 wiring and a cyclic generated network (delayed
/// inputs), with made-up statistics and seeded weights.
fn golden_models() -> Vec<(&'static str, ModelFile, Model)> {
    let (net, reduced) = aroma();
    let aroma_cfg = pi_config(ModelKind::PiGru, HiddenSizes::List(vec![3, 3, 3, 4, 8, 9]), true);
    let aroma_file = layout(&net, &reduced, &aroma_cfg);
    let cyclic = cyclic_network();
    let cyclic_file = layout(
        &cyclic,
        &reduce(&cyclic),
        &pi_config(ModelKind::PiGru, HiddenSizes::Uniform(3), true),
    );
    let a = Model::new(&aroma_file, 101).unwrap();
    let c = Model::new(&cyclic_file, 102).unwrap();
    vec![("aroma", aroma_file, a), ("cyclic", cyclic_file, c)]
}

// The golden test reads (and, to regenerate, writes) the committed PyTorch files under
// tests/golden/: the one file access of this crate, in a test.
#[allow(clippy::disallowed_methods, clippy::disallowed_types)]
#[test]
fn golden_pytorch_forward() {
    // tests/golden/pi_gru_torch.py re-implements the forward semantics of `docs/formats.md` §5 in
    // PyTorch from model.json + model.safetensors and wrote io.safetensors (inputs u and
    // outputs y, physical units, float64). Both sides compute in f64, so they agree to
    // rounding (1e-9 on values of order 10-100). With PI_RNN_WRITE_GOLDEN=1 the model files
    // are (re)written for the script instead.
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden");
    for (name, file, model) in golden_models() {
        let d = dir.join(name);
        if std::env::var_os("PI_RNN_WRITE_GOLDEN").is_some() {
            std::fs::create_dir_all(&d).unwrap();
            std::fs::write(d.join("model.json"), file.to_json_string().unwrap()).unwrap();
            std::fs::write(d.join("model.safetensors"), model.to_safetensors_bytes().unwrap())
                .unwrap();
            continue;
        }
        // The committed model files are the ones this code builds, and writes byte for byte.
        let json = std::fs::read_to_string(d.join("model.json")).unwrap();
        assert_eq!(json, file.to_json_string().unwrap(), "{name}: model.json bytes");
        let bytes = std::fs::read(d.join("model.safetensors")).unwrap();
        let (file2, model2) = Model::load(&json, &bytes).unwrap();
        assert_eq!(file2, file, "{name}: model.json");
        assert_eq!(model2, model, "{name}: weights");
        let io = rnn_core::ParamStore::from_safetensors_bytes(
            &std::fs::read(d.join("io.safetensors")).unwrap(),
        )
        .unwrap();
        let u = io.get(io.id("u").unwrap()).to_vec();
        let y_torch = io.get(io.id("y").unwrap()).to_vec();
        // The one loader of model directories gives the same model; the PyTorch check runs
        // on its physical-units model.
        let loaded = crate::LoadedModel::from_bytes(&json, &bytes).unwrap();
        assert_eq!((loaded.file(), loaded.normalised()), (&file, &model), "{name}: loader");
        assert_eq!((loaded.split(), loaded.washout()), (None, None));
        let phys = loaded.model();
        let dims = phys.dims();
        let mut y = vec![0.0; y_torch.len()];
        phys.simulate(&vec![0.0; dims.n_x], &u, &mut y, &mut vec![0.0; dims.n_x]);
        assert_eq!(y.len(), 40 * dims.n_y);
        let worst = y.iter().zip(&y_torch).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        assert!(worst < 1e-9, "{name}: max |rust - torch| = {worst}");
    }
}

/// The epoch benchmark's body (`benches/main.rs`) at its smallest size: 2100 samples of
/// smooth synthetic signals (every block of the split longer than a window), four training
/// windows in one batch, then validation; one epoch runs and gives a finite loss and FIT.
#[test]
fn epoch_bench_body_runs_at_smallest_size() {
    let aroma = dhs_graph::AROMA_TOML;
    let mut columns = vec!["time_s".to_string(), "T0s".into(), "T0r".into(), "q0".into()];
    for i in 1..=5 {
        columns.extend(["P", "Ts", "Tc", "qc"].map(|s| format!("{s}_{i}")));
    }
    let n = 2100;
    let data = (0..n)
        .flat_map(|k| {
            (0..columns.len()).map(move |c| {
                if c == 0 { 300.0 * k as f64 } else { (0.05 * k as f64 + c as f64).sin() }
            })
        })
        .collect();
    let table = Table::new(columns, data).unwrap();
    let model = ModelConfig {
        kind: ModelKind::PiGru,
        hidden: HiddenSizes::List(vec![3, 3, 3, 4, 8, 9]),
        layers: None,
        total_power_input: true,
        clusters: None,
        substation_hidden: None,
    };
    let split = SplitConfig { samples: None, train: 0.7, val: 0.15 };
    let train = rnn_core::TrainConfig { batch_size: 4, ..Default::default() };
    let mut bench =
        crate::bench_support::aroma_epoch_bench(aroma, &model, &split, &train, &table, 1).unwrap();
    assert_eq!(bench.windows_per_epoch(), 4);
    assert_eq!(bench.steps_per_epoch(), 4 * 300 + 315);
    let (loss, fit) = bench.run_epoch().unwrap();
    assert!(loss.is_finite() && fit.is_finite());
}

/// A data table on a small generated network: `time_s` every 300 s, multilevel inputs held
/// for a few samples, and outputs from a seeded teacher PI-GRU, so a student can learn them.
fn teacher_table(n_rows: usize) -> (Network, Table) {
    let net = random_network(&GenConfig {
        n_nodes: 6,
        n_loads: 3,
        n_extra_loops: 0,
        n_bidirectional: 0,
        seed: 3,
    });
    let cfg = pi_config(ModelKind::PiGru, HiddenSizes::Uniform(3), true);
    let file = model_file(&net, &reduce(&net), &cfg, 300.0, 7).unwrap();
    let table = teacher_rows(file, n_rows, [600.0, 140.0], [300.0, 100.0]);
    (net, table)
}

/// The rows of [`teacher_table`] for the teacher layout `file`: statistics T0s [75, 5],
/// Ptot_* `ptot`, P_* `demand` ([mean, std]), others [0, 1]; weights from seed 7; inputs
/// T0s = 75 + 5 z and P = mean + std z with z uniform in [-1.5, 1.5), redrawn every 6 samples
/// and with probability 0.1 in between (seed 11).
pub(crate) fn teacher_rows(
    mut file: ModelFile,
    n_rows: usize,
    ptot: [f64; 2],
    demand: [f64; 2],
) -> Table {
    for name in signal_names(&file) {
        let stat = match name.as_str() {
            "T0s" => [75.0, 5.0],
            n if n.starts_with("Ptot_") => ptot,
            n if n.starts_with("P_") => demand,
            _ => [0.0, 1.0],
        };
        file.signals.insert(name, stat);
    }
    let teacher = Model::new(&file, 7).unwrap().into_physical(&file).unwrap();
    let d = teacher.dims();
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut u = vec![0.0; n_rows * d.n_u];
    let mut level = vec![0.0; d.n_u];
    for k in 0..n_rows {
        for (j, l) in level.iter_mut().enumerate() {
            if k % 6 == 0 || rng.random_range(0.0..1.0) < 0.1 {
                let z = rng.random_range(-1.5..1.5);
                *l = if j == 0 { 75.0 + 5.0 * z } else { demand[0] + demand[1] * z };
            }
        }
        u[k * d.n_u..(k + 1) * d.n_u].copy_from_slice(&level);
    }
    let mut y = vec![0.0; n_rows * d.n_y];
    teacher.simulate(&vec![0.0; d.n_x], &u, &mut y, &mut vec![0.0; d.n_x]);
    let mut columns = vec!["time_s".to_string()];
    columns.extend(file.inputs.iter().cloned());
    columns.extend(file.outputs.iter().cloned());
    let mut values = Vec::with_capacity(n_rows * columns.len());
    for k in 0..n_rows {
        values.push(300.0 * k as f64);
        values.extend_from_slice(&u[k * d.n_u..(k + 1) * d.n_u]);
        values.extend_from_slice(&y[k * d.n_y..(k + 1) * d.n_y]);
    }
    Table::new(columns, values).unwrap()
}

/// The small identification of these tests: 3 epochs of 4 windows of 30 samples (washout 8,
/// batches of 2) of a PI-GRU with 2 states per sub-network.
pub(crate) fn identify_config() -> crate::IdentifyConfig {
    crate::IdentifyConfig {
        model: pi_config(ModelKind::PiGru, HiddenSizes::Uniform(2), true),
        split: SplitConfig::default(),
        train: rnn_core::TrainConfig {
            epochs: 3,
            window_len: 30,
            windows_per_epoch: Some(4),
            washout: 8,
            batch_size: 2,
            ..rnn_core::TrainConfig::default()
        },
    }
}

/// `identify` gives a model whose recorded test FIT is exactly the one of a separate free
/// run of the model loaded back from the serialised model.json + safetensors bytes.
#[test]
fn identify_then_load_reproduces_the_test_metrics_bit_exactly() {
    let (net, table) = teacher_table(400);
    let cfg = identify_config();
    let mut epochs = 0;
    let out = crate::identify(&net, &table, &cfg, 5, &mut |_| epochs += 1).unwrap();
    assert_eq!(epochs, out.report.history.len());
    assert_eq!(out.split, SplitConfig::default().split(400, 30).unwrap());
    assert_eq!((out.split.train, out.split.test), ([0, 280], [340, 400]));
    assert_eq!((out.washout, out.file.file.seed, out.file.file.tau_s), (8, 5, 300.0));
    assert!(out.test.fit_mean.is_finite());

    let json = out.model_json().unwrap();
    let loaded = crate::LoadedModel::from_bytes(&json, &out.safetensors().unwrap()).unwrap();
    assert_eq!(loaded.trained_file(), &out.file);
    assert_eq!((loaded.kind(), loaded.tau_s(), loaded.seed()), (ModelKind::PiGru, 300.0, 5));
    assert_eq!((loaded.split(), loaded.washout()), (Some(&out.split), Some(8)));
    assert_eq!(loaded.inputs(), ["T0s", "P_3", "P_4", "P_5"].map(String::from));
    assert_eq!(loaded.signals(), &out.file.file.signals);
    let rows = out.split.block("test").unwrap();
    let (u, y) = crate::normalised_io(loaded.file(), &table, rows.clone()).unwrap();
    let (test, pred) =
        free_run_metrics(loaded.normalised(), loaded.outputs(), &u, &y, out.washout).unwrap();
    assert_eq!(test, out.test, "bit-exact metrics after the JSON + safetensors round trip");
    assert_eq!(Some(&test), out.file.test.as_ref());
    // The recorded validation error is what the loaded model computes from the data again.
    let recorded = loaded.validation_error().expect("recorded by the identification");
    assert_eq!(recorded.horizon_steps, 72);
    assert_eq!(&loaded.compute_validation_error(&table).unwrap(), recorded);

    // The physical model is the normalised one with the file's statistics.
    let phys = loaded.model();
    let d = phys.dims();
    let u_phys = table.select(loaded.inputs(), rows).unwrap();
    let mut y_phys = vec![0.0; u_phys.len() / d.n_u * d.n_y];
    phys.simulate(&vec![0.0; d.n_x], &u_phys, &mut y_phys, &mut vec![0.0; d.n_x]);
    let mut expect = pred;
    loaded.normalization(loaded.outputs()).unwrap().denormalize_in_place(&mut expect);
    for (a, b) in y_phys.iter().zip(&expect) {
        assert!((a - b).abs() <= 1e-9 * (1.0 + b.abs()), "{a} vs {b}");
    }

    // A second seed from the same preparation trains another model; the same seed again
    // gives the same bytes.
    let prep = crate::Identification::prepare(&net, &table, &cfg).unwrap();
    let again = prep.train(5, &mut |_| {}).unwrap();
    assert_eq!(again.safetensors().unwrap(), out.safetensors().unwrap());
    assert_ne!(
        prep.train(6, &mut |_| {}).unwrap().safetensors().unwrap(),
        again.safetensors().unwrap()
    );
}

/// The trained-model JSON has exactly the keys (and layout) of the former writer, which
/// merged the extras into the model description's JSON object.
#[test]
fn trained_model_json_keeps_the_file_layout() {
    let (net, table) = teacher_table(300);
    let mut cfg = identify_config();
    cfg.train.epochs = 1;
    let out = crate::identify(&net, &table, &cfg, 1, &mut |_| {}).unwrap();
    let mut v = serde_json::to_value(&out.file.file).unwrap();
    let obj = v.as_object_mut().unwrap();
    obj.insert("split".into(), serde_json::to_value(&out.split).unwrap());
    obj.insert("washout".into(), out.washout.into());
    obj.insert("best_epoch".into(), out.report.best_epoch.into());
    obj.insert("best_val_fit".into(), serde_json::to_value(out.report.best_val_fit).unwrap());
    obj.insert("epochs_run".into(), out.report.history.len().into());
    obj.insert("test".into(), serde_json::to_value(&out.test).unwrap());
    let q = out.file.validation_error.as_ref().expect("the identification records it");
    obj.insert("validation_error".into(), serde_json::to_value(q).unwrap());
    // The one addition since: the network record that `--init-from` matches against.
    let network = out.file.network.as_ref().expect("the identification records it");
    obj.insert("network".into(), serde_json::to_value(network).unwrap());
    let former = serde_json::to_string_pretty(&v).unwrap() + "\n";
    assert_eq!(out.model_json().unwrap(), former);
    // A bare model description (no extras) loads too, without split and washout.
    let bare = out.file.file.to_json_string().unwrap();
    let loaded = crate::LoadedModel::from_bytes(&bare, &out.safetensors().unwrap()).unwrap();
    assert_eq!((loaded.split(), loaded.washout()), (None, None));
    assert_eq!(loaded.trained_file(), &crate::TrainedModelFile::new(out.file.file.clone()));
    // Non-finite metrics are written as null and read back.
    let mut nan = out.file.clone();
    nan.test.as_mut().unwrap().r2_min = f64::NAN;
    nan.best_val_fit = Some(f64::NAN);
    let text = nan.to_json_string().unwrap();
    assert!(text.contains("\"r2_min\": null"));
    let back = crate::TrainedModelFile::from_json_str(&text).unwrap();
    assert!(back.test.unwrap().r2_min.is_nan());
    assert_eq!(back.best_val_fit, None);
}

#[test]
fn identification_needs_a_uniform_time_column() {
    let (net, table) = teacher_table(300);
    let cfg = identify_config();
    let (mut columns, mut values) = table.clone().into_parts();
    let n = columns.len();
    // Without time_s.
    let no_time = Table::new(
        columns[1..].to_vec(),
        values.chunks_exact(n).flat_map(|r| r[1..].to_vec()).collect(),
    )
    .unwrap();
    let err = crate::identify(&net, &no_time, &cfg, 1, &mut |_| {}).unwrap_err();
    assert!(err.to_string().contains("no `time_s` column"), "{err}");
    // Non-uniform spacing at data row 51.
    values[50 * n] += 1.0;
    let bumpy = Table::new(columns.clone(), values.clone()).unwrap();
    let err = crate::identify(&net, &bumpy, &cfg, 1, &mut |_| {}).unwrap_err();
    assert!(matches!(&err, PiRnnError::Csv { row: 51, .. }), "{err}");
    assert!(err.to_string().starts_with("row 51: column `time_s`"), "{err}");
    // One row only.
    columns.truncate(n);
    let one = Table::new(columns, values[..n].to_vec()).unwrap();
    assert!(matches!(one.tau_s(), Err(PiRnnError::Data { .. })));
    assert_eq!(table.tau_s().unwrap(), 300.0);
}

#[test]
fn csv_tables_and_their_errors_name_the_row() {
    let t = Table::from_csv_str("time_s, T0s ,P_1\n0,70,1.5\n300,71,2\n").unwrap();
    assert_eq!(t.columns(), ["time_s", "T0s", "P_1"]);
    assert_eq!(t.signal("T0s", 0..2).unwrap(), [70.0, 71.0]);
    let cases = [
        ("time_s,T0s\n0,70\n300,x\n", "row 2: column `T0s`: `x` is not a finite number"),
        ("time_s,T0s\n0,70\n300,NaN\n", "row 2: column `T0s`"),
        ("time_s,T0s\n0,70\n300,71\n600\n", "row 3: "),
        ("time_s,T0s\n", "row 1: no data rows"),
        ("time_s,time_s\n0,1\n", "column `time_s` appears twice"),
        // Physical ranges (`docs/formats.md` §4) and a strictly increasing time.
        ("time_s,T0s\n0,70\n300,-500\n", "row 2: column `T0s`: -500.0 is out of range"),
        ("time_s,Ts_3\n0,1e300\n", "row 1: column `Ts_3`: 1e300 is out of range"),
        ("time_s,P_1\n0,1\n300,-2\n", "row 2: column `P_1`: -2.0 is out of range"),
        ("time_s,T0r,q0\n0,50,1\n300,50,1e300\n", "row 2: column `q0`: 1e300 is out of range"),
        ("time_s,T0s\n0,70\n300,70\n300,70\n", "row 3: column `time_s`: 300.0 is not larger"),
        ("time_s,T0s\n0,70\n300,70\n200,70\n", "row 3: column `time_s`: 200.0 is not larger"),
    ];
    for (text, want) in cases {
        let err = Table::from_csv_str(text).unwrap_err().to_string();
        assert!(err.contains(want), "{err:?} should contain {want:?}");
    }
    assert!(matches!(
        Table::from_csv_str("a,b\n1,2\n1,inf\n"),
        Err(PiRnnError::Csv { row: 2, column: Some(c), .. }) if c == "b"
    ));
}

#[derive(serde::Deserialize)]
struct ModelTable {
    model: ModelConfig,
}

fn parse_model(text: &str) -> Result<ModelConfig, String> {
    toml::from_str::<ModelTable>(text).map(|t| t.model).map_err(|e| e.to_string())
}

/// Sizes that set memory are bounded before allocation, and a negative size says so (not
/// "did not match any variant").
#[test]
fn model_sizes_are_bounded_and_negative_sizes_named() {
    let gru = |hidden: &str| {
        let text = format!("[model]\nkind = \"gru\"\nhidden = {hidden}\nlayers = 1\n");
        parse_model(&text).and_then(|m| m.validate().map_err(|e| e.to_string()))
    };
    assert!(gru("1024").is_ok());
    let e = gru("3000000").unwrap_err();
    assert!(e.contains("hidden") && e.contains("above the limit 1024"), "{e}");
    let e = gru("-3").unwrap_err();
    assert!(e.contains("hidden size -3: must be a positive integer"), "{e}");
    let pi = "[model]\nkind = \"pi_gru\"\nhidden = [4, -1, 3]\n";
    let e = parse_model(pi).unwrap_err();
    assert!(e.contains("hidden size -1"), "{e}");
    let ss = parse_model("[model]\nkind = \"ss\"\n[model.ss]\norder = 1000000\n").unwrap();
    let e = ss.validate().unwrap_err().to_string();
    assert!(e.contains("ss.order") && e.contains("above the limit 200"), "{e}");
}

#[test]
fn old_hidden_forms_parse_to_the_enum() {
    let uniform = parse_model("[model]\nkind = \"gru\"\nhidden = 9\nlayers = 6\n").unwrap();
    assert_eq!(uniform.hidden, HiddenSizes::Uniform(9));
    assert_eq!((uniform.layers, uniform.total_power_input), (Some(6), true));
    let list = parse_model("[model]\nkind = \"pi_gru\"\nhidden = [6, 6, 6, 8, 12, 16]\n").unwrap();
    assert_eq!(list.hidden, HiddenSizes::List(vec![6, 6, 6, 8, 12, 16]));
    let rule = parse_model(
        "[model]\nkind = \"pi_gru\"\ntotal_power_input = false\n\
         [model.hidden_rule]\nmin = 4\nmax = 12\nreturn_hidden = 16\n",
    )
    .unwrap();
    let want = HiddenRule { min: 4, max: 12, return_hidden: 16 };
    assert_eq!(rule.hidden, HiddenSizes::DistanceRule(want));
    assert!(!rule.total_power_input);
    // Serialising gives the same forms back.
    for cfg in [uniform, list, rule] {
        let text = toml::to_string(&cfg).unwrap();
        assert_eq!(toml::from_str::<ModelConfig>(&text).unwrap(), cfg, "{text}");
    }
    let both = "[model]\nkind = \"pi_gru\"\nhidden = 3\n[model.hidden_rule]\n\
                min = 1\nmax = 2\nreturn_hidden = 3\n";
    assert!(parse_model(both).unwrap_err().contains("either `hidden` or `hidden_rule`"));
    assert!(parse_model("[model]\nkind = \"gru\"\n").unwrap_err().contains("`hidden`"));
    assert!(parse_model("[model]\nkind = \"gru\"\nhidden = 3\nwidth = 2\n").is_err());
}

/// model.json (`docs/formats.md` §5): the written layout of every family (the common fields in
/// the documented order, the family's own fields between `signals` and `seed`, nothing of the
/// other families), the read-back, unknown fields ignored, and the errors naming the field.
#[test]
fn model_file_layout_of_every_family_and_errors() {
    use crate::{Architecture, MODEL_FORMAT};
    use rnn_core::{ArxOrders, Normalization, OeOrders, SsOrder};
    let inputs = vec!["T0s".to_string(), "P_1".to_string()];
    let outputs = vec!["T0r".to_string()];
    let mut file = ModelFile {
        format: MODEL_FORMAT.into(),
        tau_s: 300.0,
        inputs: inputs.clone(),
        outputs: outputs.clone(),
        signals: Default::default(),
        architecture: Architecture::Gru { hidden: 3, layers: 2 },
        seed: 8,
    };
    let un = Normalization::new(vec![75.0, 300.0], vec![5.0, 100.0]).unwrap();
    let yn = Normalization::new(vec![45.0], vec![2.0]).unwrap();
    file.set_signals(&inputs, &un).unwrap();
    file.set_signals(&outputs, &yn).unwrap();
    assert!(matches!(file.set_signals(&inputs, &yn), Err(PiRnnError::Rnn(_))));
    let common = r#""tau_s":300.0,"inputs":["T0s","P_1"],"outputs":["T0r"],"signals":{"P_1":[300.0,100.0],"T0r":[45.0,2.0],"T0s":[75.0,5.0]},"#;
    let sub = SubnetSpec {
        prefix: "return.".into(),
        inputs: inputs.clone(),
        outputs: outputs.clone(),
        hidden: 2,
        layers: 1,
        delayed_inputs: vec![],
        loads: vec![],
    };
    let sub_json = r#""subnets":[{"prefix":"return.","inputs":["T0s","P_1"],"outputs":["T0r"],"hidden":2,"layers":1,"delayed_inputs":[]}],"#;
    let cases = [
        (Architecture::Gru { hidden: 3, layers: 2 }, "gru", r#""hidden":3,"layers":2,"#),
        (Architecture::Lstm { hidden: 3, layers: 2 }, "lstm", r#""hidden":3,"layers":2,"#),
        (Architecture::PiGru { subnets: vec![sub.clone()] }, "pi_gru", sub_json),
        (Architecture::PiLstm { subnets: vec![sub] }, "pi_lstm", sub_json),
        (
            Architecture::Arx { arx: Some(ArxOrders { na: 1, nb: 2, nk: 0 }) },
            "arx",
            r#""arx":{"na":1,"nb":2,"nk":0},"#,
        ),
        (Architecture::Arx { arx: None }, "arx", ""),
        (
            Architecture::Oe { oe: OeOrders { nb: 2, nf: 1, nk: 0 } },
            "oe",
            r#""oe":{"nb":2,"nf":1,"nk":0},"#,
        ),
        (Architecture::Ss { ss: SsOrder { order: 3 } }, "ss", r#""ss":{"order":3},"#),
    ];
    for (architecture, kind, own) in cases {
        let f = ModelFile { architecture, ..file.clone() };
        let want = format!(r#"{{"format":"dhs-rnn/1","kind":"{kind}",{common}{own}"seed":8}}"#);
        assert_eq!(serde_json::to_string(&f).unwrap(), want);
        let back: ModelFile = serde_json::from_str(&want).unwrap();
        assert_eq!(back, f, "{kind}");
        assert_eq!(serde_json::to_value(back.kind()).unwrap(), kind);
        if own.is_empty() {
            // ARX before the identification has chosen its orders: readable, not valid.
            assert!(matches!(f.validate(), Err(PiRnnError::ModelFile { field: "arx", .. })));
            continue;
        }
        let text = f.to_json_string().unwrap();
        assert_eq!(ModelFile::from_json_str(&text).unwrap(), f, "{kind}");
        let extra = text.replacen('{', "{\n  \"comment\": [1, 2],", 1);
        assert_eq!(ModelFile::from_json_str(&extra).unwrap(), f, "{kind}: unknown field");
    }
    let text = file.to_json_string().unwrap();
    assert_eq!(ModelFile::from_json_str(&text).unwrap().normalization(&inputs).unwrap(), un);
    let field = |text: &str| match ModelFile::from_json_str(text) {
        Err(PiRnnError::ModelFile { field, .. }) => field,
        other => panic!("{other:?}"),
    };
    assert_eq!(field(&text.replace("dhs-rnn/1", "dhs-rnn/2")), "format");
    assert_eq!(field(&text.replace("\"P_1\": [", "\"P_9\": [")), "signals");
    assert_eq!(field(&text.replace("\"hidden\": 3", "\"hidden\": 0")), "hidden/layers");
    let json_err = |text: &str| match ModelFile::from_json_str(text) {
        Err(PiRnnError::Json(e)) => e.to_string(),
        other => panic!("{other:?}"),
    };
    json_err("{");
    assert!(json_err(&text.replace("\"hidden\": 3,", "")).contains("hidden"));
    assert!(json_err(&text.replace("\"gru\"", "\"tcn\"")).contains("tcn"));
    assert!(json_err(&text.replace("\"kind\": \"gru\",", "")).contains("kind"));
    let pi = text.replace("\"gru\"", "\"pi_gru\"");
    assert!(json_err(&pi).contains("subnets"));
    let no_subnets = pi.replacen("\"hidden\": 3,", "\"subnets\": [],", 1);
    assert_eq!(field(&no_subnets), "subnets");
}

/// The supply/return pairs of the physics-informed loss come from the output names: one per
/// load (ascending id, whatever the output order), typed errors for a lone temperature or
/// no pair, and the violation share counts rows where any load has `Tc > Ts`.
#[test]
fn supply_return_pairs_from_output_names() {
    let outputs = dhs_signals::model_outputs(&[2, 1]);
    let pairs = crate::SupplyReturnPairs::from_outputs(&outputs).unwrap();
    let at = |name: &str| outputs.iter().position(|n| n == name).unwrap();
    assert_eq!(pairs.pairs(), &[(1, at("Ts_1"), at("Tc_1")), (2, at("Ts_2"), at("Tc_2"))]);
    let lone: Vec<String> = ["T0r", "Ts_1", "Tc_1", "Ts_3"].map(String::from).to_vec();
    let err = crate::SupplyReturnPairs::from_outputs(&lone).unwrap_err().to_string();
    assert!(err.contains("Tc_3"), "{err}");
    let none: Vec<String> = ["T0r", "q0"].map(String::from).to_vec();
    assert!(crate::SupplyReturnPairs::from_outputs(&none).is_err());
    // Rows of [Ts_1, Tc_1, Ts_3, Tc_3]: ordered, load 3 broken, both broken, equal (allowed).
    let names: Vec<String> = ["Ts_1", "Tc_1", "Ts_3", "Tc_3"].map(String::from).to_vec();
    let p = crate::SupplyReturnPairs::from_outputs(&names).unwrap();
    let y = [
        70.0, 40.0, 68.0, 41.0, 70.0, 40.0, 40.0, 41.0, 39.0, 40.0, 38.0, 41.0, 50.0, 50.0, 45.0,
        45.0,
    ];
    assert_eq!(p.violation_share(&y).unwrap(), 0.5);
    assert_eq!(p.max_violation(&y).unwrap(), 3.0);
    assert_eq!(p.max_violation(&y[..4]).unwrap(), -27.0);
    assert!(p.violation_share(&y[..3]).is_err());
}

/// `[train] physics_loss`: absent and `weight = 0` identify the same model bit for bit; a
/// positive weight trains with the penalty (a different training loss) and its model is
/// still a valid identification.
#[test]
fn identify_with_the_physics_loss() {
    let (net, table) = teacher_table(400);
    let cfg = identify_config();
    let run = |physics_loss| {
        let mut cfg = cfg.clone();
        cfg.train.physics_loss = physics_loss;
        crate::identify(&net, &table, &cfg, 5, &mut |_| {}).unwrap()
    };
    let plain = run(None);
    let zero = run(Some(rnn_core::PhysicsLossConfig { weight: 0.0 }));
    let losses = |r: &rnn_core::TrainReport| -> Vec<[u64; 3]> {
        r.history
            .iter()
            .map(|e| [e.train_loss.to_bits(), e.val_loss.to_bits(), e.val_fit.to_bits()])
            .collect()
    };
    assert_eq!(losses(&zero.report), losses(&plain.report));
    assert_eq!(zero.file, plain.file);
    assert_eq!(zero.safetensors().unwrap(), plain.safetensors().unwrap());
    let on = run(Some(rnn_core::PhysicsLossConfig { weight: 1.0 }));
    assert_ne!(on.report.history[0].train_loss, plain.report.history[0].train_loss);
    assert!(on.test.fit_mean.is_finite());
}

/// The linear kinds through the whole path: `[model]` TOML, identification on the teacher
/// data, `model.json` + safetensors bytes, the loader (bit-exact test metrics again), exact
/// step Jacobians of the physical model, and the ARX order search on the validation block.
#[test]
fn linear_kinds_identify_save_and_load() {
    let (net, table) = teacher_table(400);
    let cases = [
        (
            "[model]\nkind = \"arx\"\n[model.arx]\nna = [1, 2]\nnb = 2\nnk = [0, 1]\n",
            ModelKind::Arx,
        ),
        ("[model]\nkind = \"oe\"\n[model.oe]\nnb = 2\nnf = 1\nnk = 0\n", ModelKind::Oe),
        ("[model]\nkind = \"ss\"\n[model.ss]\norder = 3\n", ModelKind::Ss),
    ];
    for (text, kind) in cases {
        let mut cfg = identify_config();
        cfg.model = parse_model(text).unwrap();
        let mut epochs = 0;
        let out = crate::identify(&net, &table, &cfg, 3, &mut |_| epochs += 1).unwrap();
        assert_eq!(out.file.file.kind(), kind);
        let json = out.model_json().unwrap();
        let loaded = crate::LoadedModel::from_bytes(&json, &out.safetensors().unwrap()).unwrap();
        assert_eq!(loaded.trained_file(), &out.file, "{kind:?}");
        let rows = out.split.block("test").unwrap();
        let (u, y) = crate::normalised_io(loaded.file(), &table, rows).unwrap();
        let (test, _) =
            free_run_metrics(loaded.normalised(), loaded.outputs(), &u, &y, out.washout).unwrap();
        assert_eq!(test, out.test, "{kind:?}: bit-exact metrics after the round trip");
        check_jacobians_fd(loaded.model(), 4);
        match kind {
            ModelKind::Arx => {
                let trials = out.file.arx_search.as_ref().expect("ARX records its search");
                assert_eq!(trials.len(), 4);
                let best = trials.iter().map(|t| t.val_fit).fold(f64::NEG_INFINITY, f64::max);
                assert_eq!(out.report.best_val_fit, best);
                let crate::Architecture::Arx { arx: Some(chosen) } = out.file.file.architecture
                else {
                    panic!("an ARX file with its orders")
                };
                let t = trials.iter().find(|t| t.val_fit == best).unwrap();
                assert_eq!((chosen.na, chosen.nb, chosen.nk), (t.na, t.nb, t.nk));
                assert_eq!((epochs, out.report.best_epoch), (0, 0));
                assert!(json.contains("\"arx_search\""));
            }
            ModelKind::Oe => {
                let crate::Architecture::Oe { oe: o } = out.file.file.architecture else {
                    panic!("OE")
                };
                assert_eq!((o.nb, o.nf, o.nk), (2, 1, 0));
                assert_eq!(epochs, cfg.train.epochs);
            }
            _ => {
                assert_eq!(
                    out.file.file.architecture,
                    crate::Architecture::Ss { ss: rnn_core::SsOrder { order: 3 } }
                );
                assert_eq!(SequenceModel::dims(loaded.normalised()).n_x, 3);
                assert_eq!(epochs, cfg.train.epochs);
            }
        }
    }
}

#[test]
fn linear_model_tables_parse_and_round_trip() {
    let grid =
        parse_model("[model]\nkind = \"arx\"\n[model.arx]\nna = [1, 2]\nnb = 3\nnk = 0\n").unwrap();
    let want = rnn_core::ArxGrid { na: vec![1, 2], nb: vec![3], nk: vec![0] };
    assert_eq!(grid.hidden, HiddenSizes::Linear(crate::LinearOrders::Arx(want)));
    let oe = parse_model("[model]\nkind = \"oe\"\n[model.oe]\nnb = 4\nnf = 2\nnk = 1\n").unwrap();
    let ss = parse_model("[model]\nkind = \"ss\"\n[model.ss]\norder = 8\n").unwrap();
    for cfg in [grid, oe, ss] {
        cfg.validate().unwrap();
        let text = toml::to_string(&cfg).unwrap();
        assert_eq!(toml::from_str::<ModelConfig>(&text).unwrap(), cfg, "{text}");
    }
    let errors = [
        ("[model]\nkind = \"arx\"\n", "[model.arx]"),
        ("[model]\nkind = \"ss\"\nhidden = 3\n[model.ss]\norder = 2\n", "orders, not sizes"),
        ("[model]\nkind = \"gru\"\nhidden = 3\n[model.ss]\norder = 2\n", "linear kinds"),
        ("[model]\nkind = \"oe\"\n[model.ss]\norder = 2\n", "[model.oe]"),
    ];
    for (text, want) in errors {
        let err = parse_model(text).unwrap_err();
        assert!(err.contains(want), "{err:?} should contain {want:?}");
    }
    assert!(parse_model("[model]\nkind = \"ss\"\n[model.ss]\norder = 2\nn = 1\n").is_err());
    for text in [
        "[model]\nkind = \"arx\"\n[model.arx]\nna = []\nnb = 1\nnk = 0\n",
        "[model]\nkind = \"arx\"\n[model.arx]\nna = 0\nnb = 1\nnk = 0\n",
        "[model]\nkind = \"oe\"\n[model.oe]\nnb = 0\nnf = 1\nnk = 0\n",
        "[model]\nkind = \"ss\"\n[model.ss]\norder = 0\n",
    ] {
        assert!(parse_model(text).unwrap().validate().is_err(), "{text}");
    }
}
