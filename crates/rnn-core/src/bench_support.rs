//! Workloads of `benches/main.rs`, as plain functions with a size parameter so that unit
//! tests run them at their smallest size (a benchmark is also a test).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::cells::CellKind;
use crate::error::RnnError;
use crate::model::{SequenceModel, StepJacobians};
use crate::stacked::{StackedDims, StackedRnn};
use crate::train::{Optimizer, SeqData, TrainConfig, TrainableModel, Trainer};

/// Normalised identification data for [`EpochBench`]: the training and validation blocks,
/// row-major (`u: T × n_u`, `y: T × n_y`), as `cargo xtask train` feeds them to
/// [`crate::train`].
#[derive(Debug, Clone, PartialEq)]
pub struct EpochData {
    /// Inputs per sample.
    pub n_u: usize,
    /// Outputs per sample.
    pub n_y: usize,
    /// Training inputs.
    pub train_u: Vec<f64>,
    /// Training outputs.
    pub train_y: Vec<f64>,
    /// Validation inputs.
    pub val_u: Vec<f64>,
    /// Validation outputs.
    pub val_y: Vec<f64>,
}

/// One epoch of [`crate::train`] (the loop body of [`Trainer::train`], with the same calls):
/// `windows_per_epoch` random window starts (default `train_len / window_len`) drawn from
/// the trainer's seeded generator, mini-batches of `batch_size` with the washout of `cfg`,
/// one optimizer step per batch, then the free-run validation. The optimizer state and the
/// generator carry over from epoch to epoch as in training. A standard stacked GRU
/// ([`EpochBench::new`]) or any [`TrainableModel`] ([`EpochBench::with_model`], e.g. the
/// AROMA PI-GRU of `pi-rnn`). A PyTorch counterpart of the epoch is
/// `crates/rnn-core/examples/pytorch_gru_epoch.py`.
#[derive(Debug)]
pub struct EpochBench<M = StackedRnn> {
    model: M,
    trainer: Trainer,
    optimizer: Optimizer,
    data: EpochData,
    cfg: TrainConfig,
    rng: ChaCha8Rng,
    n_windows: usize,
    starts: Vec<usize>,
    pred: Vec<f64>,
}

impl EpochBench {
    /// A standard GRU of `layers` layers of width `hidden` on `data`, initialised with `seed`
    /// as `cargo xtask train --seed` does (which also sets `cfg.seed`).
    pub fn new(
        data: EpochData,
        hidden: usize,
        layers: usize,
        cfg: TrainConfig,
        seed: u64,
    ) -> Result<EpochBench, RnnError> {
        let dims = StackedDims { n_u: data.n_u, hidden, layers, n_y: data.n_y };
        let model = StackedRnn::new(CellKind::Gru, dims, seed)?;
        EpochBench::with_model(model, data, TrainConfig { seed, ..cfg })
    }
}

impl<M: TrainableModel> EpochBench<M> {
    /// Set-up for `model` on `data` with the trainer settings `cfg`; errors if the shapes do
    /// not match, the data are not finite, or the blocks are too short for `cfg`.
    pub fn with_model(
        model: M,
        data: EpochData,
        cfg: TrainConfig,
    ) -> Result<EpochBench<M>, RnnError> {
        cfg.validate()?;
        let (train, val) = data_sets(&data)?;
        if (model.n_inputs(), model.n_outputs()) != (data.n_u, data.n_y) {
            return Err(crate::error::shape_err(
                "EpochBench model",
                format!("{} -> {}", data.n_u, data.n_y),
                format!("{} -> {}", model.n_inputs(), model.n_outputs()),
            ));
        }
        if train.len() <= cfg.window_len || val.len() <= cfg.washout {
            return Err(RnnError::TooShort {
                what: "EpochBench data",
                len: train.len().min(val.len()),
                needed: cfg.window_len + 1,
            });
        }
        let n_windows = cfg.windows_per_epoch.unwrap_or(train.len() / cfg.window_len).max(1);
        let optimizer = Optimizer::new(cfg.optimizer, model.params().n_values());
        let rng = ChaCha8Rng::seed_from_u64(cfg.seed);
        Ok(EpochBench {
            model,
            trainer: Trainer::new(),
            optimizer,
            data,
            cfg,
            rng,
            n_windows,
            starts: Vec::new(),
            pred: Vec::new(),
        })
    }

    /// Training windows per epoch.
    pub fn windows_per_epoch(&self) -> usize {
        self.n_windows
    }

    /// Time steps processed per epoch: windows × window length, plus the validation run.
    pub fn steps_per_epoch(&self) -> usize {
        self.n_windows * self.cfg.window_len + self.data.val_u.len() / self.data.n_u
    }

    /// Runs one epoch; returns the training loss as [`crate::EpochRecord::train_loss`]
    /// (batch losses weighted by their windows) and the validation FIT, %.
    pub fn run_epoch(&mut self) -> Result<(f64, f64), RnnError> {
        let (train, val) = data_sets(&self.data)?;
        let cfg = &self.cfg;
        self.starts.clear();
        let span = train.len() - cfg.window_len;
        self.starts.extend((0..self.n_windows).map(|_| self.rng.random_range(0..span)));
        let (mut loss_sum, mut weight) = (0.0, 0usize);
        for chunk in self.starts.chunks(cfg.batch_size) {
            let l = self.trainer.train_batch(
                &mut self.model,
                &mut self.optimizer,
                &train,
                chunk,
                cfg,
            )?;
            loss_sum += l * chunk.len() as f64;
            weight += chunk.len();
        }
        let (_, fit) = self.trainer.evaluate(&self.model, &val, cfg.washout, &mut self.pred)?;
        Ok((loss_sum / weight as f64, fit))
    }
}

fn data_sets(d: &EpochData) -> Result<(SeqData<'_>, SeqData<'_>), RnnError> {
    Ok((
        SeqData::new("train", &d.train_u, &d.train_y, d.n_u, d.n_y)?,
        SeqData::new("val", &d.val_u, &d.val_y, d.n_u, d.n_y)?,
    ))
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
    /// faer's `matmul` as the tape calls it (split into products of at most faer's
    /// nano-gemm threshold).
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
