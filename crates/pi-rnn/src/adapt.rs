//! Adaptation of a PI model to a changed network (`train --init-from`): which sub-networks of
//! an old model still describe the new network ([`AdaptationReport`]), and the new model's
//! initial parameters.
//!
//! # What the model file records
//!
//! Every `model.json` written by the identification carries a [`NetworkRecord`] of the
//! network it was trained on (field `network`): the station, the fluid and ground, every load
//! (design power, flow limits, substation) and every pipe (ends, length, diameter, roughness,
//! heat transfer coefficient, wall thickness, direction).
//!
//! # The matching rule
//!
//! Two numbers agree when they differ by at most [`MATCH_REL_TOL`] (0.1 %) of the larger
//! magnitude; two optional numbers agree when both are absent or both agree. The *inlet
//! region* of a load i is found on the supply-direction pipes (a bidirectional pipe in both
//! directions): walk upstream from i through junctions, stopping at the station and at loads;
//! the region is every pipe walked, plus every pipe with an end at a junction reached. It is
//! the part of the network between the load and its reduced-graph predecessors, with every
//! branch that leaves it at a junction (such a branch changes how the flow splits there).
//!
//! The old and the new network must have the same station id, fluid and ground temperature,
//! and the old and new model the same sample time and cell (GRU or LSTM); otherwise nothing
//! matches. Then, for each sub-network of the new model, in its evaluation order:
//!
//! - a **load sub-network** (`load<id>.`, or `cluster<r>.` for a cluster of loads) is
//!   *matched* when the old model has the sub-network of the same prefix with the same
//!   inputs, delayed inputs, outputs, hidden size and layers (so the same reduced-graph
//!   predecessors), and every load it models has the same parameters and an inlet region of
//!   the same pipes (same ends) with the same parameters in both networks. A matched
//!   sub-network starts from its old weights, every tensor copied, and is frozen with
//!   `freeze` ([`InitFrom::new`]). Any other load sub-network (a new load, a load whose
//!   inlet region, parameters or predecessors changed) is *fresh*: seeded initialisation.
//! - the **return sub-network** (`return.`) is *matched* (copied, frozen with `freeze`) when
//!   every load sub-network is matched and the two networks have the same loads and pipes
//!   (the return pipes are all the pipes' twins). Otherwise, when its hidden size and layers
//!   are the old ones, it is *reused*: every tensor copied except the input weights of its
//!   first layer, whose columns are copied for the inputs the old model had (by name,
//!   `Tc_<id>`, `qc_<id>`) and initialised fresh for the new ones; a reused sub-network is
//!   always trained. A return sub-network of another size is fresh.
//!
//! At least one load sub-network must be matched; otherwise [`PiRnnError::Adapt`] says why
//! each one is not. The old model must be a PI model (`pi_gru`, `pi_lstm`): a standard GRU or
//! LSTM mixes every load in every state and a linear model (ARX, OE, SS) has one coefficient
//! set over all inputs, so neither has a part that belongs to the unchanged network.
//!
//! # Statistics
//!
//! Every signal the old model has keeps the old model's `[mean, std]` (a matched
//! sub-network then sees exactly the normalised values it was trained on; a few days of new
//! data would give noisier statistics anyway); the new signals (those of a new load) get the
//! statistics of the new training block. `Ptot_<id>` keeps its old statistics although, with
//! a load added or removed, it sums a different set of loads. On the unchanged network every
//! sub-network is matched and every statistic kept, so the initial model is the old model,
//! bit for bit.

use std::collections::BTreeSet;

use dhs_graph::{Network, Substation};
use rnn_core::TrainableModel;
use serde::{Deserialize, Serialize};

use crate::data::{Table, normalised_io};
use crate::error::PiRnnError;
use crate::identify::Identification;
use crate::model::Model;
use crate::model_file::{ModelFile, ModelKind, SubnetSpec};
use crate::trained::{LoadedModel, TrainedModelFile};

/// Relative tolerance of the matching rule (module doc): 0.1 %.
pub const MATCH_REL_TOL: f64 = 1e-3;

