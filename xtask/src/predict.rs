//! `cargo xtask predict`: free-run simulation of a trained model from a zero state over an
//! input CSV (`docs/formats.md` §3, §4); writes `time_s` (if given) and the model outputs in physical
//! units under their names of `docs/formats.md` §4.

use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::Context;
use dhs_signals::Signal;
use rnn_core::SequenceModel;

use crate::csvio;
use crate::evaluate::read_model;
use crate::train::read_table;

/// Options of `cargo xtask predict`.
#[derive(clap::Args)]
pub(crate) struct PredictArgs {
    /// Model directory (`model.json` + `model.safetensors`).
    #[arg(long)]
    pub(crate) model: PathBuf,
    /// Input CSV with the model's input columns (`T0s, P_<id>`; other columns are ignored).
    #[arg(long)]
    pub(crate) inputs: PathBuf,
    /// Output CSV.
    #[arg(long)]
    pub(crate) out: PathBuf,
}

pub(crate) fn run(args: PredictArgs) -> anyhow::Result<()> {
    crate::fsutil::check_outputs(std::slice::from_ref(&args.out), &[&args.model, &args.inputs])?;
    // The inputs first: a bad input file is reported whatever the model directory holds.
    let table = read_table(&args.inputs)?;
    let loaded = read_model(&args.model)?;
    let ctx = || format!("{}", args.inputs.display());
    pi_rnn::check_model_loads(loaded.file(), table.columns()).with_context(ctx)?;
    let rows = 0..table.n_rows();
    let u = table.select(loaded.inputs(), rows.clone()).with_context(ctx)?;
    let time = table.signal(&Signal::Time.to_string(), rows).ok();
    let model = loaded.model();
    let d = model.dims();
    let mut y = vec![0.0; table.n_rows() * d.n_y];
    model.simulate(&vec![0.0; d.n_x], &u, &mut y, &mut vec![0.0; d.n_x]);
    let names = loaded.outputs();
    crate::fsutil::check_finite(
        |k| {
            let n = d.n_y.max(1);
            format!("{}: row {}, output `{}`", args.out.display(), k / n + 1, names[k % n])
        },
        &y,
    )?;
    let mut out = String::new();
    if time.is_some() {
        let _ = write!(out, "{},", Signal::Time);
    }
    out.push_str(&loaded.outputs().join(","));
    out.push('\n');
    for (k, row) in y.chunks_exact(d.n_y).enumerate() {
        if let Some(t) = &time {
            let _ = write!(out, "{},", t[k]);
        }
        let vals: Vec<String> = row.iter().map(|v| format!("{v:.4}")).collect();
        out.push_str(&vals.join(","));
        out.push('\n');
    }
    csvio::write_atomic(&args.out, out.as_bytes())?;
    println!("predict: {} steps of {} outputs -> {}", table.n_rows(), d.n_y, args.out.display());
    Ok(())
}
