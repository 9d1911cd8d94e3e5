//! Tests of load clustering: a worked example, determinism and partition properties on
//! generated networks, K = loads against the unclustered wiring, the clustered model's
//! Jacobians, tape, save/load and typed errors, and identification end to end.

use std::collections::BTreeSet;

use dhs_graph::generate::{GenConfig, random_network, scale_network};
use dhs_graph::{Fluid, Ground, Network, Node, NodeId, Pipe, ReducedGraph, reduce};
use rnn_core::{SequenceModel, TrainableModel};

use super::cluster_loads;
use crate::tests::{
    aroma, check_jacobians_fd, check_tape_matches_step, cyclic_network, layout, pi_config,
};
use crate::{
    HiddenRule, HiddenSizes, Model, ModelConfig, ModelFile, ModelKind, PiRnn, PiRnnError,
    SubnetSpec, free_run_metrics, model_file, model_outputs,
};

fn clustered(kind: ModelKind, hidden: HiddenSizes, k: usize) -> ModelConfig {
    ModelConfig { clusters: Some(k), ..pi_config(kind, hidden, true) }
}

fn ids(v: &[u32]) -> Vec<NodeId> {
    v.iter().map(|&i| NodeId(i)).collect()
}

fn strings(v: &[&str]) -> Vec<String> {
    v.iter().map(|s| s.to_string()).collect()
}

/// A sub-network entry without delayed inputs.
fn spec(
    prefix: &str,
    inputs: &[&str],
    outputs: &[&str],
    hidden: usize,
    loads: &[u32],
) -> SubnetSpec {
    SubnetSpec {
        prefix: prefix.into(),
        inputs: strings(inputs),
        outputs: strings(outputs),
        hidden,
        layers: 1,
        delayed_inputs: Vec::new(),
        loads: loads.to_vec(),
    }
}

/// The return sub-network of [`two_branches`].
fn two_branches_return(hidden: usize) -> SubnetSpec {
    let inputs = ["Tc_1", "qc_1", "Tc_2", "qc_2", "Tc_3", "qc_3", "Tc_4", "qc_4"];
    spec("return.", &inputs, &["T0r", "q0"], hidden, &[])
}

/// Two branches of two loads of 100 kW each, every pipe 100 m: 0 -> 1 -> 2 and 0 -> 3 -> 4.
fn two_branches() -> Network {
    let nodes = vec![
        Node::station(0),
        Node::load(1, 100.0, 45.0),
        Node::load(2, 100.0, 45.0),
        Node::load(3, 100.0, 45.0),
        Node::load(4, 100.0, 45.0),
    ];
    let pipes = [(0, 1), (1, 2), (0, 3), (3, 4)].map(|(a, b)| Pipe::new(a, b, 100.0, 0.1));
    Network::new("two-branches", Fluid::default(), Ground::default(), nodes, pipes.to_vec())
        .unwrap()
}