/// The network a model was trained on, as `model.json` records it (field `network`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NetworkRecord {
    /// The station's node id.
    pub station: u32,
    /// Ground temperature, °C.
    pub ground_c: f64,
    /// Fluid density kg/m³, specific heat J/(kg K), viscosity Pa s.
    pub fluid: [f64; 3],
    /// The loads, ascending by id.
    pub loads: Vec<LoadRecord>,
    /// The pipes in the network's order.
    pub pipes: Vec<PipeRecord>,
}

/// One load of a [`NetworkRecord`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LoadRecord {
    /// Node id.
    pub id: u32,
    /// Design power, kW.
    pub design_power_kw: f64,
    /// Valve limit, kg/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_flow_kg_s: Option<f64>,
    /// Minimum flow, kg/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min_flow_kg_s: Option<f64>,
    /// Substation kind (`return_control`, `fixed_delta_t`, `heat_exchanger`).
    pub substation: String,
    /// Its parameters in the order of the TOML schema (°C, K, kW/K; an absent UA omitted).
    pub substation_params: Vec<f64>,
}

/// One pipe of a [`NetworkRecord`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PipeRecord {
    /// Upstream node (declared supply direction).
    pub from: u32,
    /// Downstream node.
    pub to: u32,
    /// Length, m.
    pub length_m: f64,
    /// Inner diameter, m.
    pub diameter_m: f64,
    /// Roughness, m.
    pub roughness_m: f64,
    /// Heat transfer coefficient to the ground, W/(m² K).
    pub u_w_m2k: f64,
    /// Steel wall thickness, m, when given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wall_thickness_m: Option<f64>,
    /// Supply direction not known a priori.
    pub bidirectional: bool,
}

fn same(a: f64, b: f64) -> bool {
    (a - b).abs() <= MATCH_REL_TOL * a.abs().max(b.abs())
}

fn same_opt(a: Option<f64>, b: Option<f64>) -> bool {
    match (a, b) {
        (None, None) => true,
        (Some(a), Some(b)) => same(a, b),
        _ => false,
    }
}

impl NetworkRecord {
    /// The record of `net`.
    pub fn new(net: &Network) -> NetworkRecord {
        let loads = net
            .loads()
            .map(|(id, spec)| {
                let params = match spec.substation {
                    Substation::ReturnControl { setpoint_c } => vec![setpoint_c],
                    Substation::FixedDeltaT { delta_t_k } => vec![delta_t_k],
                    Substation::HeatExchanger {
                        secondary_supply_c,
                        secondary_return_c,
                        ua_kw_k,
                    } => [Some(secondary_supply_c), Some(secondary_return_c), ua_kw_k]
                        .into_iter()
                        .flatten()
                        .collect(),
                };
                LoadRecord {
                    id: id.0,
                    design_power_kw: spec.design_power_kw,
                    max_flow_kg_s: spec.max_flow_kg_s,
                    min_flow_kg_s: spec.min_flow_kg_s,
                    substation: spec.substation.as_str().to_string(),
                    substation_params: params,
                }
            })
            .collect();
        let pipes = net
            .pipes()
            .iter()
            .map(|p| PipeRecord {
                from: p.from.0,
                to: p.to.0,
                length_m: p.length_m,
                diameter_m: p.diameter_m,
                roughness_m: p.roughness_m,
                u_w_m2k: p.u_w_m2k,
                wall_thickness_m: p.wall_thickness_m,
                bidirectional: p.bidirectional,
            })
            .collect();
        let fluid = net.fluid();
        NetworkRecord {
            station: net.station().0,
            ground_c: net.ground().temperature_c,
            fluid: [fluid.density_kg_m3, fluid.specific_heat_j_kgk, fluid.viscosity_pa_s],
            loads,
            pipes,
        }
    }

    fn load(&self, id: u32) -> Option<&LoadRecord> {
        self.loads.iter().find(|l| l.id == id)
    }

    fn is_significant(&self, id: u32) -> bool {
        id == self.station || self.load(id).is_some()
    }

