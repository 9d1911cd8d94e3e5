//! Workloads of `benches/main.rs`, as plain functions with a size parameter so that unit
//! tests run them at their smallest size (a benchmark is also a test).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::cells::CellKind;
use crate::model::{SequenceModel, StepJacobians};
use crate::stacked::{StackedDims, StackedRnn};
use crate::train::{Optimizer, SeqData, TrainConfig, TrainableModel, Trainer};

/// One training epoch of exactly the work of `shared/anchors/torch_gru_epoch.py`:
/// synthetic data of `n` samples × 6 inputs → 17 outputs, training split `0.7 n`,
/// `⌊0.7 n / 300⌋` random windows of 300 steps (36 for n = 15690), washout 36,
/// mini-batches of 16, Adam (lr 0.003), a 6-layer standard GRU of width `hidden`
/// ([`EpochBench::new`]) or any model with 6 inputs and 17 outputs
/// ([`EpochBench::with_model`], e.g. the AROMA PI-GRU of `pi-rnn`).
#[derive(Debug)]
pub struct EpochBench<M = StackedRnn> {
    model: M,
    trainer: Trainer,
    optimizer: Optimizer,
    u: Vec<f64>,
    y: Vec<f64>,
    cfg: TrainConfig,
    rng: ChaCha8Rng,
    n_train: usize,
    n_windows: usize,
}

impl EpochBench {
    /// Set-up for `n` samples (paper: 15690) and GRU width `hidden` (9: 54 states; 5: 30).
    pub fn new(n: usize, hidden: usize) -> EpochBench {
        let model =
            StackedRnn::new(CellKind::Gru, StackedDims { n_u: 6, hidden, layers: 6, n_y: 17 }, 0)
                .expect("valid dims");
        EpochBench::with_model(n, model)
    }
}

impl<M: TrainableModel> EpochBench<M> {
    /// Set-up for `n` samples with a given model of 6 inputs and 17 outputs.
    ///
    /// Panics if the model does not have 6 inputs and 17 outputs (a benchmark set-up error).
    pub fn with_model(n: usize, model: M) -> EpochBench<M> {
        let (n_u, n_y) = (6, 17);
        assert_eq!((model.n_inputs(), model.n_outputs()), (n_u, n_y), "EpochBench needs 6 -> 17");
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let u = (0..n * n_u).map(|_| rng.random_range(-1.7..1.7)).collect();
        let y = (0..n * n_y).map(|_| rng.random_range(-1.7..1.7)).collect();
        let cfg = TrainConfig::default();
        let optimizer = Optimizer::new(cfg.optimizer, model.params().n_values());
        let n_train = (0.7 * n as f64) as usize;
        let n_windows = n_train / cfg.window_len;
        EpochBench { model, trainer: Trainer::new(), optimizer, u, y, cfg, rng, n_train, n_windows }
    }

    /// Time steps processed per epoch (windows × 300).
    pub fn steps_per_epoch(&self) -> usize {
        self.n_windows * self.cfg.window_len
    }

    /// Runs one epoch; returns the mean mini-batch loss.
    pub fn run_epoch(&mut self) -> f64 {
        let data =
            SeqData::new("bench", &self.u[..self.n_train * 6], &self.y[..self.n_train * 17], 6, 17)
                .expect("finite synthetic data");
        let starts: Vec<usize> = (0..self.n_windows)
            .map(|_| self.rng.random_range(0..self.n_train - self.cfg.window_len))
            .collect();
        let mut sum = 0.0;
        for chunk in starts.chunks(self.cfg.batch_size) {
            sum += self
                .trainer
                .train_batch(&mut self.model, &mut self.optimizer, &data, chunk, &self.cfg)
                .expect("consistent shapes");
        }
        sum / starts.len().div_ceil(self.cfg.batch_size) as f64
    }
}

/// One f64 step and one step with Jacobians of the 6-layer standard GRU of width `hidden`
/// (n_x = 6 · hidden) with 6 inputs and 17 outputs.
#[derive(Debug)]
pub struct StepBench {
    model: StackedRnn,
    x: Vec<f64>,
    u: Vec<f64>,
    x_next: Vec<f64>,
    y: Vec<f64>,
    jac: StepJacobians,
    scratch: Vec<f64>,
}

impl StepBench {
    /// Set-up at a random state and input.
    pub fn new(hidden: usize) -> StepBench {
        let model =
            StackedRnn::new(CellKind::Gru, StackedDims { n_u: 6, hidden, layers: 6, n_y: 17 }, 1)
                .expect("valid dims");
        let d = model.dims();
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let x = (0..d.n_x).map(|_| rng.random_range(-0.5..0.5)).collect();
        let u = (0..d.n_u).map(|_| rng.random_range(-1.0..1.0)).collect();
        StepBench {
            scratch: vec![0.0; model.scratch_len()],
            jac: StepJacobians::zeros(d),
            x_next: vec![0.0; d.n_x],
            y: vec![0.0; d.n_y],
            model,
            x,
            u,
        }
    }

    /// Number of states.
    pub fn n_x(&self) -> usize {
        self.model.dims().n_x
    }

    /// One step; returns `y[0]`.
    pub fn step(&mut self) -> f64 {
        self.model.step(&self.x, &self.u, &mut self.x_next, &mut self.y, &mut self.scratch);
        self.y[0]
    }

    /// One step with Jacobians; returns `A[0, 0]`.
    pub fn step_jacobians(&mut self) -> f64 {
        self.model.step_jacobians(
            &self.x,
            &self.u,
            &mut self.x_next,
            &mut self.y,
            &mut self.jac,
            &mut self.scratch,
        );
        self.jac.a[(0, 0)]
    }
}

/// Which kernel [`matmul_nt`] uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kernel {
    /// Transpose of `b`, then the four-row blocked hand loop (the tape's choice below the
    /// faer threshold).
    Blocked,
    /// Plain dot-product loop.
    Dot,
    /// faer's `matmul`.
    Faer,
}

/// `c[m×n] += a[m×k] b[n×k]ᵀ` by the chosen kernel, for the kernel-choice measurement.
#[allow(clippy::too_many_arguments)] // a measurement harness mirroring the kernel signature
pub fn matmul_nt(
    c: &mut [f64],
    a: &[f64],
    b: &[f64],
    m: usize,
    n: usize,
    k: usize,
    kernel: Kernel,
    tbuf: &mut Vec<f64>,
) {
    match kernel {
        Kernel::Faer => crate::kernels::gemm_nt_faer(c, a, b, m, n, k),
        Kernel::Dot => crate::kernels::gemm_nt_hand(c, a, b, m, n, k),
        Kernel::Blocked => {
            tbuf.clear();
            tbuf.resize(n * k, 0.0);
            for j in 0..n {
                for p in 0..k {
                    tbuf[p * n + j] = b[j * k + p];
                }
            }
            crate::kernels::gemm_nn_hand(c, a, tbuf, m, n, k);
        }
    }
}
