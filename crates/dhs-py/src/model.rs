//! Models: `Model` (a model directory loaded from its two files' contents,
//! `pi_rnn::LoadedModel`: free-run simulation, one step, step Jacobians) and `identify`
//! (`pi_rnn::identify` from a training config text and a data table, as `cargo xtask
//! train`), whose result `Identified` holds the two files' contents.

use std::path::PathBuf;

use numpy::{PyReadonlyArray1, PyReadonlyArray2};
use pi_rnn::{IdentifyConfig, LoadedModel, ModelConfig, SplitConfig, Table};
use pyo3::prelude::*;
use pyo3::types::PyBytes;
use rnn_core::{EpochRecord, SequenceModel, StepJacobians, TrainConfig};
use serde::Deserialize;

use crate::convert::{
    Arr1, Arr2, DhsError, Progress, array1, array2, dhs_err, mat2, run, vec1_len,
};
use crate::network::PyNetwork;
use crate::plant::parse_toml;

/// A trained model in physical units (°C, kW, kg/s), with its signal names
/// (`docs/formats.md` §5).
#[pyclass(frozen, name = "Model", module = "dhs_pirnn")]
pub(crate) struct PyModel {
    pub(crate) loaded: LoadedModel,
}

/// A matrix's values, row-major.
fn mat_rows(m: &faer::Mat<f64>) -> Vec<f64> {
    let (r, c) = (m.nrows(), m.ncols());
    let mut v = Vec::with_capacity(r * c);
    for i in 0..r {
        for j in 0..c {
            v.push(m[(i, j)]);
        }
    }
    v
}

#[pymethods]
impl PyModel {
    /// Loads a model from the text of `model.json` and the bytes of `model.safetensors`.
    #[staticmethod]
    fn from_files(model_json: &str, safetensors: &[u8]) -> PyResult<PyModel> {
        LoadedModel::from_bytes(model_json, safetensors)
            .map(|loaded| PyModel { loaded })
            .map_err(dhs_err)
    }

    /// Input names, model order (`T0s`, `P_<id>`, ...).
    #[getter]
    fn inputs(&self) -> Vec<String> {
        self.loaded.inputs().to_vec()
    }

    /// Output names, model order (`T0r`, `q0`, `Ts_<id>`, ...).
    #[getter]
    fn outputs(&self) -> Vec<String> {
        self.loaded.outputs().to_vec()
    }

    /// The model kind as in `model.json` (`pi_gru`, `gru`, `lstm`, `arx`, ...).
    #[getter]
    fn kind(&self) -> PyResult<String> {
        let v = serde_json::to_value(self.loaded.kind()).map_err(dhs_err)?;
        Ok(v.as_str().unwrap_or_default().to_string())
    }

    /// Sample time, s.
    #[getter]
    fn tau_s(&self) -> f64 {
        self.loaded.tau_s()
    }

    /// Seed of the training.
    #[getter]
    fn seed(&self) -> u64 {
        self.loaded.seed()
    }

    /// Number of states.
    #[getter]
    fn n_x(&self) -> usize {
        self.loaded.model().dims().n_x
    }

    /// Number of inputs.
    #[getter]
    fn n_u(&self) -> usize {
        self.loaded.model().dims().n_u
    }

    /// Number of outputs.
    #[getter]
    fn n_y(&self) -> usize {
        self.loaded.model().dims().n_y
    }

    /// The `model.json` text of the model.
    fn model_json(&self) -> PyResult<String> {
        self.loaded.trained_file().to_json_string().map_err(dhs_err)
    }

    /// Free-run simulation over the inputs `u` (shape `(steps, n_u)`, model input order) from
    /// the state `x0` (default zero, as `cargo xtask predict`); returns the outputs (shape
    /// `(steps, n_y)`) and the final state.
    #[pyo3(signature = (u, x0=None))]
    fn simulate<'py>(
        &self,
        py: Python<'py>,
        u: PyReadonlyArray2<'py, f64>,
        x0: Option<PyReadonlyArray1<'py, f64>>,
    ) -> PyResult<(Arr2<'py>, Arr1<'py>)> {
        let model = self.loaded.model();
        let d = model.dims();
        let (steps, u) = mat2("u", &u, None, Some(d.n_u))?;
        let x0 = match &x0 {
            Some(a) => vec1_len("x0", a, Some(d.n_x))?.into_owned(),
            None => vec![0.0; d.n_x],
        };
        let mut y = vec![0.0; steps * d.n_y];
        let mut x_final = vec![0.0; d.n_x];
        let mut progress = Progress::new(None);
        run(py, &mut progress, |_| model.simulate(&x0, &u, &mut y, &mut x_final))?;
        Ok((array2(py, y, steps, d.n_y)?, array1(py, x_final)))
    }

    /// One step from the state `x` (shape `(n_x,)`) with the input `u` (shape `(n_u,)`):
    /// returns the next state and the outputs y(k) = g(x(k), u(k)).
    fn step<'py>(
        &self,
        py: Python<'py>,
        x: PyReadonlyArray1<'py, f64>,
        u: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<(Arr1<'py>, Arr1<'py>)> {
        let model = self.loaded.model();
        let d = model.dims();
        let x = vec1_len("x", &x, Some(d.n_x))?;
        let u = vec1_len("u", &u, Some(d.n_u))?;
        let (mut x_next, mut y) = (vec![0.0; d.n_x], vec![0.0; d.n_y]);
        let mut scratch = vec![0.0; model.scratch_len()];
        model.step(&x, &u, &mut x_next, &mut y, &mut scratch);
        Ok((array1(py, x_next), array1(py, y)))
    }

    /// The step Jacobians at (`x`, `u`): A = dx(k+1)/dx(k) `(n_x, n_x)`, B = dx(k+1)/du(k)
    /// `(n_x, n_u)`, C = dy(k)/dx(k) `(n_y, n_x)`, D = dy(k)/du(k) `(n_y, n_u)`, in physical
    /// units.
    fn step_jacobians<'py>(
        &self,
        py: Python<'py>,
        x: PyReadonlyArray1<'py, f64>,
        u: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<(Arr2<'py>, Arr2<'py>, Arr2<'py>, Arr2<'py>)> {
        let model = self.loaded.model();
        let d = model.dims();
        let x = vec1_len("x", &x, Some(d.n_x))?;
        let u = vec1_len("u", &u, Some(d.n_u))?;
        let (mut x_next, mut y) = (vec![0.0; d.n_x], vec![0.0; d.n_y]);
        let mut jac = StepJacobians::zeros(d);
        let mut scratch = vec![0.0; model.scratch_len()];
        model.step_jacobians(&x, &u, &mut x_next, &mut y, &mut jac, &mut scratch);
        Ok((
            array2(py, mat_rows(&jac.a), d.n_x, d.n_x)?,
            array2(py, mat_rows(&jac.b), d.n_x, d.n_u)?,
            array2(py, mat_rows(&jac.c), d.n_y, d.n_x)?,
            array2(py, mat_rows(&jac.d), d.n_y, d.n_u)?,
        ))
    }

    fn __repr__(&self) -> String {
        let d = self.loaded.model().dims();
        format!(
            "Model(kind={:?}, n_x={}, inputs={}, outputs={})",
            self.kind().unwrap_or_default(),
            d.n_x,
            d.n_u,
            d.n_y
        )
    }
}

