//! The `model.json` description of `docs/formats.md` §5 (format `"dhs-rnn/1"`). Models are loaded from
//! it by `pi-rnn` (every kind, PI and standard).

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::error::RnnError;
use crate::linear::{ArxOrders, OeOrders, SsOrder};
use crate::norm::Normalization;

/// The value of the `format` field.
pub const MODEL_FORMAT: &str = "dhs-rnn/1";

/// Model family (`kind` field).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ModelKind {
    /// Standard stacked GRU.
    Gru,
    /// Standard stacked LSTM.
    Lstm,
    /// Physics-informed GRU (sub-networks).
    PiGru,
    /// Physics-informed LSTM (sub-networks).
    PiLstm,
    /// Linear ARX model (orders in `arx`).
    Arx,
    /// Linear output-error model, one MISO transfer function per output (orders in `oe`).
    Oe,
    /// Linear state-space model (order in `ss`).
    Ss,
}

/// One sub-network of a PI model (`subnets` entry), in evaluation order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SubnetSpec {
    /// Tensor-name prefix, e.g. `"load3."`, `"cluster2."` or `"return."`.
    pub prefix: String,
    /// Input signal names, in order.
    pub inputs: Vec<String>,
    /// Output signal names, in order.
    pub outputs: Vec<String>,
    /// Hidden size.
    pub hidden: usize,
    /// Number of stacked layers.
    pub layers: usize,
    /// Inputs taken from the previous step (delayed reduced-graph edges).
    #[serde(default)]
    pub delayed_inputs: Vec<String>,
    /// Clustered PI models: the ids of the loads a cluster sub-network models, in the order
    /// of its outputs (`Ts`, `Tc`, `qc` of each in turn). Empty (and not written) for a
    /// sub-network of one load or the return network.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub loads: Vec<u32>,
}

/// `model.json` (`docs/formats.md` §5). Unknown fields are ignored (the format allows additions).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelFile {
    /// Always [`MODEL_FORMAT`].
    pub format: String,
    /// Model family.
    pub kind: ModelKind,
    /// Sample time, s.
    pub tau_s: f64,
    /// Model input columns, in order.
    pub inputs: Vec<String>,
    /// Model output columns, in order.
    pub outputs: Vec<String>,
    /// Signal name -> `[mean, std]` from the training split.
    pub signals: BTreeMap<String, [f64; 2]>,
    /// Sub-networks (PI models only), in evaluation order.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub subnets: Vec<SubnetSpec>,
    /// Hidden size (standard models only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hidden: Option<usize>,
    /// Number of layers (standard models only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub layers: Option<usize>,
    /// ARX orders (kind `arx` only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub arx: Option<ArxOrders>,
    /// OE orders (kind `oe` only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub oe: Option<OeOrders>,
    /// State-space order (kind `ss` only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ss: Option<SsOrder>,
    /// Seed of the training run.
    pub seed: u64,
}

impl ModelFile {
    /// Parses and validates `model.json` text.
    pub fn from_json_str(text: &str) -> Result<ModelFile, RnnError> {
        let file: ModelFile = serde_json::from_str(text)?;
        file.validate()?;
        Ok(file)
    }

    /// Pretty JSON text (validated first).
    pub fn to_json_string(&self) -> Result<String, RnnError> {
        self.validate()?;
        Ok(serde_json::to_string_pretty(self)?)
    }

    /// Checks the format tag, the presence of `hidden`/`layers`, `subnets` or the linear
    /// orders (`arx`, `oe`, `ss`) for the kind,
    /// and that every input and output has valid statistics.
    pub fn validate(&self) -> Result<(), RnnError> {
        let bad = |field, reason: String| Err(RnnError::ModelFile { field, reason });
        if self.format != MODEL_FORMAT {
            return bad("format", format!("{:?}, expected {MODEL_FORMAT:?}", self.format));
        }
        if !(self.tau_s > 0.0 && self.tau_s.is_finite()) {
            return bad("tau_s", format!("{} must be positive", self.tau_s));
        }
        if self.inputs.is_empty() || self.outputs.is_empty() {
            return bad("inputs/outputs", "must not be empty".into());
        }
        match self.kind {
            ModelKind::Gru | ModelKind::Lstm => {
                if !matches!(self.hidden, Some(h) if h > 0)
                    || !matches!(self.layers, Some(l) if l > 0)
                {
                    return bad(
                        "hidden/layers",
                        "a standard model needs positive hidden and layers".into(),
                    );
                }
            }
            ModelKind::PiGru | ModelKind::PiLstm => {
                if self.subnets.is_empty() {
                    return bad("subnets", "a PI model needs sub-networks".into());
                }
            }
            ModelKind::Arx => match self.arx {
                Some(o) if o.na > 0 && o.nb > 0 => {}
                _ => return bad("arx", "an ARX model needs orders na > 0, nb > 0, nk".into()),
            },
            ModelKind::Oe => match self.oe {
                Some(o) if o.nf > 0 && o.nb > 0 => {}
                _ => return bad("oe", "an OE model needs orders nb > 0, nf > 0, nk".into()),
            },
            ModelKind::Ss => match self.ss {
                Some(o) if o.order > 0 => {}
                _ => return bad("ss", "a state-space model needs an order > 0".into()),
            },
        }
        for name in self.inputs.iter().chain(&self.outputs) {
            match self.signals.get(name) {
                None => return bad("signals", format!("no statistics for {name:?}")),
                Some([m, s]) if !(m.is_finite() && *s > 0.0 && s.is_finite()) => {
                    return bad("signals", format!("{name:?}: mean {m}, std {s}"));
                }
                Some(_) => {}
            }
        }
        Ok(())
    }

    /// The statistics of the named signals, in order.
    pub fn normalization(&self, names: &[String]) -> Result<Normalization, RnnError> {
        let mut mean = Vec::with_capacity(names.len());
        let mut std = Vec::with_capacity(names.len());
        for n in names {
            let [m, s] = *self.signals.get(n).ok_or_else(|| RnnError::ModelFile {
                field: "signals",
                reason: format!("no statistics for {n:?}"),
            })?;
            mean.push(m);
            std.push(s);
        }
        Normalization::new(mean, std)
    }

    /// Records `norm`'s statistics under `names` in `signals`.
    pub fn set_signals(&mut self, names: &[String], norm: &Normalization) -> Result<(), RnnError> {
        if names.len() != norm.len() {
            return Err(crate::error::shape_err("set_signals", names.len(), norm.len()));
        }
        for (i, n) in names.iter().enumerate() {
            self.signals.insert(n.clone(), [norm.mean()[i], norm.std()[i]]);
        }
        Ok(())
    }
}
