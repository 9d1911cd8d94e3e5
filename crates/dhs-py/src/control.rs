//! Control: `Scenario` and `DayProfile` (`dhs_control`), `Nmpc` (one `nmpc::Controller`
//! solve from a state, wired to a model by `dhs_control::ModelWiring`) and `run_day` (the
//! closed-loop day of `cargo xtask control`, with the NMPC or the rule-based policy).

use std::sync::Mutex;

use dhs_control::{
    ControlModel, DayProfile, DaySummary, ModelWiring, Policy, Scenario, trajectory_csv,
};
use nmpc::{Controller, SolveInput};
use numpy::{PyArray2, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::exceptions::PyRuntimeError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert::{DhsError, Progress, array1, array2, dhs_err, mat2, run, vec1_len};
use crate::model::PyModel;
use crate::network::PyNetwork;

/// A closed-loop scenario (`configs/control/*.toml`).
#[pyclass(name = "Scenario", module = "dhs_pirnn")]
pub(crate) struct PyScenario {
    inner: Scenario,
}

#[pymethods]
impl PyScenario {
    /// Parses and validates a scenario TOML text.
    #[staticmethod]
    fn from_toml(text: &str) -> PyResult<PyScenario> {
        Scenario::from_toml_str(text).map(|inner| PyScenario { inner }).map_err(dhs_err)
    }

    /// The day profile's path as written (relative to the scenario file).
    #[getter]
    fn day(&self) -> String {
        self.inner.day.clone()
    }

    /// Closed-loop samples of the test day.
    #[getter]
    fn get_steps(&self) -> usize {
        self.inner.steps
    }

    /// Sets the number of test-day samples (validated by `run_day`).
    #[setter]
    fn set_steps(&mut self, steps: usize) {
        self.inner.steps = steps;
    }

    /// Sample time, s.
    #[getter]
    fn tau_s(&self) -> f64 {
        self.inner.tau_s
    }

    /// Samples per hour.
    #[getter]
    fn steps_per_hour(&self) -> usize {
        self.inner.steps_per_hour()
    }

    /// Samples of the day.
    #[getter]
    fn steps_per_day(&self) -> usize {
        self.inner.ts_min.steps_per_day
    }

    /// NMPC horizon, samples.
    #[getter]
    fn horizon_steps(&self) -> usize {
        self.inner.nmpc.horizon_steps
    }

    /// The rule-based policy's constant supply temperature, °C.
    #[getter]
    fn rule_t0s_c(&self) -> f64 {
        self.inner.rule.t0s_c
    }

    /// The lower bound of the load supply temperatures at each sample of the day, °C (the
    /// scenario's day/night schedule).
    fn ts_min_schedule(&self) -> Vec<f64> {
        (0..self.inner.ts_min.steps_per_day).map(|k| self.inner.ts_min.at(k)).collect()
    }
}

/// The day's prices and per-load demands, one value per sample.
#[pyclass(frozen, name = "DayProfile", module = "dhs_pirnn")]
pub(crate) struct PyDayProfile {
    inner: DayProfile,
}

#[pymethods]
impl PyDayProfile {
    /// A profile from prices (€/MWh, shape `(n,)`) and demands (kW, shape `(n, loads)`,
    /// ascending load id).
    #[new]
    fn new(
        price_eur_mwh: PyReadonlyArray1<'_, f64>,
        demand_kw: PyReadonlyArray2<'_, f64>,
    ) -> PyResult<PyDayProfile> {
        let price = vec1_len("price_eur_mwh", &price_eur_mwh, None)?.into_owned();
        let n_loads = demand_kw.as_array().ncols();
        let (_, demand) = mat2("demand_kw", &demand_kw, Some(price.len()), None)?;
        DayProfile::new(price, demand.into_owned(), n_loads)
            .map(|inner| PyDayProfile { inner })
            .map_err(dhs_err)
    }

    /// Parses a `day.csv` text for the loads of `network` at `steps_per_hour`.
    #[staticmethod]
    fn from_csv(text: &str, network: &PyNetwork, steps_per_hour: usize) -> PyResult<Self> {
        DayProfile::from_csv_for_network(text, &network.inner, steps_per_hour)
            .map(|inner| PyDayProfile { inner })
            .map_err(dhs_err)
    }

    /// Samples in the day.
    fn __len__(&self) -> usize {
        self.inner.len()
    }

    /// Number of loads.
    #[getter]
    fn n_loads(&self) -> usize {
        self.inner.n_loads()
    }
}

/// The economic NMPC of a scenario on a model, for single solves from a given state.
#[pyclass(name = "Nmpc", module = "dhs_pirnn")]
pub(crate) struct PyNmpc {
    model: ControlModel,
    wiring: ModelWiring,
    ctl: Mutex<Controller>,
}

#[pymethods]
impl PyNmpc {
    /// The controller of `scenario`'s `[nmpc]` table on `model`, wired to `network`'s loads.
    #[new]
    fn new(model: &PyModel, network: &PyNetwork, scenario: &PyScenario) -> PyResult<PyNmpc> {
        let load_ids: Vec<u32> = network.inner.load_ids().iter().map(|id| id.0).collect();
        let model = ControlModel::from_loaded(model.loaded.clone()).map_err(dhs_err)?;
        let wiring = ModelWiring::new(&model.inputs, &model.outputs, &load_ids).map_err(dhs_err)?;
        let ctl = Controller::new(
            model.model.as_ref(),
            scenario.inner.nmpc.clone(),
            wiring.signal_map().clone(),
        )
        .map_err(dhs_err)?;
        Ok(PyNmpc { model, wiring, ctl: Mutex::new(ctl) })
    }

    /// Horizon N, samples.
    #[getter]
    fn horizon_steps(&self) -> PyResult<usize> {
        Ok(self.lock()?.config().horizon_steps)
    }

    /// The model's demand inputs in the order `solve` takes the demand columns.
    #[getter]
    fn demand_inputs(&self) -> Vec<String> {
        self.wiring.signal_map().u_demand.iter().map(|&i| self.model.inputs[i].clone()).collect()
    }

    /// Forgets the previous plan (the next solve starts cold).
    fn reset(&self) -> PyResult<()> {
        self.lock()?.reset();
        Ok(())
    }

    /// One solve from the model state `x0` (shape `(n_x,)`) with the previous supply
    /// temperature `last_t0s_c` (°C), the prices over the horizon (€/MWh, `(N,)`), the demand
    /// forecast (kW, `(N, loads)`, columns in `demand_inputs` order) and the lower bound of
    /// the load supply temperatures (°C, `(N,)` or `(N, loads)`). Returns a dict: `status`,
    /// `applied_t0s_c`, `fallback`, `plan_t0s_c` (per step), `plan_blocks_t0s_c`, `objective`
    /// (`economic_eur`, `terminal_eur`, `slack_eur`, `total_eur`), `iterations`, `qp_solves`,
    /// `solve_time_s` (measured inside the solve), `predicted_outputs` (`(N, n_y)`).
    #[allow(clippy::too_many_arguments)]
    fn solve<'py>(
        &self,
        py: Python<'py>,
        x0: PyReadonlyArray1<'py, f64>,
        last_t0s_c: f64,
        price_eur_mwh: PyReadonlyArray1<'py, f64>,
        demand_kw: PyReadonlyArray2<'py, f64>,
        ts_min_c: Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let mut ctl = self.lock()?;
        let n = ctl.config().horizon_steps;
        let d = self.model.model.dims();
        let n_loads = self.wiring.demand_loads().len();
        let x0 = vec1_len("x0", &x0, Some(d.n_x))?;
        let price = vec1_len("price_eur_mwh", &price_eur_mwh, Some(n))?;
        let (_, demand) = mat2("demand_kw", &demand_kw, Some(n), Some(n_loads))?;
        let ts_min: Vec<f64> = if let Ok(a) = ts_min_c.extract::<PyReadonlyArray1<'py, f64>>() {
            vec1_len("ts_min_c", &a, Some(n))?.into_owned()
        } else if let Ok(a) = ts_min_c.extract::<PyReadonlyArray2<'py, f64>>() {
            mat2("ts_min_c", &a, Some(n), Some(n_loads))?.1.into_owned()
        } else {
            return Err(DhsError::new_err(
                "ts_min_c: expected a float64 array of shape (N,) or (N, loads)",
            ));
        };
        let input = SolveInput {
            x0: &x0,
            last_t0s_c,
            price_eur_mwh: &price,
            demand_kw: &demand,
            ts_min_c: &ts_min,
        };
        let model = self.model.model.as_ref();
        let mut progress = Progress::new(None);
        let ctl = &mut *ctl;
        let rep = run(py, &mut progress, |_| ctl.solve(model, &input))?.map_err(dhs_err)?;
        let out = PyDict::new(py);
        out.set_item("status", format!("{:?}", rep.status))?;
        out.set_item("applied_t0s_c", rep.applied_t0s_c)?;
        out.set_item("fallback", rep.fallback.map(|f| format!("{f:?}")))?;
        out.set_item("plan_t0s_c", array1(py, ctl.plan_t0s_c().to_vec()))?;
        out.set_item("plan_blocks_t0s_c", array1(py, rep.plan_blocks_t0s_c))?;
        let obj = PyDict::new(py);
        obj.set_item("economic_eur", rep.objective.economic_eur)?;
        obj.set_item("terminal_eur", rep.objective.terminal_eur)?;
        obj.set_item("slack_eur", rep.objective.slack_eur)?;
        obj.set_item("total_eur", rep.objective.total())?;
        out.set_item("objective", obj)?;
        out.set_item("iterations", rep.iterations)?;
        out.set_item("qp_solves", rep.qp_solves)?;
        out.set_item("solve_time_s", rep.solve_time_s)?;
        let ys = ctl.predicted_outputs().to_vec();
        let rows = ys.len() / d.n_y.max(1);
        out.set_item("predicted_outputs", array2(py, ys, rows, d.n_y)?)?;
        Ok(out)
    }
}

