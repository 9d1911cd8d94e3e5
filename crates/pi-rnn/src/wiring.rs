//! From a network and its reduced graph to the `model.json` layout (`docs/formats.md` §5): model inputs
//! and outputs, and for PI models the sub-networks in evaluation order with their inputs.

use std::collections::BTreeMap;

use dhs_graph::{Network, NodeId, ReducedGraph};
use dhs_signals::Signal;

use crate::cluster::{cluster_distances, cluster_loads, cluster_order};
use crate::config::{HiddenRule, HiddenSizes, LinearOrders, ModelConfig};
use crate::error::{PiRnnError, config_err};
use crate::model_file::{Architecture, MODEL_FORMAT, ModelFile, ModelKind, SubnetSpec};

/// Model input names `[T0s, P_<id>...]`, loads ascending.
pub fn model_inputs(net: &Network) -> Vec<String> {
    dhs_signals::model_inputs(&load_ids(net))
}

/// Model output names `[T0r, q0, Ts_<id>, Tc_<id>, qc_<id>, ...]`, loads ascending.
pub fn model_outputs(net: &Network) -> Vec<String> {
    dhs_signals::model_outputs(&load_ids(net))
}

/// The network's load ids as plain numbers, ascending.
fn load_ids(net: &Network) -> Vec<u32> {
    net.load_ids().iter().map(|id| id.0).collect()
}

fn names<const N: usize>(signals: [Signal; N]) -> Vec<String> {
    signals.iter().map(Signal::to_string).collect()
}

/// Hidden sizes per load (ascending by id) and of the return sub-network from the rule of
/// [`HiddenRule`].
pub fn rule_hidden(net: &Network, reduced: &ReducedGraph, rule: &HiddenRule) -> Vec<usize> {
    let d: Vec<f64> =
        net.load_ids().iter().map(|&id| reduced.distance_m(id).unwrap_or(0.0)).collect();
    rule_sizes(&d, rule)
}

/// The sizes of [`HiddenRule`] for sub-networks at distances `d` (m), then the return size.
fn rule_sizes(d: &[f64], rule: &HiddenRule) -> Vec<usize> {
    let (lo, hi) =
        d.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| (a.min(x), b.max(x)));
    let mut out: Vec<usize> = d
        .iter()
        .map(|&di| {
            if hi - lo <= 0.0 {
                rule.max
            } else {
                let t = (di - lo) / (hi - lo);
                (rule.min as f64 + (rule.max - rule.min) as f64 * t).round() as usize
            }
        })
        .collect();
    out.push(rule.return_hidden);
    out
}