    /// The inlet region of load `id` (module doc), pipes sorted by `(from, to)`.
    fn inlet_region(&self, id: u32) -> Vec<&PipeRecord> {
        let mut pipes: BTreeSet<usize> = BTreeSet::new();
        let mut junctions: BTreeSet<u32> = BTreeSet::new();
        let mut stack = vec![id];
        while let Some(n) = stack.pop() {
            for (k, p) in self.pipes.iter().enumerate() {
                let upstream = if p.to == n {
                    p.from
                } else if p.bidirectional && p.from == n {
                    p.to
                } else {
                    continue;
                };
                pipes.insert(k);
                if !self.is_significant(upstream) && junctions.insert(upstream) {
                    stack.push(upstream);
                }
            }
        }
        for (k, p) in self.pipes.iter().enumerate() {
            if junctions.contains(&p.from) || junctions.contains(&p.to) {
                pipes.insert(k);
            }
        }
        let mut out: Vec<&PipeRecord> = pipes.into_iter().map(|k| &self.pipes[k]).collect();
        out.sort_by_key(|p| (p.from, p.to));
        out
    }

    /// Why the global data (station, fluid, ground) differ, if they do.
    fn global_difference(&self, new: &NetworkRecord) -> Option<String> {
        if self.station != new.station {
            return Some(format!("station id {} -> {}", self.station, new.station));
        }
        if !same(self.ground_c, new.ground_c) {
            return Some(format!("ground {} -> {} C", self.ground_c, new.ground_c));
        }
        if !self.fluid.iter().zip(&new.fluid).all(|(&a, &b)| same(a, b)) {
            return Some("fluid properties changed".into());
        }
        None
    }

    /// Why load `id` differs between `self` (old) and `new`, if it does.
    fn load_difference(&self, new: &NetworkRecord, id: u32) -> Option<String> {
        let (Some(a), Some(b)) = (self.load(id), new.load(id)) else {
            return Some(format!("load {id} is new"));
        };
        let params_same = a.substation == b.substation
            && a.substation_params.len() == b.substation_params.len()
            && a.substation_params.iter().zip(&b.substation_params).all(|(&x, &y)| same(x, y));
        if !same(a.design_power_kw, b.design_power_kw)
            || !same_opt(a.max_flow_kg_s, b.max_flow_kg_s)
            || !same_opt(a.min_flow_kg_s, b.min_flow_kg_s)
            || !params_same
        {
            return Some(format!("load {id}: its parameters changed"));
        }
        let (ra, rb) = (self.inlet_region(id), new.inlet_region(id));
        let ends = |r: &[&PipeRecord]| r.iter().map(|p| (p.from, p.to)).collect::<Vec<_>>();
        if ends(&ra) != ends(&rb) {
            return Some(format!("load {id}: the pipes of its inlet region changed"));
        }
        for (p, q) in ra.iter().zip(&rb) {
            if !same_pipe(p, q) {
                return Some(format!("load {id}: pipe {}-{} changed", p.from, p.to));
            }
        }
        None
    }

    /// Whether the two records have the same loads and pipes (within the tolerance).
    fn same_loads_and_pipes(&self, new: &NetworkRecord) -> bool {
        let ids = |r: &NetworkRecord| r.loads.iter().map(|l| l.id).collect::<Vec<_>>();
        let (pa, pb) = (sorted_pipes(self), sorted_pipes(new));
        ids(self) == ids(new)
            && self.loads.iter().all(|l| self.load_difference(new, l.id).is_none())
            && pa.len() == pb.len()
            && pa.iter().zip(&pb).all(|(p, q)| (p.from, p.to) == (q.from, q.to) && same_pipe(p, q))
    }
}

fn sorted_pipes(r: &NetworkRecord) -> Vec<&PipeRecord> {
    let mut v: Vec<&PipeRecord> = r.pipes.iter().collect();
    v.sort_by_key(|p| (p.from, p.to));
    v
}

fn same_pipe(p: &PipeRecord, q: &PipeRecord) -> bool {
    same(p.length_m, q.length_m)
        && same(p.diameter_m, q.diameter_m)
        && same(p.roughness_m, q.roughness_m)
        && same(p.u_w_m2k, q.u_w_m2k)
        && same_opt(p.wall_thickness_m, q.wall_thickness_m)
        && p.bidirectional == q.bidirectional
}

/// How a sub-network of the new model starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SubnetStart {
    /// Every tensor from the old model (frozen with `freeze`).
    Matched,
    /// The return sub-network of a changed network: old weights, new input columns fresh,
    /// trained.
    Reused,
    /// Seeded initialisation.
    Fresh,
}

