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
pub struct PredictArgs {
    /// Model directory (`model.json` + `model.safetensors`).
    #[arg(long)]
    pub(crate) model: PathBuf,
    /// Input CSV with the model's input columns (`T0s, P_<id>`; other columns are ignored).
    #[arg(long)]
    pub(crate) inputs: PathBuf,
    /// Output CSV.
    #[arg(long)]
    pub(crate) out: PathBuf,
    /// History inputs (`docs/formats.md` §16), resampled to the model's sample
    /// time; the model restarts from a zero state after every gap, and the rows with a
    /// missing input have empty outputs.
    #[command(flatten)]
    pub(crate) history: crate::history::HistoryArgs,
}

/// Runs `cargo xtask predict`.
pub fn run(args: PredictArgs) -> anyhow::Result<()> {
    crate::fsutil::check_outputs(std::slice::from_ref(&args.out), &[&args.model, &args.inputs])?;
    // The inputs first: a bad input file is reported whatever the model directory holds (a
    // history is resampled to the model's sample time, so it needs the model first).
    let (table, loaded) = if crate::history::is_history_file(&args.inputs)? {
        let loaded = read_model(&args.model)?;
        let data = crate::history::read_data(&args.inputs, loaded.tau_s(), args.history)?;
        if let Some(r) = &data.resampled {
            let line = crate::history::describe(&args.inputs, loaded.tau_s(), args.history, r);
            println!("{line}");
        }
        (data.table, loaded)
    } else {
        let table = read_table(&args.inputs)?;
        (table, read_model(&args.model)?)
    };
    let ctx = || format!("{}", args.inputs.display());
    pi_rnn::check_model_loads(loaded.file(), table.columns()).with_context(ctx)?;
    let rows = 0..table.n_rows();
    let u = table.select(loaded.inputs(), rows.clone()).with_context(ctx)?;
    let time = table.signal(&Signal::Time.to_string(), rows.clone()).ok();
    let model = loaded.model();
    let d = model.dims();
    let mut y = vec![0.0; table.n_rows() * d.n_y];
    // Rows with a missing input (history data) predict nothing; the model restarts from a
    // zero state on each run of complete rows.
    let valid = if table.has_missing() {
        pi_rnn::valid_rows(&table, loaded.inputs(), rows.clone()).with_context(ctx)?
    } else {
        vec![true; table.n_rows()]
    };
    let mut k = 0;
    let mut runs = 0;
    while k < valid.len() {
        if !valid[k] {
            y[k * d.n_y..(k + 1) * d.n_y].fill(f64::NAN);
            k += 1;
            continue;
        }
        let start = k;
        while k < valid.len() && valid[k] {
            k += 1;
        }
        runs += 1;
        let (us, ys) = (&u[start * d.n_u..k * d.n_u], &mut y[start * d.n_y..k * d.n_y]);
        model.simulate(&vec![0.0; d.n_x], us, ys, &mut vec![0.0; d.n_x]);
    }
    let skipped = valid.iter().filter(|v| !**v).count();
    let names = loaded.outputs();
    crate::fsutil::check_finite(
        |k| {
            let n = d.n_y.max(1);
            format!("{}: row {}, output `{}`", args.out.display(), k / n + 1, names[k % n])
        },
        &y.iter()
            .enumerate()
            .map(|(i, v)| if valid[i / d.n_y.max(1)] { *v } else { 0.0 })
            .collect::<Vec<f64>>(),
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
        let vals: Vec<String> = if valid[k] {
            row.iter().map(|v| format!("{v:.4}")).collect()
        } else {
            vec![String::new(); row.len()]
        };
        out.push_str(&vals.join(","));
        out.push('\n');
    }
    csvio::write_atomic(&args.out, out.as_bytes())?;
    if skipped > 0 {
        println!(
            "predict: {skipped} of {} rows have a missing input (empty outputs), {runs} gap-free \
             run(s), each from a zero state",
            table.n_rows()
        );
    }
    println!("predict: {} steps of {} outputs -> {}", table.n_rows(), d.n_y, args.out.display());
    Ok(())
}