/// A training config file (`configs/train/*.toml`), the format `cargo xtask train` reads.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct TrainFile {
    /// Network path relative to the config file (the caller passes the network itself).
    #[allow(dead_code)]
    network: PathBuf,
    model: ModelConfig,
    split: SplitConfig,
    train: TrainConfig,
}

/// An identified model: the contents of its two files, its test metrics and its training
/// history.
#[pyclass(frozen, name = "Identified", module = "dhs_pirnn")]
pub(crate) struct PyIdentified {
    /// The `model.json` text.
    #[pyo3(get)]
    model_json: String,
    safetensors: Vec<u8>,
    /// Free-run metrics on the test split (`docs/formats.md` §6), as JSON text.
    #[pyo3(get)]
    test_json: String,
    /// The epoch whose parameters were kept (best validation FIT), from 1.
    #[pyo3(get)]
    best_epoch: usize,
    /// Its validation FIT, %.
    #[pyo3(get)]
    best_val_fit: f64,
    /// The training history, one `(epoch, train_loss, val_loss, val_fit, wall_s)` per epoch.
    #[pyo3(get)]
    history: Vec<(usize, f64, f64, f64, f64)>,
}

#[pymethods]
impl PyIdentified {
    /// The `model.safetensors` bytes.
    #[getter]
    fn safetensors<'py>(&self, py: Python<'py>) -> Bound<'py, PyBytes> {
        PyBytes::new(py, &self.safetensors)
    }

    /// The identified model, loaded from the two files' contents.
    fn model(&self) -> PyResult<PyModel> {
        LoadedModel::from_bytes(&self.model_json, &self.safetensors)
            .map(|loaded| PyModel { loaded })
            .map_err(dhs_err)
    }
}

/// Identifies one model on `network` from a table (`columns` names, `values` of shape
/// `(rows, columns)`, with a uniform `time_s` column) with the training config `config`
/// (TOML text of `configs/train/*.toml`; its `network` entry is not read: `network` is
/// used), as `cargo xtask train` with `--seed seed` (and `--epochs epochs`).
/// `progress(epoch, train_loss, val_fit)` is called after every epoch; Ctrl-C stops the
/// training.
#[pyfunction]
#[pyo3(signature = (network, columns, values, config, *, seed=1, epochs=None, progress=None))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn identify(
    py: Python<'_>,
    network: &PyNetwork,
    columns: Vec<String>,
    values: PyReadonlyArray2<'_, f64>,
    config: &str,
    seed: u64,
    epochs: Option<usize>,
    progress: Option<Py<PyAny>>,
) -> PyResult<PyIdentified> {
    let file: TrainFile = parse_toml("training config", config)?;
    file.model.validate().map_err(|e| DhsError::new_err(format!("[model]: {e}")))?;
    let mut train = file.train;
    if let Some(e) = epochs {
        train.epochs = e;
    }
    train.validate().map_err(|e| DhsError::new_err(format!("[train]: {e}")))?;
    let (_, values) = mat2("values", &values, None, Some(columns.len()))?;
    let table = Table::new(columns, values.into_owned()).map_err(dhs_err)?;
    let cfg = IdentifyConfig { model: file.model, split: file.split, train };
    let net = &network.inner;
    let mut hook = Progress::new(progress);
    let id = run(py, &mut hook, |hook| {
        pi_rnn::identify(net, &table, &cfg, seed, &mut |r: &EpochRecord| {
            hook.tick((r.epoch, r.train_loss, r.val_fit));
        })
    })?
    .map_err(dhs_err)?;
    Ok(PyIdentified {
        model_json: id.model_json().map_err(dhs_err)?,
        safetensors: id.safetensors().map_err(dhs_err)?,
        test_json: serde_json::to_string(&id.test).map_err(dhs_err)?,
        best_epoch: id.report.best_epoch,
        best_val_fit: id.report.best_val_fit,
        history: id
            .report
            .history
            .iter()
            .map(|r| (r.epoch, r.train_loss, r.val_loss, r.val_fit, r.wall_s))
            .collect(),
    })
}
