//! `pi-rnn`: the physics-informed recurrent network of the paper (`sec:pbrnn`, `eq:rnni`) and
//! the standard stacked-GRU baseline, with their data handling and identification metrics.
//!
//! # Entry types
//!
//! - [`identify`]: one call from a [`dhs_graph::Network`], a data [`Table`] and an
//!   [`IdentifyConfig`] (model, split, trainer) to a trained model with its report, test
//!   metrics and `model.json` ([`Identified`], [`TrainedModelFile`]); [`Identification`]
//!   prepares once for several seeds.
//! - [`LoadedModel::from_bytes`]: the one loader of a model directory (`model.json` text and
//!   `model.safetensors` bytes, any kind) to the model in physical units with its names,
//!   statistics and recorded split and washout.
//! - [`ModelFile`]: `model.json` (`docs/formats.md` §5), its model family and sizes an
//!   [`Architecture`] tagged by `kind` (standard, PI, linear); [`model_file`]: from a
//!   [`dhs_graph::Network`], its [`dhs_graph::ReducedGraph`] and a
//!   [`ModelConfig`] to the `model.json` layout of `docs/formats.md` §5 (inputs `[T0s, P_<id>...]`,
//!   outputs `[T0r, q0, Ts_<id>, Tc_<id>, qc_<id>, ...]`, and for PI models the sub-networks
//!   in the reduced graph's evaluation order, one per load or per cluster of loads).
//! - [`PiRnn`]: the sub-networks wired by signal names, built from that layout, so the same
//!   description drives training, saving, loading and PyTorch (`tests/golden/pi_gru_torch.py`).
//! - [`Model`]: a [`PiRnn`], a standard [`rnn_core::StackedRnn`], or a linear baseline
//!   ([`rnn_core::LagModel`] for ARX and OE, [`rnn_core::LinearSs`]); all implement
//!   [`rnn_core::TrainableModel`] and [`rnn_core::SequenceModel`] with exact step Jacobians.
//!   The linear kinds (`[model] kind = "arx" | "oe" | "ss"`, [`LinearOrders`]) use the same
//!   data, split, statistics, outputs and free-run metrics as the RNNs; their equations are
//!   in the `rnn-core` crate doc.
//! - [`InitFrom`] and [`Identification::init_from`]: training on a changed network from an
//!   old PI model, its unchanged sub-networks starting from (and optionally frozen at) their
//!   old weights; the matching rule is in the module `adapt` ([`AdaptationReport`]).
//! - [`Table`] (from CSV text or owned columns and values), [`fill_signals`],
//!   [`normalised_io`], [`free_run_metrics`] ([`Metrics`], the JSON of `docs/formats.md` §6),
//!   [`SplitConfig`], [`HiddenSizes`].
//! - [`ErrorQuantiles`]: quantiles of the prediction error on the validation block per output
//!   (free run, and its growth over a horizon), recorded in `model.json` as
//!   `validation_error`, from which a controller sizes the back-off of its bounds.
//! - [`SupplyReturnPairs`]: the `(Ts_<id>, Tc_<id>)` output pairs of the physics-informed
//!   loss (`[train] physics_loss`, the remark after "Sensitivity analysis": the load supply
//!   temperature is above the load outlet temperature), as the trainer's
//!   [`rnn_core::OrderPenalty`], and the share of predicted samples that break the order.
//!
//! # The PI-RNN (`eq:rnni`)
//!
//! One RNN per load i and one for the return network, `n_RNN = n_c + 1`, each
//! `x^[i](k+1) = φ^[i](x^[i](k), u^[i](k))`, `y^[i](k) = ψ^[i](x^[i](k), u^[i](k))` with
//!
//! ```text
//! load i:  u^[i] = [ T_j^s for j : (j, i) in the reduced graph, ascending (T0s for the station),
//!                    P_i,  Ptot_i = Σ_{l ≠ i} P_l   (remark:pci, optional) ]
//!          y^[i] = [ Ts_i, Tc_i, qc_i ]
//! return:  u^[r] = [ Tc_l, qc_l for every load l ascending ],   y^[r] = [ T0r, q0 ]
//! ```
//!
//! Inside a step the sub-networks run in the reduced graph's evaluation order, a load's
//! predecessors' `Ts_j` being the outputs of the same step; a delayed reduced edge (a cycle
//! broken by `dhs-graph`) takes the previous step's value, zero before the first step. Every
//! signal is normalised with its own training statistics, so the sub-networks exchange
//! normalised values. Hidden sizes come from an explicit list (the paper's AROMA PI-GRU54:
//! `[6, 6, 6, 8, 12, 16]`, loads 1-5 then return) or from [`HiddenRule`], which grows them
//! with the distance from the station (`remark:loadorder`). Each sub-network is a
//! one-layer `torch.nn.GRU` (or `LSTM`) plus `nn.Linear` under `load{id}.gru.*`,
//! `load{id}.head.*`, `return.gru.*`, `return.head.*`.
//!
//! # Load clusters (`remark:loadcluster`)
//!
//! With [`ModelConfig::clusters`] = K the loads are grouped into K clusters by
//! [`cluster_loads`] (agglomerative merging of reduced-graph neighbours: an equal share of
//! the design power and short supply-path links between the loads of a cluster; the module
//! `cluster` states the rule) and each cluster gets one sub-network:
//!
//! ```text
//! cluster C:  u^[C] = [ T_j^s for every inlet j ∉ C feeding a load of C (T0s for the station),
//!                       P_i for i ∈ C,  Ptot_r (r = lowest load of C, optional) ]
//!             y^[C] = [ Ts_i, Tc_i, qc_i for i ∈ C ]
//! ```
//!
//! under `cluster<r>.gru.*`, `cluster<r>.head.*` (a one-load cluster is `load<id>.` exactly
//! as without clustering). The cluster sub-networks run in the reduced graph's order
//! contracted to clusters, an inlet from a cluster that runs later taking its previous-step
//! value. The model's inputs and outputs are those of the unclustered model, so the
//! controller keeps a bound on every load; the state is Σ_C H_C + H_r instead of
//! Σ_i H_i + H_r. K = number of loads gives the unclustered model.
//!
//! The standard model has `n_loads + 1` layers of equal width (AROMA: 6 × 9 = 54 states).
//!
//! # Example
//!
//! ```
//! use pi_rnn::{HiddenSizes, Model, ModelConfig, ModelKind, model_file};
//! use rnn_core::SequenceModel;
//!
//! let net = dhs_graph::generate::random_network(&dhs_graph::generate::GenConfig {
//!     n_nodes: 8, n_loads: 3, n_extra_loops: 0, n_bidirectional: 0, seed: 2 });
//! let reduced = dhs_graph::reduce(&net);
//! let cfg = ModelConfig { kind: ModelKind::PiGru, hidden: HiddenSizes::Uniform(4),
//!     layers: None, total_power_input: true, clusters: None, substation_hidden: None };
//! let mut file = model_file(&net, &reduced, &cfg, 300.0, 1)?;
//! for name in pi_rnn::signal_names(&file) {
//!     file.signals.insert(name, [0.0, 1.0]);
//! }
//! let model = Model::new(&file, 1)?;
//! assert_eq!(model.dims().n_x, 4 * 4); // three loads and the return network
//! # Ok::<(), pi_rnn::PiRnnError>(())
//! ```