/// By hand. Distances d = 100, 200, 100, 200 m. Neighbours: 1-2 and 3-4 (reduced edges,
/// link 100 m), 1-3 (siblings under the station, link 100 + 100 = 200 m); mean link
/// l_bar = 400/3 m.
///
/// - K = 2, P_bar = 200 kW: cost(1,2) = 200/200 + 100/l_bar = 1.75 = cost(3,4),
///   cost(1,3) = 1 + 1.5 = 2.5: {1,2} by the id tie-break; then cost({1,2},3) = 300/200 +
///   200/l_bar = 3 against cost(3,4) = 1.75: {1,2}, {3,4}, the two branches.
/// - K = 3, P_bar = 133.3 kW: cost(1,2) = cost(3,4) = 1.5 + 0.75, cost(1,3) = 1.5 + 1.5:
///   {1,2}, {3}, {4}.
///
/// The evaluation order of the reduced graph is 0, 1, 3, 2, 4 (distance, then id), so the
/// cluster {1,2} runs first; both take `T0s` and none has a delayed input.
#[test]
fn two_branches_by_hand() {
    let net = two_branches();
    let reduced = reduce(&net);
    let c = |k| cluster_loads(&net, &reduced, k).unwrap();
    assert_eq!(c(1), vec![ids(&[1, 2, 3, 4])]);
    assert_eq!(c(2), vec![ids(&[1, 2]), ids(&[3, 4])]);
    assert_eq!(c(3), vec![ids(&[1, 2]), ids(&[3]), ids(&[4])]);
    assert_eq!(c(4), vec![ids(&[1]), ids(&[2]), ids(&[3]), ids(&[4])]);

    let cfg = clustered(ModelKind::PiGru, HiddenSizes::List(vec![5, 6, 7]), 2);
    let file = model_file(&net, &reduced, &cfg, 300.0, 1).unwrap();
    let want = vec![
        spec(
            "cluster1.",
            &["T0s", "P_1", "P_2", "Ptot_1"],
            &["Ts_1", "Tc_1", "qc_1", "Ts_2", "Tc_2", "qc_2"],
            5,
            &[1, 2],
        ),
        spec(
            "cluster3.",
            &["T0s", "P_3", "P_4", "Ptot_3"],
            &["Ts_3", "Tc_3", "qc_3", "Ts_4", "Tc_4", "qc_4"],
            6,
            &[3, 4],
        ),
        two_branches_return(7),
    ];
    assert_eq!(file.subnets(), want);
    assert_eq!(file.outputs, model_outputs(&net));
    // K = 3: the one-load clusters are the unclustered load sub-networks; load 4 is fed by
    // load 3 (a separate cluster, earlier in the order).
    let cfg = clustered(ModelKind::PiGru, HiddenSizes::Uniform(4), 3);
    let file = model_file(&net, &reduced, &cfg, 300.0, 1).unwrap();
    let prefixes: Vec<&str> = file.subnets().iter().map(|s| s.prefix.as_str()).collect();
    assert_eq!(prefixes, ["cluster1.", "load3.", "load4.", "return."]);
    assert_eq!(file.subnets()[2].inputs, strings(&["Ts_3", "P_4", "Ptot_4"]));
    assert!(file.subnets()[2].loads.is_empty());
}

/// With `substation_hidden`, the clusters of [`two_branches_by_hand`] predict their members'
/// Ts only, and each member's substation follows its cluster: Ts_i and P_i in, Tc_i and qc_i
/// out. The model's outputs and the return sub-network do not change.
#[test]
fn substation_sub_networks_by_hand() {
    let net = two_branches();
    let reduced = reduce(&net);
    let cfg = ModelConfig {
        substation_hidden: Some(2),
        ..clustered(ModelKind::PiGru, HiddenSizes::List(vec![5, 6, 7]), 2)
    };
    let file = model_file(&net, &reduced, &cfg, 300.0, 1).unwrap();
    let station = |id: u32| SubnetSpec {
        prefix: format!("substation{id}."),
        inputs: vec![format!("Ts_{id}"), format!("P_{id}")],
        outputs: vec![format!("Tc_{id}"), format!("qc_{id}")],
        ..spec("", &[], &[], 2, &[])
    };
    let want = vec![
        spec("cluster1.", &["T0s", "P_1", "P_2", "Ptot_1"], &["Ts_1", "Ts_2"], 5, &[1, 2]),
        station(1),
        station(2),
        spec("cluster3.", &["T0s", "P_3", "P_4", "Ptot_3"], &["Ts_3", "Ts_4"], 6, &[3, 4]),
        station(3),
        station(4),
        two_branches_return(7),
    ];
    assert_eq!(file.subnets(), want);
    assert_eq!(file.outputs, model_outputs(&net));
    let file = layout(&net, &reduced, &cfg);
    let model = Model::new(&file, 3).unwrap();
    assert_eq!(model.dims().n_x, 5 + 6 + 7 + 4 * 2);
}

/// Loads reachable from each other along reduced edges between loads or sharing a
/// predecessor: the relation the neighbours of the clustering are drawn from.
fn related(reduced: &ReducedGraph, a: NodeId, b: NodeId) -> bool {
    let pa = reduced.predecessors(a);
    pa.contains(&b)
        || reduced.predecessors(b).contains(&a)
        || reduced.predecessors(b).iter().any(|p| pa.contains(p))
}

