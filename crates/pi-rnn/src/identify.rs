//! Identification as one call: from a network, a data table and the configs to a trained
//! model with its `model.json` ([`identify`]; [`Identification`] prepares once and trains
//! several seeds).

use dhs_graph::Network;
use rnn_core::{
    EpochRecord, LagModel, LinearSs, OrderPenalty, SeqData, StopReason, TrainConfig, TrainReport,
    Trainer,
};

use crate::adapt::{AdaptationReport, InitFrom, NetworkRecord};
use crate::config::{HiddenSizes, LinearOrders, ModelConfig, Split, SplitConfig};
use crate::data::{Metrics, Table, fill_signals, free_run_metrics, normalised_io};
use crate::error::PiRnnError;
use crate::mask::{
    SplitMasks, free_run_metrics_masked, longest_run, metrics_report, model_signals,
    training_report, valid_rows,
};
use crate::model::Model;
use crate::model_file::{Architecture, ModelFile};
use crate::physics::SupplyReturnPairs;
use crate::trained::TrainedModelFile;
use crate::uncertainty::ErrorQuantiles;
use crate::wiring::{check_loads, model_file, signal_names};

/// The configs of one identification (a training config's `[model]`, `[split]`, `[train]`).
#[derive(Debug, Clone, PartialEq)]
pub struct IdentifyConfig {
    /// What model to build.
    pub model: ModelConfig,
    /// The contiguous train/validation/test split.
    pub split: SplitConfig,
    /// The trainer's settings (its `seed` is replaced by the identification's seed).
    pub train: TrainConfig,
}

/// A prepared identification: the model layout with the statistics of the training block
/// and the normalised data of the three blocks, ready to train any number of seeds.
#[derive(Debug, Clone)]
pub struct Identification {
    pub(crate) file: ModelFile,
    pub(crate) split: Split,
    train: TrainConfig,
    /// The physics-informed penalty when `train.physics_loss` has a positive weight.
    pub(crate) penalty: Option<OrderPenalty>,
    model: ModelConfig,
    /// Normalised (inputs, outputs) of the training, validation and test blocks.
    pub(crate) io: [(Vec<f64>, Vec<f64>); 3],
    /// Data with gaps: the valid rows of the three blocks (`crate::mask`) and their reports.
    masks: Option<Box<BlockMasks>>,
    /// The network, as `model.json` records it.
    pub(crate) record: NetworkRecord,
    /// The old model and its matching ([`Identification::init_from`]).
    pub(crate) init: Option<(InitFrom, AdaptationReport)>,
}

/// The valid rows of the three blocks of data with gaps, and what they leave out.
#[derive(Debug, Clone)]
struct BlockMasks {
    valid: [Vec<bool>; 3],
    report: SplitMasks,
}

/// A trained model and everything the identification records about it.
#[derive(Debug, Clone)]
pub struct Identified {
    /// The model of the best validation epoch, on normalised signals.
    pub model: Model,
    /// Its `model.json`: description, statistics, split, washout, training outcome, test
    /// metrics.
    pub file: TrainedModelFile,
    /// The trainer's report (history, best epoch, stop reason).
    pub report: TrainReport,
    /// Free-run metrics on the test block (`docs/formats.md` §6).
    pub test: Metrics,
    /// The split used.
    pub split: Split,
    /// The washout of training and of the test metrics, samples.
    pub washout: usize,
}

impl Identified {
    /// `model.json` text.
    pub fn model_json(&self) -> Result<String, PiRnnError> {
        self.file.to_json_string()
    }

    /// `model.safetensors` bytes (f64, PyTorch names).
    pub fn safetensors(&self) -> Result<Vec<u8>, PiRnnError> {
        self.model.to_safetensors_bytes()
    }
}

