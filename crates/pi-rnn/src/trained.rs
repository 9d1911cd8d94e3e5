//! The trained-model file ([`TrainedModelFile`]: `model.json` of `docs/formats.md` §5 plus what the
//! identification records) and the one loader of a model directory from its bytes
//! ([`LoadedModel`]).

use std::collections::BTreeMap;

use rnn_core::{ArxTrial, Normalization, Scaled};
use serde::{Deserialize, Serialize};

use crate::adapt::{AdaptationReport, NetworkRecord};
use crate::config::Split;
use crate::data::{Metrics, Table, normalised_io};
use crate::error::PiRnnError;
use crate::mask::SplitMasks;
use crate::model::Model;
use crate::model_file::{ModelFile, ModelKind};
use crate::uncertainty::ErrorQuantiles;

/// `model.json` of a trained model: the model description of `docs/formats.md` §5 and, when written
/// by the identification, the split, the washout and the training outcome. Every extra field
/// is optional so that files without them (older or hand-written ones) still load.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainedModelFile {
    /// The model description (`docs/formats.md` §5).
    #[serde(flatten)]
    pub file: ModelFile,
    /// Row ranges of the training, validation and test blocks of the identification data.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub split: Option<Split>,
    /// Washout (samples) of training and evaluation.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub washout: Option<usize>,
    /// Epoch whose parameters were kept (best validation FIT).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub best_epoch: Option<usize>,
    /// Validation FIT of that epoch, %.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub best_val_fit: Option<f64>,
    /// Number of epochs trained.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub epochs_run: Option<usize>,
    /// Free-run metrics on the test block.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub test: Option<Metrics>,
    /// Quantiles of the prediction error on the validation block ([`ErrorQuantiles`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub validation_error: Option<ErrorQuantiles>,
    /// ARX only: every order of the grid with its free-run validation FIT, in grid order.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub arx_search: Option<Vec<ArxTrial>>,
    /// Identification data with gaps only: how much of each block they left out.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub masked: Option<SplitMasks>,
    /// The network the model was trained on (`train --init-from` matches against it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub network: Option<NetworkRecord>,
    /// `train --init-from`: how each sub-network started ([`AdaptationReport`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub adaptation: Option<AdaptationReport>,
}

impl TrainedModelFile {
    /// A file with the model description only.
    pub fn new(file: ModelFile) -> TrainedModelFile {
        TrainedModelFile {
            file,
            split: None,
            washout: None,
            best_epoch: None,
            best_val_fit: None,
            epochs_run: None,
            test: None,
            validation_error: None,
            arx_search: None,
            masked: None,
            network: None,
            adaptation: None,
        }
    }

    /// Parses `model.json` text; the model description must validate.
    pub fn from_json_str(text: &str) -> Result<TrainedModelFile, PiRnnError> {
        let trained: TrainedModelFile = serde_json::from_str(text)?;
        trained.file.validate()?;
        if let Some(q) = &trained.validation_error {
            q.validate()?;
        }
        Ok(trained)
    }

    /// Pretty JSON text with a final newline, keys in alphabetical order (validated first).
    pub fn to_json_string(&self) -> Result<String, PiRnnError> {
        self.file.validate()?;
        // Through a `serde_json::Value`, whose maps sort their keys: the layout of every
        // model.json written so far.
        let value = serde_json::to_value(self)?;
        Ok(serde_json::to_string_pretty(&value)? + "\n")
    }
}

/// A model directory loaded from its two files' contents: the model in physical units, its
/// signal names and statistics, and the trained-model fields when present.
#[derive(Debug, Clone)]
pub struct LoadedModel {
    trained: TrainedModelFile,
    model: Scaled<Model>,
}

impl LoadedModel {
    /// Loads `model.json` text and `model.safetensors` bytes (f32 or f64 tensors) of any
    /// kind (PI models, standard GRU/LSTM, ARX, OE, SS).
    pub fn from_bytes(model_json: &str, safetensors: &[u8]) -> Result<LoadedModel, PiRnnError> {
        let trained = TrainedModelFile::from_json_str(model_json)?;
        let model = Model::from_parts(&trained.file, safetensors)?;
        let model = model.into_physical(&trained.file)?;
        Ok(LoadedModel { trained, model })
    }

    /// The model in physical units (°C, kW, kg/s in and out).
    pub fn model(&self) -> &Scaled<Model> {
        &self.model
    }

    /// The model in physical units, by value.
    pub fn into_model(self) -> Scaled<Model> {
        self.model
    }

    /// The model on normalised signals (what the identification metrics are computed on).
    pub fn normalised(&self) -> &Model {
        self.model.inner()
    }

    /// The whole `model.json`.
    pub fn trained_file(&self) -> &TrainedModelFile {
        &self.trained
    }

    /// The model description (`docs/formats.md` §5).
    pub fn file(&self) -> &ModelFile {
        &self.trained.file
    }

    /// Model input names, in order.
    pub fn inputs(&self) -> &[String] {
        &self.trained.file.inputs
    }

    /// Model output names, in order.
    pub fn outputs(&self) -> &[String] {
        &self.trained.file.outputs
    }

    /// Signal name -> `[mean, std]` of the training split.
    pub fn signals(&self) -> &BTreeMap<String, [f64; 2]> {
        &self.trained.file.signals
    }

    /// The statistics of the named signals, in order.
    pub fn normalization(&self, names: &[String]) -> Result<Normalization, PiRnnError> {
        self.trained.file.normalization(names)
    }

    /// Model family.
    pub fn kind(&self) -> ModelKind {
        self.trained.file.kind()
    }

    /// Sample time, s.
    pub fn tau_s(&self) -> f64 {
        self.trained.file.tau_s
    }

    /// Seed of the training run.
    pub fn seed(&self) -> u64 {
        self.trained.file.seed
    }

    /// The identification split, if recorded.
    pub fn split(&self) -> Option<&Split> {
        self.trained.split.as_ref()
    }

    /// The washout of training, if recorded.
    pub fn washout(&self) -> Option<usize> {
        self.trained.washout
    }

    /// The quantiles of the prediction error on the validation block, as recorded in
    /// `model.json`.
    pub fn validation_error(&self) -> Option<&ErrorQuantiles> {
        self.trained.validation_error.as_ref()
    }

    /// Computes the quantiles of the prediction error on the validation block of `table` (the
    /// identification data) from the recorded split and washout, as the identification does:
    /// for a model file that does not record them. Errors when the file records no split or
    /// washout, or the table lacks a signal or rows.
    pub fn compute_validation_error(&self, table: &Table) -> Result<ErrorQuantiles, PiRnnError> {
        let (Some(split), Some(washout)) = (self.split(), self.washout()) else {
            return Err(PiRnnError::Data {
                reason: "model.json records no split and washout; the validation block is unknown"
                    .into(),
            });
        };
        let rows = split.val[0]..split.val[1];
        if rows.end > table.n_rows() {
            return Err(PiRnnError::Data {
                reason: format!(
                    "the validation block ends at row {}, the data have {}",
                    rows.end,
                    table.n_rows()
                ),
            });
        }
        let file = self.file();
        let rows = crate::mask::quantile_rows(file, table, rows)?;
        let (u, y) = normalised_io(file, table, rows)?;
        ErrorQuantiles::for_file(self.normalised(), file, &u, &y, washout)
    }
}
