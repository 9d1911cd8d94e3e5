//! Test support (feature `test-support`, and this crate's own tests): an affine model with
//! exact Jacobians, a synthetic scenario, and the bench bodies. Not part of the
//! controller's API.
//!
//! - [`ScalarModel`]: a one-state linear model to check observers by hand.
//! - [`LinearModel`]: `x+ = A x + B u + e`, `y = C x + D u + f` (known-optimum tests).
//! - [`SyntheticScenario`]: the synthetic price, demands and initial state that the CasADi + Ipopt
//!   comparison script `examples/casadi_ipopt_nmpc.py` also uses.
//! - [`BenchSetup`]: a controller on any model with the bench bodies (one solve cold or warm,
//!   the phases of an SQP iteration). The benchmarked models are pi-rnn's PI-GRU and
//!   rnn-core's stacked GRU, built in `src/bench_models.rs` (dev-dependencies only).

use faer::Mat;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rnn_core::{ModelDims, SequenceModel, StepJacobians};

use crate::config::{NmpcConfig, SignalMap};
use crate::controller::{Controller, SolveReport};
use crate::problem::SolveInput;
use crate::qp::QpOutcome;

/// The scalar linear model `x+ = 0.9 x + 0.5 u`, `y = [2 x, x + u]` (one state, one input,
/// two outputs; observable through y0), with exact Jacobians: observers and trajectory
/// bookkeeping can be checked against it by hand.
#[derive(Debug, Clone, Copy, Default)]
pub struct ScalarModel;

impl SequenceModel for ScalarModel {
    fn dims(&self) -> ModelDims {
        ModelDims { n_x: 1, n_u: 1, n_y: 2 }
    }
    fn scratch_len(&self) -> usize {
        0
    }
    fn step(&self, x: &[f64], u: &[f64], xn: &mut [f64], y: &mut [f64], _: &mut [f64]) {
        xn[0] = 0.9 * x[0] + 0.5 * u[0];
        y[0] = 2.0 * x[0];
        y[1] = x[0] + u[0];
    }
    fn step_jacobians(
        &self,
        x: &[f64],
        u: &[f64],
        xn: &mut [f64],
        y: &mut [f64],
        j: &mut StepJacobians,
        s: &mut [f64],
    ) {
        self.step(x, u, xn, y, s);
        j.a[(0, 0)] = 0.9;
        j.b[(0, 0)] = 0.5;
        j.c[(0, 0)] = 2.0;
        j.c[(1, 0)] = 1.0;
        j.d[(1, 0)] = 1.0;
    }
}

/// An affine state-space model `x+ = A x + B u + e`, `y = C x + D u + f`.
#[derive(Debug, Clone)]
pub struct LinearModel {
    /// A, n_x × n_x.
    pub a: Mat<f64>,
    /// B, n_x × n_u.
    pub b: Mat<f64>,
    /// C, n_y × n_x.
    pub c: Mat<f64>,
    /// D, n_y × n_u.
    pub d: Mat<f64>,
    /// State offset e, length n_x.
    pub e: Vec<f64>,
    /// Output offset f, length n_y.
    pub f: Vec<f64>,
}

impl SequenceModel for LinearModel {
    fn dims(&self) -> ModelDims {
        ModelDims { n_x: self.a.nrows(), n_u: self.b.ncols(), n_y: self.c.nrows() }
    }
    fn scratch_len(&self) -> usize {
        0
    }
    fn step(&self, x: &[f64], u: &[f64], x_next: &mut [f64], y: &mut [f64], _scratch: &mut [f64]) {
        let d = self.dims();
        for i in 0..d.n_x {
            let mut acc = self.e[i];
            for j in 0..d.n_x {
                acc += self.a[(i, j)] * x[j];
            }
            for j in 0..d.n_u {
                acc += self.b[(i, j)] * u[j];
            }
            x_next[i] = acc;
        }
        for i in 0..d.n_y {
            let mut acc = self.f[i];
            for j in 0..d.n_x {
                acc += self.c[(i, j)] * x[j];
            }
            for j in 0..d.n_u {
                acc += self.d[(i, j)] * u[j];
            }
            y[i] = acc;
        }
    }
    fn step_jacobians(
        &self,
        x: &[f64],
        u: &[f64],
        x_next: &mut [f64],
        y: &mut [f64],
        jac: &mut StepJacobians,
        scratch: &mut [f64],
    ) {
        self.step(x, u, x_next, y, scratch);
        jac.a.copy_from(&self.a);
        jac.b.copy_from(&self.b);
        jac.c.copy_from(&self.c);
        jac.d.copy_from(&self.d);
    }
}

/// The synthetic scenario of the CasADi + Ipopt comparison over `n_steps` steps: price
/// `60 + 40 sin(2π (k·5/60 − 8)/24)` €/MWh, demands `800 + 300 sin(2π (k·5/60 − 6)/24 + φ_i)` kW
/// with φ_i ~ U(0, 1), and x0 ~ U(−0.3, 0.3), all seeded.
#[derive(Debug, Clone, PartialEq)]
pub struct SyntheticScenario {
    /// Price per step, €/MWh.
    pub price_eur_mwh: Vec<f64>,
    /// Demands, row-major steps × loads, kW.
    pub demand_kw: Vec<f64>,
    /// Initial state.
    pub x0: Vec<f64>,
    /// Lower bound of the load supply temperatures per step (the paper's day/night schedule
    /// from step 0 = midnight), °C.
    pub ts_min_c: Vec<f64>,
}