#[track_caller]
fn check_partition(net: &Network, reduced: &ReducedGraph, k: usize, clusters: &[Vec<NodeId>]) {
    assert_eq!(clusters.len(), k);
    let all: Vec<NodeId> = clusters.iter().flatten().copied().collect();
    let set: BTreeSet<NodeId> = all.iter().copied().collect();
    assert_eq!(all.len(), set.len(), "a load in two clusters");
    assert_eq!(set.into_iter().collect::<Vec<_>>(), net.load_ids());
    for w in clusters.windows(2) {
        assert!(w[0][0] < w[1][0], "clusters ascending by lowest load");
    }
    for c in clusters {
        assert!(c.windows(2).all(|w| w[0] < w[1]), "loads ascending in {c:?}");
        // Connected under `related` (merges join neighbours only).
        let mut seen = BTreeSet::from([c[0]]);
        let mut stack = vec![c[0]];
        while let Some(a) = stack.pop() {
            for &b in c {
                if !seen.contains(&b) && related(reduced, a, b) {
                    seen.insert(b);
                    stack.push(b);
                }
            }
        }
        assert_eq!(seen.len(), c.len(), "cluster {c:?} is not connected");
    }
}

#[test]
fn clustering_is_a_deterministic_partition_into_connected_groups() {
    let mut nets = vec![aroma().0, cyclic_network(), scale_network(60)];
    for seed in 0..4 {
        nets.push(random_network(&GenConfig {
            n_nodes: 25,
            n_loads: 12,
            n_extra_loops: 2,
            n_bidirectional: 1,
            seed,
        }));
    }
    for net in &nets {
        let reduced = reduce(net);
        let n = net.load_ids().len();
        for k in 1..=n {
            let clusters = cluster_loads(net, &reduced, k).unwrap();
            check_partition(net, &reduced, k, &clusters);
            assert_eq!(cluster_loads(net, &reduced, k).unwrap(), clusters, "deterministic");
            // The same network rebuilt from its TOML-independent parts (nodes reversed).
            let mut nodes = net.nodes().to_vec();
            nodes.reverse();
            let again =
                Network::new(net.name(), *net.fluid(), *net.ground(), nodes, net.pipes().to_vec())
                    .unwrap();
            assert_eq!(cluster_loads(&again, &reduce(&again), k).unwrap(), clusters);
        }
    }
}

/// K = number of loads: every cluster is one load, and the model file is byte for byte the
/// unclustered one, for every form of the hidden sizes, acyclic and cyclic reduced graphs.
#[test]
fn k_equal_to_the_loads_reproduces_the_unclustered_model() {
    let nets = [aroma().0, cyclic_network(), scale_network(60)];
    for net in &nets {
        let reduced = reduce(net);
        let n = net.load_ids().len();
        let list: Vec<usize> = (0..=n).map(|i| 2 + i % 3).collect();
        let rule = HiddenRule { min: 2, max: 6, return_hidden: 5 };
        for hidden in
            [HiddenSizes::Uniform(3), HiddenSizes::List(list), HiddenSizes::DistanceRule(rule)]
        {
            for (kind, total) in [(ModelKind::PiGru, true), (ModelKind::PiLstm, false)] {
                let plain = pi_config(kind, hidden.clone(), total);
                let cfg = ModelConfig { clusters: Some(n), ..plain.clone() };
                let a = layout(net, &reduced, &plain);
                let b = layout(net, &reduced, &cfg);
                assert_eq!(a.to_json_string().unwrap(), b.to_json_string().unwrap());
                let (ma, mb) = (Model::new(&a, 4).unwrap(), Model::new(&b, 4).unwrap());
                assert_eq!(ma.to_safetensors_bytes().unwrap(), mb.to_safetensors_bytes().unwrap());
            }
        }
        assert!(!reduced.delayed_edges().is_empty() || net.name() != cyclic_network().name());
    }
}

