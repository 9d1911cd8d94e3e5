//! [`Model`]: a PI-RNN or a standard stacked RNN behind one type, built from, saved to and
//! loaded from `model.json` + `model.safetensors` bytes.

use rnn_core::{
    CellKind, LagModel, LinearSs, ModelDims, NodeId, Normalization, ParamStore, Scaled,
    SequenceModel, StackedDims, StackedRnn, StepJacobians, Tangents, Tape, TrainableModel,
    WindowInputs,
};

use crate::error::PiRnnError;
use crate::model_file::{Architecture, ModelFile, file_err};
use crate::pirnn::PiRnn;

/// A trainable model on normalised signals: the PI-RNN, the standard stacked GRU/LSTM, or a
/// linear baseline (ARX, OE, SS).
#[derive(Debug, Clone, PartialEq)]
pub enum Model {
    /// The physics-informed model (`kind` pi_gru / pi_lstm).
    Pi(PiRnn),
    /// The standard stacked model (`kind` gru / lstm), inputs `[T0s, P...]`, all outputs.
    Standard(StackedRnn),
    /// An ARX (`kind` arx) or OE (`kind` oe) model in companion form.
    Lag(LagModel),
    /// A linear state-space model (`kind` ss).
    Ss(LinearSs),
}

/// The model of `file`'s family and sizes with zero parameters (PI models: their wiring).
fn zeros(file: &ModelFile) -> Result<Model, PiRnnError> {
    let (n_u, n_y) = (file.inputs.len(), file.outputs.len());
    let stacked = |kind: CellKind, hidden: usize, layers: usize| -> Result<Model, PiRnnError> {
        let dims = StackedDims { n_u, hidden, layers, n_y };
        Ok(Model::Standard(StackedRnn::zeros(kind, dims)?))
    };
    Ok(match file.architecture {
        Architecture::PiGru { .. } | Architecture::PiLstm { .. } => {
            Model::Pi(PiRnn::from_file(file)?)
        }
        Architecture::Gru { hidden, layers } => stacked(CellKind::Gru, hidden, layers)?,
        Architecture::Lstm { hidden, layers } => stacked(CellKind::Lstm, hidden, layers)?,
        Architecture::Arx { arx } => {
            let arx = arx.ok_or_else(|| file_err("arx", "missing"))?;
            Model::Lag(LagModel::arx_zeros(n_u, n_y, arx)?)
        }
        Architecture::Oe { oe } => Model::Lag(LagModel::oe_zeros(n_u, n_y, oe)?),
        Architecture::Ss { ss } => Model::Ss(LinearSs::zeros(n_u, n_y, ss)?),
    })
}

impl Model {
    /// A freshly initialised model (PyTorch defaults, `ChaCha8Rng::seed_from_u64(seed)`) for
    /// the layout and statistics of `file` (which must validate). A linear model starts with
    /// zero parameters: its initial estimate comes from the data ([`crate::Identification`]).
    pub fn new(file: &ModelFile, seed: u64) -> Result<Model, PiRnnError> {
        file.validate()?;
        let stacked = |kind: CellKind, hidden: usize, layers: usize| -> Result<Model, PiRnnError> {
            let dims =
                StackedDims { n_u: file.inputs.len(), hidden, layers, n_y: file.outputs.len() };
            Ok(Model::Standard(StackedRnn::new(kind, dims, seed)?))
        };
        Ok(match file.architecture {
            Architecture::PiGru { .. } | Architecture::PiLstm { .. } => {
                let mut m = PiRnn::from_file(file)?;
                m.init(seed);
                Model::Pi(m)
            }
            Architecture::Gru { hidden, layers } => stacked(CellKind::Gru, hidden, layers)?,
            Architecture::Lstm { hidden, layers } => stacked(CellKind::Lstm, hidden, layers)?,
            Architecture::Arx { .. } | Architecture::Oe { .. } | Architecture::Ss { .. } => {
                zeros(file)?
            }
        })
    }

    /// Loads a model from `model.json` text and `model.safetensors` bytes (f32 or f64); the
    /// public loader is [`crate::LoadedModel::from_bytes`]; the tests compare the two.
    #[cfg(test)]
    pub(crate) fn load(
        model_json: &str,
        safetensors: &[u8],
    ) -> Result<(ModelFile, Model), PiRnnError> {
        let file = ModelFile::from_json_str(model_json)?;
        let model = Model::from_parts(&file, safetensors)?;
        Ok((file, model))
    }

    /// The model of a (validated) description with the parameters of `safetensors`.
    pub(crate) fn from_parts(file: &ModelFile, safetensors: &[u8]) -> Result<Model, PiRnnError> {
        let mut model = zeros(file)?;
        model.params_mut().load_safetensors_bytes(safetensors)?;
        Ok(model)
    }