impl Identification {
    /// Checks the configs, that the data's demand columns name the network's loads, takes
    /// the sample time from `time_s` ([`Table::tau_s`]: required, uniform), splits the rows,
    /// lays out the model and computes the statistics on the training block. With a positive
    /// `train.physics_loss` weight it pairs `Ts_<id>` with `Tc_<id>` among the outputs
    /// ([`SupplyReturnPairs`]; an error if the model has no pair).
    pub fn prepare(
        network: &Network,
        table: &Table,
        cfg: &IdentifyConfig,
    ) -> Result<Identification, PiRnnError> {
        cfg.model.validate()?;
        cfg.train.validate()?;
        check_loads(network, table.columns())?;
        let tau_s = table.tau_s().map_err(|e| match e {
            PiRnnError::MissingColumn { name } => PiRnnError::Data {
                reason: format!("no `{name}` column: the sample time is taken from it"),
            },
            e => e,
        })?;
        let split = cfg.split.split(table.n_rows(), cfg.train.window_len.max(cfg.train.washout))?;
        let reduced = dhs_graph::reduce(network);
        let mut file = model_file(network, &reduced, &cfg.model, tau_s, cfg.train.seed)?;
        let names = signal_names(&file);
        let rows = |r: [usize; 2]| r[0]..r[1];
        fill_signals(&mut file, &names, table, rows(split.train))?;
        let io = [
            normalised_io(&file, table, rows(split.train))?,
            normalised_io(&file, table, rows(split.val))?,
            normalised_io(&file, table, rows(split.test))?,
        ];
        let masks = if table.has_missing() {
            Some(Box::new(block_masks(&file, table, &split, cfg)?))
        } else {
            None
        };
        let penalty = match cfg.train.physics_loss {
            Some(p) if p.weight != 0.0 => {
                if matches!(cfg.model.hidden, HiddenSizes::Linear(_)) {
                    return Err(PiRnnError::Config {
                        field: "train.physics_loss",
                        reason: "the penalty trains the RNN kinds only, not arx, oe or ss".into(),
                    });
                }
                let pairs = SupplyReturnPairs::from_outputs(&file.outputs).map_err(|e| {
                    PiRnnError::Config { field: "train.physics_loss", reason: e.to_string() }
                })?;
                Some(pairs.order_penalty(&file.normalization(&file.outputs)?)?)
            }
            _ => None,
        };
        Ok(Identification {
            file,
            split,
            train: cfg.train.clone(),
            penalty,
            model: cfg.model.clone(),
            io,
            masks,
            record: NetworkRecord::new(network),
            init: None,
        })
    }

    /// The model description with its statistics (seed as configured; an ARX grid's orders,
    /// `arx`, are absent until [`Identification::train`] chooses them).
    pub fn file(&self) -> &ModelFile {
        &self.file
    }

    /// The row ranges of the three blocks.
    pub fn split(&self) -> &Split {
        &self.split
    }

    /// The trainer's settings.
    pub fn train_config(&self) -> &TrainConfig {
        &self.train
    }

    /// Normalised (inputs, outputs) of the training, validation and test blocks, row-major.
    #[cfg_attr(not(any(test, feature = "bench")), allow(dead_code))] // used by the bench workloads only
    pub(crate) fn normalised_blocks(&self) -> &[(Vec<f64>, Vec<f64>); 3] {
        &self.io
    }