/// A clustered model of a larger network: the model outputs are the unclustered list, each
/// load output is produced once, a cluster's inputs are its inlets, its own demands and one
/// `Ptot`, and the state is far below one sub-network per load.
#[test]
fn clustered_wiring_keeps_the_outputs_and_takes_the_inlets() {
    let net = scale_network(60);
    let reduced = reduce(&net);
    let loads = net.load_ids();
    let n = loads.len();
    assert!(n >= 15, "{n} loads");
    let k = 4;
    let clusters = cluster_loads(&net, &reduced, k).unwrap();
    let file = layout(&net, &reduced, &clustered(ModelKind::PiGru, HiddenSizes::Uniform(8), k));
    assert_eq!(file.outputs, model_outputs(&net));
    assert_eq!(file.subnets().len(), k + 1);
    let mut produced: Vec<&String> = file.subnets()[..k].iter().flat_map(|s| &s.outputs).collect();
    produced.sort();
    let mut want: Vec<&String> = file.outputs[2..].iter().collect();
    want.sort();
    assert_eq!(produced, want);
    let mut seen_clusters = Vec::new();
    for (s, sp) in file.subnets()[..k].iter().enumerate() {
        let members: Vec<NodeId> = if sp.loads.is_empty() {
            vec![NodeId(
                sp.prefix.trim_start_matches("load").trim_end_matches('.').parse().unwrap(),
            )]
        } else {
            ids(&sp.loads)
        };
        let mut sorted = members.clone();
        sorted.sort();
        seen_clusters.push(sorted.clone());
        let mut inlets = Vec::new();
        for &m in &members {
            for &p in reduced.predecessors(m) {
                if members.contains(&p) {
                    continue;
                }
                let name =
                    if p == reduced.station() { "T0s".to_string() } else { format!("Ts_{p}") };
                if !inlets.contains(&name) {
                    inlets.push(name);
                }
            }
        }
        let mut expect = inlets.clone();
        expect.extend(members.iter().map(|m| format!("P_{m}")));
        expect.push(format!("Ptot_{}", sorted[0]));
        assert_eq!(sp.inputs, expect, "inputs of {}", sp.prefix);
        // Delayed exactly when the producer runs later.
        for name in &inlets {
            let later = file.subnets()[s + 1..].iter().any(|t| t.outputs.contains(name));
            assert_eq!(sp.delayed_inputs.contains(name), later, "{} {name}", sp.prefix);
        }
    }
    seen_clusters.sort();
    assert_eq!(seen_clusters, clusters);
    let model = Model::new(&file, 3).unwrap();
    assert_eq!(model.dims().n_x, 8 * (k + 1));
    let unclustered =
        layout(&net, &reduced, &pi_config(ModelKind::PiGru, HiddenSizes::Uniform(8), true));
    assert_eq!(Model::new(&unclustered, 3).unwrap().dims().n_x, 8 * (n + 1));
}

/// The distance rule sizes the clusters by their power-weighted mean distance: the nearest
/// cluster gets `min`, the farthest `max`, monotone in between.
#[test]
fn cluster_sizes_follow_the_distance_rule() {
    let net = scale_network(60);
    let reduced = reduce(&net);
    let k = 5;
    let rule = HiddenRule { min: 3, max: 11, return_hidden: 7 };
    let clusters = cluster_loads(&net, &reduced, k).unwrap();
    let dist = super::cluster_distances(&net, &reduced, &clusters);
    let file =
        layout(&net, &reduced, &clustered(ModelKind::PiGru, HiddenSizes::DistanceRule(rule), k));
    let size_of = |c: &Vec<NodeId>| {
        let first = format!("Ts_{}", c[0]);
        file.subnets().iter().find(|s| s.outputs.contains(&first)).unwrap().hidden
    };
    let sizes: Vec<usize> = clusters.iter().map(size_of).collect();
    assert_eq!(*sizes.iter().min().unwrap(), 3);
    assert_eq!(*sizes.iter().max().unwrap(), 11);
    for a in 0..k {
        for b in 0..k {
            if dist[a] < dist[b] {
                assert!(sizes[a] <= sizes[b], "cluster {a} nearer but larger");
            }
        }
    }
    assert_eq!(file.subnets()[k].hidden, 7);
    // An explicit list: one size per cluster by lowest load id, then return.
    let list: Vec<usize> = (1..=k + 1).collect();
    let file = layout(&net, &reduced, &clustered(ModelKind::PiGru, HiddenSizes::List(list), k));
    let sizes: Vec<usize> = clusters
        .iter()
        .map(|c| {
            let first = format!("Ts_{}", c[0]);
            file.subnets().iter().find(|s| s.outputs.contains(&first)).unwrap().hidden
        })
        .collect();
    assert_eq!(sizes, (1..=k).collect::<Vec<_>>());
}

