//! The `model.json` description of `docs/formats.md` §5 (format `"dhs-rnn/1"`): [`ModelFile`],
//! the fields every model has, and [`Architecture`], the model family tagged by `kind` with
//! the fields that family needs (`hidden`/`layers`, `subnets`, or the linear orders).
//!
//! On disk the file is one flat JSON object: [`Architecture`] is serde's internally tagged
//! enum, flattened into [`ModelFile`] when read. It is written with its fields in the order
//! of `docs/formats.md` §5 (`format`, `kind`, `tau_s`, `inputs`, `outputs`, `signals`, the
//! family's fields, `seed`), the layout of every `model.json` written so far.

use std::collections::BTreeMap;

use rnn_core::{ArxOrders, Normalization, OeOrders, RnnError, SsOrder};
use serde::{Deserialize, Serialize};

use crate::error::PiRnnError;

/// The value of the `format` field.
pub const MODEL_FORMAT: &str = "dhs-rnn/1";

/// Model family (`kind` field; also `[model] kind` of a training config).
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

/// The model family with its sizes: the `kind` field of `model.json` and the fields that kind
/// requires (serde's internally tagged representation, tag `kind`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Architecture {
    /// Standard stacked GRU: `layers` layers of `hidden` states and a linear read-out.
    Gru {
        /// Hidden size of every layer.
        hidden: usize,
        /// Number of layers.
        layers: usize,
    },
    /// Standard stacked LSTM: `layers` layers of `hidden` states and a linear read-out.
    Lstm {
        /// Hidden size of every layer.
        hidden: usize,
        /// Number of layers.
        layers: usize,
    },
    /// Physics-informed GRU: one GRU sub-network per load (or cluster) and the return network.
    PiGru {
        /// Sub-networks, in evaluation order.
        subnets: Vec<SubnetSpec>,
    },
    /// Physics-informed LSTM: as [`Architecture::PiGru`] with LSTM cells.
    PiLstm {
        /// Sub-networks, in evaluation order.
        subnets: Vec<SubnetSpec>,
    },
    /// Linear ARX model.
    Arx {
        /// The orders; `None` only before an identification has chosen them from a grid.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        arx: Option<ArxOrders>,
    },
    /// Linear output-error model.
    Oe {
        /// The orders.
        oe: OeOrders,
    },
    /// Linear state-space model.
    Ss {
        /// The order.
        ss: SsOrder,
    },
}

impl Architecture {
    /// The family's `kind`.
    pub fn kind(&self) -> ModelKind {
        match self {
            Architecture::Gru { .. } => ModelKind::Gru,
            Architecture::Lstm { .. } => ModelKind::Lstm,
            Architecture::PiGru { .. } => ModelKind::PiGru,
            Architecture::PiLstm { .. } => ModelKind::PiLstm,
            Architecture::Arx { .. } => ModelKind::Arx,
            Architecture::Oe { .. } => ModelKind::Oe,
            Architecture::Ss { .. } => ModelKind::Ss,
        }
    }

    /// The sub-networks of a PI model, in evaluation order; empty for the other families.
    pub fn subnets(&self) -> &[SubnetSpec] {
        match self {
            Architecture::PiGru { subnets } | Architecture::PiLstm { subnets } => subnets,
            _ => &[],
        }
    }

    /// `(hidden, layers)` of a standard stacked model.
    pub fn stacked(&self) -> Option<(usize, usize)> {
        match *self {
            Architecture::Gru { hidden, layers } | Architecture::Lstm { hidden, layers } => {
                Some((hidden, layers))
            }
            _ => None,
        }
    }
}

/// `model.json` (`docs/formats.md` §5). Unknown fields are ignored (the format allows additions).
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct ModelFile {
    /// Always [`MODEL_FORMAT`].
    pub format: String,
    /// Sample time, s.
    pub tau_s: f64,
    /// Model input columns, in order.
    pub inputs: Vec<String>,
    /// Model output columns, in order.
    pub outputs: Vec<String>,
    /// Signal name -> `[mean, std]` from the training split.
    pub signals: BTreeMap<String, [f64; 2]>,
    /// Model family and sizes (`kind` and its fields).
    #[serde(flatten)]
    pub architecture: Architecture,
    /// Seed of the training run.
    pub seed: u64,
}

/// The written layout of [`ModelFile`]: the fields in the order of `docs/formats.md` §5, the
/// family's fields present only for their family.
#[derive(Serialize)]
struct ModelFileOut<'a> {
    format: &'a str,
    kind: ModelKind,
    tau_s: f64,
    inputs: &'a [String],
    outputs: &'a [String],
    signals: &'a BTreeMap<String, [f64; 2]>,
    #[serde(skip_serializing_if = "<[SubnetSpec]>::is_empty")]
    subnets: &'a [SubnetSpec],
    #[serde(skip_serializing_if = "Option::is_none")]
    hidden: Option<usize>,
    #[serde(skip_serializing_if = "Option::is_none")]
    layers: Option<usize>,
    #[serde(skip_serializing_if = "Option::is_none")]
    arx: Option<ArxOrders>,
    #[serde(skip_serializing_if = "Option::is_none")]
    oe: Option<OeOrders>,
    #[serde(skip_serializing_if = "Option::is_none")]
    ss: Option<SsOrder>,
    seed: u64,
}