/// One sub-network of the new model and how it starts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SubnetAdaptation {
    /// Tensor-name prefix (`load3.`, `return.`).
    pub prefix: String,
    /// Matched, reused or fresh.
    pub start: SubnetStart,
    /// Held at its initial weights during training.
    pub frozen: bool,
    /// Why it is not matched (empty when it is).
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub reason: String,
}

/// What `--init-from` matched: recorded in `model.json` as `adaptation`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AdaptationReport {
    /// Seed of the old model.
    pub from_seed: u64,
    /// The new model's sub-networks in evaluation order.
    pub subnets: Vec<SubnetAdaptation>,
    /// Signals whose statistics are the old model's.
    pub kept_statistics: Vec<String>,
    /// Signals whose statistics come from the new training block.
    pub new_statistics: Vec<String>,
    /// The relative tolerance of the rule ([`MATCH_REL_TOL`]).
    pub rel_tol: f64,
}

impl AdaptationReport {
    /// Number of sub-networks that start matched, reused and fresh.
    pub fn counts(&self) -> [usize; 3] {
        let n = |s| self.subnets.iter().filter(|a| a.start == s).count();
        [n(SubnetStart::Matched), n(SubnetStart::Reused), n(SubnetStart::Fresh)]
    }

    /// One line per sub-network (`load3.: matched, frozen`, `load9.: fresh (load 9 is new)`).
    pub fn lines(&self) -> Vec<String> {
        self.subnets
            .iter()
            .map(|a| {
                let start = match a.start {
                    SubnetStart::Matched => "matched",
                    SubnetStart::Reused => "reused",
                    SubnetStart::Fresh => "fresh",
                };
                let frozen = if a.frozen { ", frozen" } else { "" };
                let why =
                    if a.reason.is_empty() { String::new() } else { format!(" ({})", a.reason) };
                format!("{}: {start}{frozen}{why}", a.prefix)
            })
            .collect()
    }
}

/// The old model of `train --init-from`: a PI model with the network it was trained on.
#[derive(Debug, Clone)]
pub struct InitFrom {
    file: TrainedModelFile,
    record: NetworkRecord,
    model: Model,
    freeze: bool,
}

fn adapt_err(reason: impl Into<String>) -> PiRnnError {
    PiRnnError::Adapt { reason: reason.into() }
}

impl InitFrom {
    /// The old model; `freeze` holds its matched sub-networks at their weights. An error for
    /// a model kind without sub-networks (standard, linear) and for a file without its
    /// network record.
    pub fn new(old: &LoadedModel, freeze: bool) -> Result<InitFrom, PiRnnError> {
        let kind = old.kind();
        if !matches!(kind, ModelKind::PiGru | ModelKind::PiLstm) {
            return Err(adapt_err(format!(
                "the model is a {} model: only a PI model (pi_gru, pi_lstm) has per-load \
                 sub-networks to reuse; train this kind from scratch",
                serde_json::to_value(kind)?.as_str().unwrap_or("non-PI")
            )));
        }
        let Some(record) = old.trained_file().network.clone() else {
            return Err(adapt_err(
                "model.json has no `network` record of the network it was trained on (written \
                 by `train`): retrain it, or train from scratch",
            ));
        };
        Ok(InitFrom {
            file: old.trained_file().clone(),
            record,
            model: old.normalised().clone(),
            freeze,
        })
    }