    /// Trains with `seed` for both the initialisation and the trainer's window draws, keeps
    /// the best validation epoch and computes the free-run test metrics after the washout
    /// and the quantiles of the prediction error on the validation block
    /// ([`ErrorQuantiles`], recorded in `model.json`).
    /// `on_epoch` sees every epoch's record.
    ///
    /// Linear kinds (`rnn_core` module `linear`): ARX is fitted by least squares for every
    /// order of its grid on the training block, the best free-run FIT on the validation block
    /// chosen (no epochs: an empty history, `best_epoch` 0, every candidate in
    /// `arx_search`); OE starts from its equation-error estimate and SS from its
    /// seeded initialisation, then both are trained on the simulation error
    /// ([`rnn_core::refine`]: `best_epoch` 0 when no epoch beats the initial estimate).
    pub fn train(
        &self,
        seed: u64,
        on_epoch: &mut dyn FnMut(&EpochRecord),
    ) -> Result<Identified, PiRnnError> {
        let mut file = self.file.clone();
        file.seed = seed;
        let cfg = TrainConfig { seed, ..self.train.clone() };
        let [tr, _, _] = &self.io;
        let (n_u, n_y) = (file.inputs.len(), file.outputs.len());
        let train = match &self.masks {
            None => SeqData::new("train", &tr.0, &tr.1, n_u, n_y)?,
            Some(m) => SeqData::with_valid("train", &tr.0, &tr.1, n_u, n_y, &m.valid[0])?,
        };
        let val = self.validation_data(&file)?;
        let mut arx_search = None;
        let (model, report) = match &self.model.hidden {
            HiddenSizes::Linear(LinearOrders::Arx(grid)) => {
                let (arx, trials) = rnn_core::identify_arx(&train, &val, grid, cfg.washout)?;
                file.architecture = Architecture::Arx { arx: Some(arx.arx_orders()) };
                let best_val_fit = rnn_core::free_run_fit(&arx, &val, cfg.washout)?;
                arx_search = Some(trials);
                let report = TrainReport {
                    history: Vec::new(),
                    best_epoch: 0,
                    best_val_fit,
                    stop: StopReason::MaxEpochs,
                };
                (Model::Lag(arx), report)
            }
            HiddenSizes::Linear(LinearOrders::Oe(orders)) => {
                let mut oe = LagModel::oe_init(&train, *orders)?;
                let report = rnn_core::refine(&mut oe, &train, &val, &cfg, on_epoch)?;
                (Model::Lag(oe), report)
            }
            HiddenSizes::Linear(LinearOrders::Ss(order)) => {
                let mut ss = LinearSs::init(&train, *order, cfg.washout, seed)?;
                let report = rnn_core::refine(&mut ss, &train, &val, &cfg, on_epoch)?;
                (Model::Ss(ss), report)
            }
            _ => {
                let (mut model, frozen) = self.initial_model(&file, seed)?;
                let trainer = match &self.penalty {
                    Some(p) => Trainer::with_order_penalty(p.clone()),
                    None => Trainer::new(),
                };
                let report =
                    trainer.with_frozen(frozen).train(&mut model, &train, &val, &cfg, on_epoch)?;
                (model, report)
            }
        };
        self.finish(file, model, report, arx_search)
    }

    /// The validation block as the trainer sees it (its gap-free runs for data with gaps).
    fn validation_data(&self, file: &ModelFile) -> Result<SeqData<'_>, PiRnnError> {
        let va = &self.io[1];
        let (n_u, n_y) = (file.inputs.len(), file.outputs.len());
        Ok(match &self.masks {
            None => SeqData::new("val", &va.0, &va.1, n_u, n_y)?,
            Some(m) => SeqData::with_valid("val", &va.0, &va.1, n_u, n_y, &m.valid[1])?,
        })
    }

    /// The initial model of [`Identification::train`] with `seed` (the old model's weights
    /// where [`Identification::init_from`] matched) and its frozen mask (empty: none).
    fn initial_model(&self, file: &ModelFile, seed: u64) -> Result<(Model, Vec<bool>), PiRnnError> {
        match &self.init {
            Some((init, plan)) => init.initial_model(plan, file, seed),
            None => Ok((Model::new(file, seed)?, Vec::new())),
        }
    }

    /// The initial model of [`Identification::train`] with `seed`, untrained, with the
    /// metrics and `model.json` of a trained one (`best_epoch` 0, no epochs run): with
    /// [`Identification::init_from`] on the unchanged network, the old model itself. RNN
    /// kinds only.
    pub fn untrained(&self, seed: u64) -> Result<Identified, PiRnnError> {
        if matches!(self.model.hidden, HiddenSizes::Linear(_)) {
            return Err(PiRnnError::Config {
                field: "train.epochs",
                reason: "a linear model has no initial model to keep: at least one epoch".into(),
            });
        }
        let mut file = self.file.clone();
        file.seed = seed;
        let (model, _) = self.initial_model(&file, seed)?;
        let val = self.validation_data(&file)?;
        let best_val_fit = rnn_core::free_run_fit(&model, &val, self.train.washout)?;
        let report = TrainReport {
            history: Vec::new(),
            best_epoch: 0,
            best_val_fit,
            stop: StopReason::MaxEpochs,
        };
        self.finish(file, model, report, None)
    }

    /// Test metrics, validation error quantiles and `model.json` of a model (washout of the
    /// trainer's settings; on each gap-free run of the test block for data with gaps).
    fn finish(
        &self,
        file: ModelFile,
        model: Model,
        report: TrainReport,
        arx_search: Option<Vec<rnn_core::ArxTrial>>,
    ) -> Result<Identified, PiRnnError> {
        let cfg = &self.train;
        let [_, va, te] = &self.io;
        let (n_u, n_y) = (file.inputs.len(), file.outputs.len());
        let (test, validation_error) = match &self.masks {
            None => (
                free_run_metrics(&model, &file.outputs, &te.0, &te.1, cfg.washout)?.0,
                ErrorQuantiles::for_file(&model, &file, &va.0, &va.1, cfg.washout)?,
            ),
            Some(m) => {
                let test = free_run_metrics_masked(
                    &model,
                    &file.outputs,
                    &te.0,
                    &te.1,
                    &m.valid[2],
                    cfg.washout,
                )?
                .0;
                // The quantiles need one uninterrupted free run: the longest of the block.
                let r = longest_run(&m.valid[1]).unwrap_or(0..0);
                let (u, y) = (&va.0[r.start * n_u..r.end * n_u], &va.1[r.start * n_y..r.end * n_y]);
                (test, ErrorQuantiles::for_file(&model, &file, u, y, cfg.washout)?)
            }
        };
        let trained = TrainedModelFile {
            file,
            split: Some(self.split.clone()),
            washout: Some(cfg.washout),
            best_epoch: Some(report.best_epoch),
            best_val_fit: Some(report.best_val_fit),
            epochs_run: Some(report.history.len()),
            test: Some(test.clone()),
            validation_error: Some(validation_error),
            arx_search,
            masked: self.masks.as_ref().map(|m| m.report),
            network: Some(self.record.clone()),
            adaptation: self.adaptation().cloned(),
        };
        Ok(Identified {
            model,
            file: trained,
            report,
            test,
            split: self.split.clone(),
            washout: cfg.washout,
        })
    }
}