/// A clustered layout of a cyclic network whose clusters keep a delayed input.
fn cyclic_clustered(kind: ModelKind) -> (Network, ModelFile) {
    for seed in 0..200 {
        let net = random_network(&GenConfig {
            n_nodes: 14,
            n_loads: 9,
            n_extra_loops: 4,
            n_bidirectional: 2,
            seed,
        });
        let reduced = reduce(&net);
        for k in 2..9 {
            let file = layout(&net, &reduced, &clustered(kind, HiddenSizes::Uniform(3), k));
            let multi = file.subnets().iter().any(|s| !s.loads.is_empty());
            if multi && file.subnets().iter().any(|s| !s.delayed_inputs.is_empty()) {
                return (net, file);
            }
        }
    }
    unreachable!("some seed below 200 gives clusters with a delayed input")
}

#[test]
fn clustered_jacobians_match_finite_differences() {
    // As `pi_jacobians_match_finite_differences`: central differences, h = 1e-6, tol 1e-6.
    let (net, reduced) = aroma();
    for (kind, k, substation) in [
        (ModelKind::PiGru, 2, None),
        (ModelKind::PiLstm, 3, None),
        (ModelKind::PiGru, 1, None),
        (ModelKind::PiGru, 2, Some(2)),
        (ModelKind::PiLstm, 3, Some(1)),
    ] {
        let cfg = ModelConfig {
            substation_hidden: substation,
            ..clustered(kind, HiddenSizes::Uniform(3), k)
        };
        let file = layout(&net, &reduced, &cfg);
        let model = Model::new(&file, 11).unwrap();
        check_jacobians_fd(&model, 2);
        check_jacobians_fd(&model.into_physical(&file).unwrap(), 3);
    }
    for kind in [ModelKind::PiGru, ModelKind::PiLstm] {
        let (_, file) = cyclic_clustered(kind);
        let model = Model::new(&file, 12).unwrap();
        let Model::Pi(pi) = &model else { unreachable!() };
        assert!(pi.n_delayed() > 0);
        check_jacobians_fd(&model, 4);
    }
}

#[test]
fn clustered_tape_forward_equals_free_run_of_the_step() {
    let (aroma_net, aroma_red) = aroma();
    let aroma_file =
        layout(&aroma_net, &aroma_red, &clustered(ModelKind::PiGru, HiddenSizes::Uniform(3), 2));
    let substations = ModelConfig {
        substation_hidden: Some(2),
        ..clustered(ModelKind::PiGru, HiddenSizes::Uniform(3), 2)
    };
    let substation_file = layout(&aroma_net, &aroma_red, &substations);
    for (label, file) in [
        ("AROMA PI-GRU", aroma_file),
        ("AROMA PI-GRU with substations", substation_file),
        ("cyclic PI-LSTM", cyclic_clustered(ModelKind::PiLstm).1),
    ] {
        check_tape_matches_step(&Model::new(&file, 31).unwrap(), label);
    }
}