    /// The matching of the module doc for the new model layout `new` on the network `new_net`.
    pub fn plan(
        &self,
        new_net: &NetworkRecord,
        new: &ModelFile,
    ) -> Result<AdaptationReport, PiRnnError> {
        let old = &self.file.file;
        if old.kind() != new.kind() {
            return Err(adapt_err(format!(
                "nothing matches: the old model is {:?}, the new one {:?}",
                old.kind(),
                new.kind()
            )));
        }
        if old.tau_s != new.tau_s {
            return Err(adapt_err(format!(
                "nothing matches: sample time {} s in the old model, {} s in the data",
                old.tau_s, new.tau_s
            )));
        }
        if let Some(d) = self.record.global_difference(new_net) {
            return Err(adapt_err(format!("nothing matches: {d}")));
        }
        let old_spec = |prefix: &str| old.subnets().iter().find(|s| s.prefix == prefix);
        let mut subnets = Vec::with_capacity(new.subnets().len());
        let mut all_loads_matched = true;
        for spec in new.subnets().iter().filter(|s| s.prefix != "return.") {
            let reason = match old_spec(&spec.prefix) {
                None => "a new sub-network".to_string(),
                Some(o) => self.load_subnet_difference(o, spec, new_net).unwrap_or_default(),
            };
            all_loads_matched &= reason.is_empty();
            subnets.push(self.entry(spec, reason));
        }
        if !subnets.iter().any(|s| s.start == SubnetStart::Matched) {
            let why: Vec<String> = subnets.iter().map(|s| s.reason.clone()).collect();
            return Err(adapt_err(format!(
                "no sub-network of the old model matches the new network: {}",
                why.join("; ")
            )));
        }
        if let Some(spec) = new.subnets().iter().find(|s| s.prefix == "return.") {
            let entry = match old_spec("return.") {
                Some(o) if o.hidden == spec.hidden && o.layers == spec.layers => {
                    if all_loads_matched && o == spec && self.record.same_loads_and_pipes(new_net) {
                        self.entry(spec, String::new())
                    } else {
                        let kept = spec.inputs.iter().filter(|i| o.inputs.contains(i)).count();
                        SubnetAdaptation {
                            prefix: spec.prefix.clone(),
                            start: SubnetStart::Reused,
                            frozen: false,
                            reason: format!(
                                "network changed: {kept} of {} inputs from the old model",
                                spec.inputs.len()
                            ),
                        }
                    }
                }
                Some(o) => SubnetAdaptation {
                    prefix: spec.prefix.clone(),
                    start: SubnetStart::Fresh,
                    frozen: false,
                    reason: format!(
                        "size {}x{} -> {}x{}",
                        o.layers, o.hidden, spec.layers, spec.hidden
                    ),
                },
                None => self.entry(spec, "a new sub-network".into()),
            };
            subnets.push(entry);
        }
        let kept_statistics: Vec<String> =
            new.signals.keys().filter(|k| old.signals.contains_key(*k)).cloned().collect();
        let new_statistics: Vec<String> =
            new.signals.keys().filter(|k| !old.signals.contains_key(*k)).cloned().collect();
        Ok(AdaptationReport {
            from_seed: old.seed,
            subnets,
            kept_statistics,
            new_statistics,
            rel_tol: MATCH_REL_TOL,
        })
    }

    fn entry(&self, spec: &SubnetSpec, reason: String) -> SubnetAdaptation {
        let matched = reason.is_empty();
        SubnetAdaptation {
            prefix: spec.prefix.clone(),
            start: if matched { SubnetStart::Matched } else { SubnetStart::Fresh },
            frozen: matched && self.freeze,
            reason,
        }
    }

    /// Why a load (or cluster) sub-network differs from its old namesake, if it does.
    fn load_subnet_difference(
        &self,
        old: &SubnetSpec,
        new: &SubnetSpec,
        new_net: &NetworkRecord,
    ) -> Option<String> {
        if old.inputs != new.inputs || old.delayed_inputs != new.delayed_inputs {
            return Some(format!("inputs {:?} -> {:?}", old.inputs, new.inputs));
        }
        if old.outputs != new.outputs || old.loads != new.loads {
            return Some("outputs changed".into());
        }
        if (old.hidden, old.layers) != (new.hidden, new.layers) {
            return Some(format!(
                "size {}x{} -> {}x{}",
                old.layers, old.hidden, new.layers, new.hidden
            ));
        }
        // The loads it models: every `Ts_<id>` output.
        new.outputs
            .iter()
            .filter_map(|o| o.strip_prefix("Ts_").and_then(|id| id.parse::<u32>().ok()))
            .find_map(|id| self.record.load_difference(new_net, id))
    }

    /// The statistics of the module doc: the old model's for every signal it has.
    pub(crate) fn keep_statistics(&self, file: &mut ModelFile) {
        for (name, stat) in file.signals.iter_mut() {
            if let Some(old) = self.file.file.signals.get(name) {
                *stat = *old;
            }
        }
    }