impl Serialize for ModelFile {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let a = &self.architecture;
        let stacked = a.stacked();
        ModelFileOut {
            format: &self.format,
            kind: a.kind(),
            tau_s: self.tau_s,
            inputs: &self.inputs,
            outputs: &self.outputs,
            signals: &self.signals,
            subnets: a.subnets(),
            hidden: stacked.map(|(h, _)| h),
            layers: stacked.map(|(_, l)| l),
            arx: match a {
                Architecture::Arx { arx } => *arx,
                _ => None,
            },
            oe: match a {
                Architecture::Oe { oe } => Some(*oe),
                _ => None,
            },
            ss: match a {
                Architecture::Ss { ss } => Some(*ss),
                _ => None,
            },
            seed: self.seed,
        }
        .serialize(serializer)
    }
}

/// A [`PiRnnError::ModelFile`].
pub(crate) fn file_err(field: &'static str, reason: impl Into<String>) -> PiRnnError {
    PiRnnError::ModelFile { field, reason: reason.into() }
}

impl ModelFile {
    /// Parses and validates `model.json` text.
    pub fn from_json_str(text: &str) -> Result<ModelFile, PiRnnError> {
        let file: ModelFile = serde_json::from_str(text)?;
        file.validate()?;
        Ok(file)
    }

    /// Pretty JSON text (validated first).
    pub fn to_json_string(&self) -> Result<String, PiRnnError> {
        self.validate()?;
        Ok(serde_json::to_string_pretty(self)?)
    }

    /// Model family.
    pub fn kind(&self) -> ModelKind {
        self.architecture.kind()
    }

    /// The sub-networks of a PI model, in evaluation order; empty for the other families.
    pub fn subnets(&self) -> &[SubnetSpec] {
        self.architecture.subnets()
    }

    /// Checks the format tag, the sample time, positive sizes or orders for the family
    /// (a PI model has sub-networks, an ARX model its orders), and that every input and
    /// output has valid statistics.
    pub fn validate(&self) -> Result<(), PiRnnError> {
        if self.format != MODEL_FORMAT {
            return Err(file_err(
                "format",
                format!("{:?}, expected {MODEL_FORMAT:?}", self.format),
            ));
        }
        if !(self.tau_s > 0.0 && self.tau_s.is_finite()) {
            return Err(file_err("tau_s", format!("{} must be positive", self.tau_s)));
        }
        if self.inputs.is_empty() || self.outputs.is_empty() {
            return Err(file_err("inputs/outputs", "must not be empty"));
        }
        match &self.architecture {
            Architecture::Gru { hidden, layers } | Architecture::Lstm { hidden, layers } => {
                if *hidden == 0 || *layers == 0 {
                    return Err(file_err(
                        "hidden/layers",
                        "a standard model needs positive hidden and layers",
                    ));
                }
            }
            Architecture::PiGru { subnets } | Architecture::PiLstm { subnets } => {
                if subnets.is_empty() {
                    return Err(file_err("subnets", "a PI model needs sub-networks"));
                }
            }
            Architecture::Arx { arx } => match arx {
                Some(o) if o.na > 0 && o.nb > 0 => {}
                _ => return Err(file_err("arx", "an ARX model needs orders na > 0, nb > 0, nk")),
            },
            Architecture::Oe { oe } => {
                if oe.nf == 0 || oe.nb == 0 {
                    return Err(file_err("oe", "an OE model needs orders nb > 0, nf > 0, nk"));
                }
            }
            Architecture::Ss { ss } => {
                if ss.order == 0 {
                    return Err(file_err("ss", "a state-space model needs an order > 0"));
                }
            }
        }
        for name in self.inputs.iter().chain(&self.outputs) {
            match self.signals.get(name) {
                None => return Err(file_err("signals", format!("no statistics for {name:?}"))),
                Some([m, s]) if !(m.is_finite() && *s > 0.0 && s.is_finite()) => {
                    return Err(file_err("signals", format!("{name:?}: mean {m}, std {s}")));
                }
                Some(_) => {}
            }
        }
        Ok(())
    }

    /// The statistics of the named signals, in order.
    pub fn normalization(&self, names: &[String]) -> Result<Normalization, PiRnnError> {
        let mut mean = Vec::with_capacity(names.len());
        let mut std = Vec::with_capacity(names.len());
        for n in names {
            let [m, s] = *self
                .signals
                .get(n)
                .ok_or_else(|| file_err("signals", format!("no statistics for {n:?}")))?;
            mean.push(m);
            std.push(s);
        }
        Ok(Normalization::new(mean, std)?)
    }

    /// Records `norm`'s statistics under `names` in `signals`.
    pub fn set_signals(
        &mut self,
        names: &[String],
        norm: &Normalization,
    ) -> Result<(), PiRnnError> {
        if names.len() != norm.len() {
            return Err(RnnError::ShapeMismatch {
                op: "set_signals",
                expected: names.len().to_string(),
                got: norm.len().to_string(),
            }
            .into());
        }
        for (i, n) in names.iter().enumerate() {
            self.signals.insert(n.clone(), [norm.mean()[i], norm.std()[i]]);
        }
        Ok(())
    }
}