/// The `model.json` layout of the configured model for `net` (statistics `signals` empty,
/// to be filled from the training split with [`signal_names`]).
pub fn model_file(
    net: &Network,
    reduced: &ReducedGraph,
    cfg: &ModelConfig,
    tau_s: f64,
    seed: u64,
) -> Result<ModelFile, PiRnnError> {
    cfg.validate()?;
    let loads = net.load_ids();
    if loads.is_empty() {
        return Err(config_err("network", "has no loads"));
    }
    let architecture = match cfg.kind {
        ModelKind::Gru | ModelKind::Lstm => {
            let HiddenSizes::Uniform(hidden) = cfg.hidden else {
                return Err(config_err("hidden", "a standard model takes one width"));
            };
            let layers = cfg.layers.unwrap_or(loads.len() + 1);
            if cfg.kind == ModelKind::Gru {
                Architecture::Gru { hidden, layers }
            } else {
                Architecture::Lstm { hidden, layers }
            }
        }
        ModelKind::Arx | ModelKind::Oe | ModelKind::Ss => match (cfg.kind, &cfg.hidden) {
            (ModelKind::Arx, HiddenSizes::Linear(LinearOrders::Arx(g))) => {
                // Fixed orders are known now; a grid's are chosen by the identification.
                let orders = g.orders();
                Architecture::Arx { arx: (orders.len() == 1).then(|| orders[0]) }
            }
            (ModelKind::Oe, HiddenSizes::Linear(LinearOrders::Oe(o))) => {
                Architecture::Oe { oe: *o }
            }
            (ModelKind::Ss, HiddenSizes::Linear(LinearOrders::Ss(o))) => {
                Architecture::Ss { ss: *o }
            }
            _ => return Err(config_err("kind", "a linear model needs its orders")),
        },
        ModelKind::PiGru | ModelKind::PiLstm if cfg.clusters.is_some() => {
            let clusters = cluster_loads(net, reduced, cfg.clusters.unwrap_or(loads.len()))?;
            let sizes = match &cfg.hidden {
                HiddenSizes::Linear(_) => {
                    return Err(config_err("hidden", "a PI model takes sizes, not orders"));
                }
                HiddenSizes::List(l) => l.clone(),
                HiddenSizes::Uniform(h) => vec![*h; clusters.len() + 1],
                HiddenSizes::DistanceRule(rule) => {
                    rule_sizes(&cluster_distances(net, reduced, &clusters), rule)
                }
            };
            if sizes.len() != clusters.len() + 1 {
                return Err(config_err(
                    "hidden",
                    format!(
                        "{} sizes given, the model needs {} (clusters by lowest load id, then \
                         return)",
                        sizes.len(),
                        clusters.len() + 1
                    ),
                ));
            }
            pi(
                cfg.kind,
                cluster_subnets(
                    net,
                    reduced,
                    &clusters,
                    &sizes,
                    cfg.total_power_input,
                    cfg.substation_hidden,
                )?,
            )
        }
        ModelKind::PiGru | ModelKind::PiLstm => {
            let sizes = match &cfg.hidden {
                HiddenSizes::Linear(_) => {
                    return Err(config_err("hidden", "a PI model takes sizes, not orders"));
                }
                HiddenSizes::List(l) => l.clone(),
                HiddenSizes::Uniform(h) => vec![*h; loads.len() + 1],
                HiddenSizes::DistanceRule(rule) => rule_hidden(net, reduced, rule),
            };
            if sizes.len() != loads.len() + 1 {
                return Err(config_err(
                    "hidden",
                    format!(
                        "{} sizes given, the network needs {} (loads ascending, then return)",
                        sizes.len(),
                        loads.len() + 1
                    ),
                ));
            }
            pi(cfg.kind, pi_subnets(net, reduced, &sizes, cfg.total_power_input)?)
        }
    };
    Ok(ModelFile {
        format: MODEL_FORMAT.to_string(),
        tau_s,
        inputs: model_inputs(net),
        outputs: model_outputs(net),
        signals: BTreeMap::new(),
        architecture,
        seed,
    })
}

/// The PI architecture of `kind` (pi_gru or pi_lstm) with `subnets`.
fn pi(kind: ModelKind, subnets: Vec<SubnetSpec>) -> Architecture {
    if kind == ModelKind::PiLstm {
        Architecture::PiLstm { subnets }
    } else {
        Architecture::PiGru { subnets }
    }
}