#[test]
fn clustered_save_and_load_round_trip() {
    let (net, reduced) = aroma();
    let file = layout(&net, &reduced, &clustered(ModelKind::PiGru, HiddenSizes::Uniform(3), 2));
    let model = Model::new(&file, 7).unwrap();
    let json = file.to_json_string().unwrap();
    assert!(json.contains("\"loads\""), "clusters recorded");
    let (file2, model2) = Model::load(&json, &model.to_safetensors_bytes().unwrap()).unwrap();
    assert_eq!(file2, file);
    assert_eq!(model2, model);
    let p = model.params();
    let cluster = file.subnets().iter().find(|s| s.prefix.starts_with("cluster")).unwrap();
    let w = p.id(&format!("{}gru.weight_ih_l0", cluster.prefix)).expect("PyTorch-like name");
    assert_eq!(p.shape(w), (9, cluster.inputs.len()));
    let head = p.id(&format!("{}head.weight", cluster.prefix)).unwrap();
    assert_eq!(p.shape(head), (cluster.outputs.len(), 3));
    // An unclustered file writes no `loads`.
    let plain = layout(&net, &reduced, &pi_config(ModelKind::PiGru, HiddenSizes::Uniform(3), true));
    assert!(!plain.to_json_string().unwrap().contains("\"loads\""));
    // With substations, a cluster records its loads beside outputs of Ts only; the file
    // round-trips the same way.
    let cfg = ModelConfig {
        substation_hidden: Some(1),
        ..clustered(ModelKind::PiGru, HiddenSizes::Uniform(3), 2)
    };
    let sfile = layout(&net, &reduced, &cfg);
    let smodel = Model::new(&sfile, 7).unwrap();
    let (sfile2, smodel2) =
        Model::load(&sfile.to_json_string().unwrap(), &smodel.to_safetensors_bytes().unwrap())
            .unwrap();
    assert_eq!((sfile2, smodel2), (sfile.clone(), smodel));
    let station = sfile.subnets().iter().find(|s| s.prefix.starts_with("substation")).unwrap();
    let w = p.id(&format!("{}gru.weight_hh_l0", cluster.prefix)).unwrap();
    assert_eq!(p.shape(w), (9, 3));
    let sp = Model::new(&sfile, 7).unwrap();
    let sp = sp.params();
    let w = sp.id(&format!("{}gru.weight_ih_l0", station.prefix)).expect("PyTorch-like name");
    assert_eq!(sp.shape(w), (3, 2));
    // `loads` that do not match the outputs are a wiring error naming the sub-network.
    let mut bad = file.clone();
    let s = bad.subnets().iter().position(|s| !s.loads.is_empty()).unwrap();
    crate::tests::subnets_mut(&mut bad)[s].loads.reverse();
    let err = PiRnn::from_file(&bad).unwrap_err();
    assert!(
        matches!(&err, PiRnnError::Wiring { prefix, input, .. } if *prefix == file.subnets()[s].prefix && input == "loads"),
        "{err}"
    );
}

fn parse_model(text: &str) -> Result<ModelConfig, String> {
    toml::from_str::<ModelConfig>(text).map_err(|e| e.to_string())
}