    /// The initial model of `plan` for `file`: a seeded model ([`Model::new`]) whose matched
    /// and reused sub-networks take the old weights, and the frozen mask over its flat
    /// parameters.
    pub fn initial_model(
        &self,
        plan: &AdaptationReport,
        file: &ModelFile,
        seed: u64,
    ) -> Result<(Model, Vec<bool>), PiRnnError> {
        let mut model = Model::new(file, seed)?;
        let old = self.model.params();
        let mut frozen = vec![false; model.params().n_values()];
        for a in plan.subnets.iter().filter(|a| a.start != SubnetStart::Fresh) {
            let spec_of =
                |f: &ModelFile| f.subnets().iter().find(|s| s.prefix == a.prefix).cloned();
            let (Some(old_spec), Some(new_spec)) = (spec_of(&self.file.file), spec_of(file)) else {
                return Err(adapt_err(format!("sub-network `{}` missing", a.prefix)));
            };
            let store = model.params_mut();
            let ids: Vec<_> =
                store.ids().filter(|&id| store.name(id).starts_with(&a.prefix)).collect();
            for id in ids {
                let name = store.name(id).to_string();
                let Some(old_id) = old.id(&name) else {
                    return Err(adapt_err(format!("the old model has no tensor `{name}`")));
                };
                let (rows, cols) = store.shape(id);
                let src = old.get(old_id);
                let dst = store.get_mut(id);
                if a.start == SubnetStart::Reused && name.ends_with("weight_ih_l0") {
                    // Columns by input name; the new inputs keep their fresh values.
                    let old_cols = old_spec.inputs.len();
                    if old.shape(old_id) != (rows, old_cols) || cols != new_spec.inputs.len() {
                        return Err(adapt_err(format!("tensor `{name}`: shapes do not fit")));
                    }
                    for (j, input) in new_spec.inputs.iter().enumerate() {
                        if let Some(k) = old_spec.inputs.iter().position(|i| i == input) {
                            for r in 0..rows {
                                dst[r * cols + j] = src[r * old_cols + k];
                            }
                        }
                    }
                } else {
                    if old.shape(old_id) != (rows, cols) {
                        return Err(adapt_err(format!("tensor `{name}`: shapes do not fit")));
                    }
                    dst.copy_from_slice(src);
                }
                if a.frozen {
                    let off = store.offset(id);
                    frozen[off..off + rows * cols].iter_mut().for_each(|f| *f = true);
                }
            }
        }
        Ok((model, frozen))
    }
}

impl Identification {
    /// Starts the identification from an old model (`train --init-from`): the matching of
    /// the module doc against this identification's network and layout, the old statistics
    /// for the old signals (the blocks normalised again with them), and training from the
    /// old weights of the matched and reused sub-networks. `table` is the data of
    /// [`Identification::prepare`].
    pub fn init_from(
        mut self,
        table: &Table,
        init: &InitFrom,
    ) -> Result<Identification, PiRnnError> {
        let plan = init.plan(&self.record, &self.file)?;
        init.keep_statistics(&mut self.file);
        let rows = |r: [usize; 2]| r[0]..r[1];
        self.io = [
            normalised_io(&self.file, table, rows(self.split.train))?,
            normalised_io(&self.file, table, rows(self.split.val))?,
            normalised_io(&self.file, table, rows(self.split.test))?,
        ];
        if self.penalty.is_some() {
            // The penalty works in physical units: rebuilt on the kept statistics.
            let pairs =
                crate::physics::SupplyReturnPairs::from_outputs(&self.file.outputs).map_err(
                    |e| PiRnnError::Config { field: "train.physics_loss", reason: e.to_string() },
                )?;
            self.penalty =
                Some(pairs.order_penalty(&self.file.normalization(&self.file.outputs)?)?);
        }
        self.init = Some((init.clone(), plan));
        Ok(self)
    }

    /// What the initialisation from an old model matched, if there is one.
    pub fn adaptation(&self) -> Option<&AdaptationReport> {
        self.init.as_ref().map(|(_, plan)| plan)
    }
}

#[cfg(test)]
mod tests;