/// The sub-networks of a PI model in evaluation order: one per load (in the reduced graph's
/// order), then `return.`. `sizes` = hidden sizes, loads ascending by id, then return.
fn pi_subnets(
    net: &Network,
    reduced: &ReducedGraph,
    sizes: &[usize],
    total_power: bool,
) -> Result<Vec<SubnetSpec>, PiRnnError> {
    let loads = net.load_ids();
    let station = reduced.station();
    let name_of = |p: NodeId| if p == station { Signal::T0s } else { Signal::Ts(p.0) }.to_string();
    let mut subnets = Vec::with_capacity(loads.len() + 1);
    for &id in reduced.order().iter().filter(|&&id| id != station) {
        let Ok(pos) = loads.binary_search(&id) else {
            return Err(config_err("network", format!("node {id} in the order is not a load")));
        };
        let preds = reduced.predecessors(id);
        if preds.is_empty() {
            return Err(config_err("network", format!("load {id} has no supply predecessor")));
        }
        let mut inputs: Vec<String> = preds.iter().map(|&p| name_of(p)).collect();
        let delayed_inputs =
            preds.iter().filter(|&&p| reduced.is_delayed(p, id)).map(|&p| name_of(p)).collect();
        inputs.push(Signal::P(id.0).to_string());
        if total_power && loads.len() > 1 {
            inputs.push(Signal::Ptot(id.0).to_string());
        }
        subnets.push(SubnetSpec {
            prefix: format!("load{id}."),
            inputs,
            outputs: names(Signal::load_outputs(id.0)),
            hidden: sizes[pos],
            layers: 1,
            delayed_inputs,
            loads: Vec::new(),
        });
    }
    if subnets.len() != loads.len() {
        return Err(config_err("network", "the evaluation order does not cover every load"));
    }
    subnets.push(return_subnet(&loads, sizes[loads.len()]));
    Ok(subnets)
}

/// The return sub-network: `Tc_<id>, qc_<id>` of every load ascending to `T0r, q0`.
fn return_subnet(loads: &[NodeId], hidden: usize) -> SubnetSpec {
    let mut inputs = Vec::with_capacity(2 * loads.len());
    for id in loads {
        inputs.extend(names([Signal::Tc(id.0), Signal::Qc(id.0)]));
    }
    SubnetSpec {
        prefix: "return.".to_string(),
        inputs,
        outputs: names([Signal::T0r, Signal::Q0]),
        hidden,
        layers: 1,
        delayed_inputs: Vec::new(),
        loads: Vec::new(),
    }
}