#[test]
fn cluster_config_errors_name_the_field() {
    let (net, reduced) = aroma();
    let field = |r: Result<ModelFile, PiRnnError>| match r {
        Err(PiRnnError::Config { field, .. }) => field,
        other => panic!("expected a config error, got {other:?}"),
    };
    let cfg = clustered(ModelKind::PiGru, HiddenSizes::Uniform(3), 0);
    assert!(matches!(cfg.validate(), Err(PiRnnError::Config { field: "clusters", .. })));
    assert_eq!(field(model_file(&net, &reduced, &cfg, 300.0, 1)), "clusters");
    let cfg = clustered(ModelKind::PiGru, HiddenSizes::Uniform(3), 6);
    let err = model_file(&net, &reduced, &cfg, 300.0, 1).unwrap_err();
    assert!(err.to_string().contains("6 clusters, the network has 5 loads"), "{err}");
    assert_eq!(field(Err(err)), "clusters");
    assert!(matches!(
        cluster_loads(&net, &reduced, 0),
        Err(PiRnnError::Config { field: "clusters", .. })
    ));
    let cfg = clustered(ModelKind::Gru, HiddenSizes::Uniform(3), 2);
    assert!(matches!(cfg.validate(), Err(PiRnnError::Config { field: "clusters", .. })));
    // A list needs one size per cluster, then return.
    let cfg = clustered(ModelKind::PiGru, HiddenSizes::List(vec![3; 6]), 2);
    assert_eq!(field(model_file(&net, &reduced, &cfg, 300.0, 1)), "hidden");
    // TOML: `clusters = K` in `[model]`, absent = none; it round-trips and is only written
    // when set.
    let cfg = parse_model("kind = \"pi_gru\"\nhidden = 4\nclusters = 2\n").unwrap();
    assert_eq!(cfg.clusters, Some(2));
    assert_eq!(parse_model(&toml::to_string(&cfg).unwrap()).unwrap(), cfg);
    let plain = parse_model("kind = \"pi_gru\"\nhidden = 4\n").unwrap();
    assert_eq!(plain.clusters, None);
    assert!(!toml::to_string(&plain).unwrap().contains("clusters"));
    assert!(parse_model("kind = \"pi_gru\"\nhidden = 4\ncluster = 2\n").is_err());
    // `substation_hidden` needs clusters and a positive size; it round-trips.
    let cfg = ModelConfig {
        substation_hidden: Some(1),
        ..pi_config(ModelKind::PiGru, HiddenSizes::Uniform(3), true)
    };
    assert!(matches!(cfg.validate(), Err(PiRnnError::Config { field: "substation_hidden", .. })));
    assert_eq!(field(model_file(&net, &reduced, &cfg, 300.0, 1)), "substation_hidden");
    let cfg = ModelConfig { clusters: Some(2), substation_hidden: Some(0), ..cfg };
    assert!(matches!(cfg.validate(), Err(PiRnnError::Config { field: "substation_hidden", .. })));
    let cfg = parse_model("kind = \"pi_gru\"\nhidden = 4\nclusters = 2\nsubstation_hidden = 1\n")
        .unwrap();
    assert_eq!(cfg.substation_hidden, Some(1));
    assert_eq!(parse_model(&toml::to_string(&cfg).unwrap()).unwrap(), cfg);
    assert!(!toml::to_string(&plain).unwrap().contains("substation"));
}

/// A teacher PI-GRU (one sub-network per load) on a generated network of 9 loads makes the
/// data; a clustered student (3 clusters) is identified, saved and loaded back, and its
/// recorded test metrics are reproduced bit-exactly from the loaded files.
#[test]
fn identify_a_clustered_model_end_to_end() {
    let net = random_network(&GenConfig {
        n_nodes: 16,
        n_loads: 9,
        n_extra_loops: 1,
        n_bidirectional: 0,
        seed: 5,
    });
    let reduced = reduce(&net);
    let teacher_cfg = pi_config(ModelKind::PiGru, HiddenSizes::Uniform(3), true);
    let tfile = model_file(&net, &reduced, &teacher_cfg, 300.0, 7).unwrap();
    let teacher_outputs = tfile.outputs.clone();
    let table = crate::tests::teacher_rows(tfile, 400, [2000.0, 300.0], [250.0, 80.0]);

    let cfg = crate::IdentifyConfig {
        model: clustered(ModelKind::PiGru, HiddenSizes::Uniform(4), 3),
        ..crate::tests::identify_config()
    };
    let out = crate::identify(&net, &table, &cfg, 5, &mut |_| {}).unwrap();
    assert_eq!(out.report.history.len(), 3);
    assert!(out.test.fit_mean.is_finite());
    let file = &out.file.file;
    assert_eq!(file.outputs, teacher_outputs, "the same outputs as the unclustered model");
    assert_eq!(file.subnets().len(), 4);
    assert!(file.subnets().iter().any(|s| !s.loads.is_empty()));
    assert_eq!(out.model.dims().n_x, 4 * 4);

    let loaded =
        crate::LoadedModel::from_bytes(&out.model_json().unwrap(), &out.safetensors().unwrap())
            .unwrap();
    assert_eq!(loaded.trained_file(), &out.file);
    let rows = out.split.block("test").unwrap();
    let (tu, ty) = crate::normalised_io(loaded.file(), &table, rows).unwrap();
    let (test, _) =
        free_run_metrics(loaded.normalised(), loaded.outputs(), &tu, &ty, out.washout).unwrap();
    assert_eq!(test, out.test, "bit-exact metrics after the round trip");
    // The controller's view: the physical model's exact step Jacobians.
    check_jacobians_fd(loaded.model(), 6);
}
