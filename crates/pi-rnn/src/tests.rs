//! Unit tests of `pi-rnn`, with the helpers the crate's tests share: AROMA's wiring, the
//! state-size rule and the `Ptot` signal here; the exact Jacobians against finite differences
//! and the tape in `tests/jacobians.rs`, identification in `tests/identify.rs`, the model file in
//! `tests/files.rs`.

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

mod files;
mod identify;
mod jacobians;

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
    let (ex, fd) =
        (exact_jacobians(model, &x, &u), StepJacobians::central_difference(model, &x, &u, 1e-6));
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

pub(crate) fn tape_outputs(model: &Model, u: &[f64], batch: usize, steps: usize) -> Vec<f64> {
    let n_u = model.n_inputs();
    let window = WindowInputs::new(u, batch, steps, n_u).unwrap();
    let mut tape = Tape::new();
    tape.begin(model.params());
    let mut outs = Vec::new();
    model.forward_window(&mut tape, &window, &mut outs).unwrap();
    outs.iter().flat_map(|&o| tape.value(o).to_vec()).collect()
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
fn ptot_signal_of_a_table_sums_the_other_demands() {
    let cols: Vec<String> = ["T0s", "P_1", "P_2", "P_3"].map(String::from).to_vec();
    let table = Table::new(cols, vec![70.0, 1.0, 2.0, 4.0, 71.0, 10.0, 20.0, 40.0]).unwrap();
    assert_eq!(table.signal("Ptot_2", 0..2).unwrap(), [5.0, 50.0]);
    let split = SplitConfig { samples: Some(100), train: 0.7, val: 0.15 }.split(200, 5).unwrap();
    assert_eq!((split.train, split.val, split.test), ([0, 70], [70, 85], [85, 100]));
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

#[derive(serde::Deserialize)]
struct ModelTable {
    model: ModelConfig,
}

fn parse_model(text: &str) -> Result<ModelConfig, String> {
    toml::from_str::<ModelTable>(text).map(|t| t.model).map_err(|e| e.to_string())
}