impl SyntheticScenario {
    /// The scenario for `n_steps` steps, `n_loads` loads and `n_x` states.
    pub fn new(n_steps: usize, n_loads: usize, n_x: usize, seed: u64) -> SyntheticScenario {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let phase: Vec<f64> = (0..n_loads).map(|_| rng.random_range(0.0..1.0)).collect();
        let tau = std::f64::consts::TAU;
        let hours = |k: usize| k as f64 * 5.0 / 60.0;
        let price_eur_mwh =
            (0..n_steps).map(|k| 60.0 + 40.0 * (tau * (hours(k) - 8.0) / 24.0).sin()).collect();
        let mut demand_kw = Vec::with_capacity(n_steps * n_loads);
        for k in 0..n_steps {
            for p in &phase {
                demand_kw.push(800.0 + 300.0 * (tau * (hours(k) - 6.0) / 24.0 + p).sin());
            }
        }
        let x0 = (0..n_x).map(|_| rng.random_range(-0.3..0.3)).collect();
        let ts_min_c = crate::DayNightBound::default().horizon(0, n_steps);
        SyntheticScenario { price_eur_mwh, demand_kw, x0, ts_min_c }
    }
}

/// A controller on a bench model and the synthetic scenario (one step longer than the horizon, for
/// the warm solve of the next step). A bench body; the models are built by the benches and
/// tests (`src/bench_models.rs`: pi-rnn's PI-GRU and rnn-core's stacked GRU).
#[derive(Debug)]
pub struct BenchSetup<M: SequenceModel> {
    /// The model.
    pub model: M,
    /// The controller.
    pub controller: Controller,
    /// The scenario (N + 1 steps).
    pub scenario: SyntheticScenario,
    n_loads: usize,
}

impl<M: SequenceModel> BenchSetup<M> {
    /// Builds the setup for `model` (5 loads, `docs/formats.md` §5 signals) with horizon
    /// `horizon_steps` (blocks of 6).
    pub fn new(model: M, horizon_steps: usize) -> BenchSetup<M> {
        BenchSetup::with_loads(model, horizon_steps, 5)
    }

    /// The setup for a model of `n_loads` loads (inputs `[T0s, P_1..P_n]`, outputs of
    /// [`SignalMap::contract`]).
    pub fn with_loads(model: M, horizon_steps: usize, n_loads: usize) -> BenchSetup<M> {
        let cfg = NmpcConfig { horizon_steps, ..NmpcConfig::default() };
        let controller =
            Controller::new(&model, cfg, SignalMap::contract(n_loads)).expect("valid bench setup");
        let scenario = SyntheticScenario::new(horizon_steps + 1, n_loads, model.dims().n_x, 0);
        BenchSetup { model, controller, scenario, n_loads }
    }

    /// A cold solve at step 0 (previous plan forgotten, last input 75 °C).
    pub fn solve_cold(&mut self) -> SolveReport {
        self.controller.reset();
        let n = self.controller.config().horizon_steps;
        let input = input_at(&self.scenario, n, self.n_loads, 0, &self.scenario.x0, 75.0);
        self.controller.solve(&self.model, &input).expect("valid bench data")
    }

    /// The state at step 1 when `applied` was applied at step 0 (the plant is the model).
    pub fn next_state(&self, applied: f64) -> Vec<f64> {
        let n = self.model.dims();
        let mut u = vec![applied];
        u.extend_from_slice(&self.scenario.demand_kw[..self.n_loads]);
        let mut x1 = vec![0.0; n.n_x];
        let mut y = vec![0.0; n.n_y];
        let mut scratch = vec![0.0; self.model.scratch_len()];
        self.model.step(&self.scenario.x0, &u, &mut x1, &mut y, &mut scratch);
        x1
    }

    /// A warm solve at step 1 from `x1` after a solve at step 0 that applied `applied`.
    pub fn solve_warm(&mut self, x1: &[f64], applied: f64) -> SolveReport {
        let n = self.controller.config().horizon_steps;
        let input = input_at(&self.scenario, n, self.n_loads, 1, x1, applied);
        self.controller.solve(&self.model, &input).expect("valid bench data")
    }

    /// Linearises at the current iterate once more, so that the phase functions below can be
    /// timed one at a time on the data of a real SQP iteration.
    pub fn prepare_phases(&mut self) {
        let ws = &mut self.controller.ws;
        ws.linearise(&self.model);
        ws.condense(ws.cfg.sqp.hessian_reg_min);
    }

    /// Phase "simulation": one merit evaluation (N model steps).
    pub fn phase_simulation(&mut self) -> f64 {
        self.controller.ws.evaluate_current(&self.model).objective.total()
    }

    /// Phase "Jacobians": N model steps with their directional derivatives (the sensitivity
    /// recursion).
    pub fn phase_jacobians(&mut self) {
        self.controller.ws.linearise(&self.model);
    }

    /// Phase "condensing": QP assembly from the sensitivities.
    pub fn phase_condensing(&mut self) {
        let ws = &mut self.controller.ws;
        ws.condense(ws.cfg.sqp.hessian_reg_min);
    }

    /// Phase "QP": one QP solve (working set and clarabel, as the SQP does); true when solved.
    pub fn phase_qp(&mut self) -> bool {
        self.controller.ws.solve_qp(f64::INFINITY) == QpOutcome::Solved
    }
}

/// The solve data of step `shift` of the scenario.
fn input_at<'a>(
    sc: &'a SyntheticScenario,
    n: usize,
    n_loads: usize,
    shift: usize,
    x0: &'a [f64],
    last: f64,
) -> SolveInput<'a> {
    SolveInput {
        x0,
        last_t0s_c: last,
        price_eur_mwh: &sc.price_eur_mwh[shift..shift + n],
        demand_kw: &sc.demand_kw[shift * n_loads..(shift + n) * n_loads],
        ts_min_c: &sc.ts_min_c[shift..shift + n],
    }
}