mod adapt;
#[cfg(any(test, feature = "bench"))]
pub mod bench_support;
mod cluster;
mod config;
mod data;
mod error;
mod identify;
pub mod limits;
mod mask;
mod model;
mod model_file;
mod physics;
mod pirnn;
mod trained;
mod uncertainty;
mod wiring;

pub use adapt::{
    AdaptationReport, InitFrom, LoadRecord, MATCH_REL_TOL, NetworkRecord, PipeRecord,
    SubnetAdaptation, SubnetStart,
};
pub use cluster::cluster_loads;
pub use config::{HiddenRule, HiddenSizes, LinearOrders, ModelConfig, Split, SplitConfig};
pub use data::{Metrics, OutputMetrics, Table, fill_signals, free_run_metrics, normalised_io};
pub use error::PiRnnError;
pub use identify::{Identification, Identified, IdentifyConfig, identify};
pub use mask::{MaskReport, SplitMasks, free_run_metrics_masked, valid_rows};
pub use model::Model;
pub use model_file::{Architecture, MODEL_FORMAT, ModelFile, ModelKind, SubnetSpec};
pub use physics::SupplyReturnPairs;
pub use pirnn::PiRnn;
pub use trained::{LoadedModel, TrainedModelFile};
pub use uncertainty::{ErrorQuantiles, ErrorStatistic, HORIZON_S, QUANTILE_LEVELS, horizon_steps};
pub use wiring::{
    check_loads, check_model_loads, data_load_ids, model_file, model_inputs, model_outputs,
    rule_hidden, signal_names,
};

#[cfg(test)]
mod tests;