    /// The parameters as f64 safetensors under the PyTorch names of `docs/formats.md` §5.
    pub fn to_safetensors_bytes(&self) -> Result<Vec<u8>, PiRnnError> {
        Ok(self.params().to_safetensors_bytes()?)
    }

    /// The model in physical units (inputs and outputs de-normalised with `file`'s statistics).
    pub fn into_physical(self, file: &ModelFile) -> Result<Scaled<Model>, PiRnnError> {
        let (u, y) = (file.normalization(&file.inputs)?, file.normalization(&file.outputs)?);
        Ok(Scaled::new(self, u, y)?)
    }

    /// Statistics of the model's inputs and outputs from `file`.
    pub fn norms(file: &ModelFile) -> Result<(Normalization, Normalization), PiRnnError> {
        Ok((file.normalization(&file.inputs)?, file.normalization(&file.outputs)?))
    }
}

impl TrainableModel for Model {
    fn n_inputs(&self) -> usize {
        match self {
            Model::Pi(m) => m.n_inputs(),
            Model::Standard(m) => m.n_inputs(),
            Model::Lag(m) => m.n_inputs(),
            Model::Ss(m) => m.n_inputs(),
        }
    }

    fn n_outputs(&self) -> usize {
        match self {
            Model::Pi(m) => m.n_outputs(),
            Model::Standard(m) => m.n_outputs(),
            Model::Lag(m) => m.n_outputs(),
            Model::Ss(m) => m.n_outputs(),
        }
    }

    fn params(&self) -> &ParamStore {
        match self {
            Model::Pi(m) => m.params(),
            Model::Standard(m) => m.params(),
            Model::Lag(m) => m.params(),
            Model::Ss(m) => m.params(),
        }
    }

    fn params_mut(&mut self) -> &mut ParamStore {
        match self {
            Model::Pi(m) => m.params_mut(),
            Model::Standard(m) => m.params_mut(),
            Model::Lag(m) => m.params_mut(),
            Model::Ss(m) => m.params_mut(),
        }
    }

    fn forward_window(
        &self,
        tape: &mut Tape,
        window: &WindowInputs<'_>,
        outputs: &mut Vec<NodeId>,
    ) -> Result<(), rnn_core::RnnError> {
        match self {
            Model::Pi(m) => m.forward_window(tape, window, outputs),
            Model::Standard(m) => m.forward_window(tape, window, outputs),
            Model::Lag(m) => m.forward_window(tape, window, outputs),
            Model::Ss(m) => m.forward_window(tape, window, outputs),
        }
    }
}

impl SequenceModel for Model {
    fn dims(&self) -> ModelDims {
        match self {
            Model::Pi(m) => SequenceModel::dims(m),
            Model::Standard(m) => SequenceModel::dims(m),
            Model::Lag(m) => SequenceModel::dims(m),
            Model::Ss(m) => SequenceModel::dims(m),
        }
    }

    fn scratch_len(&self) -> usize {
        match self {
            Model::Pi(m) => m.scratch_len(),
            Model::Standard(m) => m.scratch_len(),
            Model::Lag(m) => m.scratch_len(),
            Model::Ss(m) => m.scratch_len(),
        }
    }

    fn step(&self, x: &[f64], u: &[f64], x_next: &mut [f64], y: &mut [f64], scratch: &mut [f64]) {
        match self {
            Model::Pi(m) => m.step(x, u, x_next, y, scratch),
            Model::Standard(m) => m.step(x, u, x_next, y, scratch),
            Model::Lag(m) => m.step(x, u, x_next, y, scratch),
            Model::Ss(m) => m.step(x, u, x_next, y, scratch),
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
        match self {
            Model::Pi(m) => m.step_jacobians(x, u, x_next, y, jac, scratch),
            Model::Standard(m) => m.step_jacobians(x, u, x_next, y, jac, scratch),
            Model::Lag(m) => m.step_jacobians(x, u, x_next, y, jac, scratch),
            Model::Ss(m) => m.step_jacobians(x, u, x_next, y, jac, scratch),
        }
    }

    fn tangent_scratch_len(&self, width: usize) -> usize {
        match self {
            Model::Pi(m) => m.tangent_scratch_len(width),
            Model::Standard(m) => m.tangent_scratch_len(width),
            Model::Lag(m) => m.tangent_scratch_len(width),
            Model::Ss(m) => m.tangent_scratch_len(width),
        }
    }

    fn step_tangents(
        &self,
        x: &[f64],
        u: &[f64],
        x_next: &mut [f64],
        y: &mut [f64],
        tan: Tangents<'_>,
        scratch: &mut [f64],
    ) {
        match self {
            Model::Pi(m) => m.step_tangents(x, u, x_next, y, tan, scratch),
            Model::Standard(m) => m.step_tangents(x, u, x_next, y, tan, scratch),
            Model::Lag(m) => m.step_tangents(x, u, x_next, y, tan, scratch),
            Model::Ss(m) => m.step_tangents(x, u, x_next, y, tan, scratch),
        }
    }
}