/// The sub-networks of a clustered PI model: one per cluster in the order of
/// [`crate::cluster`]'s module doc, then `return.`. `clusters` ascending by lowest load id
/// ([`cluster_loads`]), `sizes` one per cluster in that order, then return.
///
/// A cluster's loads run in the reduced graph's evaluation order; its inputs are the supply
/// temperatures of the cluster inlets (`T0s` or `Ts_<j>` of every reduced-graph predecessor
/// of a member outside the cluster, in the members' order, each once), the members' demands
/// `P_<id>` and, unless disabled or the cluster holds every load, `Ptot_<r>` of its lowest
/// load r; its outputs are `Ts_<id>, Tc_<id>, qc_<id>` of every member. A one-load cluster is
/// exactly the sub-network of that load in the unclustered model (prefix `load<id>.`); a
/// larger one has prefix `cluster<r>.` and records its loads.
///
/// With `substation = Some(h)` a cluster's outputs are its members' `Ts_<id>` only, and right
/// after it comes one sub-network `substation<id>.` of h states per member (members' order),
/// inputs `Ts_<id>, P_<id>`, outputs `Tc_<id>, qc_<id>`: the substation controller between
/// the load's supply temperature and demand and its return temperature and flow.
fn cluster_subnets(
    net: &Network,
    reduced: &ReducedGraph,
    clusters: &[Vec<NodeId>],
    sizes: &[usize],
    total_power: bool,
    substation: Option<usize>,
) -> Result<Vec<SubnetSpec>, PiRnnError> {
    let loads = net.load_ids();
    let station = reduced.station();
    let name_of = |p: NodeId| if p == station { Signal::T0s } else { Signal::Ts(p.0) }.to_string();
    let order = cluster_order(reduced, clusters)?;
    let mut rank = vec![0; clusters.len()];
    for (r, &c) in order.iter().enumerate() {
        rank[c] = r;
    }
    let owner: BTreeMap<NodeId, usize> =
        clusters.iter().enumerate().flat_map(|(c, m)| m.iter().map(move |&id| (id, c))).collect();
    if owner.len() != loads.len() || loads.iter().any(|id| !owner.contains_key(id)) {
        return Err(config_err("clusters", "every load must be in exactly one cluster"));
    }
    let pos: BTreeMap<NodeId, usize> =
        reduced.order().iter().enumerate().map(|(i, &id)| (id, i)).collect();
    let mut subnets = Vec::with_capacity(clusters.len() + 1);
    for &c in &order {
        let mut members = clusters[c].clone();
        members.sort_by_key(|id| pos.get(id).copied().unwrap_or(usize::MAX));
        let mut inputs: Vec<String> = Vec::new();
        let mut delayed_inputs = Vec::new();
        for &id in &members {
            let preds = reduced.predecessors(id);
            if preds.is_empty() {
                return Err(config_err("network", format!("load {id} has no supply predecessor")));
            }
            for &p in preds {
                let from = owner.get(&p).copied();
                if from == Some(c) {
                    continue;
                }
                let name = name_of(p);
                if inputs.contains(&name) {
                    continue;
                }
                if from.is_some_and(|f| rank[f] > rank[c]) {
                    delayed_inputs.push(name.clone());
                }
                inputs.push(name);
            }
        }
        inputs.extend(members.iter().map(|id| Signal::P(id.0).to_string()));
        let lowest = clusters[c][0];
        if total_power && members.len() < loads.len() {
            inputs.push(Signal::Ptot(lowest.0).to_string());
        }
        let single = members.len() == 1;
        let outputs = match substation {
            None => members.iter().flat_map(|id| names(Signal::load_outputs(id.0))).collect(),
            Some(_) => members.iter().map(|id| Signal::Ts(id.0).to_string()).collect(),
        };
        subnets.push(SubnetSpec {
            prefix: if single { format!("load{lowest}.") } else { format!("cluster{lowest}.") },
            inputs,
            outputs,
            hidden: sizes[c],
            layers: 1,
            delayed_inputs,
            loads: if single { Vec::new() } else { members.iter().map(|id| id.0).collect() },
        });
        if let Some(hidden) = substation {
            for id in &members {
                subnets.push(SubnetSpec {
                    prefix: format!("substation{id}."),
                    inputs: names([Signal::Ts(id.0), Signal::P(id.0)]),
                    outputs: names([Signal::Tc(id.0), Signal::Qc(id.0)]),
                    hidden,
                    layers: 1,
                    delayed_inputs: Vec::new(),
                    loads: Vec::new(),
                });
            }
        }
    }
    subnets.push(return_subnet(&loads, sizes[clusters.len()]));
    Ok(subnets)
}

/// Every signal whose statistics the model needs: inputs, outputs and the sub-networks'
/// derived inputs (`Ptot_<id>`), without duplicates, in first-use order.
pub fn signal_names(file: &ModelFile) -> Vec<String> {
    let mut names: Vec<String> = Vec::new();
    let all = file
        .inputs
        .iter()
        .chain(&file.outputs)
        .chain(file.subnets().iter().flat_map(|s| s.inputs.iter().chain(&s.outputs)));
    for n in all {
        if !names.contains(n) {
            names.push(n.clone());
        }
    }
    names
}

/// The load ids named by `P_<id>` columns (demands; not `P0` or `P_loss`), ascending.
pub fn data_load_ids(columns: &[String]) -> Vec<u32> {
    dhs_signals::demand_ids(columns)
}

/// Errors unless the data's `P_<id>` columns name exactly the network's loads.
pub fn check_loads(net: &Network, columns: &[String]) -> Result<(), PiRnnError> {
    let network: Vec<u32> = net.load_ids().iter().map(|id| id.0).collect();
    let data = data_load_ids(columns);
    if network != data {
        return Err(PiRnnError::LoadMismatch { network, data });
    }
    Ok(())
}

/// Errors unless the data's `P_<id>` columns name exactly the loads of a model's inputs.
pub fn check_model_loads(file: &ModelFile, columns: &[String]) -> Result<(), PiRnnError> {
    let model = data_load_ids(&file.inputs);
    let data = data_load_ids(columns);
    if model != data {
        return Err(PiRnnError::LoadMismatch { network: model, data });
    }
    Ok(())
}
