//! The plant: `simulate` (`dhs_sim::simulate_table_with`, what `cargo xtask simulate` runs)
//! and `generate_mprbs` (`dhs_sim::generate_mprbs_with`, what `cargo xtask generate-data`
//! runs). Both return the column names, the row-major values as a `(rows, columns)` array
//! (moved from the data set, no copy) and the data set's summary numbers.

use dhs_sim::{Dataset, MprbsConfig, OutputSelection, SimConfig};
use numpy::{PyArray2, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert::{DhsError, Progress, array2, dhs_err, mat2, run, vec1_len};
use crate::network::PyNetwork;

type Table<'py> = (Vec<String>, Bound<'py, PyArray2<f64>>, Bound<'py, PyDict>);

fn selection(outputs: &str) -> PyResult<OutputSelection> {
    match outputs {
        "standard" => Ok(OutputSelection::Standard),
        "full" => Ok(OutputSelection::Full),
        other => {
            Err(DhsError::new_err(format!("outputs = `{other}`: expected `standard` or `full`")))
        }
    }
}

/// A TOML text parsed into `T`; the parser's message on error.
pub(crate) fn parse_toml<T: serde::de::DeserializeOwned>(what: &str, text: &str) -> PyResult<T> {
    toml::from_str(text).map_err(|e: toml::de::Error| DhsError::new_err(format!("{what}: {e}")))
}

fn table(py: Python<'_>, ds: Dataset) -> PyResult<Table<'_>> {
    let info = PyDict::new(py);
    info.set_item("unmet_kwh", ds.unmet_kwh)?;
    info.set_item("unmet_kwh_by_load", ds.unmet_kwh_by_load.clone())?;
    info.set_item("demand_kwh", ds.demand_kwh)?;
    info.set_item("internal_steps", ds.internal_steps)?;
    info.set_item("n_cells", ds.n_cells)?;
    info.set_item("simulated_s", ds.simulated_s)?;
    info.set_item("hydraulics_converged", ds.hydraulics_converged)?;
    let (rows, cols) = (ds.n_rows(), ds.columns.len());
    let Dataset { columns, values, .. } = ds;
    Ok((columns, array2(py, values, rows, cols)?, info))
}

/// Simulates the plant on `network` driven by the station supply temperature `t0s_c` (°C,
/// shape `(n,)`) and the loads' demands `demand_kw` (kW, shape `(n, loads)`, columns in
/// ascending load id) at the times `time_s` (s, increasing), as `cargo xtask simulate`.
/// `sim` is the TOML text of a `[sim]` table's keys (default: the simulator's defaults).
#[pyfunction]
#[pyo3(signature = (network, time_s, t0s_c, demand_kw, *, outputs="standard", sim=None))]
pub(crate) fn simulate<'py>(
    py: Python<'py>,
    network: &PyNetwork,
    time_s: PyReadonlyArray1<'py, f64>,
    t0s_c: PyReadonlyArray1<'py, f64>,
    demand_kw: PyReadonlyArray2<'py, f64>,
    outputs: &str,
    sim: Option<&str>,
) -> PyResult<Table<'py>> {
    let selection = selection(outputs)?;
    let config = match sim {
        Some(text) => {
            let cfg: SimConfig = parse_toml("sim", text)?;
            cfg.validate().map_err(dhs_err)?;
            cfg
        }
        None => SimConfig::default(),
    };
    let net = &network.inner;
    let n_loads = net.load_ids().len();
    let times = vec1_len("time_s", &time_s, None)?;
    let n = times.len();
    let t0s = vec1_len("t0s_c", &t0s_c, Some(n))?;
    let (_, demand) = mat2("demand_kw", &demand_kw, Some(n), Some(n_loads))?;
    let mut progress = Progress::new(None);
    let ds = run(py, &mut progress, |_| {
        dhs_sim::simulate_table_with(net, config, selection, &times, &t0s, &demand)
    })?
    .map_err(dhs_err)?;
    table(py, ds)
}

/// The MPRBS identification data set of `samples` rows on `network` with `seed`, as `cargo
/// xtask generate-data`. `config` is the TOML text of an MPRBS config
/// (`configs/data/aroma_mprbs.toml`; default: the AROMA experiment's values).
#[pyfunction]
#[pyo3(signature = (network, samples, seed, *, config=None, outputs="standard"))]
pub(crate) fn generate_mprbs<'py>(
    py: Python<'py>,
    network: &PyNetwork,
    samples: usize,
    seed: u64,
    config: Option<&str>,
    outputs: &str,
) -> PyResult<Table<'py>> {
    let selection = selection(outputs)?;
    let cfg = match config {
        Some(text) => parse_toml::<MprbsConfig>("MPRBS config", text)?,
        None => MprbsConfig::aroma(),
    };
    let net = &network.inner;
    let mut progress = Progress::new(None);
    let ds = run(py, &mut progress, |_| {
        dhs_sim::generate_mprbs_with(net, &cfg, samples, seed, selection)
    })?
    .map_err(dhs_err)?;
    table(py, ds)
}
