//! `cargo xtask evaluate`: free-run metrics of a trained model on a split of a data set
//! (`docs/formats.md` §3, §6): FIT of all outputs stacked, per-output FIT and R², after the washout,
//! on outputs normalised with the training statistics.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use pi_rnn::LoadedModel;

use crate::fsutil::write_atomic;
use crate::train::read_table;

/// Options of `cargo xtask evaluate`.
#[derive(clap::Args)]
pub struct EvaluateArgs {
    /// Model directory (`model.json` + `model.safetensors`).
    #[arg(long)]
    pub(crate) model: PathBuf,
    /// Data set (CSV of `docs/formats.md` §4) with the model's input and output columns.
    #[arg(long)]
    pub(crate) data: PathBuf,
    /// Rows to evaluate: `train`, `val`, `test` (the split recorded in `model.json`) or `all`.
    #[arg(long, default_value = "test")]
    pub(crate) split: String,
    /// Washout in samples; default: the one recorded in `model.json` (required when the file
    /// records none).
    #[arg(long)]
    pub(crate) washout: Option<usize>,
    /// Instead of the metrics: compute the quantiles of the prediction error on the recorded
    /// validation block (`validation_error` of `docs/formats.md` §5, which the identification
    /// records) and write them into the model's `model.json` (for a file without them).
    #[arg(long, conflicts_with_all = ["split", "washout"])]
    pub(crate) record_validation_error: bool,
    /// History data (`docs/formats.md` §16), resampled to the model's sample time.
    #[command(flatten)]
    pub(crate) history: crate::history::HistoryArgs,
}

/// Reads a model directory through `pi_rnn::LoadedModel::from_bytes`; errors name the file.
pub fn read_model(dir: &Path) -> anyhow::Result<LoadedModel> {
    if !dir.is_dir() {
        bail!("{}: not a model directory", dir.display());
    }
    let json_path = dir.join("model.json");
    let st_path = dir.join("model.safetensors");
    let json =
        std::fs::read_to_string(&json_path).with_context(|| format!("{}", json_path.display()))?;
    let bytes = std::fs::read(&st_path).with_context(|| format!("{}", st_path.display()))?;
    LoadedModel::from_bytes(&json, &bytes)
        .with_context(|| format!("{} + {}", json_path.display(), st_path.display()))
}

/// Runs `cargo xtask evaluate`.
pub fn run(args: EvaluateArgs) -> anyhow::Result<()> {
    // The data first: a bad data file is reported whatever the model directory holds (a
    // history is resampled to the model's sample time, so it needs the model first).
    let (table, model, resampled) = if crate::history::is_history_file(&args.data)? {
        let model = read_model(&args.model)?;
        let data = crate::history::read_data(&args.data, model.tau_s(), args.history)?;
        (data.table, model, data.resampled)
    } else {
        let table = read_table(&args.data)?;
        (table, read_model(&args.model)?, None)
    };
    if let Some(r) = &resampled {
        eprintln!("{}", crate::history::describe(&args.data, model.tau_s(), args.history, r));
    }
    if args.record_validation_error {
        return record_validation_error(&args, model, &table);
    }
    let washout = args.washout.or(model.washout()).with_context(|| {
        format!(
            "{}: model.json has no `washout`; give it with --washout N (samples)",
            args.model.display()
        )
    })?;
    let ctx = || format!("{}", args.data.display());
    pi_rnn::check_model_loads(model.file(), table.columns()).with_context(ctx)?;
    let rows = if args.split == "all" {
        0..table.n_rows()
    } else {
        let split = model.split().with_context(|| {
            format!("{}: model.json has no `split`; use --split all", args.model.display())
        })?;
        split
            .block(&args.split)
            .with_context(|| format!("--split {}: expected train, val, test or all", args.split))?
    };
    if rows.end > table.n_rows() {
        bail!("{}: {} rows, the split needs {}", args.data.display(), table.n_rows(), rows.end);
    }
    let (u, y) = pi_rnn::normalised_io(model.file(), &table, rows.clone()).with_context(ctx)?;
    let (metrics, _) = if table.has_missing() {
        let names: Vec<String> = model.inputs().iter().chain(model.outputs()).cloned().collect();
        let valid = pi_rnn::valid_rows(&table, &names, rows).with_context(ctx)?;
        pi_rnn::free_run_metrics_masked(
            model.normalised(),
            model.outputs(),
            &u,
            &y,
            &valid,
            washout,
        )
        .with_context(ctx)?
    } else {
        pi_rnn::free_run_metrics(model.normalised(), model.outputs(), &u, &y, washout)
            .with_context(ctx)?
    };
    if let Some(m) = &metrics.masked {
        eprintln!("{}", crate::history::describe_mask(&format!("masked {}", args.split), m));
    }
    let mut values = vec![("fit_mean", metrics.fit_mean), ("r2_min", metrics.r2_min)];
    values.push(("r2_max", metrics.r2_max));
    crate::fsutil::check_finite(
        |k| format!("{}: metric `{}`", args.data.display(), values[k].0),
        values.iter().map(|(_, v)| v),
    )?;
    match &resampled {
        None => println!("{}", serde_json::to_string(&metrics)?),
        Some(r) => {
            let mut value = serde_json::to_value(&metrics)?;
            if let Some(obj) = value.as_object_mut() {
                let report = crate::history::report_json(r, model.tau_s(), args.history);
                obj.insert("history".into(), report);
            }
            println!("{}", serde_json::to_string(&value)?);
        }
    }
    Ok(())
}

/// `--record-validation-error`: the quantiles from the data, written into `model.json`.
fn record_validation_error(
    args: &EvaluateArgs,
    model: LoadedModel,
    table: &pi_rnn::Table,
) -> anyhow::Result<()> {
    let ctx = || format!("{}", args.data.display());
    pi_rnn::check_model_loads(model.file(), table.columns()).with_context(ctx)?;
    let quantiles = model.compute_validation_error(table).with_context(ctx)?;
    let mut trained = model.trained_file().clone();
    trained.validation_error = Some(quantiles);
    let path = args.model.join("model.json");
    write_atomic(&path, trained.to_json_string()?.as_bytes())?;
    println!("{}: validation_error recorded", path.display());
    Ok(())
}