/// The valid rows of the three blocks for the model's signals, after checking that the
/// training block has a gap-free window and the validation and test blocks a gap-free run
/// longer than the washout + 1, and that the kind trains on gaps (not the linear kinds).
fn block_masks(
    file: &ModelFile,
    table: &Table,
    split: &Split,
    cfg: &IdentifyConfig,
) -> Result<BlockMasks, PiRnnError> {
    if matches!(cfg.model.hidden, HiddenSizes::Linear(_)) {
        return Err(PiRnnError::Config {
            field: "model.kind",
            reason: "the linear kinds (arx, oe, ss) are identified on data without gaps; these \
                     data have missing values"
                .into(),
        });
    }
    let names = model_signals(file);
    let (w, washout) = (cfg.train.window_len, cfg.train.washout);
    let mut valid: [Vec<bool>; 3] = Default::default();
    for (i, (name, [a, b])) in
        [("training", split.train), ("validation", split.val), ("test", split.test)]
            .into_iter()
            .enumerate()
    {
        valid[i] = valid_rows(table, &names, a..b)?;
        let longest = longest_run(&valid[i]).map_or(0, |r| r.len());
        let needed = if i == 0 { w + 1 } else { washout + 2 };
        if longest < needed {
            return Err(PiRnnError::Data {
                reason: format!(
                    "the {name} block (rows {a}..{b}) has no run of {needed} samples without a \
                     missing value (the longest has {longest}; {} of its {} rows miss a value \
                     of the model's signals)",
                    valid[i].iter().filter(|v| !**v).count(),
                    b - a
                ),
            });
        }
    }
    let report = SplitMasks {
        train: training_report(&valid[0], w),
        val: metrics_report(&valid[1], washout, washout),
        test: metrics_report(&valid[2], washout, washout + 1),
    };
    Ok(BlockMasks { valid, report })
}

/// Identifies one model: [`Identification::prepare`] then [`Identification::train`] with
/// `seed`.
pub fn identify(
    network: &Network,
    table: &Table,
    cfg: &IdentifyConfig,
    seed: u64,
    on_epoch: &mut dyn FnMut(&EpochRecord),
) -> Result<Identified, PiRnnError> {
    Identification::prepare(network, table, cfg)?.train(seed, on_epoch)
}
