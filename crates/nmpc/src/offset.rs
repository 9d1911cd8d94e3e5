//! [`OutputOffset`]: a model whose outputs carry constant additive disturbances, the
//! prediction model of offset-free NMPC (module [`crate::observer`]).

use rnn_core::{ModelDims, SequenceModel, StepJacobians, Tangents};

use crate::error::NmpcError;

#[cfg(test)]
mod tests;

/// `model` with `y = g(x, u) + d` for a fixed `d` (one value per output, model order and
/// units): the same states, state equation and Jacobians. Solving the NMPC on it with `d`
/// from an offset-free [`crate::Observer`] ([`crate::Observer::disturbance`]) holds the
/// estimated disturbances constant over the horizon, so the soft bounds, the station power
/// and the terminal cost act on the plant's values rather than on the model's.
#[derive(Debug, Clone, Copy)]
pub struct OutputOffset<'a, M: ?Sized> {
    model: &'a M,
    offset: &'a [f64],
}

impl<'a, M: SequenceModel + ?Sized> OutputOffset<'a, M> {
    /// The offset model; `offset` must have one finite value per output of `model`.
    pub fn new(model: &'a M, offset: &'a [f64]) -> Result<OutputOffset<'a, M>, NmpcError> {
        let n_y = model.dims().n_y;
        if offset.len() != n_y {
            return Err(NmpcError::DimensionMismatch {
                what: "output offset (one per model output)",
                expected: n_y,
                got: offset.len(),
            });
        }
        if let Some(index) = offset.iter().position(|v| !v.is_finite()) {
            return Err(NmpcError::NonFinite { what: "output offset", index });
        }
        Ok(OutputOffset { model, offset })
    }

    /// The offsets, model order.
    pub fn offset(&self) -> &[f64] {
        self.offset
    }
}

impl<M: SequenceModel + ?Sized> SequenceModel for OutputOffset<'_, M> {
    fn dims(&self) -> ModelDims {
        self.model.dims()
    }

    fn scratch_len(&self) -> usize {
        self.model.scratch_len()
    }

    fn step(&self, x: &[f64], u: &[f64], x_next: &mut [f64], y: &mut [f64], scratch: &mut [f64]) {
        self.model.step(x, u, x_next, y, scratch);
        for (yi, di) in y.iter_mut().zip(self.offset) {
            *yi += di;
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
        self.model.step_jacobians(x, u, x_next, y, jac, scratch);
        for (yi, di) in y.iter_mut().zip(self.offset) {
            *yi += di;
        }
    }

    fn tangent_scratch_len(&self, width: usize) -> usize {
        self.model.tangent_scratch_len(width)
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
        self.model.step_tangents(x, u, x_next, y, tan, scratch);
        for (yi, di) in y.iter_mut().zip(self.offset) {
            *yi += di;
        }
    }
}