impl PyNmpc {
    fn lock(&self) -> PyResult<std::sync::MutexGuard<'_, Controller>> {
        self.ctl.lock().map_err(|_| PyRuntimeError::new_err("the controller is poisoned"))
    }
}

type DayResult<'py> = (String, String, Vec<String>, Bound<'py, PyArray2<f64>>);

/// The closed-loop day of `scenario` on the plant of `network` with the day `profile`, as
/// `cargo xtask control`: `policy` is `"nmpc"` (with `model`) or `"rule"`.
/// `progress(samples_done, cost_eur)` is called after every sample; Ctrl-C stops the day.
/// Returns the `summary.json` text, the `trajectory.csv` text, and per sample the solver
/// status labels and an array `(steps, 4)` of applied T0s (°C), price (€/MWh), T_s lower
/// bound (°C) and solve time (s).
#[pyfunction]
#[pyo3(signature = (network, scenario, profile, policy, *, model=None, scenario_hash="", progress=None))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn run_day<'py>(
    py: Python<'py>,
    network: &PyNetwork,
    scenario: &PyScenario,
    profile: &PyDayProfile,
    policy: &str,
    model: Option<&PyModel>,
    scenario_hash: &str,
    progress: Option<Py<PyAny>>,
) -> PyResult<DayResult<'py>> {
    let control_model = match (policy, model) {
        ("nmpc", Some(m)) => Some(ControlModel::from_loaded(m.loaded.clone()).map_err(dhs_err)?),
        ("nmpc", None) => return Err(DhsError::new_err("policy `nmpc` needs a model")),
        ("rule" | "heating_curve", _) => None,
        (other, _) => {
            return Err(DhsError::new_err(format!(
                "policy = `{other}`: expected `nmpc`, `rule` or `heating_curve`"
            )));
        }
    };
    let pol = match (&control_model, policy) {
        (Some(m), _) => Policy::Nmpc(m),
        (None, "heating_curve") => Policy::HeatingCurve,
        (None, _) => Policy::Rule,
    };
    let (net, sc, day) = (&network.inner, &scenario.inner, &profile.inner);
    let mut hook = Progress::new(progress);
    let day_run = run(py, &mut hook, |hook| {
        dhs_control::run_day(net, sc, day, pol, &mut |k, cost| hook.tick((k, cost)))
    })?
    .map_err(dhs_err)?;
    let summary = DaySummary::new(&day_run, sc, pol, scenario_hash);
    let summary = serde_json::to_string_pretty(&summary).map_err(dhs_err)?;
    let csv = trajectory_csv(net, &day_run, sc.tau_s);
    let labels = day_run.records.iter().map(|r| r.status.label()).collect();
    let steps = day_run.records.len();
    let values =
        day_run.records.iter().flat_map(|r| [r.t0s_c, r.price_eur_mwh, r.ts_min_c, r.solve_s]);
    let values = array2(py, values.collect(), steps, 4)?;
    Ok((summary, csv, labels, values))
}
